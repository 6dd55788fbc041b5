#pragma once
// .safetensors files (https://github.com/huggingface/safetensors): an 8-byte little-endian header
// length N, N bytes of JSON {"name": {"dtype": "F32", "shape": [..], "data_offsets": [begin, end]},
// ..., "__metadata__": {"key": "value"}}, then the raw little-endian tensor data.
//
// Read: dtypes F32 F64 I32 I64 U8 BOOL as they are; F16 and BF16 (common in PyTorch checkpoints)
// are converted to F32. The file is validated as strictly as the reference implementation does:
// the tensors must tile the data section exactly (no overlaps, no holes, nothing after the last
// one), names are unique, metadata values are strings. Any violation is an m23::Error naming the
// file and the problem. The file is mapped once, so checkpoints of hundreds of MB load at memory
// speed.
//
// Write: tensors in the given order, packed back to back; the header is padded with spaces so that
// the data starts at a multiple of 8 bytes, as the reference writer does. Writes are atomic.
#include <cstdint>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "tensor/io_common.h"
#include "tensor/tensor.h"

namespace m23 {

struct SafeTensorsFile {
  std::map<std::string, std::string> metadata;             // "__metadata__"
  std::vector<std::pair<std::string, HostArray>> tensors;  // header order when read

  const HostArray* find(std::string_view name) const;  // null if absent
  const HostArray& at(std::string_view name) const;    // throws naming the missing tensor
  // Appends; throws if the name is taken or is "__metadata__".
  void add(std::string name, HostArray array);
};

SafeTensorsFile read_safetensors(const std::filesystem::path& path);
void write_safetensors(const std::filesystem::path& path, const SafeTensorsFile& file);

// The same, on memory buffers. `source` names the buffer in error messages.
SafeTensorsFile decode_safetensors(std::span<const uint8_t> data, std::string_view source = "<memory>");
std::vector<uint8_t> encode_safetensors(const SafeTensorsFile& file);

// Tensor-level helpers: every tensor converted to float32 (see HostArray::to_tensor), straight from
// the mapped file; `metadata`, if given, receives "__metadata__".
// `dtypes`, if given, receives each tensor's dtype as the file stores it ("F32", "I32", "BF16", ...).
std::map<std::string, Tensor> load_safetensors(const std::filesystem::path& path,
                                               std::map<std::string, std::string>* metadata = nullptr,
                                               std::map<std::string, std::string>* dtypes = nullptr);
// F32 tensors (any strides), stored in name order.
void save_safetensors(const std::filesystem::path& path, const std::map<std::string, Tensor>& tensors,
                      const std::map<std::string, std::string>& metadata = {});

}  // namespace m23
