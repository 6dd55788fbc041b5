#pragma once
// Helpers shared by the I/O tests: raw byte builders for .npy and .safetensors files, on top of
// tests/test_util.h (TempDir, slurp, error_of, CHECK_ERROR: the m23::Error message names the file
// and the problem).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "tensor/io_npy.h"
#include "tensor/io_safetensors.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;
using namespace m23;

// Named, not anonymous: each test file uses only some of these, and inline functions in an
// anonymous namespace would be "defined but not used" there.
namespace m23::testing {

inline void write_raw(const fs::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  REQUIRE(f.good());
}

inline std::string as_string(const std::vector<uint8_t>& v) { return std::string(v.begin(), v.end()); }

template <class T>
inline std::string le_bytes(const std::vector<T>& values) {
  std::string s(values.size() * sizeof(T), '\0');
  if (!values.empty()) std::memcpy(s.data(), values.data(), s.size());
  return s;
}

inline std::string u16le(uint32_t v) {
  return {static_cast<char>(v & 0xff), static_cast<char>((v >> 8) & 0xff)};
}
inline std::string u32le(uint32_t v) { return u16le(v & 0xffff) + u16le(v >> 16); }
inline std::string u64le(uint64_t v) {
  return u32le(static_cast<uint32_t>(v)) + u32le(static_cast<uint32_t>(v >> 32));
}

// A .npy file with the header text exactly as given (no padding added), for malformed headers.
inline std::string npy_raw(const std::string& header, const std::string& data = "", int major = 1,
                           int minor = 0) {
  std::string s = "\x93NUMPY";
  s += static_cast<char>(major);
  s += static_cast<char>(minor);
  s += major == 1 ? u16le(static_cast<uint32_t>(header.size())) : u32le(static_cast<uint32_t>(header.size()));
  return s + header + data;
}

// A .npy file with a header dict padded the way numpy pads it (to 64 bytes, '\n' last).
inline std::string npy_file(const std::string& dict, const std::string& data = "", int major = 1) {
  const size_t prefix = major == 1 ? 10 : 12;
  std::string h = dict;
  h.append(64 - (prefix + h.size() + 1) % 64, ' ');
  return npy_raw(h + "\n", data, major);
}

inline std::string npy_dict(const std::string& descr, const std::string& shape,
                            const std::string& fortran = "False") {
  return "{'descr': '" + descr + "', 'fortran_order': " + fortran + ", 'shape': " + shape + ", }";
}

// A .safetensors file: 8-byte length, the JSON as given, the data.
inline std::string st_file(const std::string& json, const std::string& data = "") {
  return u64le(json.size()) + json + data;
}

}  // namespace m23::testing
using namespace m23::testing;
