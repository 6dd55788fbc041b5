// safetensors (tensor/io_safetensors.h): decode_safetensors on any bytes. Accepted: every tensor's
// bytes agree with its shape, and the file re-encodes to one that decodes to the same tensors and
// metadata.
#include "fuzz/harness.h"
#include "tensor/io_safetensors.h"

M23_FUZZ_TARGET({
  const m23::SafeTensorsFile f = m23::decode_safetensors({data, size}, "fuzz.safetensors");
  for (const auto& [name, a] : f.tensors)
    M23_FUZZ_REQUIRE(a.bytes.size() == static_cast<size_t>(a.shape.numel()) * m23::dtype_size(a.dtype));
  const std::vector<uint8_t> again = m23::encode_safetensors(f);
  const m23::SafeTensorsFile g = m23::decode_safetensors(again, "re-encoded");
  M23_FUZZ_REQUIRE(g.metadata == f.metadata && g.tensors.size() == f.tensors.size());
  for (size_t i = 0; i < f.tensors.size(); ++i) {
    M23_FUZZ_REQUIRE(g.tensors[i].first == f.tensors[i].first);
    M23_FUZZ_REQUIRE(g.tensors[i].second.dtype == f.tensors[i].second.dtype);
    M23_FUZZ_REQUIRE(g.tensors[i].second.shape == f.tensors[i].second.shape);
    M23_FUZZ_REQUIRE(g.tensors[i].second.bytes == f.tensors[i].second.bytes);
  }
})
