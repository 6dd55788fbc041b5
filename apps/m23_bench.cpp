// m23-bench: times m23's kernels and layers case by case and prints one JSON line per case, in the
// format of the PyTorch peer (../shared/peer/torch_m23.py), so the two compare line by line
// (benchmarks/compare_peer.sh). Cases live in apps/bench/cases_*.cpp.
//   m23-bench --cases gemm,fma_peak --reps 7 --threads 2
//   m23-bench --list
#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include <algorithm>
#include <cstdio>
#include <set>
#include <string>
#include <vector>

#include "apps/bench/bench.h"
#include "apps/bench/forward.h"
#include "apps/cli_checks.h"
#include "apps/tool_main.h"
#include "tensor/error.h"
#include "tensor/threads.h"

namespace {

using m23::bench::Case;

std::vector<std::string> split_commas(const std::string& s) {
  std::vector<std::string> out;
  size_t start = 0;
  while (start <= s.size()) {
    const size_t end = std::min(s.find(',', start), s.size());
    std::string tok = s.substr(start, end - start);
    const size_t b = tok.find_first_not_of(" \t"), e = tok.find_last_not_of(" \t");
    if (b != std::string::npos) out.push_back(tok.substr(b, e - b + 1));
    start = end + 1;
  }
  return out;
}

// Each token is a group (all its cases) or a case name; cases keep registry order within a group
// and the order of the tokens across them, and none runs twice.
std::vector<const Case*> select_cases(const std::string& spec) {
  const auto& all = m23::bench::registry();
  std::vector<const Case*> out;
  std::set<const Case*> seen;
  const std::vector<std::string> tokens = split_commas(spec);
  M23_CHECK(!tokens.empty(), "--cases '{}': no case named", spec);
  for (const std::string& tok : tokens) {
    bool found = false;
    for (const Case& c : all)
      if (c.group == tok || c.name == tok) {
        found = true;
        if (seen.insert(&c).second) out.push_back(&c);
      }
    M23_CHECK(found, "unknown case or group '{}' (m23-bench --list shows them)", tok);
  }
  return out;
}

std::string all_groups() {
  std::string out;
  std::set<std::string> seen;
  for (const Case& c : m23::bench::registry())
    if (seen.insert(c.group).second) out += (out.empty() ? "" : ",") + c.group;
  return out;
}

int run(int argc, char** argv) {
  CLI::App app{"m23-bench: time m23 case by case; one JSON line per case, like ../shared/peer/torch_m23.py"};
  m23::bench::Options opt;
  std::string cases = all_groups();
  bool list = false;
  app.add_option("--cases", cases, "comma-separated groups (gemm, ...) and/or case names")
      ->capture_default_str();
  app.add_option("--reps", opt.reps, "timed repetitions per case")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
  app.add_option("--warmup", opt.warmup, "untimed repetitions before them")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000000));
  app.add_option("--threads", opt.threads, "OpenMP threads")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  app.add_flag("--list", list, "print the case names (with their group) and exit");
  m23::bench::ForwardArgs fwd;
  CLI::App* forward = app.add_subcommand(
      "forward",
      "one forward pass of a denoiser from published-name weights (checks the port against PyTorch)");
  forward->add_option("--model", fwd.model, "2d (MDM2D) or mv (MDM2DMV)")
      ->capture_default_str()
      ->check(CLI::IsMember({"2d", "mv"}));
  forward
      ->add_option("--checkpoint", fwd.checkpoint, "weights .safetensors under the published parameter names")
      ->required();
  forward->add_option("--inputs", fwd.inputs, "inputs .safetensors: x, t, text, text_len, length[, cam]")
      ->required();
  forward
      ->add_option("-o,--output", fwd.output, "output .safetensors with x0 (B, V, 44, F), written atomically")
      ->required();
  forward->add_option("--heads", fwd.heads, "attention heads (not stored in the weights)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  m23::apps::require_finite_numbers(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  if (*forward) {
    m23::set_num_threads(opt.threads);
    m23::bench::run_forward(fwd);
    return 0;
  }
  if (list) {
    for (const Case& c : m23::bench::registry()) std::printf("%s\t%s\n", c.name.c_str(), c.group.c_str());
    return 0;
  }
  const std::vector<const Case*> selected = select_cases(cases);
  m23::set_num_threads(opt.threads);
  for (const Case* c : selected) {
    const m23::bench::Result r = c->run(opt);
    std::printf("%s\n", m23::bench::format_record(c->name, r, opt.threads).c_str());
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return m23::apps::tool_main("m23-bench", run, argc, argv); }
