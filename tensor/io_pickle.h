#pragma once
// A restricted unpickler for the pickles inside PyTorch files (tensor/io_torch.h): it builds a tree
// of plain values instead of running code. Python's pickle module imports and calls whatever global
// a file names; this one knows an allow-list and refuses everything else by name.
//
// Opcodes: those of protocols 2 to 5 that torch.save, the TorchScript pickler and Python's pickler
// write for containers, numbers, strings and bytes (PROTO FRAME STOP MARK POP POP_MARK DUP, the
// BININT/LONG/BINFLOAT numbers, the BIN*UNICODE/BINSTRING/BINBYTES strings, the EMPTY_* containers,
// APPEND(S) SETITEM(S) ADDITEMS LIST TUPLE* DICT FROZENSET, GLOBAL STACK_GLOBAL REDUCE NEWOBJ(_EX)
// BUILD, the memo's PUT/GET/MEMOIZE, BINPERSID). The text opcodes of protocols 0 and 1 are refused.
//
// Globals allowed (module.name):
//   collections.OrderedDict, builtins.set/frozenset/bytearray     -> Dict, Set, Bytes
//   torch._utils._rebuild_tensor, _rebuild_tensor_v2               -> Tensor (a view of a Storage)
//   torch._utils._rebuild_parameter, _rebuild_parameter_with_state -> the parameter's Tensor
//   torch._tensor._rebuild_from_type_v2 (tensor subclasses), torch.Tensor, torch.nn.parameter.Parameter
//   torch.{Float,Half,BFloat16,Double,Long,Int,Byte,Bool}Storage   -> storage types (persistent ids)
//   _codecs.encode (bytes in protocol 2), torch.Size, torch.device, the torch.jit._pickle list
//   builders and restore_type_tag
//   __torch__.* (TorchScript's module classes)                     -> Object, only if Options says so
// Anything else is an m23::Error naming the global, unless it matches Options::skip ("module.name",
// or "module.*" for a whole module): such objects are read as Opaque values, whatever their
// arguments and state, so a checkpoint's optimizer or callback state does not block its weights.
//
// Persistent ids (BINPERSID) must be torch's storage records, ('storage', <storage type>, key,
// location, numel[, view_metadata]); they become Storage values that the caller resolves.
//
// Values live in an arena owned by the Unpickled result, so a pickle that makes a cycle (a list
// that contains itself) is representable and frees cleanly; walkers must detect cycles themselves.
// Every length is checked against the bytes that remain before anything is allocated.
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace m23::pickle {

enum class Kind : uint8_t {
  None,
  Bool,
  Int,
  BigInt,
  Float,
  Str,
  Bytes,
  List,
  Tuple,
  Dict,
  Set,
  Global,   // a class or function named by GLOBAL / STACK_GLOBAL (text: "module.name")
  Object,   // an instance of an allowed class (TorchScript modules); `state` is what BUILD gave it
  Opaque,   // an object of a skipped global (text: its name)
  Storage,  // a torch storage record
  Tensor,   // a strided view of a Storage
};
const char* kind_name(Kind k);

// The element types of torch's storage classes.
enum class StorageType : uint8_t { F32, F16, BF16, F64, I64, I32, U8, Bool };
size_t storage_type_size(StorageType t);
const char* storage_type_name(StorageType t);  // "float32", "float16", ...

struct Value {
  Kind kind = Kind::None;
  bool b = false;
  int64_t i = 0;  // Int; Storage: numel; Tensor: storage offset
  double f = 0;
  std::string s;              // Str, Bytes; BigInt: little-endian two's complement; Global, Object, Opaque:
                              // "module.name"; Storage: its key
  std::vector<Value*> items;  // List, Tuple, Set; Tensor: size then stride
  std::vector<std::pair<Value*, Value*>> entries;  // Dict
  Value* state = nullptr;                          // Object, Dict: what BUILD gave (or null)
  Value* storage = nullptr;                        // Tensor: its Storage
  StorageType stype = StorageType::F32;            // Storage
  std::string location;                            // Storage: "cpu", "cuda:0", ...
  int ndim = 0;                                    // Tensor: items = size[ndim] + stride[ndim]

  // A dict key as a name part: a str as it is, an int in decimal; anything else has none.
  std::optional<std::string> key_name() const;
  // Dict with a Str key `key` (first match), else null.
  const Value* get(std::string_view key) const;
  bool is_str(std::string_view text) const { return kind == Kind::Str && s == text; }
};

struct Options {
  std::vector<std::string> skip;  // globals read as Opaque: "module.name" or "module.*"
  bool torchscript = false;       // __torch__.* classes are read as Objects
};

class Unpickled {
 public:
  const Value* root = nullptr;
  size_t consumed = 0;  // bytes read, up to and including STOP
  Value* make(Kind k);
  size_t size() const { return arena_.size(); }

 private:
  std::vector<std::unique_ptr<Value>> arena_;
};

// Unpickles one pickle from the start of `data`; bytes after its STOP are left (see `consumed`).
// Errors: m23::Error "<source>: byte <offset>: <what>" (an unknown opcode, a refused global, a
// length past the end, an operation on the wrong kind of value, a missing memo entry, no STOP).
Unpickled unpickle(std::span<const uint8_t> data, std::string_view source, const Options& options = {});

}  // namespace m23::pickle
