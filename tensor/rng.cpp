#include "tensor/rng.h"

#include <cmath>

#include "tensor/threads.h"

namespace m23 {
namespace {
constexpr uint32_t kM0 = 0xD2511F53u, kM1 = 0xCD9E8D57u;  // Philox multipliers
constexpr uint32_t kW0 = 0x9E3779B9u, kW1 = 0xBB67AE85u;  // Weyl key increments
constexpr float kInv24 = 1.0f / 16777216.0f;              // 2^-24
constexpr int64_t kBlocksPerTask = 1024;                  // parallel grain, in Philox blocks

std::array<uint32_t, 4> block(uint64_t seed, uint64_t block_index) {
  return philox4x32({static_cast<uint32_t>(block_index), static_cast<uint32_t>(block_index >> 32), 0u, 0u},
                    seed);
}

// Runs fn(block_index, out_block, count) over the blocks covering [first, first + n), in parallel;
// each output element depends only on its counter.
template <class Fn>
void for_blocks(float* out, int64_t n, uint64_t first, Fn fn) {
  const uint64_t b0 = first / 4;
  const int64_t nblocks = (n + 3) / 4;
#pragma omp parallel for schedule(static) if (nblocks > kBlocksPerTask) num_threads(num_threads())
  for (int64_t b = 0; b < nblocks; ++b) {
    const int64_t i = b * 4;
    fn(b0 + static_cast<uint64_t>(b), out + i, static_cast<int>(std::min<int64_t>(4, n - i)));
  }
}
}  // namespace

std::array<uint32_t, 4> philox4x32(std::array<uint32_t, 4> c, uint64_t key) {
  uint32_t k0 = static_cast<uint32_t>(key), k1 = static_cast<uint32_t>(key >> 32);
  for (int r = 0; r < 10; ++r) {
    const uint64_t p0 = static_cast<uint64_t>(kM0) * c[0];
    const uint64_t p1 = static_cast<uint64_t>(kM1) * c[2];
    c = {static_cast<uint32_t>(p1 >> 32) ^ c[1] ^ k0, static_cast<uint32_t>(p1),
         static_cast<uint32_t>(p0 >> 32) ^ c[3] ^ k1, static_cast<uint32_t>(p0)};
    k0 += kW0;
    k1 += kW1;
  }
  return c;
}

float uniform_at(uint64_t seed, uint64_t index) {
  return static_cast<float>(block(seed, index / 4)[index % 4] >> 8) * kInv24;
}

void fill_uniform(float* out, int64_t n, uint64_t seed, uint64_t first) {
  M23_CHECK(first % 4 == 0, "fill_uniform: stream offset {} is not a multiple of 4", first);
  for_blocks(out, n, first, [seed](uint64_t b, float* o, int cnt) {
    const auto r = block(seed, b);
    for (int j = 0; j < cnt; ++j) o[j] = static_cast<float>(r[static_cast<size_t>(j)] >> 8) * kInv24;
  });
}

void fill_normal(float* out, int64_t n, uint64_t seed, uint64_t first) {
  M23_CHECK(first % 4 == 0, "fill_normal: stream offset {} is not a multiple of 4", first);
  for_blocks(out, n, first, [seed](uint64_t b, float* o, int cnt) {
    const auto r = block(seed, b);
    float z[4];
    for (int j = 0; j < 4; j += 2) {
      // u1 in (0, 1] keeps log finite; u2 in [0, 1).
      const double u1 = (static_cast<double>(r[static_cast<size_t>(j)] >> 8) + 1.0) * (1.0 / 16777216.0);
      const double u2 = static_cast<double>(r[static_cast<size_t>(j + 1)] >> 8) * (1.0 / 16777216.0);
      const double rad = std::sqrt(-2.0 * std::log(u1)), th = 6.283185307179586 * u2;
      z[j] = static_cast<float>(rad * std::cos(th));
      z[j + 1] = static_cast<float>(rad * std::sin(th));
    }
    for (int j = 0; j < cnt; ++j) o[j] = z[j];
  });
}

Tensor rand(const Shape& shape, Generator& gen) {
  Tensor t = Tensor::empty(shape);
  fill_uniform(t.data(), t.numel(), gen.seed(), gen.reserve(static_cast<uint64_t>(t.numel())));
  return t;
}

Tensor randn(const Shape& shape, Generator& gen) {
  Tensor t = Tensor::empty(shape);
  fill_normal(t.data(), t.numel(), gen.seed(), gen.reserve(static_cast<uint64_t>(t.numel())));
  return t;
}

Tensor uniform(const Shape& shape, float lo, float hi, Generator& gen) {
  Tensor t = rand(shape, gen);
  float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i) p[i] = lo + (hi - lo) * p[i];
  return t;
}

}  // namespace m23
