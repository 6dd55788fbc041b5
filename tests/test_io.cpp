// .npy and .safetensors I/O: round trips of every dtype, byte-exact agreement with what numpy and
// the safetensors reference write, atomic writes, and one test per kind of malformed file. Every
// file is built byte by byte here, in a temporary directory, so no binary fixtures are needed.
#include <doctest/doctest.h>
#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "tensor/io_npy.h"
#include "tensor/io_safetensors.h"

namespace fs = std::filesystem;
using namespace m23;

namespace {

// A fresh directory, removed with its content at scope exit.
class TempDir {
 public:
  TempDir() {
    static std::atomic<int> n{0};
    path_ = fs::temp_directory_path() / fmt::format("m23_test_io_{}_{}", ::getpid(), n++);
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  fs::path operator/(const std::string& name) const { return path_ / name; }
  const fs::path& path() const { return path_; }
  // Names of the files in the directory (to spot leftover temporary files).
  std::vector<std::string> files() const {
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(path_)) out.push_back(e.path().filename().string());
    std::sort(out.begin(), out.end());
    return out;
  }

 private:
  fs::path path_;
};

void write_raw(const fs::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  REQUIRE(f.good());
}

std::string read_raw(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

std::string as_string(const std::vector<uint8_t>& v) { return std::string(v.begin(), v.end()); }

template <class T>
std::string le_bytes(const std::vector<T>& values) {
  std::string s(values.size() * sizeof(T), '\0');
  if (!values.empty()) std::memcpy(s.data(), values.data(), s.size());
  return s;
}

std::string u16le(uint32_t v) { return {static_cast<char>(v & 0xff), static_cast<char>((v >> 8) & 0xff)}; }
std::string u32le(uint32_t v) { return u16le(v & 0xffff) + u16le(v >> 16); }
std::string u64le(uint64_t v) { return u32le(static_cast<uint32_t>(v)) + u32le(static_cast<uint32_t>(v >> 32)); }

// A .npy file with the header text exactly as given (no padding added), for malformed headers.
std::string npy_raw(const std::string& header, const std::string& data = "", int major = 1, int minor = 0) {
  std::string s = "\x93NUMPY";
  s += static_cast<char>(major);
  s += static_cast<char>(minor);
  s += major == 1 ? u16le(static_cast<uint32_t>(header.size())) : u32le(static_cast<uint32_t>(header.size()));
  return s + header + data;
}

// A .npy file with a header dict padded the way numpy pads it (to 64 bytes, '\n' last).
std::string npy_file(const std::string& dict, const std::string& data = "", int major = 1) {
  const size_t prefix = major == 1 ? 10 : 12;
  std::string h = dict;
  h.append(64 - (prefix + h.size() + 1) % 64, ' ');
  return npy_raw(h + "\n", data, major);
}

std::string npy_dict(const std::string& descr, const std::string& shape, const std::string& fortran = "False") {
  return "{'descr': '" + descr + "', 'fortran_order': " + fortran + ", 'shape': " + shape + ", }";
}

// A .safetensors file: 8-byte length, the JSON as given, the data.
std::string st_file(const std::string& json, const std::string& data = "") { return u64le(json.size()) + json + data; }

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "<no m23::Error thrown>";
}

}  // namespace

// The message must name the file (or buffer) and the problem.
#define CHECK_ERROR(expr, where, problem)                              \
  do {                                                                 \
    const std::string msg_ = error_of([&] { (void)(expr); });          \
    INFO("error message: ", msg_);                                     \
    CHECK(msg_.find(std::string(where)) != std::string::npos);         \
    CHECK(msg_.find(std::string(problem)) != std::string::npos);       \
  } while (0)

// =============================================================================================
// HostArray

TEST_CASE("HostArray: construction, conversion and checks") {
  const HostArray i = HostArray::from_values<int64_t>({2, 2}, {1, -2, std::numeric_limits<int64_t>::max(), 4});
  CHECK(i.dtype == DType::I64);
  CHECK(i.nbytes() == 32);
  CHECK(i.to_int64() == std::vector<int64_t>{1, -2, std::numeric_limits<int64_t>::max(), 4});
  CHECK(i.to_double()[1] == -2.0);

  const HostArray b = HostArray::from_values<bool>({3}, {true, false, true});
  CHECK(b.dtype == DType::Bool);
  CHECK(b.bytes == std::vector<uint8_t>{1, 0, 1});
  CHECK(b.to_float() == std::vector<float>{1, 0, 1});

  const Tensor t = HostArray::from_values<double>({3}, {0.5, -1e300, 3}).to_tensor();
  CHECK(t.shape() == Shape{3});
  CHECK(t.to_vector()[0] == 0.5f);
  CHECK(std::isinf(t.to_vector()[1]));

  // Floats convert to int64 only when they hold whole numbers.
  CHECK(HostArray::from_values<float>({2}, {3.0f, -7.0f}).to_int64() == std::vector<int64_t>{3, -7});
  CHECK_ERROR(HostArray::from_values<float>({2}, {3.0f, 2.5f}).to_int64(), "to_int64", "not an int64 integer");
  CHECK_ERROR(HostArray::from_values<double>({1}, {1e19}).to_int64(), "to_int64", "not an int64 integer");
  CHECK_ERROR(HostArray::from_values<double>({1}, {NAN}).to_int64(), "to_int64", "not an int64 integer");

  CHECK_ERROR(HostArray::from_values<int32_t>({2, 2}, {1, 2, 3}), "from_values", "3 values for shape (2, 2)");
  CHECK_ERROR(HostArray::from_bytes(DType::F32, {2}, std::vector<uint8_t>(7)), "from_bytes", "needs 8 bytes, holds 7");
  CHECK_ERROR(HostArray::zeros(DType::F32, {-1, 2}), "zeros", "negative extent -1");
  CHECK_ERROR(HostArray::zeros(DType::F32, {int64_t{1} << 40, int64_t{1} << 40}), "zeros", "too large");
  CHECK_ERROR(HostArray::zeros(DType::F64, {int64_t{1} << 61}), "zeros", "too large");
  CHECK_ERROR(Shape({1, 1, 1, 1, 1, 1, 1}), "Shape", "at most 6");
}

TEST_CASE("HostArray::from_tensor gathers non-contiguous views") {
  const Tensor t = Tensor::from_vector({2, 3}, {0, 1, 2, 3, 4, 5}).transpose(0, 1);  // (3, 2)
  REQUIRE(!t.is_contiguous());
  const HostArray a = HostArray::from_tensor(t);
  CHECK(a.shape == Shape{3, 2});
  CHECK(a.to_float() == std::vector<float>{0, 3, 1, 4, 2, 5});
  CHECK(HostArray::from_tensor(Tensor::zeros({0, 4})).nbytes() == 0);
  CHECK_ERROR(HostArray::from_tensor(Tensor()), "from_tensor", "undefined");
}

// =============================================================================================
// .npy

TEST_CASE("npy: the f4 writer is byte-identical to numpy") {
  // numpy >= 1.23 np.save: sorted keys, then 21 - len(str(shape[0])) spare spaces, then spaces up to
  // a 64-byte multiple and '\n'. Header length 118 -> 128 bytes before the data.
  const std::string dict23 = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }";
  std::string expect = std::string("\x93NUMPY\x01\x00", 8) + u16le(118) + dict23 + std::string(20, ' ');
  expect += std::string(128 - 10 - dict23.size() - 20 - 1, ' ') + "\n";
  REQUIRE(expect.size() == 128);
  const std::vector<float> v{0, 1, 2, 3, 4, 5};
  expect += le_bytes(v);

  TempDir dir;
  save_npy(dir / "x.npy", Tensor::from_vector({2, 3}, v));
  CHECK(read_raw(dir / "x.npy") == expect);
  CHECK(as_string(encode_npy(HostArray::from_values<float>({2, 3}, v))) == expect);

  // Other ranks, as numpy writes them: "(5,)", "()", and a long axis 0 that eats the spare room.
  const auto header_of = [](const Shape& s) { return npy_header(DType::F32, s); };
  CHECK(header_of({5}).substr(10) ==
        "{'descr': '<f4', 'fortran_order': False, 'shape': (5,), }" + std::string(60, ' ') + "\n");
  CHECK(header_of({}).substr(10) == "{'descr': '<f4', 'fortran_order': False, 'shape': (), }" + std::string(62, ' ') + "\n");
  CHECK(header_of({1000000, 3}).substr(10) ==
        "{'descr': '<f4', 'fortran_order': False, 'shape': (1000000, 3), }" + std::string(52, ' ') + "\n");
  CHECK(header_of({2, 3, 4, 5, 6, 7}).size() == 128);
  CHECK(npy_header(DType::U8, {4}).find("'descr': '|u1'") != std::string::npos);
  CHECK(npy_header(DType::Bool, {4}).find("'descr': '|b1'") != std::string::npos);
}

TEST_CASE("npy: every dtype round-trips through files and buffers") {
  TempDir dir;
  const std::vector<HostArray> arrays = {
      HostArray::from_values<float>({2, 3}, {0.f, -1.5f, 3.25f, 1e-30f, -0.f, std::numeric_limits<float>::max()}),
      HostArray::from_values<double>({3}, {1.0 / 3, -1e300, std::numeric_limits<double>::denorm_min()}),
      HostArray::from_values<int32_t>({2, 1, 2}, {std::numeric_limits<int32_t>::min(), -1, 0, 7}),
      HostArray::from_values<int64_t>({4}, {std::numeric_limits<int64_t>::min(), -1, 0, int64_t{1} << 62}),
      HostArray::from_values<uint8_t>({2, 2}, {0, 1, 128, 255}),
      HostArray::from_values<bool>({5}, {true, false, false, true, true}),
      HostArray::from_values<int64_t>({}, {42}),        // 0-d
      HostArray::from_values<float>({0, 3}, {}),        // zero-size
      HostArray::from_values<uint8_t>({3, 0, 2}, {}),  // zero-size in the middle
  };
  for (size_t k = 0; k < arrays.size(); ++k) {
    const HostArray& a = arrays[k];
    CAPTURE(k);
    const fs::path p = dir / fmt::format("a{}.npy", k);
    write_npy(p, a);
    const HostArray b = read_npy(p);
    CHECK(b.dtype == a.dtype);
    CHECK(b.shape == a.shape);
    CHECK(b.bytes == a.bytes);
    CHECK(as_string(encode_npy(a)) == read_raw(p));
    const HostArray c = decode_npy(encode_npy(a));
    CHECK(c.bytes == a.bytes);
    CHECK(load_npy(p).to_vector() == a.to_float());
  }
  CHECK(read_npy(dir / "a6.npy").to_int64() == std::vector<int64_t>{42});
  CHECK(dir.files().size() == arrays.size());  // no temporary files left behind
}

TEST_CASE("npy: save_npy/load_npy of tensors: views, 0-d, zero-size") {
  TempDir dir;
  const Tensor base = Tensor::from_vector({2, 3}, {0, 1, 2, 3, 4, 5});
  save_npy(dir / "t.npy", base.transpose(0, 1));
  const Tensor t = load_npy(dir / "t.npy");
  CHECK(t.shape() == Shape{3, 2});
  CHECK(t.to_vector() == std::vector<float>{0, 3, 1, 4, 2, 5});

  save_npy(dir / "s.npy", base.slice(1, 0, 3, 2));  // strided columns 0 and 2
  CHECK(load_npy(dir / "s.npy").to_vector() == std::vector<float>{0, 2, 3, 5});

  save_npy(dir / "scalar.npy", Tensor::scalar(3.5f));
  const Tensor s = load_npy(dir / "scalar.npy");
  CHECK(s.ndim() == 0);
  CHECK(s.item() == 3.5f);

  save_npy(dir / "empty.npy", Tensor::zeros({4, 0}));
  const Tensor e = load_npy(dir / "empty.npy");
  CHECK(e.shape() == Shape{4, 0});
  CHECK(read_raw(dir / "empty.npy").size() == 128);

  // Other dtypes load as float32.
  write_raw(dir / "i8.npy", npy_file(npy_dict("<i8", "(3,)"), le_bytes<int64_t>({1, -2, 300})));
  CHECK(load_npy(dir / "i8.npy").to_vector() == std::vector<float>{1, -2, 300});
  write_raw(dir / "b1.npy", npy_file(npy_dict("|b1", "(3,)"), std::string("\x01\x00\x01", 3)));
  CHECK(load_npy(dir / "b1.npy").to_vector() == std::vector<float>{1, 0, 1});
  CHECK_ERROR(save_npy(dir / "u.npy", Tensor()), "u.npy", "undefined tensor");
}

TEST_CASE("npy: readers accept every header variant numpy (old and new) produces") {
  TempDir dir;
  const std::string data = le_bytes<float>({1, 2, 3, 4, 5, 6});
  const auto check_reads = [&](const std::string& file, const char* name) {
    CAPTURE(name);
    const HostArray a = decode_npy({reinterpret_cast<const uint8_t*>(file.data()), file.size()});
    CHECK(a.dtype == DType::F32);
    CHECK(a.shape == Shape{2, 3});
    CHECK(a.to_float() == std::vector<float>{1, 2, 3, 4, 5, 6});
  };
  check_reads(npy_file(npy_dict("<f4", "(2, 3)"), data, 1), "version 1.0");
  check_reads(npy_file(npy_dict("<f4", "(2, 3)"), data, 2), "version 2.0");
  check_reads(npy_file(npy_dict("<f4", "(2, 3)"), data, 3), "version 3.0 (utf8 header)");
  check_reads(npy_file(npy_dict("<f4", "(2L, 3L)"), data), "Python 2 long literals");
  // numpy < 1.23: no spare room, 16-byte alignment.
  check_reads(npy_raw("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }     \n", data), "16-aligned");
  check_reads(npy_raw("{\"shape\":(2,3),\"fortran_order\":False,\"descr\":\"<f4\"}", data), "other spelling");
  const HostArray u = decode_npy(encode_npy(HostArray::from_values<uint8_t>({2}, {7, 9})));
  CHECK(u.dtype == DType::U8);
  const std::string u1 = npy_file(npy_dict("<u1", "(2,)"), "\x07\x09");
  CHECK(decode_npy({reinterpret_cast<const uint8_t*>(u1.data()), u1.size()}).bytes == u.bytes);
}

TEST_CASE("npy: malformed files are clear errors naming the file") {
  TempDir dir;
  const std::string f4x6 = le_bytes<float>({1, 2, 3, 4, 5, 6});
  // Writes `bytes` to a file and returns the read_npy error message check inputs.
  int n = 0;
  const auto bad = [&](const std::string& bytes) {
    const fs::path p = dir / fmt::format("bad{}.npy", n++);
    write_raw(p, bytes);
    return p;
  };
  const auto expect_error = [&](const std::string& bytes, const std::string& problem) {
    const fs::path p = bad(bytes);
    CHECK_ERROR(read_npy(p), "read_npy: " + p.string() + ": ", problem);
    CHECK_ERROR(load_npy(p), p.string(), problem);
  };

  SUBCASE("missing file / directory") {
    CHECK_ERROR(read_npy(dir / "nope.npy"), (dir / "nope.npy").string(), "cannot open: No such file");
    CHECK_ERROR(read_npy(dir.path()), dir.path().string(), "not a regular file");
  }
  SUBCASE("preamble") {
    expect_error("", "not a .npy file");
    expect_error("\x93NUMP", "not a .npy file");
    expect_error("PK\x03\x04 this is a zip", "not a .npy file");
    expect_error(std::string("\x93NUMPY\x01", 7), "truncated .npy preamble");
    expect_error(std::string("\x93NUMPY\x02\x00\x10\x00", 10), "truncated .npy preamble");
    expect_error(npy_file(npy_dict("<f4", "(2, 3)"), f4x6, 4), "unsupported .npy format version 4.0");
    expect_error(npy_raw(npy_dict("<f4", "(2, 3)"), f4x6, 1, 1), "unsupported .npy format version 1.1");
    expect_error(std::string("\x93NUMPY\x01\x00", 8) + u16le(1000) + "{'descr'", "header length 1000 runs past the end");
    expect_error(std::string("\x93NUMPY\x02\x00", 8) + u32le(0xffffffffu) + "{}", "runs past the end");
  }
  SUBCASE("header is not a valid dict") {
    expect_error(npy_file("[1, 2]", f4x6), "header is not a valid numpy header dict");
    expect_error(npy_file("", f4x6), "header is not a valid numpy header dict");
    expect_error(npy_raw("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3)", f4x6), "expected ',' or '}'");
    expect_error(npy_file(npy_dict("<f4", "(2, 3)") + " junk", f4x6), "unexpected text after the closing '}'");
    expect_error(npy_file("{'descr': '<f4, 'fortran_order': False, 'shape': (2, 3), }", f4x6), "header is not a valid");
    expect_error(npy_file("{'descr': '<f4', 'fortran_order': Flase, 'shape': (2, 3), }", f4x6), "unknown name 'Flase'");
    expect_error(npy_file("{descr: '<f4'}", f4x6), "expected a quoted key");
    expect_error(npy_file("{'descr': {'a': 1}}", f4x6), "nested dicts are not supported");
    expect_error(npy_file("{'shape': " + std::string(100, '(') + std::string(100, ')') + "}", f4x6), "nesting too deep");
  }
  SUBCASE("missing, extra and duplicate keys") {
    expect_error(npy_file("{'descr': '<f4', 'fortran_order': False, }", f4x6), "header has no 'shape' key");
    expect_error(npy_file("{'shape': (2, 3), 'fortran_order': False}", f4x6), "header has no 'descr' key");
    expect_error(npy_file("{'descr': '<f4', 'shape': (2, 3)}", f4x6), "header has no 'fortran_order' key");
    expect_error(npy_file("{}", f4x6), "has no 'descr' key");
    expect_error(npy_file("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), 'x': 1}", f4x6),
                 "unexpected key 'x'");
    expect_error(npy_file("{'descr': '<f4', 'descr': '<f8', 'fortran_order': False, 'shape': (2, 3)}", f4x6),
                 "duplicate key 'descr'");
  }
  SUBCASE("fortran order") {
    expect_error(npy_file(npy_dict("<f4", "(2, 3)", "True"), f4x6),
                 "fortran_order=True is not supported (save C-order arrays)");
    expect_error(npy_file(npy_dict("<f4", "(2, 3)", "1"), f4x6), "'fortran_order' must be True or False");
  }
  SUBCASE("unsupported dtypes") {
    expect_error(npy_file(npy_dict("<c8", "(3,)"), std::string(24, '\0')), "unsupported dtype '<c8'");
    expect_error(npy_file(npy_dict(">f4", "(2, 3)"), f4x6), "big-endian dtype '>f4' is not supported");
    expect_error(npy_file(npy_dict(">i8", "(3,)"), std::string(24, '\0')), "big-endian dtype '>i8'");
    expect_error(npy_file(npy_dict("<U10", "(1,)"), std::string(40, '\0')), "unsupported dtype '<U10'");
    expect_error(npy_file(npy_dict("<f2", "(2,)"), std::string(4, '\0')), "unsupported dtype '<f2'");
    expect_error(npy_file(npy_dict("|O", "(1,)"), std::string(8, '\0')), "unsupported dtype '|O'");
    expect_error(npy_file("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (1,), }", std::string(4, '\0')),
                 "structured dtypes are not supported");
    expect_error(npy_file("{'descr': 4, 'fortran_order': False, 'shape': (1,), }", std::string(4, '\0')),
                 "'descr' must be a dtype string");
  }
  SUBCASE("bad shapes") {
    expect_error(npy_file(npy_dict("<f4", "(-1, 3)"), f4x6), "shape entry -1 is negative");
    expect_error(npy_file(npy_dict("<f4", "(2.5,)"), f4x6), "shape entry 2.5 is not an integer");
    expect_error(npy_file(npy_dict("<f4", "('a',)"), f4x6), "is not an integer");
    expect_error(npy_file(npy_dict("<f4", "(None,)"), f4x6), "shape entry None is not an integer");
    expect_error(npy_file(npy_dict("<f4", "((2, 3),)"), f4x6), "is not an integer");
    expect_error(npy_file(npy_dict("<f4", "[2, 3]"), f4x6), "'shape' must be a tuple");
    expect_error(npy_file(npy_dict("<f4", "6"), f4x6), "'shape' must be a tuple");
    expect_error(npy_file(npy_dict("<f4", "(1, 1, 1, 1, 1, 1, 6)"), f4x6), "7 dims, at most 6 are supported");
    expect_error(npy_file(npy_dict("<f4", "(99999999999999999999,)"), f4x6), "does not fit in int64");
    expect_error(npy_file(npy_dict("<f4", "(1099511627776, 1099511627776)"), f4x6), "too large");
    expect_error(npy_file(npy_dict("<f8", "(2305843009213693952,)"), f4x6), "too large");  // 2^61 * 8 bytes
  }
  SUBCASE("data size disagrees with the shape") {
    expect_error(npy_file(npy_dict("<f4", "(2, 3)"), f4x6.substr(0, 20)),
                 "truncated data: shape (2, 3) of <f4 needs 24 bytes, the file has 20");
    expect_error(npy_file(npy_dict("<f4", "(2, 3)")), "truncated data");
    expect_error(npy_file(npy_dict("<f4", "(2, 3)"), f4x6 + "junk"), "4 trailing bytes after the data");
    expect_error(npy_file(npy_dict("<f4", "()"), f4x6), "20 trailing bytes");
    expect_error(npy_file(npy_dict("<f4", "(0,)"), "x"), "1 trailing bytes");
  }
  SUBCASE("memory buffers name the source") {
    const std::string f = npy_file(npy_dict("<f4", "(2, 3)", "True"), f4x6);
    CHECK_ERROR(decode_npy({reinterpret_cast<const uint8_t*>(f.data()), f.size()}, "blob"), "decode_npy: blob:",
                "fortran_order=True");
  }
}

// =============================================================================================
// Atomic writes

TEST_CASE("writes are atomic: a failed write replaces nothing and leaves no temporary file") {
  TempDir dir;
  const fs::path p = dir / "x.npy";
  save_npy(p, Tensor::from_vector({2}, {1, 2}));
  const std::string before = read_raw(p);

  SUBCASE("target directory does not exist") {
    CHECK_ERROR(save_npy(dir / "no/such/dir/y.npy", Tensor::zeros({2})), "y.npy", "cannot create temporary file");
    CHECK_ERROR(write_safetensors(dir / "no/dir/y.safetensors", SafeTensorsFile{}), "y.safetensors",
                "cannot create temporary file");
  }
  SUBCASE("the disk fills up mid-write") {
    // RLIMIT_FSIZE makes write() fail with EFBIG past the limit, as a full disk fails with ENOSPC.
    struct rlimit old {};
    REQUIRE(getrlimit(RLIMIT_FSIZE, &old) == 0);
    struct rlimit lim = old;
    lim.rlim_cur = 4096;
    auto* old_handler = signal(SIGXFSZ, SIG_IGN);  // else the signal kills the process
    REQUIRE(setrlimit(RLIMIT_FSIZE, &lim) == 0);
    const std::string npy_msg = error_of([&] { save_npy(p, Tensor::zeros({10000})); });
    SafeTensorsFile big;
    big.add("w", HostArray::zeros(DType::F64, {1000}));
    const std::string st_msg = error_of([&] { write_safetensors(dir / "x.npy", big); });
    setrlimit(RLIMIT_FSIZE, &old);
    signal(SIGXFSZ, old_handler);
    INFO(npy_msg, " / ", st_msg);
    CHECK(npy_msg.find("save_npy: " + p.string() + ": write failed after 4096 bytes: File too large") !=
          std::string::npos);
    CHECK(st_msg.find("write_safetensors: " + p.string() + ": write failed") != std::string::npos);
  }
  SUBCASE("the target is a directory") {
    fs::create_directory(dir / "d.npy");
    CHECK_ERROR(save_npy(dir / "d.npy", Tensor::zeros({2})), "d.npy", "cannot rename");
    CHECK(fs::is_directory(dir / "d.npy"));
    fs::remove(dir / "d.npy");
  }
  CHECK(read_raw(p) == before);
  CHECK(dir.files() == std::vector<std::string>{"x.npy"});
}

// =============================================================================================
// .safetensors

TEST_CASE("safetensors: writer output matches the reference layout byte for byte") {
  // {"a": F32 [2]} as safetensors.torch.save_file writes it: compact JSON, entry keys dtype, shape,
  // data_offsets; padded with spaces to a multiple of 8; metadata first.
  const std::string json = R"({"__metadata__":{"format":"pt"},"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})";
  REQUIRE(json.size() == 85);
  const std::string expect = u64le(88) + json + "   " + le_bytes<float>({1.5f, -2.f});

  SafeTensorsFile f;
  f.metadata["format"] = "pt";
  f.add("a", HostArray::from_values<float>({2}, {1.5f, -2.f}));
  CHECK(as_string(encode_safetensors(f)) == expect);
  TempDir dir;
  write_safetensors(dir / "a.safetensors", f);
  CHECK(read_raw(dir / "a.safetensors") == expect);
  save_safetensors(dir / "b.safetensors", {{"a", Tensor::from_vector({2}, {1.5f, -2.f})}}, {{"format", "pt"}});
  CHECK(read_raw(dir / "b.safetensors") == expect);

  // No tensors, no metadata: "{}" and six spaces.
  CHECK(as_string(encode_safetensors(SafeTensorsFile{})) == u64le(8) + "{}      ");
}

TEST_CASE("safetensors: every dtype, order, metadata, 0-d and zero-size round-trip") {
  TempDir dir;
  SafeTensorsFile f;
  f.metadata = {{"format", "pt"}, {"note", "ünïcödé \"quoted\"\n"}, {"empty", ""}};
  // Deliberately not in name order, and with odd byte sizes so later tensors are unaligned.
  f.add("z.u8", HostArray::from_values<uint8_t>({3}, {1, 2, 255}));
  f.add("a.f32", HostArray::from_values<float>({2, 2}, {1, -2, 3.5f, NAN}));
  f.add("m.bool", HostArray::from_values<bool>({1, 3}, {false, true, true}));
  f.add("f64", HostArray::from_values<double>({2}, {1e-300, -1.0 / 7}));
  f.add("i32", HostArray::from_values<int32_t>({1}, {-123456}));
  f.add("i64", HostArray::from_values<int64_t>({2}, {std::numeric_limits<int64_t>::min(), 5}));
  f.add("scalar", HostArray::from_values<float>({}, {9.f}));
  f.add("empty", HostArray::from_values<int64_t>({0, 5}, {}));
  f.add("", HostArray::from_values<float>({1}, {0.f}));  // the empty name is legal
  write_safetensors(dir / "f.safetensors", f);

  const SafeTensorsFile g = read_safetensors(dir / "f.safetensors");
  CHECK(g.metadata == f.metadata);
  REQUIRE(g.tensors.size() == f.tensors.size());
  for (size_t k = 0; k < f.tensors.size(); ++k) {
    CAPTURE(f.tensors[k].first);
    CHECK(g.tensors[k].first == f.tensors[k].first);
    CHECK(g.tensors[k].second.dtype == f.tensors[k].second.dtype);
    CHECK(g.tensors[k].second.shape == f.tensors[k].second.shape);
    CHECK(g.tensors[k].second.bytes == f.tensors[k].second.bytes);
  }
  CHECK(g.at("i64").to_int64()[0] == std::numeric_limits<int64_t>::min());
  CHECK(g.find("nope") == nullptr);
  CHECK_ERROR(g.at("nope"), "SafeTensorsFile", "no tensor named 'nope'");
  const auto bytes = encode_safetensors(f);
  CHECK(as_string(bytes) == read_raw(dir / "f.safetensors"));
  CHECK(decode_safetensors(bytes).tensors.size() == f.tensors.size());
  uint64_t n = 0;
  std::memcpy(&n, bytes.data(), 8);
  CHECK((8 + n) % 8 == 0);  // data section 8-byte aligned

  // Tensor level: everything as float32.
  std::map<std::string, std::string> meta;
  const auto ts = load_safetensors(dir / "f.safetensors", &meta);
  CHECK(meta == f.metadata);
  CHECK(ts.at("z.u8").to_vector() == std::vector<float>{1, 2, 255});
  CHECK(ts.at("m.bool").shape() == Shape{1, 3});
  CHECK(ts.at("i32").to_vector() == std::vector<float>{-123456});
  CHECK(ts.at("scalar").ndim() == 0);
  CHECK(ts.at("empty").shape() == Shape{0, 5});
  CHECK(dir.files() == std::vector<std::string>{"f.safetensors"});
}

TEST_CASE("safetensors: save/load of tensors, including views") {
  TempDir dir;
  const Tensor base = Tensor::from_vector({2, 3}, {0, 1, 2, 3, 4, 5});
  save_safetensors(dir / "t.safetensors",
                   {{"w", base.transpose(0, 1)}, {"b", Tensor::scalar(2.f)}, {"e", Tensor::zeros({0})}},
                   {{"step", "10"}});
  std::map<std::string, std::string> meta;
  const auto ts = load_safetensors(dir / "t.safetensors", &meta);
  CHECK(meta.at("step") == "10");
  CHECK(ts.at("w").shape() == Shape{3, 2});
  CHECK(ts.at("w").to_vector() == std::vector<float>{0, 3, 1, 4, 2, 5});
  CHECK(ts.at("b").item() == 2.f);
  CHECK(ts.at("e").numel() == 0);
  CHECK_ERROR(save_safetensors(dir / "u.safetensors", {{"x", Tensor()}}), "u.safetensors", "tensor 'x' is undefined");
}

TEST_CASE("safetensors: hand-written files (as PyTorch writes them), F16 and BF16") {
  // Key order and spacing differ from ours; F16 and BF16 become F32.
  const std::string f16 = le_bytes<uint16_t>({0x3C00, 0xC000, 0x7BFF, 0x0001, 0x7C00, 0xFC00, 0x7E00, 0x8000});
  const std::string bf16 = le_bytes<uint16_t>({0x3F80, 0xBF00, 0x4049});
  const std::string i64 = le_bytes<int64_t>({-5});
  const std::string json =
      R"({"h": {"data_offsets": [0, 16], "shape": [2, 4], "dtype": "F16"},)"
      R"( "__metadata__": {"format": "pt"}, "g": {"dtype": "BF16", "shape": [3], "data_offsets": [16, 22]},)"
      R"( "n": {"dtype": "I64", "shape": [], "data_offsets": [22, 30]}}   )";
  TempDir dir;
  write_raw(dir / "h.safetensors", st_file(json, f16 + bf16 + i64));
  const SafeTensorsFile f = read_safetensors(dir / "h.safetensors");
  REQUIRE(f.tensors.size() == 3);
  CHECK(f.tensors[0].first == "h");
  CHECK(f.tensors[1].first == "g");
  CHECK(f.metadata.at("format") == "pt");
  const HostArray& h = f.at("h");
  CHECK(h.dtype == DType::F32);
  CHECK(h.shape == Shape{2, 4});
  const std::vector<float> hv = h.to_float();
  CHECK(hv[0] == 1.f);
  CHECK(hv[1] == -2.f);
  CHECK(hv[2] == 65504.f);
  CHECK(hv[3] == std::ldexp(1.f, -24));
  CHECK(hv[4] == std::numeric_limits<float>::infinity());
  CHECK(hv[5] == -std::numeric_limits<float>::infinity());
  CHECK(std::isnan(hv[6]));
  CHECK((hv[7] == 0.f && std::signbit(hv[7])));
  CHECK(f.at("g").to_float() == std::vector<float>{1.f, -0.5f, 3.140625f});
  CHECK(f.at("n").to_int64() == std::vector<int64_t>{-5});
  const auto ts = load_safetensors(dir / "h.safetensors");
  CHECK(ts.at("g").to_vector() == std::vector<float>{1.f, -0.5f, 3.140625f});
  CHECK(ts.at("h").to_vector()[2] == 65504.f);
}

TEST_CASE("safetensors: malformed files are clear errors naming the file") {
  TempDir dir;
  int n = 0;
  const auto expect_error = [&](const std::string& bytes, const std::string& problem) {
    const fs::path p = dir / fmt::format("bad{}.safetensors", n++);
    write_raw(p, bytes);
    CHECK_ERROR(read_safetensors(p), "read_safetensors: " + p.string() + ": ", problem);
    CHECK_ERROR(load_safetensors(p), p.string(), problem);
  };
  const auto entry = [](const std::string& name, const std::string& dtype, const std::string& shape,
                        const std::string& offsets) {
    return "\"" + name + "\":{\"dtype\":\"" + dtype + "\",\"shape\":" + shape + ",\"data_offsets\":" + offsets + "}";
  };
  const std::string d24(24, '\0');

  SUBCASE("file and header length") {
    CHECK_ERROR(read_safetensors(dir / "nope.safetensors"), "nope.safetensors", "cannot open");
    expect_error("", "file is 0 bytes, too short");
    expect_error(std::string("\x10\x00\x00", 3), "file is 3 bytes, too short");
    expect_error(u64le(100) + "{}", "header length 100 runs past the end of the file (10 bytes)");
    expect_error(u64le(~uint64_t{0}) + "{}", "implausibly large");
    expect_error(u64le(uint64_t{1} << 40) + "{}", "implausibly large");
  }
  SUBCASE("header is not a JSON object") {
    expect_error(u64le(0), "header is not valid JSON");
    expect_error(st_file("{\"a\":"), "header is not valid JSON");
    expect_error(st_file("{abc}"), "header is not valid JSON");
    expect_error(st_file("\xff\xfe{}"), "header is not valid JSON");
    expect_error(st_file("{\"\xff\":1}"), "header is not valid JSON");  // invalid UTF-8
    expect_error(st_file("[1, 2]"), "header must be a JSON object, got array");
    expect_error(st_file("42"), "header must be a JSON object");
    expect_error(st_file("{} {}"), "header is not valid JSON");
  }
  SUBCASE("bad entries") {
    expect_error(st_file("{\"a\":[1]}"), "tensor 'a': entry must be an object");
    expect_error(st_file(R"({"a":{"shape":[2],"data_offsets":[0,8]}})", std::string(8, '\0')), "entry has no \"dtype\"");
    expect_error(st_file(R"({"a":{"dtype":"F32","data_offsets":[0,8]}})", std::string(8, '\0')), "entry has no \"shape\"");
    expect_error(st_file(R"({"a":{"dtype":"F32","shape":[2]}})", std::string(8, '\0')), "entry has no \"data_offsets\"");
    expect_error(st_file("{" + entry("a", "Q7", "[2]", "[0,8]") + "}", std::string(8, '\0')), "unsupported dtype \"Q7\"");
    expect_error(st_file("{" + entry("a", "I16", "[4]", "[0,8]") + "}", std::string(8, '\0')), "unsupported dtype \"I16\"");
    expect_error(st_file(R"({"a":{"dtype":4,"shape":[2],"data_offsets":[0,8]}})", std::string(8, '\0')),
                 "dtype must be a string");
    expect_error(st_file("{" + entry("a", "F32", "[-2]", "[0,8]") + "}", std::string(8, '\0')),
                 "shape entry must be a non-negative integer, got -2");
    expect_error(st_file("{" + entry("a", "F32", "[2.0]", "[0,8]") + "}", std::string(8, '\0')),
                 "must be a non-negative integer");
    expect_error(st_file("{" + entry("a", "F32", "2", "[0,8]") + "}", std::string(8, '\0')), "shape must be an array");
    expect_error(st_file("{" + entry("a", "F32", "[1,1,1,1,1,1,2]", "[0,8]") + "}", std::string(8, '\0')),
                 "7 dims, at most 6");
    expect_error(st_file("{" + entry("a", "F32", "[1099511627776,1099511627776]", "[0,8]") + "}", std::string(8, '\0')),
                 "too large");
    expect_error(st_file("{" + entry("a", "F32", "[18446744073709551615]", "[0,8]") + "}", std::string(8, '\0')),
                 "too large");
    expect_error(st_file("{" + entry("a", "F32", "[2]", "[0]") + "}", std::string(8, '\0')),
                 "data_offsets must be [begin, end]");
    expect_error(st_file("{" + entry("a", "F32", "[2]", "[0,-8]") + "}", std::string(8, '\0')),
                 "data_offsets end must be a non-negative integer");
  }
  SUBCASE("offsets and coverage of the data section") {
    expect_error(st_file("{" + entry("a", "F32", "[6]", "[0,32]") + "}", d24),
                 "data_offsets [0, 32] lie outside the data section (24 bytes)");
    expect_error(st_file("{" + entry("a", "F32", "[0]", "[20,16]") + "}", d24), "data_offsets [20, 16] have begin > end");
    expect_error(st_file("{" + entry("a", "F32", "[2, 3]", "[0,20]") + "}", d24),
                 "dtype F32 and shape (2, 3) need 24 bytes, but data_offsets [0, 20] span 20");
    expect_error(st_file("{" + entry("a", "F32", "[4]", "[0,16]") + "," + entry("b", "F32", "[2]", "[12,20]") + "," +
                         entry("c", "F32", "[1]", "[20,24]") + "}", d24),
                 "tensors 'a' [0, 16) and 'b' [12, 20) overlap");
    expect_error(st_file("{" + entry("a", "F32", "[2]", "[0,8]") + "," + entry("b", "F32", "[2]", "[0,8]") + "}",
                         std::string(8, '\0')),
                 "overlap");
    expect_error(st_file("{" + entry("a", "F32", "[2]", "[0,8]") + "," + entry("b", "F32", "[3]", "[12,24]") + "}", d24),
                 "bytes [8, 12) of the data section belong to no tensor (hole before 'b')");
    expect_error(st_file("{" + entry("a", "F32", "[4]", "[0,16]") + "}", d24),
                 "bytes [16, 24) at the end of the data section belong to no tensor");
    expect_error(st_file("{}", "x"), "bytes [0, 1) at the end");
  }
  SUBCASE("duplicates and metadata") {
    expect_error(st_file("{" + entry("a", "F32", "[2]", "[0,8]") + "," + entry("a", "F32", "[4]", "[8,24]") + "}", d24),
                 "duplicate key \"a\" in the header");
    expect_error(st_file(R"({"a":{"dtype":"F32","dtype":"F64","shape":[2],"data_offsets":[0,8]}})", std::string(8, '\0')),
                 "duplicate key \"dtype\"");
    expect_error(st_file(R"({"__metadata__":{"a":1}})"), "__metadata__ value of \"a\" must be a string, got 1");
    expect_error(st_file(R"({"__metadata__":{"a":null}})"), "must be a string");
    expect_error(st_file(R"({"__metadata__":["a"]})"), "__metadata__ must be an object of strings");
  }
  SUBCASE("memory buffers name the source") {
    const std::vector<uint8_t> b{1, 2, 3};
    CHECK_ERROR(decode_safetensors(b, "ckpt"), "decode_safetensors: ckpt:", "too short");
  }
}

TEST_CASE("safetensors: writers refuse inconsistent input") {
  TempDir dir;
  SafeTensorsFile f;
  f.add("a", HostArray::zeros(DType::F32, {2}));
  CHECK_ERROR(f.add("a", HostArray::zeros(DType::F32, {2})), "SafeTensorsFile::add", "duplicate tensor name 'a'");
  CHECK_ERROR(f.add("__metadata__", HostArray::zeros(DType::F32, {2})), "SafeTensorsFile::add", "__metadata__");

  SafeTensorsFile dup = f;  // bypassing add()
  dup.tensors.emplace_back("a", HostArray::zeros(DType::U8, {1}));
  CHECK_ERROR(write_safetensors(dir / "d.safetensors", dup), "d.safetensors", "duplicate tensor name \"a\"");
  SafeTensorsFile meta = f;
  meta.tensors.emplace_back("__metadata__", HostArray::zeros(DType::U8, {1}));
  CHECK_ERROR(encode_safetensors(meta), "encode_safetensors", "cannot be named \"__metadata__\"");
  SafeTensorsFile bad = f;
  bad.tensors[0].second.bytes.pop_back();
  CHECK_ERROR(write_safetensors(dir / "b.safetensors", bad), "tensor 'a'", "needs 8 bytes, holds 7");
  SafeTensorsFile utf = f;
  utf.metadata["k"] = "\xff";
  CHECK_ERROR(write_safetensors(dir / "u.safetensors", utf), "u.safetensors", "must be valid UTF-8");
  CHECK(dir.files().empty());
}
