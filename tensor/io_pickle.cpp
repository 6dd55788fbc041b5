#include "tensor/io_pickle.h"

#include <fmt/format.h>

#include <array>
#include <bit>
#include <cstring>
#include <unordered_map>

#include "tensor/error.h"

namespace m23::pickle {

const char* kind_name(Kind k) {
  static constexpr std::array<const char*, 16> names = {
      "None",  "bool", "int", "int",    "float",  "str",           "bytes",   "list",
      "tuple", "dict", "set", "global", "object", "opaque object", "storage", "tensor"};
  return names[static_cast<size_t>(k)];
}

namespace {

// torch's storage classes: the element type, its size and name.
struct StorageClass {
  const char* name;
  StorageType type;
  size_t size;
  const char* dtype;
};
constexpr std::array<StorageClass, 8> kStorageClasses = {
    {{"torch.FloatStorage", StorageType::F32, 4, "float32"},
     {"torch.HalfStorage", StorageType::F16, 2, "float16"},
     {"torch.BFloat16Storage", StorageType::BF16, 2, "bfloat16"},
     {"torch.DoubleStorage", StorageType::F64, 8, "float64"},
     {"torch.LongStorage", StorageType::I64, 8, "int64"},
     {"torch.IntStorage", StorageType::I32, 4, "int32"},
     {"torch.ByteStorage", StorageType::U8, 1, "uint8"},
     {"torch.BoolStorage", StorageType::Bool, 1, "bool"}}};

const StorageClass& class_of(StorageType t) {
  for (const auto& c : kStorageClasses)
    if (c.type == t) return c;
  return kStorageClasses[0];
}

}  // namespace

size_t storage_type_size(StorageType t) { return class_of(t).size; }
const char* storage_type_name(StorageType t) { return class_of(t).dtype; }

std::optional<std::string> Value::key_name() const {
  if (kind == Kind::Str) return s;
  if (kind == Kind::Int) return std::to_string(i);
  return std::nullopt;
}

const Value* Value::get(std::string_view key) const {
  if (kind != Kind::Dict) return nullptr;
  for (const auto& [k, v] : entries)
    if (k->is_str(key)) return v;
  return nullptr;
}

Value* Unpickled::make(Kind k) {
  arena_.push_back(std::make_unique<Value>());
  arena_.back()->kind = k;
  return arena_.back().get();
}

namespace {

// Globals that are called (REDUCE / NEWOBJ) or passed as type markers.
constexpr std::array<const char*, 20> kCallables = {"collections.OrderedDict",
                                                    "builtins.set",
                                                    "builtins.frozenset",
                                                    "builtins.bytearray",
                                                    "torch._utils._rebuild_tensor",
                                                    "torch._utils._rebuild_tensor_v2",
                                                    "torch._utils._rebuild_parameter",
                                                    "torch._utils._rebuild_parameter_with_state",
                                                    "torch._tensor._rebuild_from_type_v2",
                                                    "torch.Tensor",
                                                    "torch.nn.parameter.Parameter",
                                                    "_codecs.encode",
                                                    "torch.Size",
                                                    "torch.device",
                                                    "torch.jit._pickle.build_intlist",
                                                    "torch.jit._pickle.build_doublelist",
                                                    "torch.jit._pickle.build_boollist",
                                                    "torch.jit._pickle.build_tensorlist",
                                                    "torch.jit._pickle.build_strlist",
                                                    "torch.jit._pickle.restore_type_tag"};

const StorageClass* storage_class(std::string_view name) {
  for (const auto& c : kStorageClasses)
    if (name == c.name) return &c;
  return nullptr;
}

class Machine {
 public:
  Machine(std::span<const uint8_t> data, std::string_view source, const Options& opt)
      : d_(data), source_(source), opt_(opt) {}

  Unpickled run();

 private:
  std::span<const uint8_t> d_;
  std::string_view source_;
  const Options& opt_;
  size_t pos_ = 0;
  size_t op_pos_ = 0;  // where the current opcode starts
  Unpickled out_;
  std::vector<Value*> stack_;
  std::vector<size_t> marks_;
  std::unordered_map<uint64_t, Value*> memo_;

  template <class... A>
  [[noreturn]] void fail(fmt::format_string<A...> f, A&&... a) const {
    throw Error(fmt::format("{}: byte {}: {}", source_, op_pos_, fmt::format(f, std::forward<A>(a)...)));
  }

  const uint8_t* take(uint64_t n) {
    if (n > d_.size() - pos_) fail("needs {} bytes, only {} remain (truncated)", n, d_.size() - pos_);
    const uint8_t* p = d_.data() + pos_;
    pos_ += static_cast<size_t>(n);
    return p;
  }
  template <class T>
  T le() {
    const uint8_t* p = take(sizeof(T));
    uint64_t u = 0;
    for (size_t k = 0; k < sizeof(T); ++k) u |= static_cast<uint64_t>(p[k]) << (8 * k);
    return static_cast<T>(u);
  }
  std::string_view line() {
    const size_t start = pos_;
    while (pos_ < d_.size() && d_[pos_] != '\n') ++pos_;
    if (pos_ == d_.size()) fail("a text argument without its newline (truncated)");
    const std::string_view s(reinterpret_cast<const char*>(d_.data()) + start, pos_ - start);
    ++pos_;
    return s;
  }

  Value* make(Kind k) { return out_.make(k); }
  Value* make_str(Kind k, const uint8_t* p, uint64_t n) {
    Value* v = make(k);
    v->s.assign(reinterpret_cast<const char*>(p), static_cast<size_t>(n));
    return v;
  }
  Value* make_int(int64_t i) {
    Value* v = make(Kind::Int);
    v->i = i;
    return v;
  }
  void push(Value* v) { stack_.push_back(v); }
  Value* pop() {
    if (stack_.empty() || (!marks_.empty() && stack_.size() == marks_.back()))
      fail("the stack is empty (or its top is a mark)");
    Value* v = stack_.back();
    stack_.pop_back();
    return v;
  }
  Value* top() {
    if (stack_.empty() || (!marks_.empty() && stack_.size() == marks_.back())) fail("the stack is empty");
    return stack_.back();
  }
  // The values above the last mark, removed from the stack.
  std::vector<Value*> pop_mark() {
    if (marks_.empty()) fail("no mark to pop to");
    const size_t m = marks_.back();
    marks_.pop_back();
    std::vector<Value*> items(stack_.begin() + static_cast<std::ptrdiff_t>(m), stack_.end());
    stack_.resize(m);
    return items;
  }

  Value* long_value(const uint8_t* p, uint64_t n);
  Value* global(std::string module, std::string_view name);
  bool skipped(std::string_view name) const;
  Value* call(Value* callable, Value* args, bool newobj);
  Value* rebuild_tensor(const std::vector<Value*>& a, std::string_view fn);
  Value* persistent(Value* pid);
  void append(Value* list, std::vector<Value*> items);
  void set_items(Value* dict, const std::vector<Value*>& kv);
  void build(Value* obj, Value* state);
  void step(uint8_t op);
};

Value* Machine::long_value(const uint8_t* p, uint64_t n) {
  if (n == 0) return make_int(0);
  if (n <= 8) {
    uint64_t u = 0;
    for (uint64_t k = 0; k < n; ++k) u |= static_cast<uint64_t>(p[k]) << (8 * k);
    if (n < 8 && (p[n - 1] & 0x80)) u |= ~uint64_t{0} << (8 * n);  // sign-extend
    return make_int(static_cast<int64_t>(u));
  }
  return make_str(Kind::BigInt, p, n);
}

bool Machine::skipped(std::string_view name) const {
  for (const auto& s : opt_.skip) {
    if (s == name) return true;
    if (s.size() >= 2 && s.ends_with(".*") && name.size() > s.size() - 1 &&
        name.substr(0, s.size() - 1) == std::string_view(s).substr(0, s.size() - 1))
      return true;
  }
  return false;
}

Value* Machine::global(std::string module, std::string_view name) {
  // Python 2 pickles name builtins "__builtin__".
  if (module == "__builtin__") module = "builtins";
  std::string full = module + "." + std::string(name);
  bool ok =
      storage_class(full) != nullptr || skipped(full) || (opt_.torchscript && full.starts_with("__torch__."));
  for (const char* c : kCallables) ok = ok || full == c;
  if (!ok)
    fail(
        "refuses the global '{}': not a tensor, a container or a plain value (skipping it, e.g. "
        "m23-data convert --skip {}, reads its objects as opaque values)",
        full, full);
  Value* v = make(Kind::Global);
  v->s = std::move(full);
  return v;
}

Value* Machine::persistent(Value* pid) {
  // ('storage', storage_type, key, location, numel[, view_metadata])
  if (pid->kind != Kind::Tuple || (pid->items.size() != 5 && pid->items.size() != 6) ||
      !pid->items[0]->is_str("storage"))
    fail("a persistent id that is not a torch storage record ('storage', type, key, location, numel)");
  const auto& it = pid->items;
  const StorageClass* sc = it[1]->kind == Kind::Global ? storage_class(it[1]->s) : nullptr;
  if (!sc)
    fail("a storage of type {} (known: Float, Half, BFloat16, Double, Long, Int, Byte, BoolStorage)",
         it[1]->kind == Kind::Global ? it[1]->s : kind_name(it[1]->kind));
  if (it[2]->kind != Kind::Str) fail("a storage key of type {}, not str", kind_name(it[2]->kind));
  if (it[3]->kind != Kind::Str) fail("a storage location of type {}, not str", kind_name(it[3]->kind));
  if (it[4]->kind != Kind::Int || it[4]->i < 0) fail("a storage size that is not an int >= 0");
  if (it.size() == 6 && it[5]->kind != Kind::None)
    fail("a storage view (view_metadata; torch < 0.4 files) is not supported");
  Value* v = make(Kind::Storage);
  v->stype = sc->type;
  v->s = it[2]->s;
  v->location = it[3]->s;
  v->i = it[4]->i;
  return v;
}

Value* Machine::rebuild_tensor(const std::vector<Value*>& a, std::string_view fn) {
  // _rebuild_tensor(storage, storage_offset, size, stride) and _v2(..., requires_grad, hooks[, meta])
  if (a.size() < 4) fail("{} with {} arguments (at least 4)", fn, a.size());
  if (a[0]->kind != Kind::Storage) fail("{}: argument 1 is a {}, not a storage", fn, kind_name(a[0]->kind));
  if (a[1]->kind != Kind::Int || a[1]->i < 0) fail("{}: the storage offset is not an int >= 0", fn);
  const Value* size = a[2];
  const Value* stride = a[3];
  if ((size->kind != Kind::Tuple && size->kind != Kind::List) ||
      (stride->kind != Kind::Tuple && stride->kind != Kind::List))
    fail("{}: size and stride must be tuples", fn);
  if (size->items.size() != stride->items.size())
    fail("{}: a size of {} dims with a stride of {}", fn, size->items.size(), stride->items.size());
  if (size->items.size() > 64) fail("{}: {} dims", fn, size->items.size());
  Value* t = make(Kind::Tensor);
  t->storage = a[0];
  t->i = a[1]->i;
  t->ndim = static_cast<int>(size->items.size());
  for (const Value* s : {size, stride})
    for (Value* e : s->items) {
      if (e->kind != Kind::Int || e->i < 0) fail("{}: a size or stride that is not an int >= 0", fn);
      t->items.push_back(e);
    }
  return t;
}

Value* Machine::call(Value* callable, Value* args, bool newobj) {
  if (callable->kind != Kind::Global) fail("calls a {}, not a global", kind_name(callable->kind));
  const std::string& fn = callable->s;
  if (skipped(fn)) {
    Value* v = make(Kind::Opaque);
    v->s = fn;
    return v;
  }
  if (args->kind != Kind::Tuple)
    fail("{} called with arguments of type {}, not a tuple", fn, kind_name(args->kind));
  const auto& a = args->items;
  if (opt_.torchscript && fn.starts_with("__torch__.")) {
    Value* v = make(Kind::Object);
    v->s = fn;
    return v;
  }
  if (fn == "collections.OrderedDict") {
    Value* d = make(Kind::Dict);
    if (a.size() == 1 && a[0]->kind == Kind::List) {
      for (Value* kv : a[0]->items) {
        if ((kv->kind != Kind::Tuple && kv->kind != Kind::List) || kv->items.size() != 2)
          fail("OrderedDict of an item that is not a pair");
        d->entries.emplace_back(kv->items[0], kv->items[1]);
      }
    } else if (!a.empty()) {
      fail("OrderedDict with {} arguments", a.size());
    }
    return d;
  }
  if (fn == "builtins.set" || fn == "builtins.frozenset") {
    Value* s = make(Kind::Set);
    if (a.size() == 1 && (a[0]->kind == Kind::List || a[0]->kind == Kind::Tuple || a[0]->kind == Kind::Set))
      s->items = a[0]->items;
    else if (!a.empty())
      fail("{} of a {}", fn, a.empty() ? "nothing" : kind_name(a[0]->kind));
    return s;
  }
  if (fn == "builtins.bytearray" || fn == "_codecs.encode") {
    Value* b = make(Kind::Bytes);
    if (a.empty()) return b;
    if (a[0]->kind == Kind::Bytes) {
      b->s = a[0]->s;
      return b;
    }
    if (a[0]->kind != Kind::Str) fail("{} of a {}", fn, kind_name(a[0]->kind));
    const bool latin1 = a.size() >= 2 && (a[1]->is_str("latin1") || a[1]->is_str("latin-1"));
    if (!latin1) {
      b->s = a[0]->s;  // utf-8, as stored
      return b;
    }
    // latin1: code points below 256 from their UTF-8 encoding.
    const std::string& u = a[0]->s;
    for (size_t k = 0; k < u.size(); ++k) {
      const auto c = static_cast<uint8_t>(u[k]);
      if (c < 0x80) {
        b->s.push_back(static_cast<char>(c));
      } else if ((c == 0xc2 || c == 0xc3) && k + 1 < u.size()) {
        b->s.push_back(static_cast<char>(((c & 0x03) << 6) | (static_cast<uint8_t>(u[k + 1]) & 0x3f)));
        ++k;
      } else {
        fail("_codecs.encode: a character outside latin1");
      }
    }
    return b;
  }
  if (fn == "torch._utils._rebuild_tensor" || fn == "torch._utils._rebuild_tensor_v2")
    return rebuild_tensor(a, fn);
  if (fn == "torch._utils._rebuild_parameter" || fn == "torch._utils._rebuild_parameter_with_state") {
    if (a.empty() || a[0]->kind != Kind::Tensor) fail("{} of something that is not a tensor", fn);
    return a[0];
  }
  if (fn == "torch._tensor._rebuild_from_type_v2") {
    // (func, type, args, state): a tensor subclass rebuilt by func(*args)
    if (a.size() < 3 || a[2]->kind != Kind::Tuple) fail("{} with the wrong arguments", fn);
    if (newobj) fail("{} used as a class", fn);
    return call(a[0], a[2], false);
  }
  if (fn == "torch.Size") {
    Value* t = make(Kind::Tuple);
    if (a.size() == 1 && (a[0]->kind == Kind::Tuple || a[0]->kind == Kind::List)) t->items = a[0]->items;
    return t;
  }
  if (fn == "torch.device") {
    if (a.empty() || a[0]->kind != Kind::Str)
      fail("torch.device of a {}", a.empty() ? "nothing" : kind_name(a[0]->kind));
    return a[0];
  }
  if (fn.starts_with("torch.jit._pickle.build_")) {
    if (a.size() != 1 || a[0]->kind != Kind::List) fail("{} of something that is not a list", fn);
    return a[0];
  }
  if (fn == "torch.jit._pickle.restore_type_tag") {
    if (a.empty()) fail("{} without arguments", fn);
    return a[0];
  }
  fail("the global '{}' cannot be called", fn);
}

void Machine::append(Value* list, std::vector<Value*> items) {
  if (list->kind == Kind::Opaque) return;
  if (list->kind != Kind::List) fail("appends to a {}, not a list", kind_name(list->kind));
  list->items.insert(list->items.end(), items.begin(), items.end());
}

void Machine::set_items(Value* dict, const std::vector<Value*>& kv) {
  if (kv.size() % 2) fail("SETITEMS with an odd number of values");
  if (dict->kind == Kind::Opaque) return;
  if (dict->kind != Kind::Dict) fail("sets items of a {}, not a dict", kind_name(dict->kind));
  for (size_t k = 0; k < kv.size(); k += 2) {
    // A repeated str or int key replaces the first, as in a Python dict.
    bool replaced = false;
    if (kv[k]->kind == Kind::Str || kv[k]->kind == Kind::Int)
      for (auto& [ek, ev] : dict->entries)
        if (ek->kind == kv[k]->kind && ek->s == kv[k]->s && ek->i == kv[k]->i) {
          ev = kv[k + 1];
          replaced = true;
          break;
        }
    if (!replaced) dict->entries.emplace_back(kv[k], kv[k + 1]);
  }
}

void Machine::build(Value* obj, Value* state) {
  switch (obj->kind) {
    case Kind::Object:
    case Kind::Dict:
      obj->state = state;
      return;  // an OrderedDict's attributes (_metadata)
    case Kind::Opaque:
    case Kind::Tensor:
      return;  // a tensor's Python attributes (rare) carry no weights
    default:
      fail("BUILD on a {}", kind_name(obj->kind));
  }
}

void Machine::step(uint8_t op) {
  switch (op) {
    case 0x80: {  // PROTO
      const uint8_t p = *take(1);
      if (p < 2 || p > 5) fail("pickle protocol {} (2 to 5 are read)", p);
      return;
    }
    case 0x95:
      take(8);
      return;  // FRAME: a hint only
    case '(':
      marks_.push_back(stack_.size());
      return;
    case '0':  // POP
      if (!marks_.empty() && stack_.size() == marks_.back())
        marks_.pop_back();
      else
        pop();
      return;
    case '1':
      pop_mark();
      return;  // POP_MARK
    case '2':
      push(top());
      return;  // DUP
    case 'J':
      push(make_int(le<int32_t>()));
      return;
    case 'K':
      push(make_int(*take(1)));
      return;
    case 'M':
      push(make_int(le<uint16_t>()));
      return;
    case 0x8a: {  // LONG1
      const uint8_t n = *take(1);
      push(long_value(take(n), n));
      return;
    }
    case 0x8b: {  // LONG4
      const int32_t n = le<int32_t>();
      if (n < 0) fail("LONG4 of negative length");
      push(long_value(take(static_cast<uint64_t>(n)), static_cast<uint64_t>(n)));
      return;
    }
    case 'G': {  // BINFLOAT, big-endian
      uint64_t u = 0;
      const uint8_t* p = take(8);
      for (int k = 0; k < 8; ++k) u = (u << 8) | p[k];
      Value* v = make(Kind::Float);
      v->f = std::bit_cast<double>(u);
      push(v);
      return;
    }
    case 'N':
      push(make(Kind::None));
      return;
    case 0x88:
    case 0x89: {
      Value* v = make(Kind::Bool);
      v->b = op == 0x88;
      push(v);
      return;
    }
    case 'X': {  // BINUNICODE
      const uint32_t n = le<uint32_t>();
      push(make_str(Kind::Str, take(n), n));
      return;
    }
    case 0x8c: {  // SHORT_BINUNICODE
      const uint8_t n = *take(1);
      push(make_str(Kind::Str, take(n), n));
      return;
    }
    case 0x8d: {  // BINUNICODE8
      const uint64_t n = le<uint64_t>();
      push(make_str(Kind::Str, take(n), n));
      return;
    }
    case 'T': {  // BINSTRING (Python 2 str)
      const int32_t n = le<int32_t>();
      if (n < 0) fail("BINSTRING of negative length");
      push(make_str(Kind::Str, take(static_cast<uint64_t>(n)), static_cast<uint64_t>(n)));
      return;
    }
    case 'U': {  // SHORT_BINSTRING
      const uint8_t n = *take(1);
      push(make_str(Kind::Str, take(n), n));
      return;
    }
    case 'B': {  // BINBYTES
      const uint32_t n = le<uint32_t>();
      push(make_str(Kind::Bytes, take(n), n));
      return;
    }
    case 'C': {  // SHORT_BINBYTES
      const uint8_t n = *take(1);
      push(make_str(Kind::Bytes, take(n), n));
      return;
    }
    case 0x8e:    // BINBYTES8
    case 0x96: {  // BYTEARRAY8
      const uint64_t n = le<uint64_t>();
      push(make_str(Kind::Bytes, take(n), n));
      return;
    }
    case ']':
      push(make(Kind::List));
      return;
    case '}':
      push(make(Kind::Dict));
      return;
    case ')':
      push(make(Kind::Tuple));
      return;
    case 0x8f:
      push(make(Kind::Set));
      return;    // EMPTY_SET
    case 'a': {  // APPEND
      Value* v = pop();
      append(top(), {v});
      return;
    }
    case 'e': {  // APPENDS
      std::vector<Value*> items = pop_mark();
      append(top(), std::move(items));
      return;
    }
    case 's': {  // SETITEM
      Value* v = pop();
      Value* k = pop();
      set_items(top(), {k, v});
      return;
    }
    case 'u': {  // SETITEMS
      const std::vector<Value*> kv = pop_mark();
      set_items(top(), kv);
      return;
    }
    case 0x90: {  // ADDITEMS
      std::vector<Value*> items = pop_mark();
      Value* s = top();
      if (s->kind != Kind::Set) fail("adds items to a {}, not a set", kind_name(s->kind));
      s->items.insert(s->items.end(), items.begin(), items.end());
      return;
    }
    case 'l': {  // LIST
      Value* v = make(Kind::List);
      v->items = pop_mark();
      push(v);
      return;
    }
    case 't': {  // TUPLE
      Value* v = make(Kind::Tuple);
      v->items = pop_mark();
      push(v);
      return;
    }
    case 0x91: {  // FROZENSET
      Value* v = make(Kind::Set);
      v->items = pop_mark();
      push(v);
      return;
    }
    case 0x85:
    case 0x86:
    case 0x87: {  // TUPLE1..3
      const size_t n = static_cast<size_t>(op - 0x84);
      std::vector<Value*> items(n);
      for (size_t k = n; k-- > 0;) items[k] = pop();
      Value* v = make(Kind::Tuple);
      v->items = std::move(items);
      push(v);
      return;
    }
    case 'd': {  // DICT
      const std::vector<Value*> kv = pop_mark();
      Value* v = make(Kind::Dict);
      set_items(v, kv);
      push(v);
      return;
    }
    case 'c': {  // GLOBAL
      std::string module(line());
      const std::string_view name = line();
      push(global(std::move(module), name));
      return;
    }
    case 0x93: {  // STACK_GLOBAL
      Value* name = pop();
      Value* module = pop();
      if (name->kind != Kind::Str || module->kind != Kind::Str) fail("STACK_GLOBAL of non-strings");
      push(global(module->s, name->s));
      return;
    }
    case 'R': {  // REDUCE
      Value* args = pop();
      Value* fn = pop();
      push(call(fn, args, false));
      return;
    }
    case 0x81: {  // NEWOBJ
      Value* args = pop();
      Value* cls = pop();
      push(call(cls, args, true));
      return;
    }
    case 0x92: {  // NEWOBJ_EX
      Value* kwargs = pop();
      Value* args = pop();
      Value* cls = pop();
      if (kwargs->kind != Kind::Dict || !kwargs->entries.empty()) {
        if (cls->kind == Kind::Global && skipped(cls->s)) {
          push(call(cls, args, true));
          return;
        }
        fail("NEWOBJ_EX with keyword arguments");
      }
      push(call(cls, args, true));
      return;
    }
    case 'b': {  // BUILD
      Value* state = pop();
      build(top(), state);
      return;
    }
    case 'q':
      memo_[*take(1)] = top();
      return;  // BINPUT
    case 'r':
      memo_[le<uint32_t>()] = top();
      return;  // LONG_BINPUT
    case 0x94:
      memo_[memo_.size()] = top();
      return;    // MEMOIZE
    case 'h':    // BINGET
    case 'j': {  // LONG_BINGET
      const uint64_t k = op == 'h' ? *take(1) : le<uint32_t>();
      const auto it = memo_.find(k);
      if (it == memo_.end()) fail("gets memo entry {}, which was never put", k);
      push(it->second);
      return;
    }
    case 'Q':
      push(persistent(pop()));
      return;  // BINPERSID
    default:
      if (op >= 0x20 && op < 0x7f)
        fail("opcode 0x{:02x} ('{}') is not one of the protocol 2-5 opcodes read here", op,
             static_cast<char>(op));
      fail("opcode 0x{:02x} is not one of the protocol 2-5 opcodes read here", op);
  }
}

Unpickled Machine::run() {
  while (true) {
    op_pos_ = pos_;
    if (pos_ >= d_.size()) fail("the pickle ends without STOP (truncated)");
    const uint8_t op = d_[pos_++];
    if (op == '.') {  // STOP
      Value* result = pop();
      if (!marks_.empty() || !stack_.empty()) fail("STOP with values or marks left on the stack");
      out_.root = result;
      out_.consumed = pos_;
      return std::move(out_);
    }
    step(op);
  }
}

}  // namespace

Unpickled unpickle(std::span<const uint8_t> data, std::string_view source, const Options& options) {
  return Machine(data, source, options).run();
}

}  // namespace m23::pickle
