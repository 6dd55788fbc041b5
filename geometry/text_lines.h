#pragma once
// Line-oriented text reading shared by the motion-file readers (BVH, ASF/AMC): the whole file as
// lines (LF or CRLF; bytes are never decoded, so Latin-1 comments pass through), each split into
// whitespace-separated tokens, with 1-based line numbers. Every problem is reported as
//   "<op>: <file>:<line>: <problem>"
// through TextLines::fail, so that a malformed file names the file and the line.
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace m23::geometry::detail {

struct TextLine {
  int64_t number = 0;                   // 1-based
  std::vector<std::string_view> words;  // whitespace-separated tokens (views into TextLines::text)
};

class TextLines {
 public:
  // `op` ("read_bvh") and `source` (the file name) prefix every error.
  TextLines(std::string text, std::string op, std::string source);
  // Reads the whole file; a missing or unreadable file is an error naming it.
  static TextLines from_file(const std::filesystem::path& path, std::string op);

  // Every line, empty ones included (words empty), in file order.
  const std::vector<TextLine>& lines() const { return lines_; }
  const std::string& source() const { return source_; }
  const std::string& op() const { return op_; }

  [[noreturn]] void fail(int64_t line, const std::string& problem) const;
  // A finite number (optional sign, decimals, exponent); anything else fails with `what`.
  double number(const TextLine& line, size_t word, std::string_view what) const;
  // A whole number in int64 range.
  int64_t integer(const TextLine& line, size_t word, std::string_view what) const;
  // A table (the TSV files of the datasets): the first non-empty line must be exactly `header`, and
  // every later non-empty line has header.size() fields; returns those rows in file order. A file
  // without the header line is an error ("empty file").
  std::vector<const TextLine*> table_rows(const std::vector<std::string_view>& header) const;

 private:
  std::string text_;
  std::string op_, source_;
  std::vector<TextLine> lines_;
};

// Parses a finite double from the whole token; false if it is not one.
bool parse_double(std::string_view token, double& out);

}  // namespace m23::geometry::detail
