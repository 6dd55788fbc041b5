#pragma once
// m23-eval --pose-test NAME / --gait on motion files (.npy joints (F, 22, 3), what m23-sample and the
// 3D layout's new_joints hold): eval/pose_tests.h per motion, the share passing with its Wilson
// 95% interval, the gait's means with 1.96·std/√n (the step length over the motions that step at
// least twice); a JSON summary with -o.
#include <string>
#include <vector>

namespace m23::apps {

struct MotionCheckArgs {
  std::string pose_test;  // a test name, or "" for --gait
  bool gait = false;
  std::vector<std::string> motions;  // .npy files or directories of them
  double fps = 0;                    // 0: each file's NAME.json "fps" (m23-sample), else an error
  std::string out;                   // JSON summary
};

// Prints one line per motion and the summary; returns 0. Errors (no motions, unreadable files, no
// frame rate) are m23::Error naming the file.
int run_motion_checks(const MotionCheckArgs& a);

}  // namespace m23::apps
