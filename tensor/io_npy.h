#pragma once
// NumPy .npy files (format versions 1.0, 2.0 and 3.0).
//
// Read: dtypes '<f4' '<f8' '<i4' '<i8' '|u1' '|b1' (single-byte types with any byte-order mark),
// C order, up to kMaxDims dims (0-d and zero-size arrays included). Everything else is refused
// with an m23::Error naming the file and the problem: big-endian, Fortran order, structured or
// string dtypes, a header that is not the dict numpy writes, data shorter or longer than the shape
// says (trailing bytes are an error, not ignored).
//
// Write: byte-identical to numpy >= 1.23 `np.save` (version 1.0, keys sorted, header padded with
// spaces to a multiple of 64 bytes, including numpy's spare room for growing axis 0), so numpy and
// every other reader load our files. Writes are atomic (see io_detail::write_file_atomic).
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "tensor/io_common.h"
#include "tensor/tensor.h"

namespace m23 {

HostArray read_npy(const std::filesystem::path& path);
void write_npy(const std::filesystem::path& path, const HostArray& array);

// Any supported dtype, converted to float32 (see HostArray::to_tensor).
Tensor load_npy(const std::filesystem::path& path);
// float32 '<f4' file of any tensor (non-contiguous views are written in logical C order).
void save_npy(const std::filesystem::path& path, const Tensor& t);

// The same, on memory buffers. `source` names the buffer in error messages.
HostArray decode_npy(std::span<const uint8_t> data, std::string_view source = "<memory>");
std::vector<uint8_t> encode_npy(const HostArray& array);

// The preamble numpy writes before the data of a C-order array: magic, version 1.0, header length
// and the padded header dict ending in '\n' (a multiple of 64 bytes).
std::string npy_header(DType dtype, const Shape& shape);

}  // namespace m23
