// m23-bench as people run it (M23_BENCH_EXE): `forward` on published-name weights and inputs made
// by the peer (tests/fixtures/gen_denoiser_fixtures.py) reproduces the peer's output to 1e-4; bad
// weights or inputs give exit code 1 and one line naming the key, and overwrite nothing; --list
// and --help work.
#include <doctest/doctest.h>
#include <fmt/format.h>

#include <fstream>
#include <string>

#include "tensor/io_safetensors.h"
#include "tests/check_close.h"
#include "tests/cli.h"
#include "tests/fixture.h"
#include "tests/test_io_util.h"

using m23::testing::CliRun;
using m23::testing::quote;
using m23::testing::slurp;
using m23::testing::TempDir;

namespace {

const fs::path kDir = fs::path(M23_FIXTURES_DIR) / "denoiser";

CliRun bench(const std::string& args) { return m23::testing::run_cli(M23_BENCH_EXE, "--threads 2 " + args); }

std::string forward_args(const std::string& model, const fs::path& w, const fs::path& in,
                         const fs::path& out) {
  return fmt::format("forward --model {} --heads 2 --checkpoint {} --inputs {} -o {}", model, quote(w),
                     quote(in), quote(out));
}

}  // namespace

TEST_CASE("m23-bench forward reproduces the peer's MDM2DMV and MDM2D outputs") {
  TempDir dir;
  for (const std::string c : {"mv", "2d"}) {
    INFO("case ", c);
    const CliRun r = bench(forward_args(c, kDir / (c + "__weights.safetensors"),
                                        kDir / (c + "__inputs.safetensors"), dir / (c + ".safetensors")));
    INFO("stderr: ", r.err);
    REQUIRE(r.code == 0);
    const auto out = load_safetensors(dir / (c + ".safetensors"));
    REQUIRE(out.count("x0") == 1);
    m23::testing::expect_close(out.at("x0"), m23::testing::Fixture("denoiser", c)("out"), c + " x0", 1e-4,
                               1e-4);
  }
}

TEST_CASE("m23-bench forward: unknown, missing or misshapen keys and bad inputs are refused") {
  TempDir dir;
  const fs::path out = dir / "out.safetensors";
  std::ofstream(out) << "keep me";
  const SafeTensorsFile w = read_safetensors(kDir / "mv__weights.safetensors");
  auto refused = [&](const std::string& args, const std::string& needle) {
    const CliRun r = bench(args);
    INFO("args: ", args, "\nstderr: ", r.err);
    CHECK(r.code == 1);
    CHECK(r.err.find(needle) != std::string::npos);
    CHECK(slurp(out) == "keep me");
  };
  const fs::path in = kDir / "mv__inputs.safetensors";
  {  // an unknown key
    SafeTensorsFile f = w;
    f.add("seqTransDecoder.layers.0.extra", HostArray::zeros(DType::F32, Shape{3}));
    write_safetensors(dir / "unknown.safetensors", f);
    refused(forward_args("mv", dir / "unknown.safetensors", in, out), "seqTransDecoder.layers.0.extra");
  }
  {  // a missing key
    SafeTensorsFile f;
    for (const auto& [k, a] : w.tensors)
      if (k != "seqTransDecoder.layers.1.mv_norm.bias") f.add(k, a);
    write_safetensors(dir / "missing.safetensors", f);
    refused(forward_args("mv", dir / "missing.safetensors", in, out),
            "seqTransDecoder.layers.1.mv_norm.bias");
  }
  {  // a positional table that is not the sinusoidal one
    SafeTensorsFile f;
    for (const auto& [k, a] : w.tensors)
      f.add(k, k == "sequence_pos_encoder.pe" ? HostArray::zeros(DType::F32, a.shape) : a);
    write_safetensors(dir / "pe.safetensors", f);
    refused(forward_args("mv", dir / "pe.safetensors", in, out), "sequence_pos_encoder.pe");
  }
  {  // torch's float32 table (up to ~4e-4 from m23's): loaded as the model's state, so the output moves
    SafeTensorsFile f;
    for (const auto& [k, a] : w.tensors) {
      if (k != "sequence_pos_encoder.pe" && k != "embed_timestep.sequence_pos_encoder.pe") {
        f.add(k, a);
        continue;
      }
      std::vector<float> v = a.to_float();
      for (size_t i = 0; i < v.size(); ++i) v[i] += (i % 7 == 3) ? 2.44e-4f : 0.0f;
      f.add(k, HostArray::from_values<float>(a.shape, v));
    }
    write_safetensors(dir / "pe_f32.safetensors", f);
    const CliRun r0 = bench(forward_args("mv", kDir / "mv__weights.safetensors", in, dir / "o0.safetensors"));
    const CliRun r1 = bench(forward_args("mv", dir / "pe_f32.safetensors", in, dir / "o1.safetensors"));
    INFO("stderr: ", r1.err);
    REQUIRE(r0.code == 0);
    REQUIRE(r1.code == 0);
    const m23::Tensor o0 = load_safetensors(dir / "o0.safetensors").at("x0");
    const m23::Tensor o1 = load_safetensors(dir / "o1.safetensors").at("x0");
    const double d = m23::testing::max_abs_diff(o0, o1);
    CHECK(d > 0);
    CHECK(d < 1e-2);
  }
  {  // the two copies of the table differ
    SafeTensorsFile f;
    for (const auto& [k, a] : w.tensors) {
      if (k != "embed_timestep.sequence_pos_encoder.pe") {
        f.add(k, a);
        continue;
      }
      std::vector<float> v = a.to_float();
      v[5] += 1e-4f;
      f.add(k, HostArray::from_values<float>(a.shape, v));
    }
    write_safetensors(dir / "pe2.safetensors", f);
    refused(forward_args("mv", dir / "pe2.safetensors", in, out), "is not the same table as");
  }
  // The 2D model's weights for the mv model (no mv_* keys), and the other way round.
  refused(forward_args("mv", kDir / "2d__weights.safetensors", kDir / "2d__inputs.safetensors", out),
          "--model mv, but the weights are a 2D denoiser");
  refused(forward_args("2d", kDir / "mv__weights.safetensors", in, out),
          "--model 2d, but the weights are a multi-view denoiser");
  {  // t as float, and a length beyond the frames
    const SafeTensorsFile good = read_safetensors(in);
    SafeTensorsFile f;
    for (const auto& [k, a] : good.tensors) f.add(k, k == "t" ? HostArray::zeros(DType::F32, a.shape) : a);
    write_safetensors(dir / "t.safetensors", f);
    refused(forward_args("mv", kDir / "mv__weights.safetensors", dir / "t.safetensors", out),
            "'t' must be 1-D int64");
  }
  refused(forward_args("mv", dir / "absent.safetensors", in, out), "absent.safetensors");
  const CliRun bad_model = bench(forward_args("3d", kDir / "mv__weights.safetensors", in, out));
  CHECK(bad_model.code != 0);
}

TEST_CASE("m23-bench: --list and --help") {
  const CliRun list = bench("--list");
  CHECK(list.code == 0);
  CHECK(list.out.find("gemm") != std::string::npos);
  const CliRun help = bench("forward --help");
  CHECK(help.code == 0);
  CHECK(help.out.find("--checkpoint") != std::string::npos);
}
