# m23_nn: Module and layers, fused attention, decoder layers, optimizers, checkpoints
# (../shared/DESIGN.md). Depends on m23_tensor and m23_text only.
#
# Three rooms, strictly downward (scripts/layering.cmake checks it, ctest `layering`):
#   kernels/  fused autograd kernels over raw tensors, no Module: multi-head and view attention (with
#             their naive references), the GRU recurrence. Include neither modules/ nor models/.
#   modules/  generic building blocks with PyTorch's names: Module, init, layers (Linear, LayerNorm,
#             Embedding, ...), Conv1d, GRU, the Transformer layers, optimizers, checkpoints. May
#             include kernels/.
#   models/   the networks of this project: the Motion-2-to-3 denoisers, the text encoders (learned
#             and GloVe: word_vectors.h reads the vector files for its encoder, so it lives here), the
#             T2M evaluator. May include modules/ and kernels/.
add_library(m23_nn STATIC
  kernels/attention.cpp
  kernels/attention_backward.cpp
  kernels/attention_reference.cpp
  kernels/view_attention.cpp
  kernels/gru.cpp
  modules/init.cpp
  modules/module.cpp
  modules/layers.cpp
  modules/conv1d.cpp
  modules/recurrent.cpp
  modules/transformer.cpp
  modules/optim.cpp
  modules/checkpoint.cpp
  models/denoiser.cpp
  models/text_encoder.cpp
  models/word_vectors.cpp
  models/t2m_evaluator.cpp
  models/clip_text.cpp
  models/clip_text_encoder.cpp
)
target_link_libraries(m23_nn PUBLIC m23_tensor m23_text)
add_library(m23::nn ALIAS m23_nn)
