// PyTorch files (tensor/io_torch.h): decode_torch on any bytes (zip, legacy pickle stream,
// TorchScript), every global of __main__ skipped as the tests' Lightning checkpoint needs. Accepted:
// every tensor's bytes agree with its shape and dtype, its stored dtype is named, and the object's
// plain values convert to JSON (or give m23::Error: a cycle, nesting too deep).
#include "fuzz/harness.h"
#include "tensor/io_torch.h"

M23_FUZZ_TARGET({
  m23::TorchReadOptions opt;
  opt.skip = {"__main__.*"};
  const m23::TorchFile f = m23::decode_torch({data, size}, "fuzz.pt", opt);
  for (const auto& [name, a] : f.tensors) {
    M23_FUZZ_REQUIRE(!name.empty());
    M23_FUZZ_REQUIRE(a.bytes.size() == static_cast<size_t>(a.shape.numel()) * m23::dtype_size(a.dtype));
    M23_FUZZ_REQUIRE(f.stored_dtypes.count(name) == 1);
  }
  std::vector<std::string> dropped;
  const std::string json = m23::torch_plain_json(f.tree.root, &dropped);
  M23_FUZZ_REQUIRE(!json.empty());
})
