#pragma once
// HostArray (a typed, C-order, little-endian host array: what .npy and .safetensors files hold)
// and the file plumbing the readers and writers share: whole-file read-only mapping, checked size
// arithmetic, and atomic replacement of a file.
//
// Why a separate type instead of Tensor: Tensor is fp32 only, but data files also carry indices
// (int64), masks (bool) and float64 statistics that must survive a round trip bit for bit.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <functional>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "tensor/error.h"
#include "tensor/shape.h"
#include "tensor/tensor.h"

namespace m23 {

enum class DType : uint8_t { F32, F64, I32, I64, U8, Bool };

// Bytes per element.
size_t dtype_size(DType dtype);
// "float32", "float64", "int32", "int64", "uint8", "bool" (for messages).
const char* dtype_name(DType dtype);

template <class T>
constexpr DType dtype_of() {
  if constexpr (std::is_same_v<T, float>)
    return DType::F32;
  else if constexpr (std::is_same_v<T, double>)
    return DType::F64;
  else if constexpr (std::is_same_v<T, int32_t>)
    return DType::I32;
  else if constexpr (std::is_same_v<T, int64_t>)
    return DType::I64;
  else if constexpr (std::is_same_v<T, uint8_t>)
    return DType::U8;
  else if constexpr (std::is_same_v<T, bool>)
    return DType::Bool;
  else
    static_assert(!sizeof(T*),
                  "HostArray: element type must be float, double, int32_t, int64_t, uint8_t or bool");
}

// A typed host array. `bytes` holds shape.numel() * dtype_size(dtype) bytes in C order,
// little-endian (the layout of both file formats, so reading and writing is a plain copy). Bool
// elements are one byte each; readers treat any nonzero byte as true.
struct HostArray {
  DType dtype = DType::F32;
  Shape shape;
  std::vector<uint8_t> bytes;

  int64_t numel() const { return shape.numel(); }
  size_t nbytes() const { return bytes.size(); }

  // Throws unless the shape is valid (no negative extents, no overflow) and bytes.size() matches it.
  void check(std::string_view context = "HostArray") const;

  static HostArray zeros(DType dtype, const Shape& shape);
  // Takes ownership of `bytes`; throws if their size does not match dtype and shape.
  static HostArray from_bytes(DType dtype, const Shape& shape, std::vector<uint8_t> bytes);
  // float32 copy of a tensor (any strides: non-contiguous views are gathered via contiguous()).
  static HostArray from_tensor(const Tensor& t);
  // values.size() must equal shape.numel(); the dtype follows T (see dtype_of).
  template <class T>
  static HostArray from_values(const Shape& shape, const std::vector<T>& values);

  // Converts any dtype to a float32 tensor (bool -> 0/1; float64 beyond the float range -> +-inf).
  Tensor to_tensor() const;
  std::vector<float> to_float() const;
  std::vector<double> to_double() const;
  // Integer and bool dtypes convert exactly; float dtypes only if every value is a whole number
  // within the int64 range (so that indices saved as floats load, but 2.5 is an error).
  std::vector<int64_t> to_int64() const;
};

template <class T>
HostArray HostArray::from_values(const Shape& shape, const std::vector<T>& values) {
  constexpr DType dt = dtype_of<T>();
  HostArray a = zeros(dt, shape);
  M23_CHECK(static_cast<int64_t>(values.size()) == a.numel(),
            "HostArray::from_values: {} values for shape {} ({} elements)", values.size(), shape, a.numel());
  if constexpr (std::is_same_v<T, bool>) {
    // std::vector<bool> is bit-packed, so it has no data() to copy from.
    for (size_t i = 0; i < values.size(); ++i) a.bytes[i] = values[i] ? 1 : 0;
  } else if (!values.empty()) {
    std::memcpy(a.bytes.data(), values.data(), a.bytes.size());
  }
  return a;
}

namespace io_detail {

// shape.numel(), after checking that every extent is >= 0 and that the product (with zero extents
// counted as 1, so that the strides of the shape cannot overflow either) fits in int64.
int64_t checked_numel(const Shape& shape, std::string_view context);
// checked_numel(shape) * dtype bytes, checked for overflow.
uint64_t checked_nbytes(const Shape& shape, size_t itemsize, std::string_view context);

// IEEE half and bfloat16 to float32 (both exact).
float half_to_float(uint16_t h);
inline float bf16_to_float(uint16_t h) {
  const uint32_t u = static_cast<uint32_t>(h) << 16;
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}

// Converts n little-endian elements of `dtype` at `src` (any alignment) to float32 at `dst`.
void convert_to_f32(DType dtype, const uint8_t* src, int64_t n, float* dst);

// The whole content of a regular file, mapped read-only (one mmap, populated up front, so that
// files of hundreds of MB load at memory speed). Do not truncate a file while it is mapped.
class FileBytes {
 public:
  // `op` prefixes errors: "<op>: <path>: cannot open: No such file or directory".
  FileBytes(const std::filesystem::path& path, std::string_view op);
  ~FileBytes();
  FileBytes(const FileBytes&) = delete;
  FileBytes& operator=(const FileBytes&) = delete;

  std::span<const uint8_t> bytes() const { return {data_, size_}; }

 private:
  const uint8_t* data_ = nullptr;
  size_t size_ = 0;
  void* map_ = nullptr;  // null for an empty file
};

// Receives the content of a file being written by write_file_atomic.
class FileSink {
 public:
  virtual ~FileSink() = default;
  virtual void write(const void* data, size_t n) = 0;
};

// Writes `path` atomically: `produce` streams the content into a temporary file in the same
// directory ("<name>.tmp.<pid>.<n>"), which is flushed to disk (fsync) and renamed over `path`.
// Any failure (disk full, no permission, an exception from `produce`) removes the temporary file,
// leaves an existing `path` untouched and throws "<op>: <path>: <problem>". The new file gets the
// default permissions (0666 minus umask). An existing `path` that is not a regular file (a symlink,
// a directory, a FIFO, a device, a socket) is refused with that error and left as it is: m23 writes
// regular files only, and never turns /dev/null or a link into one.
void write_file_atomic(const std::filesystem::path& path, std::string_view op,
                       const std::function<void(FileSink&)>& produce);

// Removes the temporaries write_file_atomic leaves when its process is killed ("<name>.tmp.<pid>.<n>"
// in `dir` whose process is no longer running on this machine); returns how many. The trainer calls
// it on its output directory when it starts or resumes.
int remove_stale_temporaries(const std::filesystem::path& dir);

}  // namespace io_detail

// The most any text input (BVH, ASF/AMC, TSV, captions, JSON) may hold: 1 GiB. A larger file, or
// an endless one (/dev/zero, a pipe that never ends), is refused at that size instead of read until
// memory runs out.
inline constexpr uint64_t kMaxTextFileBytes = uint64_t{1} << 30;
// The whole content of a text file (or of a pipe), read in chunks; past max_bytes it throws
// "<op>: <path>: larger than <max> (...)". A directory is "<op>: <path>: is a directory".
std::string read_text_file_bounded(const std::filesystem::path& path, std::string_view op,
                                   uint64_t max_bytes = kMaxTextFileBytes);

// The one atomic writer, for every file m23 writes (library and tools alike): write_file_atomic
// above, and write_text_atomic for a string (JSON, Markdown, CSV logs) with the same guarantees.
using io_detail::FileSink;
using io_detail::write_file_atomic;
void write_text_atomic(const std::filesystem::path& path, std::string_view text, std::string_view op);

}  // namespace m23
