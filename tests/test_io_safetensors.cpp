// .safetensors I/O: round trips of every dtype, byte-exact agreement with the reference writer,
// F16/BF16 reading, and one test per kind of malformed file (built byte by byte).
#include <doctest/doctest.h>

#include "tests/test_io_util.h"

// =============================================================================================
// .safetensors

TEST_CASE("safetensors: writer output matches the reference layout byte for byte") {
  // {"a": F32 [2]} as safetensors.torch.save_file writes it: compact JSON, entry keys dtype, shape,
  // data_offsets; padded with spaces to a multiple of 8; metadata first.
  const std::string json =
      R"({"__metadata__":{"format":"pt"},"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})";
  REQUIRE(json.size() == 85);
  const std::string expect = u64le(88) + json + "   " + le_bytes<float>({1.5f, -2.f});

  SafeTensorsFile f;
  f.metadata["format"] = "pt";
  f.add("a", HostArray::from_values<float>({2}, {1.5f, -2.f}));
  CHECK(as_string(encode_safetensors(f)) == expect);
  TempDir dir;
  write_safetensors(dir / "a.safetensors", f);
  CHECK(slurp(dir / "a.safetensors") == expect);
  save_safetensors(dir / "b.safetensors", {{"a", Tensor::from_vector({2}, {1.5f, -2.f})}},
                   {{"format", "pt"}});
  CHECK(slurp(dir / "b.safetensors") == expect);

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
  CHECK(as_string(bytes) == slurp(dir / "f.safetensors"));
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
  CHECK_ERROR(save_safetensors(dir / "u.safetensors", {{"x", Tensor()}}), "u.safetensors",
              "tensor 'x' is undefined");
}

TEST_CASE("safetensors: hand-written files (as PyTorch writes them), F16 and BF16") {
  // Key order and spacing differ from ours; F16 and BF16 become F32.
  const std::string f16 =
      le_bytes<uint16_t>({0x3C00, 0xC000, 0x7BFF, 0x0001, 0x7C00, 0xFC00, 0x7E00, 0x8000});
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
    return "\"" + name + "\":{\"dtype\":\"" + dtype + "\",\"shape\":" + shape +
           ",\"data_offsets\":" + offsets + "}";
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
    expect_error(st_file(R"({"a":{"shape":[2],"data_offsets":[0,8]}})", std::string(8, '\0')),
                 "entry has no \"dtype\"");
    expect_error(st_file(R"({"a":{"dtype":"F32","data_offsets":[0,8]}})", std::string(8, '\0')),
                 "entry has no \"shape\"");
    expect_error(st_file(R"({"a":{"dtype":"F32","shape":[2]}})", std::string(8, '\0')),
                 "entry has no \"data_offsets\"");
    expect_error(st_file("{" + entry("a", "Q7", "[2]", "[0,8]") + "}", std::string(8, '\0')),
                 "unsupported dtype \"Q7\"");
    expect_error(st_file("{" + entry("a", "I16", "[4]", "[0,8]") + "}", std::string(8, '\0')),
                 "unsupported dtype \"I16\"");
    expect_error(st_file(R"({"a":{"dtype":4,"shape":[2],"data_offsets":[0,8]}})", std::string(8, '\0')),
                 "dtype must be a string");
    expect_error(st_file("{" + entry("a", "F32", "[-2]", "[0,8]") + "}", std::string(8, '\0')),
                 "shape entry must be a non-negative integer, got -2");
    expect_error(st_file("{" + entry("a", "F32", "[2.0]", "[0,8]") + "}", std::string(8, '\0')),
                 "must be a non-negative integer");
    expect_error(st_file("{" + entry("a", "F32", "2", "[0,8]") + "}", std::string(8, '\0')),
                 "shape must be an array");
    expect_error(st_file("{" + entry("a", "F32", "[1,1,1,1,1,1,2]", "[0,8]") + "}", std::string(8, '\0')),
                 "7 dims, at most 6");
    expect_error(st_file("{" + entry("a", "F32", "[1099511627776,1099511627776]", "[0,8]") + "}",
                         std::string(8, '\0')),
                 "too large");
    expect_error(
        st_file("{" + entry("a", "F32", "[18446744073709551615]", "[0,8]") + "}", std::string(8, '\0')),
        "too large");
    expect_error(st_file("{" + entry("a", "F32", "[2]", "[0]") + "}", std::string(8, '\0')),
                 "data_offsets must be [begin, end]");
    expect_error(st_file("{" + entry("a", "F32", "[2]", "[0,-8]") + "}", std::string(8, '\0')),
                 "data_offsets end must be a non-negative integer");
  }
  SUBCASE("offsets and coverage of the data section") {
    expect_error(st_file("{" + entry("a", "F32", "[6]", "[0,32]") + "}", d24),
                 "data_offsets [0, 32] lie outside the data section (24 bytes)");
    expect_error(st_file("{" + entry("a", "F32", "[0]", "[20,16]") + "}", d24),
                 "data_offsets [20, 16] have begin > end");
    expect_error(st_file("{" + entry("a", "F32", "[2, 3]", "[0,20]") + "}", d24),
                 "dtype F32 and shape (2, 3) need 24 bytes, but data_offsets [0, 20] span 20");
    expect_error(
        st_file("{" + entry("a", "F32", "[4]", "[0,16]") + "," + entry("b", "F32", "[2]", "[12,20]") + "," +
                    entry("c", "F32", "[1]", "[20,24]") + "}",
                d24),
        "tensors 'a' [0, 16) and 'b' [12, 20) overlap");
    expect_error(
        st_file("{" + entry("a", "F32", "[2]", "[0,8]") + "," + entry("b", "F32", "[2]", "[0,8]") + "}",
                std::string(8, '\0')),
        "overlap");
    expect_error(
        st_file("{" + entry("a", "F32", "[2]", "[0,8]") + "," + entry("b", "F32", "[3]", "[12,24]") + "}",
                d24),
        "bytes [8, 12) of the data section belong to no tensor (hole before 'b')");
    expect_error(st_file("{" + entry("a", "F32", "[4]", "[0,16]") + "}", d24),
                 "bytes [16, 24) at the end of the data section belong to no tensor");
    expect_error(st_file("{}", "x"), "bytes [0, 1) at the end");
  }
  SUBCASE("duplicates and metadata") {
    expect_error(
        st_file("{" + entry("a", "F32", "[2]", "[0,8]") + "," + entry("a", "F32", "[4]", "[8,24]") + "}",
                d24),
        "duplicate key \"a\" in the header");
    expect_error(st_file(R"({"a":{"dtype":"F32","dtype":"F64","shape":[2],"data_offsets":[0,8]}})",
                         std::string(8, '\0')),
                 "duplicate key \"dtype\"");
    expect_error(st_file(R"({"__metadata__":{"a":1}})"),
                 "__metadata__ value of \"a\" must be a string, got 1");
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
  CHECK_ERROR(f.add("a", HostArray::zeros(DType::F32, {2})), "SafeTensorsFile::add",
              "duplicate tensor name 'a'");
  CHECK_ERROR(f.add("__metadata__", HostArray::zeros(DType::F32, {2})), "SafeTensorsFile::add",
              "__metadata__");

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
