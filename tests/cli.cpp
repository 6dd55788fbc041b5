#include "tests/cli.h"

#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <system_error>

#include <fmt/format.h>

#include "tests/test_util.h"

namespace m23::testing {

std::string quote(const std::filesystem::path& p) { return fmt::format("'{}'", p.string()); }

CliRun run_cli(const std::filesystem::path& exe, const std::string& args) {
  static std::atomic<int> n{0};
  const std::filesystem::path base =
      std::filesystem::temp_directory_path() / fmt::format("m23_cli_{}_{}", ::getpid(), n++);
  const std::filesystem::path out = base.string() + ".out", err = base.string() + ".err";
  const std::string cmd = fmt::format("{} {} >{} 2>{}", quote(exe), args, quote(out), quote(err));
  const int status = std::system(cmd.c_str());
  CliRun r;
  r.code = status != -1 && WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  std::error_code ec;
  std::filesystem::remove(out, ec);
  std::filesystem::remove(err, ec);
  return r;
}

void record_refusal(const std::string& input_class, const std::filesystem::path& exe, const std::string& args,
                    const std::string& said, const std::filesystem::path& dir) {
  const char* table = std::getenv("M23_BAD_INPUT_TABLE");
  if (table == nullptr || *table == '\0') return;
  auto clean = [&](std::string s) {
    const std::string from = dir.string();
    for (size_t at; !from.empty() && (at = s.find(from)) != std::string::npos;)
      s.replace(at, from.size(), "DIR");
    for (char& c : s)
      if (c == '\t' || c == '\n' || c == '\r') c = ' ';
    while (!s.empty() && s.back() == ' ') s.pop_back();
    return s;
  };
  std::string first = said.substr(0, said.find('\n'));
  std::ofstream f(table, std::ios::app);
  f << clean(input_class) << '\t' << exe.filename().string() << ' ' << clean(args) << '\t' << clean(first)
    << '\n';
}

}  // namespace m23::testing
