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

// The bad-input table (docs/bad-input.md) is made of what the tests see: with M23_BAD_INPUT_TABLE
// set to a file, each call appends one row "input class<TAB>command<TAB>what the tool said" to it,
// `dir` (the test's temporary directory) replaced by DIR and the executable by its name, so that
// scripts/bad_input_table.sh can write the table from a test run. Without the variable: nothing.
void record_refusal(const std::string& input_class, const std::filesystem::path& exe, const std::string& args,
                    const std::string& said, const std::filesystem::path& dir);

}  // namespace m23::testing
