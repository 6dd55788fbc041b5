#pragma once
// Counter-based random numbers (Philox4x32-10, Salmon et al. 2011). Element i of a draw is a pure
// function of (seed, offset + i), so a tensor of random numbers, or a dropout mask, is the same
// for a seed whatever the thread count and however the work is split — and a mask can be
// regenerated in backward instead of stored.
#include <array>
#include <cstdint>

#include "tensor/tensor.h"

namespace m23 {

// Philox4x32-10 on a 128-bit counter (c0..c3) with a 64-bit key: four uniformly random words.
std::array<uint32_t, 4> philox4x32(std::array<uint32_t, 4> counter, uint64_t key);

// A seed plus a running counter offset. Each draw reserves its elements' counters.
class Generator {
 public:
  explicit Generator(uint64_t seed = 0) : seed_(seed) {}
  uint64_t seed() const { return seed_; }
  uint64_t offset() const { return offset_; }
  void set_state(uint64_t seed, uint64_t offset) {
    seed_ = seed;
    offset_ = offset;
  }
  // Reserves counters for n elements (rounded up to whole Philox blocks of 4) and returns the
  // first element's counter index.
  uint64_t reserve(uint64_t n) {
    const uint64_t first = offset_;
    offset_ += (n + 3) / 4 * 4;
    return first;
  }

 private:
  uint64_t seed_ = 0;
  uint64_t offset_ = 0;
};

// The i-th uniform in [0, 1) of the stream (seed, index): 24 random bits, exact in fp32.
float uniform_at(uint64_t seed, uint64_t index);

// Fills out[0..n) with the stream's elements first..first+n; `first` must be a multiple of 4.
void fill_uniform(float* out, int64_t n, uint64_t seed, uint64_t first);  // [0, 1)
void fill_normal(float* out, int64_t n, uint64_t seed, uint64_t first);   // N(0, 1), Box-Muller

Tensor rand(const Shape& shape, Generator& gen);   // U[0, 1)
Tensor randn(const Shape& shape, Generator& gen);  // N(0, 1)
// U[lo, hi)
Tensor uniform(const Shape& shape, float lo, float hi, Generator& gen);

}  // namespace m23
