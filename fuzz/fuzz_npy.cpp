// npy (tensor/io_npy.h): decode_npy on any bytes. Accepted: the shape and the bytes agree, the
// array re-encodes to a file that decodes to the same array, and converts to float32.
#include "fuzz/harness.h"
#include "tensor/io_npy.h"

M23_FUZZ_TARGET({
  const m23::HostArray a = m23::decode_npy({data, size}, "fuzz.npy");
  M23_FUZZ_REQUIRE(a.shape.numel() >= 0);
  M23_FUZZ_REQUIRE(a.bytes.size() == static_cast<size_t>(a.shape.numel()) * m23::dtype_size(a.dtype));
  const std::vector<uint8_t> again = m23::encode_npy(a);
  const m23::HostArray b = m23::decode_npy(again, "re-encoded");
  M23_FUZZ_REQUIRE(b.dtype == a.dtype && b.shape == a.shape && b.bytes == a.bytes);
  if (a.numel() <= (1 << 16)) (void)a.to_float();
})
