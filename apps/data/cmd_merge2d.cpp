// m23-data merge2d A B [C ...] -o OUT: several 2D layouts -> one (data/merge2d.h): the joint set
// kept when all agree, else every clip mapped to smpl22 with the missing joints at confidence 0;
// splits kept; names must be unique; the licences listed per source.
#include <fmt/format.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "apps/data/command.h"
#include "data/merge2d.h"

namespace {

using namespace m23;

struct Merge2DArgs {
  std::vector<std::string> in;
  std::string out;
};

const data_cli::Registrar kMerge2D(
    "merge2d", "several 2D layouts -> one (mixed joint sets mapped to smpl22 with confidence masks)",
    [](CLI::App& sub) {
      auto a = std::make_shared<Merge2DArgs>();
      sub.footer(
          "Mixed joint sets are mapped to smpl22 as the trainer maps them (joints a set lacks get "
          "confidence 0);\n"
          "frame rates must agree; clip names must be unique; each input's splits are kept; licence.txt "
          "lists\n"
          "every source's licence.");
      sub.add_option("IN", a->in, "2D dataset directories (meta.json layout), two or more")
          ->required()
          ->expected(2, -1);
      sub.add_option("-o,--output", a->out, "2D dataset directory to create (must not exist or be empty)")
          ->required();
      sub.callback([a] {
        std::vector<std::filesystem::path> in(a->in.begin(), a->in.end());
        const data::Imported2D d = data::merge2d(in);
        data::write_imported(a->out, d);
        fmt::print("{} -> {} (train {}, val {}, test {}; joint set {})\n", d.summary.line("merge2d"), a->out,
                   d.splits.train.size(), d.splits.val.size(), d.splits.test.size(),
                   d.clips.empty() ? "-" : geometry::keypoint_set_name(d.clips[0].keypoints.set));
      });
    });

}  // namespace
