// The line-oriented text files of the datasets. The first byte of the input picks the reader, the
// rest is the file:
//   0  captions (data/layout.h parse_captions: HumanML3D's caption#tokens#start#end lines)
//   1  AMC labels (data/import_amc.h parse_amc_labels: KEY<TAB>caption... TSV)
//   2  Bandai-Namco's clips.tsv (data/import_bandai.h parse_bandai_clips)
//   3  a vocabulary (text/vocabulary.h from_text: the word list a checkpoint carries)
//   4  numbers and integers of a table (geometry/text_lines.h, under every reader above)
// Accepted: the fields each reader promises (finite times in order, positive frames and rates,
// words without whitespace, a vocabulary that reads back the same).
#include <cmath>

#include "data/import_amc.h"
#include "data/import_bandai.h"
#include "data/layout.h"
#include "fuzz/harness.h"
#include "geometry/text_lines.h"
#include "text/vocabulary.h"

M23_FUZZ_TARGET({
  if (size == 0) return 0;
  std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  switch (data[0] % 5) {
    case 0: {
      for (const m23::data::Caption& c : m23::data::parse_captions(text, "fuzz.txt")) {
        M23_FUZZ_REQUIRE(std::isfinite(c.start) && std::isfinite(c.end));
        M23_FUZZ_REQUIRE(c.text.find('\n') == std::string::npos);
      }
      break;
    }
    case 1: {
      for (const auto& [key, captions] : m23::data::parse_amc_labels(text, "fuzz.tsv")) {
        M23_FUZZ_REQUIRE(!key.empty() && !captions.empty());
        for (const std::string& c : captions) M23_FUZZ_REQUIRE(!c.empty());
      }
      break;
    }
    case 2: {
      for (const m23::data::BandaiClipInfo& c : m23::data::parse_bandai_clips(text, "clips.tsv"))
        M23_FUZZ_REQUIRE(c.frames >= 1 && c.fps > 0 && std::isfinite(c.fps) && !c.file.empty());
      break;
    }
    case 3: {
      const m23::text::Vocabulary v = m23::text::Vocabulary::from_text(text, "fuzz vocabulary");
      M23_FUZZ_REQUIRE(v.size() >= 4);
      const m23::text::Vocabulary w = m23::text::Vocabulary::from_text(v.to_text(), "written back");
      M23_FUZZ_REQUIRE(w.size() == v.size() && w.to_text() == v.to_text());
      break;
    }
    case 4: {
      const m23::geometry::detail::TextLines t(std::move(text), "fuzz", "fuzz.txt");
      for (const auto& line : t.lines())
        for (size_t w = 0; w < line.words.size() && w < 4; ++w) {
          try {
            M23_FUZZ_REQUIRE(std::isfinite(t.number(line, w, "number")));
          } catch (const m23::Error&) {
          }
          try {
            (void)t.integer(line, w, "integer");
          } catch (const m23::Error&) {
          }
        }
      break;
    }
  }
})
