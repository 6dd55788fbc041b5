// CLIP's text cleaning and split (text/clip_tokenizer.h, text/html_unescape.h) on any bytes: only
// invalid UTF-8 may be refused (and must be). Accepted: the cleaned text is UTF-8 without leading,
// trailing or doubled spaces, and the pieces of the split are exactly its characters other than
// spaces, in order.
#include <string>

#include "fuzz/harness.h"
#include "text/clip_tokenizer.h"
#include "text/utf8.h"

M23_FUZZ_TARGET({
  using m23::text::ClipTokenizer;
  const std::string text(reinterpret_cast<const char*>(data), size);
  if (m23::text::invalid_utf8_at(text)) {
    bool refused = false;
    try {
      (void)ClipTokenizer::clean(text);
    } catch (const m23::Error&) {
      refused = true;
    }
    M23_FUZZ_REQUIRE(refused);
    return 0;
  }
  const std::string c = ClipTokenizer::clean(text);
  M23_FUZZ_REQUIRE(!m23::text::invalid_utf8_at(c));
  M23_FUZZ_REQUIRE(c.empty() || (c.front() != ' ' && c.back() != ' '));
  M23_FUZZ_REQUIRE(c.find("  ") == std::string::npos);
  std::string joined;
  std::string bare;
  for (const std::string& p : ClipTokenizer::split(c)) {
    M23_FUZZ_REQUIRE(!p.empty());
    joined += p;
  }
  for (char ch : c)
    if (ch != ' ') bare += ch;
  M23_FUZZ_REQUIRE(joined == bare);
})
