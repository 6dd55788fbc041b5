// m23-data: motion data tools (features, recovery, file formats, cameras, rendering). Each
// subcommand lives in apps/data/cmd_*.cpp and registers itself (apps/data/command.h).
//   m23-data --help             lists the subcommands
//   m23-data SUBCOMMAND --help  its options
#include <cstdio>

#include "apps/cli_checks.h"
#include "apps/data/command.h"
#include "apps/tool_main.h"
#include "tensor/error.h"
#include "tensor/threads.h"

namespace m23::data_cli {

std::vector<Command>& commands() {
  static std::vector<Command> all;
  return all;
}

Registrar::Registrar(std::string name, std::string description, Setup setup) {
  commands().push_back({std::move(name), std::move(description), std::move(setup)});
}

}  // namespace m23::data_cli

namespace {

int run(int argc, char** argv) {
  CLI::App app{"m23-data: motion data tools of m23 (HumanML3D features, motion files, cameras, rendering)"};
  int threads = 0;
  app.add_option("--threads", threads, "OpenMP threads (default: M23_THREADS or the number of cores)")
      ->check(CLI::Range(1, 1024));
  app.require_subcommand(1);
  for (const auto& c : m23::data_cli::commands()) c.setup(*app.add_subcommand(c.name, c.description));
  app.parse_complete_callback([&] {
    if (threads > 0) m23::set_num_threads(threads);
  });
  m23::apps::require_finite_numbers(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return m23::apps::tool_main("m23-data", run, argc, argv); }
