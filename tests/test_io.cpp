// HostArray and .npy I/O: round trips of every dtype, byte-exact agreement with what numpy writes,
// atomic writes (shared with .safetensors), and one test per kind of malformed file. Every file is
// built byte by byte here, in a temporary directory, so no binary fixtures are needed. The
// .safetensors tests are in test_io_safetensors.cpp (same executable).
#include <doctest/doctest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>

#include "tests/test_io_util.h"

// =============================================================================================
// HostArray

TEST_CASE("HostArray: construction, conversion and checks") {
  const HostArray i =
      HostArray::from_values<int64_t>({2, 2}, {1, -2, std::numeric_limits<int64_t>::max(), 4});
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
  CHECK_ERROR(HostArray::from_values<float>({2}, {3.0f, 2.5f}).to_int64(), "to_int64",
              "not an int64 integer");
  CHECK_ERROR(HostArray::from_values<double>({1}, {1e19}).to_int64(), "to_int64", "not an int64 integer");
  CHECK_ERROR(HostArray::from_values<double>({1}, {NAN}).to_int64(), "to_int64", "not an int64 integer");

  CHECK_ERROR(HostArray::from_values<int32_t>({2, 2}, {1, 2, 3}), "from_values", "3 values for shape (2, 2)");
  CHECK_ERROR(HostArray::from_bytes(DType::F32, {2}, std::vector<uint8_t>(7)), "from_bytes",
              "needs 8 bytes, holds 7");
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
  CHECK(slurp(dir / "x.npy") == expect);
  CHECK(as_string(encode_npy(HostArray::from_values<float>({2, 3}, v))) == expect);

  // Other ranks, as numpy writes them: "(5,)", "()", and a long axis 0 that eats the spare room.
  const auto header_of = [](const Shape& s) { return npy_header(DType::F32, s); };
  CHECK(header_of({5}).substr(10) ==
        "{'descr': '<f4', 'fortran_order': False, 'shape': (5,), }" + std::string(60, ' ') + "\n");
  CHECK(header_of({}).substr(10) ==
        "{'descr': '<f4', 'fortran_order': False, 'shape': (), }" + std::string(62, ' ') + "\n");
  CHECK(header_of({1000000, 3}).substr(10) ==
        "{'descr': '<f4', 'fortran_order': False, 'shape': (1000000, 3), }" + std::string(52, ' ') + "\n");
  CHECK(header_of({2, 3, 4, 5, 6, 7}).size() == 128);
  CHECK(npy_header(DType::U8, {4}).find("'descr': '|u1'") != std::string::npos);
  CHECK(npy_header(DType::Bool, {4}).find("'descr': '|b1'") != std::string::npos);
}

TEST_CASE("npy: every dtype round-trips through files and buffers") {
  TempDir dir;
  const std::vector<HostArray> arrays = {
      HostArray::from_values<float>({2, 3},
                                    {0.f, -1.5f, 3.25f, 1e-30f, -0.f, std::numeric_limits<float>::max()}),
      HostArray::from_values<double>({3}, {1.0 / 3, -1e300, std::numeric_limits<double>::denorm_min()}),
      HostArray::from_values<int32_t>({2, 1, 2}, {std::numeric_limits<int32_t>::min(), -1, 0, 7}),
      HostArray::from_values<int64_t>({4}, {std::numeric_limits<int64_t>::min(), -1, 0, int64_t{1} << 62}),
      HostArray::from_values<uint8_t>({2, 2}, {0, 1, 128, 255}),
      HostArray::from_values<bool>({5}, {true, false, false, true, true}),
      HostArray::from_values<int64_t>({}, {42}),       // 0-d
      HostArray::from_values<float>({0, 3}, {}),       // zero-size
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
    CHECK(as_string(encode_npy(a)) == slurp(p));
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
  CHECK(slurp(dir / "empty.npy").size() == 128);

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
  check_reads(npy_raw("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }     \n", data),
              "16-aligned");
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
    expect_error(std::string("\x93NUMPY\x01\x00", 8) + u16le(1000) + "{'descr'",
                 "header length 1000 runs past the end");
    expect_error(std::string("\x93NUMPY\x02\x00", 8) + u32le(0xffffffffu) + "{}", "runs past the end");
  }
  SUBCASE("header is not a valid dict") {
    expect_error(npy_file("[1, 2]", f4x6), "header is not a valid numpy header dict");
    expect_error(npy_file("", f4x6), "header is not a valid numpy header dict");
    expect_error(npy_raw("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3)", f4x6),
                 "expected ',' or '}'");
    expect_error(npy_file(npy_dict("<f4", "(2, 3)") + " junk", f4x6),
                 "unexpected text after the closing '}'");
    expect_error(npy_file("{'descr': '<f4, 'fortran_order': False, 'shape': (2, 3), }", f4x6),
                 "header is not a valid");
    expect_error(npy_file("{'descr': '<f4', 'fortran_order': Flase, 'shape': (2, 3), }", f4x6),
                 "unknown name 'Flase'");
    expect_error(npy_file("{descr: '<f4'}", f4x6), "expected a quoted key");
    expect_error(npy_file("{'descr': {'a': 1}}", f4x6), "nested dicts are not supported");
    expect_error(npy_file("{'shape': " + std::string(100, '(') + std::string(100, ')') + "}", f4x6),
                 "nesting too deep");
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
    expect_error(
        npy_file("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (1,), }", std::string(4, '\0')),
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
    CHECK_ERROR(decode_npy({reinterpret_cast<const uint8_t*>(f.data()), f.size()}, "blob"),
                "decode_npy: blob:", "fortran_order=True");
  }
}

// =============================================================================================
// Atomic writes

TEST_CASE("writes are atomic: a failed write replaces nothing and leaves no temporary file") {
  TempDir dir;
  const fs::path p = dir / "x.npy";
  save_npy(p, Tensor::from_vector({2}, {1, 2}));
  const std::string before = slurp(p);

  SUBCASE("target directory does not exist") {
    CHECK_ERROR(save_npy(dir / "no/such/dir/y.npy", Tensor::zeros({2})), "y.npy",
                "cannot create temporary file");
    CHECK_ERROR(write_safetensors(dir / "no/dir/y.safetensors", SafeTensorsFile{}), "y.safetensors",
                "cannot create temporary file");
    CHECK_ERROR(write_text_atomic(dir / "no/dir/y.json", "{}", "m23-tool"), "m23-tool", "y.json");
  }
  SUBCASE("text: written whole, replacing the old file") {
    write_text_atomic(dir / "t.json", "{\"a\": 1}\n", "m23-tool");
    write_text_atomic(dir / "t.json", "{\"a\": 2}\n", "m23-tool");
    CHECK(slurp(dir / "t.json") == "{\"a\": 2}\n");
    fs::remove(dir / "t.json");
  }
  SUBCASE("text: the target is a directory") {
    fs::create_directory(dir / "d.json");
    CHECK_ERROR(write_text_atomic(dir / "d.json", "x", "m23-tool"), "d.json", "exists and is a directory");
    fs::remove(dir / "d.json");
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
    CHECK_ERROR(save_npy(dir / "d.npy", Tensor::zeros({2})), "d.npy", "exists and is a directory");
    CHECK(fs::is_directory(dir / "d.npy"));
    fs::remove(dir / "d.npy");
  }
  SUBCASE("the target is a FIFO, a symlink or a device: refused, left as it is") {
    REQUIRE(::mkfifo((dir / "f.npy").c_str(), 0600) == 0);
    CHECK_ERROR(save_npy(dir / "f.npy", Tensor::zeros({2})), "f.npy", "exists and is a FIFO");
    CHECK(fs::is_fifo(dir / "f.npy"));
    fs::remove(dir / "f.npy");
    fs::create_symlink(p, dir / "l.npy");
    CHECK_ERROR(save_npy(dir / "l.npy", Tensor::zeros({2})), "l.npy", "exists and is a symbolic link");
    CHECK(fs::is_symlink(dir / "l.npy"));
    fs::create_symlink(dir / "nowhere", dir / "dangling.json");
    CHECK_ERROR(write_text_atomic(dir / "dangling.json", "x", "m23-tool"), "dangling.json",
                "exists and is a symbolic link");
    CHECK(fs::is_symlink(dir / "dangling.json"));
    CHECK(!fs::exists(dir / "nowhere"));
    fs::remove(dir / "l.npy");
    fs::remove(dir / "dangling.json");
    // A device node of its own (mknod needs root, as CI runs; without the check, root's rename
    // would have replaced it: so never /dev/null itself).
    if (::mknod((dir / "null.json").c_str(), S_IFCHR | 0600, makedev(1, 3)) == 0) {
      CHECK_ERROR(write_text_atomic(dir / "null.json", "x", "m23-tool"), "null.json",
                  "exists and is a character device");
      CHECK(fs::is_character_file(dir / "null.json"));
      fs::remove(dir / "null.json");
    } else {
      MESSAGE("not root: the device-node case is not run");
    }
  }
  CHECK(slurp(p) == before);
  CHECK(dir.files() == std::vector<std::string>{"x.npy"});
}

TEST_CASE("remove_stale_temporaries: a killed writer's temporaries go, a live one's and other files stay") {
  TempDir dir;
  // A pid that is not running: a child that has exited and been reaped.
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  REQUIRE(child > 0);
  int status = 0;
  REQUIRE(::waitpid(child, &status, 0) == child);
  const std::string dead = std::to_string(child), alive = std::to_string(::getppid());
  for (const std::string& name :
       std::vector<std::string>{"checkpoint.safetensors.tmp." + dead + ".0", "log.csv.tmp." + dead + ".12",
                                "checkpoint.safetensors.tmp." + alive + ".3", "checkpoint.safetensors",
                                "notes.tmp.txt", "x.tmp." + dead, "x.tmp." + dead + ".1a"})
    write_text_atomic(dir / name, "x", "test");
  CHECK(io_detail::remove_stale_temporaries(dir.path()) == 2);
  std::vector<std::string> want = {"checkpoint.safetensors", "checkpoint.safetensors.tmp." + alive + ".3",
                                   "notes.tmp.txt", "x.tmp." + dead, "x.tmp." + dead + ".1a"};
  std::sort(want.begin(), want.end());
  CHECK(dir.files() == want);
  CHECK(io_detail::remove_stale_temporaries(dir / "nonexistent") == 0);
}

TEST_CASE("read_text_file_bounded: whole files, pipes and endless streams stopped at the bound") {
  TempDir dir;
  write_text_atomic(dir / "a.txt", std::string(5000, 'a'), "test");
  CHECK(read_text_file_bounded(dir / "a.txt", "op") == std::string(5000, 'a'));
  CHECK_ERROR(read_text_file_bounded(dir / "a.txt", "op", 4096), "op: ", "a.txt", "larger than");
  CHECK_ERROR(read_text_file_bounded("/dev/zero", "op", 1 << 20), "op: /dev/zero",
              "more than 1 MiB (an endless stream such as /dev/zero?)");
  CHECK_ERROR(read_text_file_bounded(dir / "none.txt", "op"), "none.txt", "cannot open");
  CHECK_ERROR(read_text_file_bounded(dir.path(), "op"), "is a directory");
}
