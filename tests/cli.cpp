#include "tests/cli.h"

#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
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

}  // namespace m23::testing
