// Vocabulary of caption tokens (text/vocabulary.h).
#include "text/vocabulary.h"

#include <algorithm>
#include <fstream>
#include <map>
#include <sstream>

#include "tensor/error.h"
#include "tensor/io_common.h"
#include "text/tokenize.h"

namespace m23::text {
namespace {

constexpr std::string_view kHeader = "m23-vocabulary 1";
constexpr std::string_view kSpecials[] = {"<pad>", "<unk>", "<sos>", "<eos>"};

}  // namespace

Vocabulary::Vocabulary() {
  for (std::string_view s : kSpecials) add(std::string(s));
}

void Vocabulary::add(std::string token) {
  ids_.emplace(token, size());
  tokens_.push_back(std::move(token));
}

Vocabulary Vocabulary::build(const std::vector<std::string>& captions, int64_t min_count) {
  M23_CHECK(min_count >= 1, "Vocabulary::build: min_count must be >= 1, got {}", min_count);
  std::map<std::string, int64_t> counts;  // ordered, so ties sort by byte order below
  for (const std::string& c : captions)
    for (std::string& t : tokenize(c)) ++counts[std::move(t)];
  std::vector<std::pair<std::string, int64_t>> words;
  for (auto& [w, n] : counts) {
    // A caption word spelled like a special token ("<unk>" splits into < unk >, so this cannot
    // happen through tokenize; kept as a guard for the invariant that specials are unique).
    bool special = false;
    for (std::string_view s : kSpecials) special |= (w == s);
    if (n >= min_count && !special) words.emplace_back(w, n);
  }
  std::stable_sort(words.begin(), words.end(),
                   [](const auto& a, const auto& b) { return a.second > b.second; });
  Vocabulary v;
  for (auto& [w, n] : words) v.add(w);
  return v;
}

int64_t Vocabulary::id(std::string_view token) const {
  const auto it = ids_.find(std::string(token));
  return it == ids_.end() ? kUnk : it->second;
}

const std::string& Vocabulary::token(int64_t id) const {
  M23_CHECK(id >= 0 && id < size(), "Vocabulary::token: id {} out of range [0, {})", id, size());
  return tokens_[static_cast<size_t>(id)];
}

EncodedCaption Vocabulary::encode(std::string_view caption, int64_t max_len) const {
  M23_CHECK(max_len >= 2, "Vocabulary::encode: max_len must be >= 2 (<sos> and <eos>), got {}", max_len);
  const std::vector<std::string> words = tokenize(caption);
  const size_t keep = std::min(words.size(), static_cast<size_t>(max_len - 2));
  EncodedCaption e;
  e.ids.reserve(keep + 2);
  e.ids.push_back(kSos);
  for (size_t i = 0; i < keep; ++i) e.ids.push_back(id(words[i]));
  e.ids.push_back(kEos);
  e.length = static_cast<int64_t>(e.ids.size());
  return e;
}

Vocabulary::Coverage Vocabulary::coverage(std::string_view caption, int64_t max_len) const {
  M23_CHECK(max_len >= 2, "Vocabulary::coverage: max_len must be >= 2 (<sos> and <eos>), got {}", max_len);
  const std::vector<std::string> words = tokenize(caption);
  Coverage c;
  c.words = static_cast<int64_t>(words.size());
  c.dropped = std::max<int64_t>(0, c.words - (max_len - 2));
  for (const std::string& w : words)
    if (id(w) == kUnk && std::find(c.unknown.begin(), c.unknown.end(), w) == c.unknown.end())
      c.unknown.push_back(w);
  return c;
}

std::string Vocabulary::to_text() const {
  std::string content(kHeader);
  content.push_back('\n');
  for (const std::string& t : tokens_) {
    content += t;
    content.push_back('\n');
  }
  return content;
}

void Vocabulary::save(const std::filesystem::path& path) const {
  const std::string content = to_text();
  io_detail::write_file_atomic(path, "Vocabulary::save", [&](io_detail::FileSink& sink) {
    sink.write(content.data(), content.size());
  });
}

Vocabulary Vocabulary::load(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  M23_CHECK(in, "Vocabulary::load: {}: cannot open", path.string());
  return read(in, path.string());
}

Vocabulary Vocabulary::from_text(const std::string& text, const std::string& source) {
  std::istringstream in(text);
  return read(in, source);
}

Vocabulary Vocabulary::read(std::istream& in, const std::string& name) {
  std::string line;
  int64_t line_no = 0;
  M23_CHECK(std::getline(in, line), "Vocabulary::load: {}:1: empty file (expected \"{}\")", name, kHeader);
  ++line_no;
  if (!line.empty() && line.back() == '\r') line.pop_back();
  M23_CHECK(line == kHeader, "Vocabulary::load: {}:1: header is \"{}\", expected \"{}\"", name, line,
            kHeader);
  Vocabulary v;
  v.tokens_.clear();
  v.ids_.clear();
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    M23_CHECK(!line.empty(), "Vocabulary::load: {}:{}: empty line (one token per line)", name, line_no);
    M23_CHECK(line.find_first_of(" \t\v\f\r") == std::string::npos,
              "Vocabulary::load: {}:{}: token \"{}\" contains whitespace", name, line_no, line);
    const auto it = v.ids_.find(line);
    M23_CHECK(it == v.ids_.end(), "Vocabulary::load: {}:{}: duplicate token \"{}\" (first at line {})", name,
              line_no, line, it == v.ids_.end() ? 0 : it->second + 2);
    const size_t index = v.tokens_.size();
    if (index < std::size(kSpecials))
      M23_CHECK(line == kSpecials[index],
                "Vocabulary::load: {}:{}: expected special token {} (id {}), got \"{}\"", name, line_no,
                kSpecials[index], index, line);
    for (size_t s = 0; s < std::size(kSpecials) && index >= std::size(kSpecials); ++s)
      M23_CHECK(line != kSpecials[s], "Vocabulary::load: {}:{}: special token {} out of place", name, line_no,
                line);
    v.add(line);
  }
  M23_CHECK(v.size() >= static_cast<int64_t>(std::size(kSpecials)),
            "Vocabulary::load: {}:{}: file ends before the 4 special tokens <pad> <unk> <sos> <eos>", name,
            line_no);
  return v;
}

}  // namespace m23::text
