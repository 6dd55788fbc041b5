#include "tensor/io_safetensors.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>

namespace m23 {
namespace {

using Json = nlohmann::ordered_json;  // ordered: tensors keep their header order

// The reference implementation refuses headers above 100 MB; a larger length means a corrupt or
// foreign file, and honouring it would only produce a confusing out-of-memory or JSON error.
constexpr uint64_t kMaxHeaderBytes = 100'000'000;

// Dtypes as stored in the file. F16 and BF16 are read-only: they become F32 HostArrays.
enum class FileDType { F32, F64, I32, I64, U8, Bool, F16, BF16 };

struct DTypeInfo {
  const char* name;
  FileDType file;
  DType host;  // dtype of the HostArray it is read into
  size_t size;
};
constexpr DTypeInfo kDTypes[] = {
    {"F32", FileDType::F32, DType::F32, 4}, {"F64", FileDType::F64, DType::F64, 8},
    {"I32", FileDType::I32, DType::I32, 4}, {"I64", FileDType::I64, DType::I64, 8},
    {"U8", FileDType::U8, DType::U8, 1},    {"BOOL", FileDType::Bool, DType::Bool, 1},
    {"F16", FileDType::F16, DType::F32, 2}, {"BF16", FileDType::BF16, DType::F32, 2},
};

const DTypeInfo& info_of(FileDType d) {
  for (const auto& i : kDTypes)
    if (i.file == d) return i;
  throw Error("safetensors: invalid dtype");
}

// Writers store HostArray dtypes as themselves (never as F16/BF16).
const char* file_name_of(DType d) {
  for (const auto& i : kDTypes)
    if (i.host == d && i.file != FileDType::F16 && i.file != FileDType::BF16) return i.name;
  throw Error("safetensors: invalid dtype");
}

void to_f32(FileDType d, const uint8_t* src, int64_t n, float* dst) {
  if (n <= 0) return;
  if (d == FileDType::F16 || d == FileDType::BF16) {
    for (int64_t i = 0; i < n; ++i) {
      uint16_t h;
      std::memcpy(&h, src + 2 * i, 2);
      dst[i] = d == FileDType::F16 ? io_detail::half_to_float(h) : io_detail::bf16_to_float(h);
    }
    return;
  }
  io_detail::convert_to_f32(info_of(d).host, src, n, dst);
}

struct Entry {
  std::string name;
  FileDType dtype;
  Shape shape;
  uint64_t begin, end;  // within the data section
};

struct Parsed {
  std::map<std::string, std::string> metadata;
  std::vector<Entry> entries;  // header order
  const uint8_t* data = nullptr;
  uint64_t data_size = 0;
};

uint64_t json_uint(const Json& v, const std::string& ctx, const std::string& what) {
  M23_CHECK(v.is_number_unsigned(), "{}: {} must be a non-negative integer, got {}", ctx, what, v.dump());
  return v.get<uint64_t>();
}

Entry parse_entry(const std::string& name, const Json& v, uint64_t data_size, const std::string& ctx) {
  const std::string t = fmt::format("tensor '{}'", name);
  M23_CHECK(v.is_object(), "{}: {}: entry must be an object, got {}", ctx, t, v.dump());
  for (const char* key : {"dtype", "shape", "data_offsets"})
    M23_CHECK(v.contains(key), "{}: {}: entry has no \"{}\"", ctx, t, key);
  Entry e{name, FileDType::F32, {}, 0, 0};

  const Json& dt = v["dtype"];
  M23_CHECK(dt.is_string(), "{}: {}: dtype must be a string, got {}", ctx, t, dt.dump());
  const auto* info = std::find_if(std::begin(kDTypes), std::end(kDTypes),
                                  [&](const DTypeInfo& i) { return dt.get<std::string>() == i.name; });
  M23_CHECK(info != std::end(kDTypes),
            "{}: {}: unsupported dtype {} (supported: F32 F64 I32 I64 U8 BOOL F16 BF16)", ctx, t, dt.dump());
  e.dtype = info->file;

  const Json& sh = v["shape"];
  M23_CHECK(sh.is_array(), "{}: {}: shape must be an array, got {}", ctx, t, sh.dump());
  M23_CHECK(sh.size() <= static_cast<size_t>(kMaxDims),
            "{}: {}: shape {} has {} dims, at most {} are supported", ctx, t, sh.dump(), sh.size(), kMaxDims);
  for (const Json& d : sh) {
    const uint64_t x = json_uint(d, ctx, t + " shape entry");
    M23_CHECK(x <= static_cast<uint64_t>(std::numeric_limits<int64_t>::max()),
              "{}: {}: shape entry {} is too large", ctx, t, x);
    e.shape.push_back(static_cast<int64_t>(x));
  }

  const Json& off = v["data_offsets"];
  M23_CHECK(off.is_array() && off.size() == 2, "{}: {}: data_offsets must be [begin, end], got {}", ctx, t,
            off.dump());
  e.begin = json_uint(off[0], ctx, t + " data_offsets begin");
  e.end = json_uint(off[1], ctx, t + " data_offsets end");
  M23_CHECK(e.begin <= e.end, "{}: {}: data_offsets [{}, {}] have begin > end", ctx, t, e.begin, e.end);
  M23_CHECK(e.end <= data_size, "{}: {}: data_offsets [{}, {}] lie outside the data section ({} bytes)", ctx,
            t, e.begin, e.end, data_size);
  const uint64_t need = io_detail::checked_nbytes(e.shape, info->size, ctx + ": " + t);
  M23_CHECK(e.end - e.begin == need,
            "{}: {}: dtype {} and shape {} need {} bytes, but data_offsets [{}, {}] span {}", ctx, t,
            info->name, e.shape, need, e.begin, e.end, e.end - e.begin);
  return e;
}

Parsed parse(std::span<const uint8_t> buf, const std::string& ctx) {
  M23_CHECK(buf.size() >= 8,
            "{}: file is {} bytes, too short for a safetensors file (8-byte header length first)", ctx,
            buf.size());
  uint64_t n = 0;
  std::memcpy(&n, buf.data(), 8);  // little-endian host (see io_common.cpp)
  M23_CHECK(n <= kMaxHeaderBytes,
            "{}: header length {} is implausibly large (limit {}); not a safetensors file?", ctx, n,
            kMaxHeaderBytes);
  M23_CHECK(n <= buf.size() - 8, "{}: header length {} runs past the end of the file ({} bytes)", ctx, n,
            buf.size());
  const auto* hp = reinterpret_cast<const char*>(buf.data() + 8);

  // nlohmann keeps the last of duplicate keys silently; a callback records them instead. One set of
  // keys per open object, so duplicates inside an entry ("dtype" twice) are caught as well.
  std::vector<std::set<std::string>> open_objects;
  std::string duplicate;
  auto on_event = [&](int /*depth*/, Json::parse_event_t ev, Json& parsed) {
    if (ev == Json::parse_event_t::object_start) {
      open_objects.emplace_back();
    } else if (ev == Json::parse_event_t::object_end) {
      open_objects.pop_back();
    } else if (ev == Json::parse_event_t::key && !open_objects.empty()) {
      if (!open_objects.back().insert(parsed.get<std::string>()).second && duplicate.empty())
        duplicate = parsed.get<std::string>();
    }
    return true;
  };
  Json header;
  try {
    header = Json::parse(hp, hp + n, on_event);
  } catch (const nlohmann::json::exception& e) {
    throw Error(fmt::format("{}: header is not valid JSON: {}", ctx, e.what()));
  }
  M23_CHECK(header.is_object(), "{}: header must be a JSON object, got {}", ctx, header.type_name());
  M23_CHECK(duplicate.empty(), "{}: duplicate key \"{}\" in the header", ctx, duplicate);

  Parsed p;
  p.data = buf.data() + 8 + n;
  p.data_size = buf.size() - 8 - n;
  for (const auto& [name, v] : header.items()) {
    if (name == "__metadata__") {
      M23_CHECK(v.is_object(), "{}: __metadata__ must be an object of strings, got {}", ctx, v.dump());
      for (const auto& [k, s] : v.items()) {
        M23_CHECK(s.is_string(), "{}: __metadata__ value of \"{}\" must be a string, got {}", ctx, k,
                  s.dump());
        p.metadata.emplace(k, s.get<std::string>());
      }
    } else {
      p.entries.push_back(parse_entry(name, v, p.data_size, ctx));
    }
  }

  // The tensors must tile the data section exactly, like the reference implementation requires:
  // sorted by offset, each begins where the previous ended, and the last ends at the file's end.
  std::vector<const Entry*> order;
  for (const Entry& e : p.entries) order.push_back(&e);
  std::sort(order.begin(), order.end(), [](const Entry* a, const Entry* b) {
    return std::pair(a->begin, a->end) < std::pair(b->begin, b->end);
  });
  uint64_t pos = 0;
  const Entry* prev = nullptr;
  for (const Entry* e : order) {
    M23_CHECK(e->begin >= pos, "{}: tensors '{}' [{}, {}) and '{}' [{}, {}) overlap", ctx,
              prev ? prev->name : "", prev ? prev->begin : 0, pos, e->name, e->begin, e->end);
    M23_CHECK(e->begin == pos,
              "{}: bytes [{}, {}) of the data section belong to no tensor (hole before '{}')", ctx, pos,
              e->begin, e->name);
    pos = e->end;
    prev = e;
  }
  M23_CHECK(pos == p.data_size, "{}: bytes [{}, {}) at the end of the data section belong to no tensor", ctx,
            pos, p.data_size);
  return p;
}

SafeTensorsFile to_file(const Parsed& p) {
  SafeTensorsFile f;
  f.metadata = p.metadata;
  f.tensors.reserve(p.entries.size());
  for (const Entry& e : p.entries) {  // names are unique already: no add() and its O(n) check
    const DTypeInfo& info = info_of(e.dtype);
    const uint8_t* src = p.data + e.begin;
    HostArray a;
    a.dtype = info.host;
    a.shape = e.shape;
    if (e.dtype == FileDType::F16 || e.dtype == FileDType::BF16) {
      a.bytes.resize(static_cast<size_t>(e.shape.numel()) * 4);
      std::vector<float> tmp(static_cast<size_t>(e.shape.numel()));
      to_f32(e.dtype, src, e.shape.numel(), tmp.data());
      if (!tmp.empty()) std::memcpy(a.bytes.data(), tmp.data(), a.bytes.size());
    } else {
      a.bytes.assign(src, src + (e.end - e.begin));
    }
    f.tensors.emplace_back(e.name, std::move(a));
  }
  return f;
}

// What the writer needs of one tensor; `data` stays owned by the caller.
struct OutTensor {
  const std::string* name;
  DType dtype;
  Shape shape;
  const void* data;
  size_t nbytes;
};

// Header JSON padded with spaces to a multiple of 8 (so that the data is 8-byte aligned), prefixed
// by its length.
std::string build_header(const std::vector<OutTensor>& ts, const std::map<std::string, std::string>& metadata,
                         const std::string& ctx) {
  Json h = Json::object();
  std::set<std::string_view> names;
  if (!metadata.empty()) {
    Json m = Json::object();
    for (const auto& [k, v] : metadata) m[k] = v;
    h["__metadata__"] = std::move(m);
  }
  uint64_t offset = 0;
  for (const OutTensor& t : ts) {
    M23_CHECK(*t.name != "__metadata__", "{}: a tensor cannot be named \"__metadata__\"", ctx);
    M23_CHECK(names.insert(*t.name).second, "{}: duplicate tensor name \"{}\"", ctx, *t.name);
    Json e = Json::object();
    e["dtype"] = file_name_of(t.dtype);
    e["shape"] = Json::array();
    for (int64_t d : t.shape) e["shape"].push_back(d);
    e["data_offsets"] = {offset, offset + t.nbytes};
    h[*t.name] = std::move(e);
    offset += t.nbytes;
  }
  std::string json;
  try {
    json = h.dump();
  } catch (const nlohmann::json::exception& e) {
    throw Error(fmt::format("{}: tensor names and metadata must be valid UTF-8: {}", ctx, e.what()));
  }
  json.append((8 - json.size() % 8) % 8, ' ');
  const uint64_t n = json.size();
  std::string out(8, '\0');
  std::memcpy(out.data(), &n, 8);
  return out + json;
}

void write_tensors(const std::filesystem::path& path, const char* op, const std::vector<OutTensor>& ts,
                   const std::map<std::string, std::string>& metadata) {
  const std::string header = build_header(ts, metadata, fmt::format("{}: {}", op, path.string()));
  io_detail::write_file_atomic(path, op, [&](io_detail::FileSink& out) {
    out.write(header.data(), header.size());
    for (const OutTensor& t : ts) out.write(t.data, t.nbytes);
  });
}

std::vector<OutTensor> out_tensors(const SafeTensorsFile& file, const std::string& ctx) {
  std::vector<OutTensor> ts;
  for (const auto& [name, a] : file.tensors) {
    a.check(fmt::format("{}: tensor '{}'", ctx, name));
    ts.push_back({&name, a.dtype, a.shape, a.bytes.data(), a.bytes.size()});
  }
  return ts;
}

}  // namespace

const HostArray* SafeTensorsFile::find(std::string_view name) const {
  for (const auto& [n, a] : tensors)
    if (n == name) return &a;
  return nullptr;
}

const HostArray& SafeTensorsFile::at(std::string_view name) const {
  const HostArray* a = find(name);
  M23_CHECK(a, "SafeTensorsFile: no tensor named '{}' ({} tensors)", name, tensors.size());
  return *a;
}

void SafeTensorsFile::add(std::string name, HostArray array) {
  M23_CHECK(name != "__metadata__", "SafeTensorsFile::add: a tensor cannot be named \"__metadata__\"");
  M23_CHECK(!find(name), "SafeTensorsFile::add: duplicate tensor name '{}'", name);
  tensors.emplace_back(std::move(name), std::move(array));
}

SafeTensorsFile read_safetensors(const std::filesystem::path& path) {
  const io_detail::FileBytes file(path, "read_safetensors");
  return to_file(parse(file.bytes(), fmt::format("read_safetensors: {}", path.string())));
}

SafeTensorsFile decode_safetensors(std::span<const uint8_t> data, std::string_view source) {
  return to_file(parse(data, fmt::format("decode_safetensors: {}", source)));
}

void write_safetensors(const std::filesystem::path& path, const SafeTensorsFile& file) {
  const std::string ctx = fmt::format("write_safetensors: {}", path.string());
  write_tensors(path, "write_safetensors", out_tensors(file, ctx), file.metadata);
}

std::vector<uint8_t> encode_safetensors(const SafeTensorsFile& file) {
  const std::vector<OutTensor> ts = out_tensors(file, "encode_safetensors");
  const std::string header = build_header(ts, file.metadata, "encode_safetensors");
  std::vector<uint8_t> out(header.begin(), header.end());
  for (const OutTensor& t : ts) {
    const auto* p = static_cast<const uint8_t*>(t.data);
    if (t.nbytes > 0) out.insert(out.end(), p, p + t.nbytes);
  }
  return out;
}

std::map<std::string, Tensor> load_safetensors(const std::filesystem::path& path,
                                               std::map<std::string, std::string>* metadata,
                                               std::map<std::string, std::string>* dtypes) {
  const io_detail::FileBytes file(path, "load_safetensors");
  const Parsed p = parse(file.bytes(), fmt::format("load_safetensors: {}", path.string()));
  std::map<std::string, Tensor> out;
  for (const Entry& e : p.entries) {
    // Straight from the mapped file into the tensor: one copy, no HostArray in between.
    Tensor t = Tensor::empty(e.shape);
    if (t.numel() > 0) to_f32(e.dtype, p.data + e.begin, t.numel(), t.data());
    out.emplace(e.name, std::move(t));
    if (dtypes) (*dtypes)[e.name] = info_of(e.dtype).name;
  }
  if (metadata) *metadata = p.metadata;
  return out;
}

void save_safetensors(const std::filesystem::path& path, const std::map<std::string, Tensor>& tensors,
                      const std::map<std::string, std::string>& metadata) {
  std::vector<Tensor> keep;  // contiguous copies must outlive the write
  keep.reserve(tensors.size());
  std::vector<OutTensor> ts;
  for (const auto& [name, t] : tensors) {
    M23_CHECK(t.defined(), "save_safetensors: {}: tensor '{}' is undefined", path.string(), name);
    keep.push_back(t.detach().contiguous());
    const Tensor& c = keep.back();
    ts.push_back({&name, DType::F32, c.shape(), c.numel() > 0 ? c.data() : nullptr,
                  static_cast<size_t>(c.numel()) * sizeof(float)});
  }
  write_tensors(path, "save_safetensors", ts, metadata);
}

}  // namespace m23
