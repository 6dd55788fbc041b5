# m23_nn: Module and layers, fused attention, decoder layers, optimizers, checkpoints
# (../shared/DESIGN.md). Depends on m23_tensor only.
add_library(m23_nn STATIC
  # parameters, modules, layers, optimizers, checkpoints
  init.cpp
  module.cpp
  layers.cpp
  optim.cpp
  checkpoint.cpp
  # attention kernels and the layers built on them
  attention.cpp
  attention_backward.cpp
  attention_reference.cpp
  view_attention.cpp
  # Transformer layers (modules over the kernels above)
  transformer.cpp
  # the Motion-2-to-3 denoisers (MDM2D, MDM2DMV)
  denoiser.cpp
)
target_link_libraries(m23_nn PUBLIC m23_tensor m23_text)
add_library(m23::nn ALIAS m23_nn)
# text encoders (captions -> token memory; the tokenizer and vocabulary are in text/)
target_sources(m23_nn PRIVATE text_encoder.cpp word_vectors.cpp)
# sequence layers (Conv1d, GRU) and the T2M evaluator networks of Guo et al. 2022
target_sources(m23_nn PRIVATE recurrent.cpp t2m_evaluator.cpp)
