#pragma once
// CLIP's text transformer (Radford et al. 2021; ViT-B/32's text tower: 12 layers, width 512, 8
// heads, context 77, vocabulary 49,408, projection 512), for inference with published weights:
//   x = token_embedding[ids] + positional_embedding
//   per block: x = x + attn(ln_1(x), causal mask); x = x + c_proj(quick_gelu(c_fc(ln_2(x))))
//              (quick_gelu(h) = h * sigmoid(1.702 h))
//   hidden = ln_final(x)                              (B, T, W): Motion-2-to-3's text memory
//   pooled = hidden[b, argmax(ids[b])] @ text_projection   (B, E): MDM's, at the end-of-text token
// Parameters carry OpenAI's names (token_embedding.weight, positional_embedding,
// transformer.resblocks.N.{ln_1, attn.in_proj_weight, attn.in_proj_bias, attn.out_proj, ln_2,
// mlp.c_fc, mlp.c_proj}, ln_final, text_projection (W, E)).
//
// Weights load from either published layout, found by its names wherever they sit in the file:
//   OpenAI   ViT-B-32.pt (a TorchScript archive) or any state dict with those names (a Lightning
//            checkpoint's "clip_model." entries, a convert'ed .safetensors);
//   Hugging Face  openai/clip-vit-base-patch32's model.safetensors (text_model.embeddings.*,
//            text_model.encoder.layers.N.self_attn.{q,k,v,out}_proj, layer_norm1/2, mlp.fc1/fc2,
//            text_model.final_layer_norm, text_projection.weight = text_projection^T); q, k, v are
//            stacked into in_proj.
// The sizes come from the weights' shapes; the heads from W / 64 (CLIP's rule) unless given.
// float16 weights (OpenAI's ViT-B-32.pt is float16) are read as float32.
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "nn/modules/module.h"
#include "tensor/tensor.h"

namespace m23::nn {

struct ClipTextConfig {
  int64_t vocab = 49408;
  int64_t context = 77;
  int64_t width = 512;
  int64_t heads = 8;
  int64_t layers = 12;
  int64_t embed_dim = 512;  // 0: no text_projection (a Hugging Face CLIPTextModel without it)
};

class ClipTextModel : public Module {
 public:
  explicit ClipTextModel(const ClipTextConfig& cfg);  // parameters 0 until loaded

  // From a state dict in either layout (above). `heads` 0: W / 64. Errors name `source` and the
  // missing or misshapen weight.
  static std::shared_ptr<ClipTextModel> from_state_dict(const std::map<std::string, Tensor>& sd,
                                                        const std::string& source, int64_t heads = 0,
                                                        std::string* layout = nullptr);
  // From a file: .safetensors, or a PyTorch file (tensor/io_torch.h: .pt TorchScript, .ckpt, .pth).
  static std::shared_ptr<ClipTextModel> load(const std::filesystem::path& path, int64_t heads = 0,
                                             std::string* layout = nullptr);

  struct Output {
    Tensor hidden;               // (B, T, W) after ln_final
    Tensor pooled;               // (B, E), undefined without text_projection
    std::vector<Tensor> blocks;  // each block's output (B, T, W), if asked for
  };
  // ids: B rows of T = context ids each (row-major), every id in [0, vocab); the end-of-text token
  // is the largest id of its row (as in CLIP). No autograd (the encoder is frozen).
  Output forward(const std::vector<int64_t>& ids, int64_t batch, bool keep_blocks = false) const;

  const ClipTextConfig& config() const { return cfg_; }

 private:
  ClipTextConfig cfg_;
};

}  // namespace m23::nn
