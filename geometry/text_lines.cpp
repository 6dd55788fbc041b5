#include "geometry/text_lines.h"
#include "tensor/io_common.h"

#include <fmt/ranges.h>

#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

#include "tensor/error.h"

namespace m23::geometry::detail {

TextLines::TextLines(std::string text, std::string op, std::string source)
    : text_(std::move(text)), op_(std::move(op)), source_(std::move(source)) {
  const std::string_view all(text_);
  size_t pos = 0;
  int64_t number = 0;
  while (pos < all.size()) {
    size_t end = all.find('\n', pos);
    if (end == std::string_view::npos) end = all.size();
    TextLine line;
    line.number = ++number;
    size_t i = pos;
    while (i < end) {
      // Whitespace: space, tab, CR (of CRLF), vertical tab, form feed.
      while (i < end &&
             (all[i] == ' ' || all[i] == '\t' || all[i] == '\r' || all[i] == '\v' || all[i] == '\f'))
        ++i;
      const size_t start = i;
      while (i < end &&
             !(all[i] == ' ' || all[i] == '\t' || all[i] == '\r' || all[i] == '\v' || all[i] == '\f'))
        ++i;
      if (i > start) line.words.push_back(all.substr(start, i - start));
    }
    lines_.push_back(std::move(line));
    pos = end + 1;
  }
}

TextLines TextLines::from_file(const std::filesystem::path& path, std::string op) {
  std::string text = read_text_file_bounded(path, op);
  return TextLines(std::move(text), std::move(op), path.string());
}

void TextLines::fail(int64_t line, const std::string& problem) const {
  throw Error(fmt::format("{}: {}:{}: {}", op_, source_, line, problem));
}

bool parse_double(std::string_view token, double& out) {
  if (token.empty()) return false;
  if (token.front() == '+') token.remove_prefix(1);
  if (token.empty() || token.front() == '+') return false;
  const char* end = token.data() + token.size();
  const auto r = std::from_chars(token.data(), end, out, std::chars_format::general);
  return r.ec == std::errc() && r.ptr == end && std::isfinite(out);
}

double TextLines::number(const TextLine& line, size_t word, std::string_view what) const {
  if (word >= line.words.size()) fail(line.number, fmt::format("missing {}", what));
  double v = 0;
  if (!parse_double(line.words[word], v))
    fail(line.number, fmt::format("{} is not a finite number: '{}'", what, line.words[word]));
  return v;
}

int64_t TextLines::integer(const TextLine& line, size_t word, std::string_view what) const {
  if (word >= line.words.size()) fail(line.number, fmt::format("missing {}", what));
  const std::string_view t = line.words[word];
  int64_t v = 0;
  const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
  if (r.ec != std::errc() || r.ptr != t.data() + t.size())
    fail(line.number, fmt::format("{} is not a whole number: '{}'", what, t));
  return v;
}

std::vector<const TextLine*> TextLines::table_rows(const std::vector<std::string_view>& header) const {
  std::vector<const TextLine*> rows;
  bool first = true;
  for (const TextLine& l : lines_) {
    if (l.words.empty()) continue;
    if (first) {
      if (l.words != header) fail(l.number, fmt::format("header must be '{}'", fmt::join(header, " ")));
      first = false;
      continue;
    }
    if (l.words.size() != header.size())
      fail(l.number, fmt::format("{} fields, expected {}", l.words.size(), header.size()));
    rows.push_back(&l);
  }
  if (first) fail(1, "empty file");
  return rows;
}

}  // namespace m23::geometry::detail
