#include "tensor/io_npy.h"

#include <cctype>
#include <cstring>
#include <optional>
#include <string>
#include <utility>

namespace m23 {
namespace {

constexpr char kMagic[] = "\x93NUMPY";
constexpr size_t kMagicLen = 6;
constexpr size_t kAlign = 64;         // numpy's ARRAY_ALIGN
constexpr size_t kGrowthDigits = 21;  // numpy's GROWTH_AXIS_MAX_DIGITS (numpy >= 1.23)
constexpr int kMaxNesting = 16;       // tuples in a valid header nest at most 1 deep

// ---------------------------------------------------------------------------------------------
// The header is a Python literal dict, e.g. "{'descr': '<f4', 'fortran_order': False,
// 'shape': (2, 3), }". numpy reads it with ast.literal_eval; this parses the subset that can occur
// (strings, True/False/None, integers, tuples and lists), so that any other text is an error rather
// than something half-understood.

struct PyValue {
  enum Kind { Str, Bool, None, Int, OtherNumber, Tuple, List } kind = None;
  std::string text;  // Str: the string; Int/OtherNumber: the literal as written
  bool b = false;
  std::optional<int64_t> i;  // Int: empty when it does not fit in int64
  std::vector<PyValue> items;
};

// Printable excerpt of header text for messages.
std::string quote(std::string_view s);

std::string repr(const PyValue& v) {
  switch (v.kind) {
    case PyValue::Str:
      return quote(v.text);
    case PyValue::Tuple:
      return "(a tuple)";
    case PyValue::List:
      return "(a list)";
    default:
      return v.text;
  }
}

std::string quote(std::string_view s) {
  std::string out = "\"";
  for (size_t k = 0; k < s.size() && k < 200; ++k) {
    const auto c = static_cast<unsigned char>(s[k]);
    if (c == '\n')
      out += "\\n";
    else if (c < 0x20 || c >= 0x7f)
      out += fmt::format("\\x{:02x}", c);
    else
      out += static_cast<char>(c);
  }
  if (s.size() > 200) out += "...";
  return out + "\"";
}

class HeaderParser {
 public:
  HeaderParser(std::string_view text, const std::string& context) : s_(text), ctx_(context) {}

  // Parses "{key: value, ...}" followed only by whitespace. Duplicate keys are an error.
  std::vector<std::pair<std::string, PyValue>> parse_dict() {
    std::vector<std::pair<std::string, PyValue>> out;
    skip_ws();
    expect('{');
    skip_ws();
    while (peek() != '}') {
      if (peek() != '\'' && peek() != '"') fail("expected a quoted key or '}'");
      std::string key = parse_string();
      for (const auto& kv : out)
        if (kv.first == key) fail(fmt::format("duplicate key '{}'", key));
      skip_ws();
      expect(':');
      PyValue v = parse_value(1);
      out.emplace_back(std::move(key), std::move(v));
      skip_ws();
      if (peek() == ',') {
        ++pos_;
        skip_ws();
      } else if (peek() != '}') {
        fail("expected ',' or '}'");
      }
    }
    ++pos_;
    skip_ws();
    if (pos_ != s_.size()) fail("unexpected text after the closing '}'");
    return out;
  }

 private:
  [[noreturn]] void fail(std::string_view what) const {
    throw Error(fmt::format("{}: header is not a valid numpy header dict: {} at offset {} of {}", ctx_, what,
                            pos_, quote(s_)));
  }
  char peek() const { return pos_ < s_.size() ? s_[pos_] : '\0'; }
  void expect(char c) {
    if (peek() != c) fail(fmt::format("expected '{}'", c));
    ++pos_;
  }
  void skip_ws() {
    while (pos_ < s_.size() && (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\n' || s_[pos_] == '\r'))
      ++pos_;
  }

  std::string parse_string() {
    const char q = s_[pos_++];
    std::string out;
    while (true) {
      if (pos_ >= s_.size() || s_[pos_] == '\n') fail("unterminated string");
      const char c = s_[pos_++];
      if (c == q) return out;
      if (c == '\\') {
        if (pos_ >= s_.size()) fail("unterminated string");
        out += s_[pos_++];  // enough for \' \" \\; dtype strings have no other escapes
      } else {
        out += c;
      }
    }
  }

  PyValue parse_value(int depth) {
    if (depth > kMaxNesting) fail("nesting too deep");
    skip_ws();
    PyValue v;
    const char c = peek();
    if (c == '\'' || c == '"') {
      v.kind = PyValue::Str;
      v.text = parse_string();
    } else if (c == '(' || c == '[') {
      const char close = c == '(' ? ')' : ']';
      v.kind = c == '(' ? PyValue::Tuple : PyValue::List;
      ++pos_;
      skip_ws();
      bool comma = false;  // "(2)" is the int 2 in Python, "(2,)" a tuple
      while (peek() != close) {
        v.items.push_back(parse_value(depth + 1));
        skip_ws();
        if (peek() == ',') {
          ++pos_;
          comma = true;
          skip_ws();
        } else if (peek() != close) {
          fail(fmt::format("expected ',' or '{}'", close));
        }
      }
      ++pos_;
      if (v.kind == PyValue::Tuple && v.items.size() == 1 && !comma) return std::move(v.items[0]);
    } else if (c == '{') {
      fail("nested dicts are not supported");
    } else {
      const size_t start = pos_;
      while (pos_ < s_.size() && (std::isalnum(static_cast<unsigned char>(s_[pos_])) || s_[pos_] == '_' ||
                                  s_[pos_] == '.' || s_[pos_] == '+' || s_[pos_] == '-'))
        ++pos_;
      const std::string_view tok = s_.substr(start, pos_ - start);
      if (tok.empty()) fail("expected a value");
      v.text = std::string(tok);
      if (tok == "True" || tok == "False") {
        v.kind = PyValue::Bool;
        v.b = tok == "True";
      } else if (tok == "None") {
        v.kind = PyValue::None;
      } else if (std::isdigit(static_cast<unsigned char>(tok[0])) || tok[0] == '-' || tok[0] == '+') {
        v.kind = parse_int(tok, v.i) ? PyValue::Int : PyValue::OtherNumber;
      } else {
        fail(fmt::format("unknown name '{}'", tok));
      }
    }
    return v;
  }

  // Decimal integer with optional sign and Python 2 'L' suffix (old numpy wrote "(2L, 3L)").
  // Returns false if `tok` is not an integer literal; leaves `out` empty if it overflows int64.
  static bool parse_int(std::string_view tok, std::optional<int64_t>& out) {
    bool neg = false;
    if (tok[0] == '+' || tok[0] == '-') {
      neg = tok[0] == '-';
      tok.remove_prefix(1);
    }
    if (!tok.empty() && (tok.back() == 'L' || tok.back() == 'l')) tok.remove_suffix(1);
    if (tok.empty()) return false;
    int64_t acc = 0;
    bool overflow = false;
    for (char ch : tok) {
      if (ch < '0' || ch > '9') return false;
      // Accumulate negatively: -2^63 is representable, +2^63 is not.
      overflow =
          overflow || __builtin_mul_overflow(acc, 10, &acc) || __builtin_sub_overflow(acc, ch - '0', &acc);
    }
    if (!overflow && !neg) overflow = __builtin_mul_overflow(acc, -1, &acc);
    if (!overflow) out = acc;
    return true;
  }

  std::string_view s_;
  size_t pos_ = 0;
  const std::string& ctx_;
};

struct DescrInfo {
  const char* descr;
  DType dtype;
};
constexpr DescrInfo kDescrs[] = {{"<f4", DType::F32}, {"<f8", DType::F64}, {"<i4", DType::I32},
                                 {"<i8", DType::I64}, {"|u1", DType::U8},  {"|b1", DType::Bool}};

const char* descr_of(DType dtype) {
  for (const auto& d : kDescrs)
    if (d.dtype == dtype) return d.descr;
  throw Error(fmt::format("npy: invalid dtype {}", static_cast<int>(dtype)));
}

DType parse_descr(const std::string& descr, const std::string& ctx) {
  for (const auto& d : kDescrs)
    if (descr == d.descr) return d.dtype;
  // Byte order is meaningless for one-byte types; numpy writes '|' but accepts the others.
  if (descr.size() == 3 && (descr[0] == '<' || descr[0] == '>' || descr[0] == '=' || descr[0] == '|')) {
    const std::string_view t = std::string_view(descr).substr(1);
    if (t == "u1") return DType::U8;
    if (t == "b1") return DType::Bool;
    if (descr[0] == '>' && (t == "f4" || t == "f8" || t == "i4" || t == "i8"))
      throw Error(fmt::format("{}: big-endian dtype '{}' is not supported (save with arr.astype('<{}'))", ctx,
                              descr, t));
  }
  throw Error(fmt::format("{}: unsupported dtype '{}' (supported: <f4 <f8 <i4 <i8 |u1 |b1)", ctx, descr));
}

// Where the data of a parsed .npy buffer is.
struct NpyLayout {
  DType dtype;
  Shape shape;
  const uint8_t* data;
  size_t nbytes;
};

NpyLayout parse_npy(std::span<const uint8_t> buf, const std::string& ctx) {
  M23_CHECK(buf.size() >= kMagicLen && std::memcmp(buf.data(), kMagic, kMagicLen) == 0,
            "{}: not a .npy file (it does not start with the magic \\x93NUMPY; {} bytes)", ctx, buf.size());
  M23_CHECK(buf.size() >= kMagicLen + 2, "{}: truncated .npy preamble ({} bytes)", ctx, buf.size());
  const int major = buf[6];
  const int minor = buf[7];
  M23_CHECK((major == 1 || major == 2 || major == 3) && minor == 0,
            "{}: unsupported .npy format version {}.{} (supported: 1.0, 2.0, 3.0)", ctx, major, minor);
  // 1.0: uint16 header length; 2.0 and 3.0: uint32 (3.0 only changes the header text to UTF-8).
  const size_t len_bytes = major == 1 ? 2 : 4;
  const size_t prefix = kMagicLen + 2 + len_bytes;
  M23_CHECK(buf.size() >= prefix, "{}: truncated .npy preamble ({} bytes)", ctx, buf.size());
  uint64_t hlen = 0;
  for (size_t k = 0; k < len_bytes; ++k) hlen |= static_cast<uint64_t>(buf[8 + k]) << (8 * k);
  M23_CHECK(hlen <= buf.size() - prefix,
            "{}: header length {} runs past the end of the file ({} bytes, header starts at byte {})", ctx,
            hlen, buf.size(), prefix);
  const std::string_view header(reinterpret_cast<const char*>(buf.data() + prefix), hlen);

  HeaderParser parser(header, ctx);
  const auto dict = parser.parse_dict();
  const PyValue* descr = nullptr;
  const PyValue* fortran = nullptr;
  const PyValue* shape = nullptr;
  for (const auto& [key, value] : dict) {
    if (key == "descr")
      descr = &value;
    else if (key == "fortran_order")
      fortran = &value;
    else if (key == "shape")
      shape = &value;
    else
      throw Error(fmt::format("{}: header has unexpected key '{}' in {}", ctx, key, quote(header)));
  }
  for (auto [p, name] : {std::pair{descr, "descr"}, {fortran, "fortran_order"}, {shape, "shape"}})
    M23_CHECK(p, "{}: header has no '{}' key: {}", ctx, name, quote(header));

  M23_CHECK(descr->kind != PyValue::List, "{}: structured dtypes are not supported", ctx);
  M23_CHECK(descr->kind == PyValue::Str, "{}: 'descr' must be a dtype string, got {}", ctx, quote(header));
  const DType dtype = parse_descr(descr->text, ctx);

  M23_CHECK(fortran->kind == PyValue::Bool, "{}: 'fortran_order' must be True or False, got '{}'", ctx,
            fortran->text);
  M23_CHECK(!fortran->b, "{}: fortran_order=True is not supported (save C-order arrays)", ctx);

  M23_CHECK(shape->kind == PyValue::Tuple, "{}: 'shape' must be a tuple of integers: {}", ctx, quote(header));
  M23_CHECK(shape->items.size() <= static_cast<size_t>(kMaxDims),
            "{}: array has {} dims, at most {} are supported", ctx, shape->items.size(), kMaxDims);
  Shape sh;
  for (const PyValue& e : shape->items) {
    M23_CHECK(e.kind == PyValue::Int, "{}: shape entry {} is not an integer", ctx, repr(e));
    M23_CHECK(e.i.has_value(), "{}: shape entry {} does not fit in int64", ctx, e.text);
    M23_CHECK(*e.i >= 0, "{}: shape entry {} is negative", ctx, *e.i);
    sh.push_back(*e.i);
  }

  const uint64_t need = io_detail::checked_nbytes(sh, dtype_size(dtype), ctx);
  const size_t have = buf.size() - prefix - hlen;
  M23_CHECK(have >= need,
            "{}: truncated data: shape {} of {} needs {} bytes, the file has {} after the header", ctx, sh,
            descr->text, need, have);
  M23_CHECK(have == need,
            "{}: {} trailing bytes after the data (shape {} of {} needs {} bytes, the file has {})", ctx,
            have - need, sh, descr->text, need, have);
  return {dtype, sh, buf.data() + prefix + hlen, static_cast<size_t>(need)};
}

std::string shape_repr(const Shape& shape) {
  // Python's repr of a tuple: "()", "(5,)", "(2, 3)".
  if (shape.ndim() == 1) return fmt::format("({},)", shape[0]);
  return shape.str();
}

}  // namespace

std::string npy_header(DType dtype, const Shape& shape) {
  io_detail::checked_numel(shape, "npy_header");
  // Exactly numpy's _write_array_header: sorted keys, "key: repr(value), " each, then spare
  // spaces so that axis 0 can grow in place, then padding to the alignment and '\n'.
  std::string dict = fmt::format("{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}", descr_of(dtype),
                                 shape_repr(shape));
  if (shape.ndim() > 0) {
    const size_t digits = std::to_string(shape[0]).size();
    dict.append(kGrowthDigits > digits ? kGrowthDigits - digits : 0, ' ');
  }
  const size_t hlen = dict.size() + 1;  // + '\n'
  // numpy pads a full 64 bytes when already aligned, hence no "% kAlign" around the subtraction.
  auto padding = [&](size_t prefix_len) { return kAlign - (prefix_len + hlen) % kAlign; };
  // Version 1.0 unless the length does not fit its uint16 (cannot happen with <= 6 dims).
  const int major = hlen + padding(kMagicLen + 4) <= 65535 ? 1 : 2;
  const size_t prefix = kMagicLen + 2 + (major == 1 ? 2 : 4);
  const size_t padlen = padding(prefix);
  const size_t total = hlen + padlen;

  std::string out(kMagic, kMagicLen);
  out += static_cast<char>(major);
  out += '\0';
  for (size_t k = 0; k < prefix - kMagicLen - 2; ++k) out += static_cast<char>((total >> (8 * k)) & 0xff);
  out += dict;
  out.append(padlen, ' ');
  out += '\n';
  return out;
}

HostArray decode_npy(std::span<const uint8_t> data, std::string_view source) {
  const NpyLayout l = parse_npy(data, fmt::format("decode_npy: {}", source));
  HostArray a;
  a.dtype = l.dtype;
  a.shape = l.shape;
  a.bytes.assign(l.data, l.data + l.nbytes);
  return a;
}

std::vector<uint8_t> encode_npy(const HostArray& array) {
  array.check("encode_npy");
  const std::string header = npy_header(array.dtype, array.shape);
  std::vector<uint8_t> out(header.begin(), header.end());
  out.insert(out.end(), array.bytes.begin(), array.bytes.end());
  return out;
}

HostArray read_npy(const std::filesystem::path& path) {
  const std::string ctx = fmt::format("read_npy: {}", path.string());
  const io_detail::FileBytes file(path, "read_npy");
  const NpyLayout l = parse_npy(file.bytes(), ctx);
  HostArray a;
  a.dtype = l.dtype;
  a.shape = l.shape;
  a.bytes.assign(l.data, l.data + l.nbytes);
  return a;
}

Tensor load_npy(const std::filesystem::path& path) {
  const std::string ctx = fmt::format("load_npy: {}", path.string());
  const io_detail::FileBytes file(path, "load_npy");
  const NpyLayout l = parse_npy(file.bytes(), ctx);
  // Straight from the mapped file into the tensor: one copy, no HostArray in between.
  Tensor t = Tensor::empty(l.shape);
  if (t.numel() > 0) io_detail::convert_to_f32(l.dtype, l.data, t.numel(), t.data());
  return t;
}

void write_npy(const std::filesystem::path& path, const HostArray& array) {
  array.check(fmt::format("write_npy: {}", path.string()));
  const std::string header = npy_header(array.dtype, array.shape);
  io_detail::write_file_atomic(path, "write_npy", [&](io_detail::FileSink& out) {
    out.write(header.data(), header.size());
    out.write(array.bytes.data(), array.bytes.size());
  });
}

void save_npy(const std::filesystem::path& path, const Tensor& t) {
  M23_CHECK(t.defined(), "save_npy: {}: undefined tensor", path.string());
  const Tensor c = t.detach().contiguous();
  const std::string header = npy_header(DType::F32, c.shape());
  io_detail::write_file_atomic(path, "save_npy", [&](io_detail::FileSink& out) {
    out.write(header.data(), header.size());
    if (c.numel() > 0) out.write(c.data(), static_cast<size_t>(c.numel()) * sizeof(float));
  });
}

}  // namespace m23
