#include "tensor/io_torch.h"

#include <fmt/format.h>
#include <zip.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <memory>
#include <unordered_map>
#include <unordered_set>

#include "tensor/error.h"
#include "tensor/shape.h"

namespace m23 {

const char* torch_format_name(TorchFormat f) {
  switch (f) {
    case TorchFormat::Zip:
      return "zip";
    case TorchFormat::TorchScript:
      return "TorchScript";
    case TorchFormat::Legacy:
      return "legacy";
  }
  return "?";
}

const HostArray* TorchFile::find(std::string_view name) const {
  for (const auto& [n, a] : tensors)
    if (n == name) return &a;
  return nullptr;
}

const pickle::Value* torch_select(const pickle::Value* root, std::string_view path) {
  if (path.empty() || !root) return root;
  if (root->kind != pickle::Kind::Dict) return nullptr;
  // The longest key that is the path itself, else the shortest prefix up to a dot.
  if (const pickle::Value* v = root->get(path)) return v;
  for (size_t dot = path.find('.'); dot != std::string_view::npos; dot = path.find('.', dot + 1))
    if (const pickle::Value* v = root->get(path.substr(0, dot)))
      if (const pickle::Value* r = torch_select(v, path.substr(dot + 1))) return r;
  return nullptr;
}

namespace {

using pickle::Kind;
using pickle::StorageType;
using pickle::Value;

// ---- zip archives, through libzip ----

class Zip {
 public:
  Zip(std::span<const uint8_t> data, const std::string& source)
      : source_(source), archive_bytes_(data.size()) {
    zip_error_t err;
    zip_error_init(&err);
    zip_source_t* src = zip_source_buffer_create(data.data(), data.size(), 0, &err);
    if (src) {
      za_ = zip_open_from_source(src, ZIP_RDONLY | ZIP_CHECKCONS, &err);
      if (!za_) zip_source_free(src);
    }
    if (!za_) fail_open(&err);
  }
  Zip(const std::filesystem::path& path, const std::string& source, uint64_t archive_bytes)
      : source_(source), archive_bytes_(archive_bytes) {
    int code = 0;
    za_ = zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &code);
    if (!za_) {
      zip_error_t err;
      zip_error_init_with_code(&err, code);
      fail_open(&err);
    }
  }
  ~Zip() {
    if (za_) zip_discard(za_);
  }
  Zip(const Zip&) = delete;
  Zip& operator=(const Zip&) = delete;

  std::vector<std::string> names() const {
    std::vector<std::string> out;
    const zip_int64_t n = zip_get_num_entries(za_, 0);
    for (zip_int64_t k = 0; k < n; ++k)
      if (const char* name = zip_get_name(za_, static_cast<zip_uint64_t>(k), 0)) out.emplace_back(name);
    return out;
  }
  bool has(const std::string& name) const { return zip_name_locate(za_, name.c_str(), 0) >= 0; }
  uint64_t size(const std::string& name) const { return stat(name).size; }

  uint64_t archive_bytes() const { return archive_bytes_; }

  // The whole entry; refuses, before allocating, one larger than max_bytes, one whose compressed
  // bytes would not fit in the archive, a stored one whose size is not its stored size, and a
  // compressed one that claims more than 1024 times its compressed size (a zip bomb).
  std::vector<uint8_t> read(const std::string& name, uint64_t max_bytes) const {
    const zip_stat_t st = stat(name);
    M23_CHECK(st.size <= max_bytes, "read_torch: {}: entry '{}' holds {} bytes, more than the {} expected",
              source_, name, st.size, max_bytes);
    M23_CHECK(st.comp_size <= archive_bytes_ && (st.comp_method != ZIP_CM_STORE || st.size == st.comp_size),
              "read_torch: {}: entry '{}' claims {} bytes ({} stored) in an archive of {} (damaged)", source_,
              name, st.size, st.comp_size, archive_bytes_);
    M23_CHECK(st.comp_method == ZIP_CM_STORE || st.size / 1024 <= st.comp_size,
              "read_torch: {}: entry '{}' claims {} bytes from {} compressed (damaged)", source_, name,
              st.size, st.comp_size);
    zip_file_t* f = zip_fopen_index(za_, st.index, 0);
    M23_CHECK(f, "read_torch: {}: cannot read entry '{}': {}", source_, name, zip_strerror(za_));
    std::vector<uint8_t> out(static_cast<size_t>(st.size));
    uint64_t got = 0;
    while (got < st.size) {
      const zip_int64_t n = zip_fread(f, out.data() + got, st.size - got);
      if (n <= 0) {
        const std::string why = n < 0 ? zip_error_strerror(zip_file_get_error(f)) : "it ends early";
        zip_fclose(f);
        throw Error(
            fmt::format("read_torch: {}: entry '{}' is damaged or truncated ({})", source_, name, why));
      }
      got += static_cast<uint64_t>(n);
    }
    // Reading to the end lets libzip check the CRC.
    uint8_t extra;
    const zip_int64_t tail = zip_fread(f, &extra, 1);
    const std::string why = tail < 0 ? zip_error_strerror(zip_file_get_error(f)) : "";
    zip_fclose(f);
    M23_CHECK(tail == 0, "read_torch: {}: entry '{}' is damaged ({})", source_, name,
              tail < 0 ? why : "longer than its size");
    return out;
  }

 private:
  std::string source_;
  uint64_t archive_bytes_ = 0;
  zip_t* za_ = nullptr;

  [[noreturn]] void fail_open(zip_error_t* err) const {
    const std::string why = zip_error_strerror(err);
    zip_error_fini(err);
    throw Error(fmt::format("read_torch: {}: a damaged or truncated zip archive (libzip: {})", source_, why));
  }
  zip_stat_t stat(const std::string& name) const {
    zip_stat_t st;
    zip_stat_init(&st);
    M23_CHECK(zip_stat(za_, name.c_str(), 0, &st) == 0, "read_torch: {}: the archive has no entry '{}'",
              source_, name);
    M23_CHECK((st.valid & ZIP_STAT_SIZE) && (st.valid & ZIP_STAT_COMP_SIZE) && (st.valid & ZIP_STAT_INDEX) &&
                  (st.valid & ZIP_STAT_COMP_METHOD),
              "read_torch: {}: entry '{}' has no size", source_, name);
    return st;
  }
};

// ---- the tensors of an object tree ----

struct Leaf {
  std::string name;
  const Value* tensor;
};

class Flattener {
 public:
  Flattener(const std::string& source, size_t values) : source_(source), budget_(10 * values + 1024) {}
  std::vector<Leaf> leaves;

  void walk(const Value* v, const std::string& name, int depth) {
    M23_CHECK(--budget_ > 0, "read_torch: {}: the object shares its parts too many times to be flattened",
              source_);
    M23_CHECK(depth < 200, "read_torch: {}: '{}' is nested more than 200 deep", source_, name);
    switch (v->kind) {
      case Kind::Tensor:
        leaves.push_back({name.empty() ? "tensor" : name, v});
        return;
      case Kind::Dict:
      case Kind::List:
      case Kind::Tuple:
      case Kind::Set:
      case Kind::Object:
        break;
      default:
        return;  // scalars, strings, opaque objects: no tensors
    }
    M23_CHECK(on_path_.insert(v).second, "read_torch: {}: '{}' contains itself (a cycle)", source_,
              name.empty() ? "the object" : name);
    const auto child = [&](std::string_view key) {
      return name.empty() ? std::string(key) : name + "." + std::string(key);
    };
    if (v->kind == Kind::Dict) {
      for (const auto& [k, x] : v->entries) {
        const std::optional<std::string> key = k->key_name();
        if (!key && !has_tensor(x, 0)) continue;
        M23_CHECK(key, "read_torch: {}: '{}' holds tensors under a dict key of type {}", source_, name,
                  pickle::kind_name(k->kind));
        walk(x, child(*key), depth + 1);
      }
    } else if (v->kind == Kind::Object) {
      if (v->state) walk(v->state, name, depth + 1);
    } else {
      for (size_t k = 0; k < v->items.size(); ++k) walk(v->items[k], child(std::to_string(k)), depth + 1);
    }
    on_path_.erase(v);
  }

 private:
  std::string source_;
  int64_t budget_;
  std::unordered_set<const Value*> on_path_;

  bool has_tensor(const Value* v, int depth) {
    M23_CHECK(--budget_ > 0 && depth < 200, "read_torch: {}: the object is too deep or too shared", source_);
    if (v->kind == Kind::Tensor) return true;
    if (!on_path_.insert(v).second) return false;
    bool found = v->state && has_tensor(v->state, depth + 1);
    for (const Value* x : v->items) found = found || (x->kind != Kind::Int && has_tensor(x, depth + 1));
    for (const auto& e : v->entries) found = found || has_tensor(e.second, depth + 1);
    on_path_.erase(v);
    return found;
  }
};

DType host_dtype(StorageType t) {
  switch (t) {
    case StorageType::F32:
    case StorageType::F16:
    case StorageType::BF16:
      return DType::F32;
    case StorageType::F64:
      return DType::F64;
    case StorageType::I64:
      return DType::I64;
    case StorageType::I32:
      return DType::I32;
    case StorageType::U8:
      return DType::U8;
    case StorageType::Bool:
      return DType::Bool;
  }
  return DType::F32;
}

struct View {
  std::vector<int64_t> size, stride;
  int64_t offset = 0, numel = 1;
  bool contiguous = true;  // C order from offset
};

View check_view(const Value& t, int64_t storage_numel, const std::string& source, const std::string& name) {
  View v;
  v.offset = t.i;
  M23_CHECK(t.ndim <= kMaxDims, "read_torch: {}: tensor '{}' has {} dims; at most {} are read", source, name,
            t.ndim, kMaxDims);
  for (int d = 0; d < t.ndim; ++d) {
    v.size.push_back(t.items[static_cast<size_t>(d)]->i);
    v.stride.push_back(t.items[static_cast<size_t>(t.ndim + d)]->i);
  }
  int64_t last = v.offset;  // the largest element index the view touches
  bool empty = false;
  for (int d = 0; d < t.ndim; ++d) {
    empty = empty || v.size[d] == 0;
    M23_CHECK(!__builtin_mul_overflow(v.numel, std::max<int64_t>(v.size[d], 1), &v.numel),
              "read_torch: {}: tensor '{}' is too large", source, name);
    int64_t reach = 0;
    M23_CHECK(v.size[d] == 0 || (!__builtin_mul_overflow(v.size[d] - 1, v.stride[d], &reach) &&
                                 !__builtin_add_overflow(last, reach, &last)),
              "read_torch: {}: tensor '{}' is too large", source, name);
  }
  if (empty) v.numel = 0;
  if (v.numel > 0)
    M23_CHECK(
        last < storage_numel,
        "read_torch: {}: tensor '{}' (offset {}, size {}, stride {}) reaches element {} of a storage of "
        "{}",
        source, name, v.offset, fmt::join(v.size, "x"), fmt::join(v.stride, ","), last, storage_numel);
  // Overlapping strides (an expanded tensor) are gathered into a copy: refuse absurd ones.
  M23_CHECK(v.numel <= std::max<int64_t>(storage_numel, int64_t{1} << 24),
            "read_torch: {}: tensor '{}' expands its storage of {} elements to {}; refused", source, name,
            storage_numel, v.numel);
  int64_t expect = 1;
  for (int d = t.ndim; d-- > 0;) {
    if (v.size[d] != 1 && v.stride[d] != expect) v.contiguous = false;
    expect *= std::max<int64_t>(v.size[d], 1);
  }
  return v;
}

// Element `i` of the storage as stored, to the output element at `dst`.
inline void put(const uint8_t* src, StorageType t, bool swap, uint8_t* dst) {
  const size_t es = pickle::storage_type_size(t);
  uint8_t e[8];
  std::memcpy(e, src, es);
  if (swap && es > 1) {
    uint64_t u = 0;
    std::memcpy(&u, src, 8 < es ? 8 : es);
    u = __builtin_bswap64(u) >> (8 * (8 - es));  // the es bytes reversed
    std::memcpy(e, &u, es);
  }
  if (t == StorageType::F16 || t == StorageType::BF16) {
    uint16_t h;
    std::memcpy(&h, e, 2);
    const float f = t == StorageType::F16 ? io_detail::half_to_float(h) : io_detail::bf16_to_float(h);
    std::memcpy(dst, &f, 4);
  } else {
    std::memcpy(dst, e, es);
  }
}

HostArray build(const Value& t, std::span<const uint8_t> storage, std::vector<uint8_t>* owned, bool swap,
                const std::string& source, const std::string& name) {
  const Value& st = *t.storage;
  const size_t es = pickle::storage_type_size(st.stype);
  const View v = check_view(t, st.i, source, name);
  const DType dt = host_dtype(st.stype);
  const Shape shape(std::span<const int64_t>(v.size));
  const bool same = dt != DType::F32 || st.stype == StorageType::F32;
  if (owned && same && !swap && v.contiguous && v.offset == 0 &&
      static_cast<uint64_t>(v.numel) * es == owned->size())
    return HostArray::from_bytes(dt, shape, std::move(*owned));
  std::vector<uint8_t> out(static_cast<size_t>(v.numel) * dtype_size(dt));
  if (v.numel == 0) return HostArray::from_bytes(dt, shape, std::move(out));
  const size_t os = dtype_size(dt);
  if (same && !swap && v.contiguous) {
    std::memcpy(out.data(), storage.data() + static_cast<size_t>(v.offset) * es, out.size());
    return HostArray::from_bytes(dt, shape, std::move(out));
  }
  const int nd = static_cast<int>(v.size.size());
  std::vector<int64_t> idx(static_cast<size_t>(nd), 0);
  int64_t src = v.offset;
  for (int64_t k = 0; k < v.numel; ++k) {
    put(storage.data() + static_cast<size_t>(src) * es, st.stype, swap,
        out.data() + static_cast<size_t>(k) * os);
    for (int d = nd; d-- > 0;) {
      src += v.stride[d];
      if (++idx[d] < v.size[d]) break;
      src -= v.stride[d] * v.size[d];
      idx[d] = 0;
    }
  }
  return HostArray::from_bytes(dt, shape, std::move(out));
}

std::vector<Leaf> select_leaves(const TorchFile& f, const TorchReadOptions& opt) {
  const Value* sel = torch_select(f.tree.root, opt.select);
  M23_CHECK(sel, "read_torch: {}: the file's object has no '{}'", f.source, opt.select);
  Flattener fl(f.source, f.tree.size());
  fl.walk(sel, "", 0);
  std::unordered_set<std::string> seen;
  for (const Leaf& l : fl.leaves)
    M23_CHECK(seen.insert(l.name).second, "read_torch: {}: two tensors are named '{}'", f.source, l.name);
  return std::move(fl.leaves);
}

// Builds the tensors of `leaves`, one storage at a time: `load(storage)` gives its bytes (owned,
// or a view of the mapped file).
template <class Load>
void build_all(TorchFile& f, const std::vector<Leaf>& leaves, bool swap, Load load) {
  std::unordered_map<std::string, std::vector<size_t>> by_key;
  std::vector<std::string> order;
  for (size_t k = 0; k < leaves.size(); ++k) {
    const std::string& key = leaves[k].tensor->storage->s;
    auto [it, fresh] = by_key.try_emplace(key);
    if (fresh) order.push_back(key);
    it->second.push_back(k);
  }
  std::vector<HostArray> arrays(leaves.size());
  for (const std::string& key : order) {
    const std::vector<size_t>& users = by_key[key];
    const Value& st = *leaves[users[0]].tensor->storage;
    for (size_t u : users) {
      const Value& other = *leaves[u].tensor->storage;
      M23_CHECK(other.stype == st.stype && other.i == st.i,
                "read_torch: {}: storage '{}' is recorded as {} {} and as {} {}", f.source, key, st.i,
                pickle::storage_type_name(st.stype), other.i, pickle::storage_type_name(other.stype));
    }
    std::vector<uint8_t> owned;
    const std::span<const uint8_t> bytes = load(st, owned);
    for (size_t n = 0; n < users.size(); ++n) {
      const Leaf& l = leaves[users[n]];
      const bool last = n + 1 == users.size();
      arrays[users[n]] =
          build(*l.tensor, bytes, last && !owned.empty() ? &owned : nullptr, swap, f.source, l.name);
    }
  }
  for (size_t k = 0; k < leaves.size(); ++k) {
    f.stored_dtypes[leaves[k].name] = pickle::storage_type_name(leaves[k].tensor->storage->stype);
    f.tensors.emplace_back(leaves[k].name, std::move(arrays[k]));
  }
}

std::string archive_prefix(const std::vector<std::string>& names, const std::string& source) {
  std::string prefix;
  for (const std::string& n : names) {
    const size_t slash = n.find('/');
    if (slash == std::string::npos || n.substr(slash + 1) != "data.pkl") continue;
    M23_CHECK(prefix.empty(), "read_torch: {}: two records in one archive ('{}/data.pkl', '{}')", source,
              prefix, n);
    prefix = n.substr(0, slash);
  }
  M23_CHECK(!prefix.empty(), "read_torch: {}: a zip archive without ARCHIVE/data.pkl (not a torch.save file)",
            source);
  return prefix;
}

void read_zip(TorchFile& f, const Zip& zip, const TorchReadOptions& opt) {
  const std::vector<std::string> names = zip.names();
  const std::string prefix = archive_prefix(names, f.source);
  const bool script = zip.has(prefix + "/constants.pkl") ||
                      std::any_of(names.begin(), names.end(),
                                  [&](const std::string& n) { return n.starts_with(prefix + "/code/"); });
  f.format = script ? TorchFormat::TorchScript : TorchFormat::Zip;
  bool swap = false;
  if (zip.has(prefix + "/byteorder")) {
    const std::vector<uint8_t> b = zip.read(prefix + "/byteorder", 16);
    const std::string order(b.begin(), b.end());
    M23_CHECK(order == "little" || order == "big", "read_torch: {}: byteorder '{}' (little or big)", f.source,
              order);
    swap = (order == "big") != (std::endian::native == std::endian::big);
  }
  const std::vector<uint8_t> pkl = zip.read(prefix + "/data.pkl", zip.archive_bytes() * 1024 + (1u << 20));
  pickle::Options po;
  po.skip = opt.skip;
  po.torchscript = script;
  f.tree = pickle::unpickle(pkl, f.source + ": " + prefix + "/data.pkl", po);
  if (!opt.tensors) return;
  const std::vector<Leaf> leaves = select_leaves(f, opt);
  build_all(f, leaves, swap, [&](const Value& st, std::vector<uint8_t>& owned) {
    const std::string entry = prefix + "/data/" + st.s;
    M23_CHECK(zip.has(entry), "read_torch: {}: storage '{}' is missing (no entry '{}')", f.source, st.s,
              entry);
    const uint64_t need = static_cast<uint64_t>(st.i) * pickle::storage_type_size(st.stype);
    const uint64_t have = zip.size(entry);
    M23_CHECK(have >= need, "read_torch: {}: storage '{}' holds {} bytes, shorter than its {} {} elements",
              f.source, st.s, have, st.i, pickle::storage_type_name(st.stype));
    owned = zip.read(entry, have);
    return std::span<const uint8_t>(owned);
  });
}

// The legacy stream: magic, protocol, system info, object, storage keys, storages.
void read_legacy(TorchFile& f, std::span<const uint8_t> data, const TorchReadOptions& opt) {
  f.format = TorchFormat::Legacy;
  size_t pos = 0;
  pickle::Options po;
  po.skip = opt.skip;
  const auto next = [&](const char* what) {
    pickle::Unpickled u =
        pickle::unpickle(data.subspan(pos), fmt::format("{}: {} at byte {}", f.source, what, pos), po);
    pos += u.consumed;
    return u;
  };
  {
    const pickle::Unpickled magic = next("magic number");
    static constexpr uint8_t kMagic[] = {0x6c, 0xfc, 0x9c, 0x46, 0xf9, 0x20, 0x6a, 0xa8, 0x50, 0x19};
    M23_CHECK(magic.root->kind == Kind::BigInt &&
                  magic.root->s == std::string(reinterpret_cast<const char*>(kMagic), sizeof kMagic),
              "read_torch: {}: not a PyTorch file (a pickle without torch's magic number)", f.source);
    const pickle::Unpickled proto = next("protocol version");
    M23_CHECK(proto.root->kind == Kind::Int && proto.root->i == 1001,
              "read_torch: {}: legacy protocol version {} (1001 is read)", f.source,
              proto.root->kind == Kind::Int ? std::to_string(proto.root->i) : "?");
  }
  bool little = true;
  {
    const pickle::Unpickled info = next("system info");
    const Value* le = info.root->get("little_endian");
    M23_CHECK(le && le->kind == Kind::Bool, "read_torch: {}: the system info has no little_endian", f.source);
    little = le->b;
  }
  f.tree = next("object");
  const pickle::Unpickled keys = next("storage keys");
  M23_CHECK(keys.root->kind == Kind::List, "read_torch: {}: the storage keys are a {}, not a list", f.source,
            pickle::kind_name(keys.root->kind));
  const bool swap = little != (std::endian::native == std::endian::little);
  // Where each storage's elements are (the stream holds them in the keys' order).
  struct Span {
    size_t begin;
    int64_t count;
  };
  // Storages' element sizes from the records in the object, to walk the stream.
  std::unordered_map<std::string, size_t> elem;
  {
    std::vector<const Value*> todo{f.tree.root};
    std::unordered_set<const Value*> seen;
    while (!todo.empty()) {
      const Value* v = todo.back();
      todo.pop_back();
      if (!seen.insert(v).second) continue;
      if (v->kind == Kind::Tensor) todo.push_back(v->storage);
      if (v->kind == Kind::Storage) elem[v->s] = pickle::storage_type_size(v->stype);
      if (v->state) todo.push_back(v->state);
      for (const Value* x : v->items) todo.push_back(x);
      for (const auto& e : v->entries) todo.push_back(e.second);
    }
  }
  std::unordered_map<std::string, Span> where;
  for (const Value* k : keys.root->items) {
    M23_CHECK(k->kind == Kind::Str, "read_torch: {}: a storage key of type {}", f.source,
              pickle::kind_name(k->kind));
    M23_CHECK(data.size() - pos >= 8, "read_torch: {}: storage '{}' is missing (the file ends at byte {})",
              f.source, k->s, pos);
    uint64_t n;
    std::memcpy(&n, data.data() + pos, 8);
    if (swap) n = __builtin_bswap64(n);
    pos += 8;
    const auto es = elem.find(k->s);
    M23_CHECK(es != elem.end(), "read_torch: {}: storage '{}' is listed but no tensor records it", f.source,
              k->s);
    M23_CHECK(n <= (data.size() - pos) / es->second,
              "read_torch: {}: storage '{}' claims {} elements, more than the {} bytes left (truncated?)",
              f.source, k->s, n, data.size() - pos);
    M23_CHECK(where.emplace(k->s, Span{pos, static_cast<int64_t>(n)}).second,
              "read_torch: {}: storage '{}' is listed twice", f.source, k->s);
    pos += static_cast<size_t>(n) * es->second;
  }
  if (!opt.tensors) return;
  const std::vector<Leaf> leaves = select_leaves(f, opt);
  build_all(f, leaves, swap, [&](const Value& st, std::vector<uint8_t>&) {
    const auto it = where.find(st.s);
    M23_CHECK(it != where.end(), "read_torch: {}: storage '{}' is missing from the stream", f.source, st.s);
    M23_CHECK(it->second.count >= st.i,
              "read_torch: {}: storage '{}' holds {} elements, fewer than its record's {}", f.source, st.s,
              it->second.count, st.i);
    return data.subspan(it->second.begin,
                        static_cast<size_t>(it->second.count) * pickle::storage_type_size(st.stype));
  });
}

enum class Sniff { Zip, Pickle, Tar, Other };

Sniff sniff(std::span<const uint8_t> head) {
  if (head.size() >= 4 && head[0] == 'P' && head[1] == 'K' && head[2] == 3 && head[3] == 4) return Sniff::Zip;
  if (head.size() >= 2 && head[0] == 0x80 && head[1] >= 2 && head[1] <= 5) return Sniff::Pickle;
  if (head.size() >= 262 && std::memcmp(head.data() + 257, "ustar", 5) == 0) return Sniff::Tar;
  return Sniff::Other;
}

void refuse(Sniff s, const std::string& source) {
  M23_CHECK(s != Sniff::Tar, "read_torch: {}: a tar archive (torch < 0.4's format) is not read", source);
  M23_CHECK(s != Sniff::Other,
            "read_torch: {}: not a PyTorch file (neither a zip archive nor a pickle stream)", source);
}

}  // namespace

namespace {

nlohmann::ordered_json plain(const Value* v, const std::string& path, std::vector<std::string>* dropped,
                             std::unordered_set<const Value*>& on_path, int depth) {
  M23_CHECK(depth < 100, "torch_plain_json: '{}' is nested more than 100 deep", path);
  const auto drop = [&] {
    if (dropped) dropped->push_back(path.empty() ? "(root)" : path);
    return nlohmann::ordered_json(nlohmann::ordered_json::value_t::discarded);
  };
  switch (v->kind) {
    case Kind::None:
      return nullptr;
    case Kind::Bool:
      return v->b;
    case Kind::Int:
      return v->i;
    case Kind::Float:
      if (std::isfinite(v->f)) return v->f;
      return std::isnan(v->f) ? "nan" : (v->f > 0 ? "inf" : "-inf");
    case Kind::Str: {
      nlohmann::ordered_json j = v->s;
      try {
        (void)j.dump();
      } catch (const nlohmann::ordered_json::exception&) {
        return drop();  // not UTF-8
      }
      return j;
    }
    case Kind::List:
    case Kind::Tuple:
    case Kind::Dict:
      break;
    default:
      return drop();
  }
  M23_CHECK(on_path.insert(v).second, "torch_plain_json: '{}' contains itself (a cycle)", path);
  const auto child = [&](const std::string& k) { return path.empty() ? k : path + "." + k; };
  nlohmann::ordered_json out;
  if (v->kind == Kind::Dict) {
    out = nlohmann::ordered_json::object();
    for (const auto& [k, x] : v->entries) {
      const std::optional<std::string> name = k->key_name();
      if (!name) {
        if (dropped) dropped->push_back(child("?"));
        continue;
      }
      const std::string& key = *name;
      nlohmann::ordered_json j = plain(x, child(key), dropped, on_path, depth + 1);
      if (j.is_discarded()) continue;
      try {
        out[key] = std::move(j);
      } catch (const nlohmann::ordered_json::exception&) {
        if (dropped) dropped->push_back(child(key));
      }
    }
  } else {
    out = nlohmann::ordered_json::array();
    for (size_t k = 0; k < v->items.size(); ++k) {
      nlohmann::ordered_json j = plain(v->items[k], child(std::to_string(k)), dropped, on_path, depth + 1);
      out.push_back(j.is_discarded() ? nlohmann::ordered_json(nullptr) : std::move(j));
    }
  }
  on_path.erase(v);
  return out;
}

}  // namespace

std::string torch_plain_json(const pickle::Value* v, std::vector<std::string>* dropped) {
  if (!v) return "null";
  std::unordered_set<const Value*> on_path;
  const nlohmann::ordered_json j = plain(v, "", dropped, on_path, 0);
  if (j.is_discarded()) return "null";
  return j.dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace);
}

TorchFile decode_torch(std::span<const uint8_t> data, std::string_view source,
                       const TorchReadOptions& options) {
  TorchFile f;
  f.source = std::string(source);
  const Sniff s = sniff(data.first(std::min<size_t>(data.size(), 512)));
  refuse(s, f.source);
  if (s == Sniff::Zip) {
    const Zip zip(data, f.source);
    read_zip(f, zip, options);
  } else {
    read_legacy(f, data, options);
  }
  return f;
}

TorchFile read_torch(const std::filesystem::path& path, const TorchReadOptions& options) {
  TorchFile f;
  f.source = path.string();
  std::error_code ec;
  M23_CHECK(!std::filesystem::is_directory(path, ec), "read_torch: {}: is a directory", f.source);
  std::ifstream in(path, std::ios::binary);
  M23_CHECK(in, "read_torch: {}: cannot open: {}", f.source, std::strerror(errno));
  std::vector<uint8_t> head(512);
  in.read(reinterpret_cast<char*>(head.data()), static_cast<std::streamsize>(head.size()));
  head.resize(static_cast<size_t>(in.gcount()));
  in.close();
  const Sniff s = sniff(head);
  refuse(s, f.source);
  if (s == Sniff::Zip) {
    // libzip reads the entries from the file: no mapping, so memory is the tensors and one storage.
    const uint64_t n = std::filesystem::file_size(path, ec);
    M23_CHECK(!ec, "read_torch: {}: cannot read its size: {}", f.source, ec.message());
    const Zip zip(path, f.source, n);
    read_zip(f, zip, options);
    return f;
  }
  const io_detail::FileBytes bytes(path, "read_torch");
  read_legacy(f, bytes.bytes(), options);
  return f;
}

}  // namespace m23
