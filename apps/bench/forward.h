#pragma once
// `m23-bench forward`: one forward pass of a denoiser whose weights come from a state dict under the
// published parameter names — a safetensors file, or a PyTorch file as it is (the released Lightning
// .ckpt: the denoiser is found under its prefix, pipeline/published.h) — on inputs from a
// safetensors file, written to a safetensors file, so anyone can check the port against the
// published PyTorch model.
//
//   m23-bench forward --model 2d|mv --checkpoint W --inputs I.safetensors -o O.safetensors
//
// Inputs: x (B, V, 44, F) f32, t (B) i64, text (B, M, 512) f32, text_len (B) i64, length (B) i64,
// cam (B, V, 5) f32 (multi-view; optional). Output: x0 (B, V, 44, F) f32.
// The model's sizes are read from the weights' shapes (channels, width, layers, ff, text and camera
// widths); the head count is not in any shape: --heads (default 4, the paper's). The buffers the
// published code also saves (sequence_pos_encoder.pe, embed_timestep.sequence_pos_encoder.pe, the
// same table twice) are loaded as the model's state: torch computed them in float32, and they differ
// from m23's own table by up to ~4e-4 at the far positions; a table further than 1e-3 from the
// sinusoid, or two that differ, is refused. Any other unknown or missing key is an error naming it.
#include <filesystem>
#include <string>

namespace m23::bench {

struct ForwardArgs {
  std::string model = "mv";
  std::filesystem::path checkpoint, inputs, output;
  int heads = 4;
};

// Throws m23::Error naming the file and key for any problem; writes the output atomically.
void run_forward(const ForwardArgs& a);

}  // namespace m23::bench
