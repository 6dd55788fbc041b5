#pragma once
// The PyTorch fixtures: one case (what one test reads together, e.g. one layer's inputs, weights,
// outputs and gradients) is one file tests/fixtures/<area>/<case>.safetensors, written by the
// tests/fixtures/gen_*.py scripts through tests/fixtures/fixture_io.py. Its tensors are named
// "<case>__<key>"; a Fixture takes the keys.
//
//   const m23::testing::Fixture fx("attention", "self");
//   Tensor x = fx("x");                         // "self__x", as float32
//   std::vector<int64_t> t = fx.ints("t");      // int64 (or whole-number) values, exact
//
// A file is read once per test binary (the files are a few hundred KB at most).
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "tensor/io_common.h"
#include "tensor/io_safetensors.h"
#include "tensor/tensor.h"

namespace m23::testing {

class Fixture {
 public:
  // Reads tests/fixtures/<area>/<name>.safetensors (an m23::Error naming the file if it cannot).
  Fixture(std::string_view area, std::string_view name);

  // tests/fixtures/<area>/<name>.safetensors, and whether it is there.
  static std::filesystem::path path(std::string_view area, std::string_view name);
  static bool exists(std::string_view area, std::string_view name);

  // The tensor "<name>__<key>" as float32 (HostArray::to_tensor); a missing key is an m23::Error
  // naming the file and the tensor.
  Tensor operator()(std::string_view key) const;
  // Its values as int64 (HostArray::to_int64: integer dtypes exactly, floats if whole numbers).
  std::vector<int64_t> ints(std::string_view key) const;
  const HostArray& array(std::string_view key) const;
  bool has(std::string_view key) const;
  // Every key of the case, in file order (the "<name>__" prefix taken off).
  std::vector<std::string> keys() const;

  const std::string& name() const { return name_; }

 private:
  std::string name_;
  std::filesystem::path path_;
  std::shared_ptr<const SafeTensorsFile> file_;
};

}  // namespace m23::testing
