#pragma once
// m23-data's subcommands register themselves, one file each (apps/data/cmd_*.cpp), so that an area
// adds a command without touching the others:
//
//   const m23::data_cli::Registrar kFeatures("features", "joints (F,22,3) .npy -> 263-dim features",
//       [](CLI::App& sub) {
//         auto in = std::make_shared<std::string>();
//         sub.add_option("IN", *in, "input .npy")->required();
//         sub.callback([in] { ... });   // throws m23::Error on bad input
//       });
//
// setup() adds the options and the callback to the subcommand; the callback does the work and
// throws m23::Error (with the file and what is wrong) on bad input, which main turns into one line
// on stderr and exit code 1. Outputs are written atomically or not at all.
#include <CLI/CLI.hpp>

#include <functional>
#include <string>
#include <vector>

namespace m23::data_cli {

using Setup = std::function<void(CLI::App& sub)>;

struct Command {
  std::string name, description;
  Setup setup;
};

// Every registered command, in registration order.
std::vector<Command>& commands();

struct Registrar {
  Registrar(std::string name, std::string description, Setup setup);
};

}  // namespace m23::data_cli
