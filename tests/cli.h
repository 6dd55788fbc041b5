#pragma once
// The command-line tools as people run them (the test_cli_*.cpp suites): run one, capture what it
// writes and its exit code.
//
//   const CliRun r = run_cli(M23_DATA_EXE, "--threads 2 features " + quote(in) + " -o " + quote(out));
//   CHECK(r.code == 0);
//   CHECK(r.err.find("...") != std::string::npos);
#include <filesystem>
#include <string>

namespace m23::testing {

struct CliRun {
  int code = -1;         // the exit status; -1 if the tool did not exit normally (a signal)
  std::string out, err;  // all it wrote to stdout and to stderr
};

// Runs `'exe' args` through the shell: `args` go as they are (quote paths with quote()), stdin is
// the test's, stdout and stderr are captured in temporary files that are removed afterwards.
CliRun run_cli(const std::filesystem::path& exe, const std::string& args);

// `p` in single quotes, for a shell command line.
std::string quote(const std::filesystem::path& p);

}  // namespace m23::testing
