#pragma once
// PyTorch's files, read without Python: what torch.save writes (.pt, .pth, .ckpt, .tar) and the
// weights of TorchScript archives (torch.jit.save, the form OpenAI ships CLIP in).
//
// Layouts (torch/serialization.py; the TorchScript serializer):
//   zip (torch >= 1.6)   ARCHIVE/data.pkl (the object, protocol 2), ARCHIVE/data/<key> (one entry
//                        per storage, raw elements), ARCHIVE/version, ARCHIVE/byteorder ("little" or
//                        "big"; absent = little); the archive name ARCHIVE is free.
//   TorchScript          the same zip with ARCHIVE/code/ and ARCHIVE/constants.pkl; data.pkl holds
//                        the module tree, __torch__.* objects whose BUILD state is a dict of attributes
//                        (parameters and buffers among them).
//   legacy (torch < 1.6, or _use_new_zipfile_serialization=False): one stream of pickles: the magic
//                        number 0x1950a86a20f9469cfc6c, the protocol version 1001, the system info
//                        (little_endian), the object, the list of storage keys, then each storage in
//                        that order as an int64 element count and the raw elements.
// The pickles are read by the restricted unpickler (tensor/io_pickle.h): globals outside its
// allow-list are refused by name unless TorchReadOptions::skip lists them.
//
// Tensors: every torch.Tensor reached from the selected object, flattened to dotted names: dict keys
// (str or int), list and tuple indices, and a TorchScript module's attribute names
// ("transformer.resblocks.0.attn.in_proj_weight"). Strides and storage offsets are honoured (a view
// comes out as its own C-order array), and the byte order is the file's. float32, float64, int64,
// int32, uint8 and bool stay as they are; float16 and bfloat16 are widened to float32 (exactly).
//
// Bad files give one m23::Error naming the file and the problem (not a PyTorch file, a truncated or
// damaged zip, a refused global, a missing storage, a storage shorter than its tensor or than its
// record, a cycle, more than kMaxDims dims, a tensor that would expand its storage absurdly) before
// anything of that size is allocated. Memory: each storage is read once and dropped when its tensors
// are built; a contiguous tensor that is its whole storage keeps the storage's buffer (no copy).
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "tensor/io_common.h"
#include "tensor/io_pickle.h"

namespace m23 {

enum class TorchFormat { Zip, TorchScript, Legacy };
const char* torch_format_name(TorchFormat f);  // "zip", "TorchScript", "legacy"

struct TorchReadOptions {
  std::vector<std::string> skip;  // globals read as opaque values ("module.name", "module.*")
  // The object whose tensors are read, as a path of dict keys from the root ("state_dict",
  // "model.encoder"); empty: the root. A path that does not exist is an error.
  std::string select;
  bool tensors = true;  // false: only the object tree (no storage is read)
};

struct TorchFile {
  TorchFormat format = TorchFormat::Zip;
  std::string source;
  pickle::Unpickled tree;  // the whole object, tensors as Kind::Tensor
  // The tensors of the selected object, in depth-first order of the pickle.
  std::vector<std::pair<std::string, HostArray>> tensors;
  std::map<std::string, std::string> stored_dtypes;  // name -> "float16", ... (as the file stores it)

  const HostArray* find(std::string_view name) const;
};

TorchFile read_torch(const std::filesystem::path& path, const TorchReadOptions& options = {});
// The same, on a file's bytes. `source` names it in error messages.
TorchFile decode_torch(std::span<const uint8_t> data, std::string_view source,
                       const TorchReadOptions& options = {});

// The object at a path of dict keys ("a.b.c"; a key may itself hold dots if no shorter prefix
// matches), or null.
const pickle::Value* torch_select(const pickle::Value* root, std::string_view path);

// The plain values of an object as JSON text (None, bool, int, float, str, list, tuple, dicts with str
// or int keys); anything else (tensors, opaque and TorchScript objects, big ints, bytes, strings
// that are not UTF-8) is left out and its dotted path appended to `dropped`. Non-finite floats are
// written as the strings "nan", "inf", "-inf". Cycles and nesting past 100 are errors.
std::string torch_plain_json(const pickle::Value* v, std::vector<std::string>* dropped = nullptr);

}  // namespace m23
