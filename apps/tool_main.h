#pragma once
// The main() of every m23 tool: runs the tool and turns an m23::Error (or any other exception)
// into one line "TOOL: error: ..." on stderr and exit code 1, never a crash or a stack trace.
//   int main(int argc, char** argv) { return m23::apps::tool_main("m23-data", run, argc, argv); }
#include <cstdio>
#include <exception>

namespace m23::apps {

template <class Run>
int tool_main(const char* tool, Run&& run, int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {  // m23::Error is one
    std::fprintf(stderr, "%s: error: %s\n", tool, e.what());
  }
  return 1;
}

}  // namespace m23::apps
