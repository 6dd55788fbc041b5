// m23-data convert (PyTorch files -> safetensors) and clip-tokenize as people run them: the
// executable on the committed torch fixtures (tests/fixtures/torch) and on caption files.
#include <doctest/doctest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "tensor/io_npy.h"
#include "tensor/io_safetensors.h"
#include "tensor/io_torch.h"
#include "tests/cli.h"
#include "tests/skip.h"
#include "tests/test_util.h"

namespace {

namespace fs = std::filesystem;
using m23::testing::CliRun;
using m23::testing::quote;

CliRun data_cli(const std::string& args) {
  const CliRun r = m23::testing::run_cli(M23_DATA_EXE, args);
  INFO("command: m23-data ", args);
  INFO("stderr: ", r.err);
  return r;
}

fs::path torch_file(const std::string& name) { return fs::path(M23_FIXTURES_DIR) / "torch" / name; }
fs::path clip_vocab() { return fs::path(M23_SHARED_DIR) / "data" / "clip" / "bpe_simple_vocab_16e6.txt.gz"; }

}  // namespace

TEST_CASE(
    "m23-data convert: a Lightning checkpoint's state_dict, prefix, metadata; refusals keep the output") {
  m23::testing::TempDir dir;
  const fs::path out = dir / "model.safetensors";
  // Refused by name without --skip; nothing written.
  CliRun r = data_cli("convert " + quote(torch_file("lightning.ckpt")) + " -o " + quote(out));
  CHECK(r.code == 1);
  CHECK(r.err.find("refuses the global '__main__.Config'") != std::string::npos);
  CHECK(r.err.find("--skip __main__.Config") != std::string::npos);
  CHECK(!fs::exists(out));

  r = data_cli("convert " + quote(torch_file("lightning.ckpt")) + " -o " + quote(out) +
               " --skip __main__.Config --prefix pipeline.denoisermv.");
  REQUIRE(r.code == 0);
  CHECK(r.out.find("3 tensors") != std::string::npos);
  CHECK(r.out.find("hyper_parameters.config_object") != std::string::npos);  // said what it left out
  const m23::SafeTensorsFile f = m23::read_safetensors(out);
  REQUIRE(f.tensors.size() == 3);
  CHECK(f.tensors[0].first == "input_process.poseEmbedding.weight");
  CHECK(f.find("sequence_pos_encoder.pe")->shape == m23::Shape{10, 1, 8});
  // The same values as the library reads.
  m23::TorchReadOptions o;
  o.skip = {"__main__.Config"};
  o.select = "state_dict";
  const m23::TorchFile t = m23::read_torch(torch_file("lightning.ckpt"), o);
  CHECK(f.at("input_process.poseEmbedding.bias").bytes ==
        t.find("pipeline.denoisermv.input_process.poseEmbedding.bias")->bytes);
  CHECK(f.metadata.at("m23.torch_format") == "zip");
  CHECK(f.metadata.at("m23.select") == "state_dict");
  CHECK(f.metadata.at("global_step") == "1200");
  const nlohmann::json hp = nlohmann::json::parse(f.metadata.at("hyper_parameters"));
  CHECK(hp.at("latent_dim") == 8);
  CHECK(hp.at("views") == nlohmann::json::array({0, 90, 180}));
  CHECK(!hp.contains("config_object"));

  // A prefix nothing has: an error, the earlier output untouched.
  const std::string before = m23::testing::slurp(out);
  r = data_cli("convert " + quote(torch_file("lightning.ckpt")) + " -o " + quote(out) +
               " --skip '__main__.*' --prefix nothing.");
  CHECK(r.code == 1);
  CHECK(r.err.find("no tensor named nothing.*") != std::string::npos);
  CHECK(m23::testing::slurp(out) == before);
  // Malformed files: one line naming the file.
  for (const char* bad : {"bad_truncated.pt", "bad_cycle.pt", "bad_not_torch.pt"}) {
    r = data_cli("convert " + quote(torch_file(bad)) + " -o " + quote(dir / "x.safetensors"));
    CHECK(r.code == 1);
    CHECK(r.err.find(bad) != std::string::npos);
    CHECK(!fs::exists(dir / "x.safetensors"));
  }
  // A TorchScript archive and the legacy format.
  r = data_cli("convert " + quote(torch_file("script.pt")) + " -o " + quote(dir / "s.safetensors"));
  REQUIRE(r.code == 0);
  CHECK(m23::read_safetensors(dir / "s.safetensors").metadata.at("m23.torch_format") == "TorchScript");
  r = data_cli("convert " + quote(torch_file("state_legacy.pt")) + " -o " + quote(dir / "l.safetensors"));
  REQUIRE(r.code == 0);
  CHECK(m23::read_safetensors(dir / "l.safetensors").tensors.size() == 16);
}

TEST_CASE("m23-data clip-tokenize: (N, 77) int64 ids as clip.tokenize; an over-long line is named") {
  if (!fs::exists(clip_vocab())) return m23::testing::skip("no " + clip_vocab().string());
  m23::testing::TempDir dir;
  {
    std::ofstream f(dir / "caps.txt");
    f << "a photo of a cat\n\nA person walks forward.\n";
  }
  const std::string vocab = " --vocab " + quote(clip_vocab());
  CliRun r = data_cli("clip-tokenize" + vocab + " --text-file " + quote(dir / "caps.txt") + " -o " +
                      quote(dir / "ids.npy"));
  REQUIRE(r.code == 0);
  const m23::HostArray ids = m23::read_npy(dir / "ids.npy");
  CHECK(ids.dtype == m23::DType::I64);
  REQUIRE(ids.shape == m23::Shape{3, 77});
  const std::vector<int64_t> v = ids.to_int64();
  CHECK(std::vector<int64_t>(v.begin(), v.begin() + 8) ==
        std::vector<int64_t>{49406, 320, 1125, 539, 320, 2368, 49407, 0});
  CHECK(v[77] == 49406);
  CHECK(v[78] == 49407);  // the empty line
  CHECK(v[79] == 0);
  CHECK(v[154] == 49406);

  std::string longer = "a person";
  for (int i = 0; i < 80; ++i) longer += " walks";
  {
    std::ofstream f(dir / "long.txt");
    f << "a person walks\n" << longer << "\n";
  }
  r = data_cli("clip-tokenize" + vocab + " --text-file " + quote(dir / "long.txt") + " -o " +
               quote(dir / "l.npy"));
  CHECK(r.code == 1);
  CHECK(r.err.find("long.txt: line 2: 84 tokens") != std::string::npos);
  CHECK(!fs::exists(dir / "l.npy"));
  r = data_cli("clip-tokenize" + vocab + " --truncate --text-file " + quote(dir / "long.txt") + " -o " +
               quote(dir / "l.npy"));
  REQUIRE(r.code == 0);
  CHECK(r.out.find("1 truncated") != std::string::npos);
  const std::vector<int64_t> l = m23::read_npy(dir / "l.npy").to_int64();
  CHECK(l[77 + 76] == 49407);
  CHECK(l[77 + 75] != 0);
}
