// PyTorch files (tensor/io_torch.h) and the restricted unpickler (tensor/io_pickle.h): the files
// torch.save and torch.jit.save wrote (tests/fixtures/gen_torch_fixtures.py, committed) against the
// values torch had, every malformed-file error, and the unpickler's opcodes on hand-built pickles.
#include <doctest/doctest.h>

#include <set>

#include "tensor/io_torch.h"
#include "tests/fixture.h"
#include "tests/test_io_util.h"

namespace {

using m23::testing::Fixture;

fs::path torch_file(const std::string& name) { return fs::path(M23_FIXTURES_DIR) / "torch" / name; }

std::vector<uint8_t> file_bytes(const fs::path& p) {
  const std::string s = slurp(p);
  return {s.begin(), s.end()};
}

// Every tensor of `f` equals the fixture case's, in dtype, shape and bytes, and there are no others.
void check_against(const TorchFile& f, const Fixture& fx) {
  std::set<std::string> want;
  for (const std::string& k : fx.keys()) want.insert(k);
  std::set<std::string> got;
  for (const auto& [name, a] : f.tensors) {
    INFO("tensor ", name);
    got.insert(name);
    REQUIRE(fx.has(name));
    const HostArray& e = fx.array(name);
    CHECK(dtype_name(a.dtype) == std::string(dtype_name(e.dtype)));
    CHECK(a.shape == e.shape);
    CHECK(a.bytes == e.bytes);
  }
  CHECK(got == want);
}

std::string pk(std::initializer_list<int> bytes) {
  std::string s;
  for (int b : bytes) s += static_cast<char>(b);
  return s;
}

pickle::Unpickled unpick(const std::string& s, const pickle::Options& o = {}) {
  return pickle::unpickle({reinterpret_cast<const uint8_t*>(s.data()), s.size()}, "test.pkl", o);
}

}  // namespace

TEST_CASE("read_torch: a zip-format state dict, every dtype and view, as torch had it") {
  const TorchFile f = read_torch(torch_file("state_zip.pt"));
  CHECK(f.format == TorchFormat::Zip);
  check_against(f, Fixture("torch", "state"));
  // Pickle order, not name order.
  REQUIRE(f.tensors.size() == 16);
  CHECK(f.tensors[0].first == "w");
  CHECK(f.tensors[1].first == "w_t");
  CHECK(f.tensors[15].first == "five");
  CHECK(f.stored_dtypes.at("h") == "float16");
  CHECK(f.stored_dtypes.at("bf") == "bfloat16");
  CHECK(f.stored_dtypes.at("w") == "float32");
  CHECK(f.find("h")->dtype == DType::F32);  // widened
  CHECK(f.find("mask")->dtype == DType::Bool);
  CHECK(f.find("scalar")->shape.ndim() == 0);
  CHECK(f.find("expanded")->shape == Shape{4, 3});
  CHECK(f.find("nope") == nullptr);
}

TEST_CASE("read_torch: the legacy format and a big-endian archive give the same tensors") {
  const TorchFile legacy = read_torch(torch_file("state_legacy.pt"));
  CHECK(legacy.format == TorchFormat::Legacy);
  check_against(legacy, Fixture("torch", "state"));
  const TorchFile big = read_torch(torch_file("state_big.pt"));
  CHECK(big.format == TorchFormat::Zip);
  check_against(big, Fixture("torch", "state"));
}

TEST_CASE("decode_torch: from memory, the same as from the file") {
  for (const char* name : {"state_zip.pt", "state_legacy.pt", "script.pt"}) {
    INFO(name);
    const std::vector<uint8_t> bytes = file_bytes(torch_file(name));
    const TorchFile a = decode_torch(bytes, name);
    const TorchFile b = read_torch(torch_file(name));
    REQUIRE(a.tensors.size() == b.tensors.size());
    for (size_t k = 0; k < a.tensors.size(); ++k) {
      CHECK(a.tensors[k].first == b.tensors[k].first);
      CHECK(a.tensors[k].second.bytes == b.tensors[k].second.bytes);
    }
  }
}

TEST_CASE("read_torch: nested dicts, lists, tuples and int keys flatten to dotted names") {
  const TorchFile f = read_torch(torch_file("nested.pt"));
  check_against(f, Fixture("torch", "nested"));
  std::vector<std::string> names;
  for (const auto& t : f.tensors) names.push_back(t.first);
  CHECK(names == std::vector<std::string>{"model.enc.a", "model.enc.b", "list.0", "list.1", "3", "tuple.0"});

  TorchReadOptions o;
  o.select = "model.enc";
  const TorchFile sub = read_torch(torch_file("nested.pt"), o);
  REQUIRE(sub.tensors.size() == 2);
  CHECK(sub.tensors[0].first == "a");
  o.select = "model.nope";
  CHECK_ERROR(read_torch(torch_file("nested.pt"), o), "nested.pt", "has no 'model.nope'");
  // The tree alone: no storage read.
  TorchReadOptions tree;
  tree.tensors = false;
  const TorchFile t = read_torch(torch_file("nested.pt"), tree);
  CHECK(t.tensors.empty());
  REQUIRE(t.tree.root->get("count"));
  CHECK(t.tree.root->get("count")->i == 7);
}

TEST_CASE(
    "read_torch: a Lightning checkpoint: a refused class by name, --skip, state_dict, hyper-parameters") {
  CHECK_ERROR(read_torch(torch_file("lightning.ckpt")), "lightning.ckpt",
              "refuses the global '__main__.Config'");
  TorchReadOptions o;
  o.skip = {"__main__.Config"};
  o.select = "state_dict";
  const TorchFile f = read_torch(torch_file("lightning.ckpt"), o);
  check_against(f, Fixture("torch", "lightning"));
  // A whole module skipped by pattern; a pattern does not match a longer module name's prefix.
  o.skip = {"__main__.*"};
  CHECK(read_torch(torch_file("lightning.ckpt"), o).tensors.size() == 4);
  o.skip = {"__mai.*"};
  CHECK_ERROR(read_torch(torch_file("lightning.ckpt"), o), "__main__.Config");

  o.skip = {"__main__.Config"};
  o.select = "";
  const TorchFile whole = read_torch(torch_file("lightning.ckpt"), o);
  CHECK(whole.tensors.size() == 4 + 4 * 3);  // the model and Adam's step, exp_avg, exp_avg_sq
  CHECK(whole.find("optimizer_states.0.state.2.exp_avg_sq") != nullptr);

  std::vector<std::string> dropped;
  const std::string hp = torch_plain_json(f.tree.root->get("hyper_parameters"), &dropped);
  CHECK(
      hp ==
      R"({"lr":0.0001,"latent_dim":8,"name":"mdm2dmv","views":[0,90,180],"cond":{"mask_prob":0.1,"encoder":null,"flip":true},"nan":"nan"})");
  CHECK(dropped == std::vector<std::string>{"config_object"});
  CHECK(torch_plain_json(f.tree.root->get("global_step")) == "1200");
  CHECK(torch_plain_json(f.tree.root->get("state_dict"), &dropped) == "{}");
}

TEST_CASE("read_torch: a TorchScript archive's module tree gives its state dict") {
  const TorchFile f = read_torch(torch_file("script.pt"));
  CHECK(f.format == TorchFormat::TorchScript);
  check_against(f, Fixture("torch", "script"));
  CHECK(f.stored_dtypes.at("scale") == "float16");
  CHECK(f.find("blocks.1.fc.weight") != nullptr);
  // Outside a TorchScript archive, __torch__ classes are refused like any other.
  const std::string pkl = pk({0x80, 2}) + "c__torch__\nM\n)\x81}b.";
  CHECK_ERROR(unpick(pkl), "test.pkl", "byte 2", "refuses the global '__torch__.M'");
  pickle::Options ts;
  ts.torchscript = true;
  const pickle::Unpickled u = unpick(pkl, ts);
  CHECK(u.root->kind == pickle::Kind::Object);
  CHECK(u.root->s == "__torch__.M");
}

TEST_CASE("read_torch: every malformed file gives one error naming it and the problem") {
  CHECK_ERROR(read_torch(torch_file("bad_truncated.pt")), "bad_truncated.pt", "damaged or truncated zip");
  CHECK_ERROR(read_torch(torch_file("bad_global.pt")), "bad_global.pt", "data.pkl",
              "refuses the global 'posix.system'");
  CHECK_ERROR(read_torch(torch_file("bad_short_storage.pt")), "bad_short_storage.pt",
              "storage '0' holds 8 bytes, shorter than its 12 float32 elements");
  CHECK_ERROR(read_torch(torch_file("bad_missing_storage.pt")), "bad_missing_storage.pt",
              "storage '1' is missing");
  CHECK_ERROR(read_torch(torch_file("bad_cycle.pt")), "bad_cycle.pt", "'x.1' contains itself (a cycle)");
  CHECK_ERROR(read_torch(torch_file("bad_expand.pt")), "bad_expand.pt", "tensor 'huge' expands its storage",
              "1073741824");
  CHECK_ERROR(read_torch(torch_file("bad_legacy_count.pt")), "bad_legacy_count.pt",
              "claims 1099511627776 elements");
  CHECK_ERROR(read_torch(torch_file("bad_legacy_truncated.pt")), "bad_legacy_truncated.pt", "truncated");
  CHECK_ERROR(read_torch(torch_file("bad_not_torch.pt")), "bad_not_torch.pt", "not a PyTorch file");
  CHECK_ERROR(read_torch(torch_file("missing.pt")), "missing.pt", "cannot open");
  CHECK_ERROR(read_torch(fs::path(M23_FIXTURES_DIR) / "torch"), "is a directory");
  TempDir dir;
  write_raw(dir / "tar.pt", std::string(257, '\0') + "ustar" + std::string(300, '\0'));
  CHECK_ERROR(read_torch(dir / "tar.pt"), "tar.pt", "tar archive");
}

TEST_CASE("decode_torch: every truncation of the files is refused, never a crash") {
  for (const char* name : {"state_zip.pt", "state_legacy.pt", "lightning.ckpt"}) {
    const std::vector<uint8_t> bytes = file_bytes(torch_file(name));
    int refused = 0, read = 0;
    TorchReadOptions o;
    o.skip = {"__main__.*"};
    for (size_t n = 0; n < bytes.size(); n += 3) {
      const std::string msg = m23::testing::error_of([&] { (void)decode_torch({bytes.data(), n}, name, o); });
      (msg == m23::testing::kNoError ? read : refused)++;
      if (msg != m23::testing::kNoError) CHECK(msg.find(name) != std::string::npos);
    }
    INFO(name, ": ", read, " prefixes read");
    CHECK(read == 0);
    CHECK(refused > 100);
  }
}

TEST_CASE("unpickle: the opcodes of protocols 2-5") {
  // {'a': [1, -2, 300, 70000, -(2**70)], 'b': (1.5, None, True, False), 'c': b'xy', 'd': {1, 2}}
  // with BINPUT/BINGET, DUP, POP, FRAME (protocol 4), MEMOIZE, STACK_GLOBAL.
  std::string s = pk({0x80, 4, 0x95}) + std::string(8, '\0') + pk({'}', 0x94, '('});
  s += pk({0x8c, 1, 'a', ']', 'q', 7, '(', 'K', 1, 'J'}) + u32le(static_cast<uint32_t>(-2));
  s += pk({'M'}) + u16le(300) + pk({0x8a, 3, 0x70, 0x11, 0x01});
  s += pk({0x8a, 9, 0, 0, 0, 0, 0, 0, 0, 0, 0xc0, 'e'});
  s += pk({0x8c, 1, 'b', '(', 'G', 0x3f, 0xf8, 0, 0, 0, 0, 0, 0, 'N', 0x88, 0x89, 'N', '0', 't'});
  s += pk({0x8c, 1, 'c', 'C', 2, 'x', 'y'});
  s += pk({0x8c, 1, 'd', 0x8f, '(', 'K', 1, 'K', 2, 0x90});
  s += pk({0x8c, 1, 'e', 'h', 7, '2', 0x86});  // 'e': ([...], [...]) via BINGET and DUP
  s += pk({'u', '.'});
  const pickle::Unpickled u = unpick(s);
  const pickle::Value& r = *u.root;
  REQUIRE(r.kind == pickle::Kind::Dict);
  const pickle::Value* a = r.get("a");
  REQUIRE(a);
  REQUIRE(a->items.size() == 5);
  CHECK(a->items[0]->i == 1);
  CHECK(a->items[1]->i == -2);
  CHECK(a->items[2]->i == 300);
  CHECK(a->items[3]->i == 70000);
  CHECK(a->items[4]->kind == pickle::Kind::BigInt);
  const pickle::Value* b = r.get("b");
  REQUIRE(b->items.size() == 4);
  CHECK(b->items[0]->f == 1.5);
  CHECK(b->items[1]->kind == pickle::Kind::None);
  CHECK(b->items[2]->b);
  CHECK(!b->items[3]->b);
  CHECK(r.get("c")->kind == pickle::Kind::Bytes);
  CHECK(r.get("c")->s == "xy");
  CHECK(r.get("d")->items.size() == 2);
  const pickle::Value* e = r.get("e");
  REQUIRE(e->items.size() == 2);
  CHECK(e->items[0] == a);
  CHECK(e->items[1] == a);
  CHECK(
      torch_plain_json(&r) ==
      R"({"a":[1,-2,300,70000,null],"b":[1.5,null,true,false],"e":[[1,-2,300,70000,null],[1,-2,300,70000,null]]})");
}

TEST_CASE("unpickle: malformed pickles are errors at their byte") {
  CHECK_ERROR(unpick(pk({0x80, 1, 'N', '.'})), "test.pkl", "byte 0", "pickle protocol 1");
  CHECK_ERROR(unpick(pk({0x80, 2, 'I', '1', '\n', '.'})), "byte 2", "opcode 0x49 ('I')");
  CHECK_ERROR(unpick(pk({0x80, 2, 'N'})), "byte 3", "without STOP");
  CHECK_ERROR(unpick(pk({0x80, 2, '.'})), "stack is empty");
  CHECK_ERROR(unpick(pk({0x80, 2, 'h', 3, '.'})), "memo entry 3");
  CHECK_ERROR(unpick(pk({0x80, 2, '}', 'K', 1, 'a', '.'})), "appends to a dict");
  CHECK_ERROR(unpick(pk({0x80, 2, ']', 'K', 1, 'K', 2, 's', '.'})), "sets items of a list");
  CHECK_ERROR(unpick(pk({0x80, 2, 'X', 0xff, 0xff, 0xff, 0x7f, 'a', '.'})), "needs 2147483647 bytes");
  CHECK_ERROR(unpick(pk({0x80, 2, 0x8d}) + u64le(uint64_t{1} << 62) + "."), "bytes, only");
  CHECK_ERROR(unpick(pk({0x80, 2, 'N', 'N', '.'})), "values or marks left");
  CHECK_ERROR(unpick(pk({0x80, 2, 't', '.'})), "no mark");
  CHECK_ERROR(unpick(pk({0x80, 2}) + "cos\nsystem\n."), "refuses the global 'os.system'");
  CHECK_ERROR(unpick(pk({0x80, 2}) + "cbuiltins\neval\n."), "'builtins.eval'");
  CHECK_ERROR(unpick(pk({0x80, 2}) + "ctorch.FloatStorage\n"), "without its newline");
  CHECK_ERROR(unpick(pk({0x80, 2}) + "ctorch\nFloatStorage\n)R."), "cannot be called");
  CHECK_ERROR(unpick(pk({0x80, 2, 'K', 1, 'Q', '.'})), "not a torch storage record");
  // A skipped global: its objects are opaque whatever is done to them.
  pickle::Options o;
  o.skip = {"os.system"};
  const pickle::Unpickled u = unpick(pk({0x80, 2}) + "cos\nsystem\nK\x01\x85R}b.", o);
  CHECK(u.root->kind == pickle::Kind::Opaque);
  CHECK(u.root->s == "os.system");
  // A list that contains itself is fine to read; flattening it is the error.
  const pickle::Unpickled c = unpick(pk({0x80, 2, ']', 'q', 0, 'h', 0, 'a', '.'}));
  CHECK(c.root->items.size() == 1);
  CHECK(c.root->items[0] == c.root);
  CHECK_ERROR(torch_plain_json(c.root), "a cycle");
}
