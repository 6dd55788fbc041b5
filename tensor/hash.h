#pragma once
// The one string hash of m23: 64-bit FNV-1a over bytes, and splitmix64's finaliser to avalanche
// it. Pure functions of their input (no seed state, no platform dependence: bytes are taken as
// unsigned), so what is derived from them (dataset splits, per-clip caption and camera choices, the
// trainer's data fingerprint in checkpoints) is the same on every machine and thread count.
// tests/test_datasets_layout.cpp pins their values.
#include <cstdint>
#include <string_view>

namespace m23 {

inline constexpr uint64_t kFnv1aOffset = 0xcbf29ce484222325ULL;  // FNV-1a 64's offset basis
inline constexpr uint64_t kFnv1aPrime = 0x100000001b3ULL;

// FNV-1a 64 of `bytes`, continuing from `state` (the offset basis starts a fresh hash), so
// fnv1a(b, fnv1a(a)) == fnv1a(a + b).
constexpr uint64_t fnv1a(std::string_view bytes, uint64_t state = kFnv1aOffset) {
  for (char c : bytes) state = (state ^ static_cast<uint8_t>(c)) * kFnv1aPrime;
  return state;
}

// splitmix64's finaliser: a bijection on 64 bits in which every input bit flips about half of
// the output bits.
constexpr uint64_t mix64(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

}  // namespace m23
