#pragma once
// Helpers shared by the I/O tests: temporary directories, raw byte builders for .npy and
// .safetensors files, and CHECK_ERROR (the m23::Error message names the file and the problem).
#include <doctest/doctest.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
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

namespace fs = std::filesystem;
using namespace m23;

// Named, not anonymous: each test file uses only some of these, and inline functions in an
// anonymous namespace would be "defined but not used" there.
namespace m23_test {

// A fresh directory, removed with its content at scope exit.
class TempDir {
 public:
  TempDir() {
    static std::atomic<int> n{0};
    path_ = fs::temp_directory_path() / fmt::format("m23_test_io_{}_{}", ::getpid(), n++);
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  fs::path operator/(const std::string& name) const { return path_ / name; }
  const fs::path& path() const { return path_; }
  // Names of the files in the directory (to spot leftover temporary files).
  std::vector<std::string> files() const {
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(path_)) out.push_back(e.path().filename().string());
    std::sort(out.begin(), out.end());
    return out;
  }

 private:
  fs::path path_;
};

inline void write_raw(const fs::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  REQUIRE(f.good());
}

inline std::string read_raw(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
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

template <class F>
inline std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "<no m23::Error thrown>";
}

}  // namespace m23_test
using namespace m23_test;

// The message must name the file (or buffer) and the problem.
#define CHECK_ERROR(expr, where, problem)                        \
  do {                                                           \
    const std::string msg_ = error_of([&] { (void)(expr); });    \
    INFO("error message: ", msg_);                               \
    CHECK(msg_.find(std::string(where)) != std::string::npos);   \
    CHECK(msg_.find(std::string(problem)) != std::string::npos); \
  } while (0)
