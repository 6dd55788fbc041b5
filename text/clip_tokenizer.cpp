#include "text/clip_tokenizer.h"

#include <fmt/format.h>
#include <unicode/locid.h>
#include <unicode/normalizer2.h>
#include <unicode/uchar.h>
#include <unicode/unistr.h>
#include <zlib.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>

#include "tensor/error.h"
#include "text/html_unescape.h"
#include "text/utf8.h"

namespace m23::text {

namespace {

constexpr int kMerges = 49152 - 256 - 2;  // the merges CLIP uses: lines 2 .. 48,895
constexpr uint64_t kMaxVocabBytes = uint64_t{64} << 20;

uint64_t pair_key(int32_t a, int32_t b) {
  return (static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) | static_cast<uint32_t>(b);
}

icu::UnicodeString to_icu(std::u32string_view s) {
  return icu::UnicodeString::fromUTF32(reinterpret_cast<const UChar32*>(s.data()),
                                       static_cast<int32_t>(s.size()));
}

std::u32string from_icu(const icu::UnicodeString& u) {
  UErrorCode st = U_ZERO_ERROR;
  std::u32string out(static_cast<size_t>(u.countChar32()), U'\0');
  u.toUTF32(reinterpret_cast<UChar32*>(out.data()), static_cast<int32_t>(out.size()), st);
  M23_CHECK(U_SUCCESS(st), "ClipTokenizer: ICU: {}", u_errorName(st));
  return out;
}

// Python's str.isspace: category Zs, or bidirectional class WS, B or S.
bool py_space(char32_t c) {
  if (u_charType(static_cast<UChar32>(c)) == U_SPACE_SEPARATOR) return true;
  const UCharDirection d = u_charDirection(static_cast<UChar32>(c));
  return d == U_WHITE_SPACE_NEUTRAL || d == U_BLOCK_SEPARATOR || d == U_SEGMENT_SEPARATOR;
}

bool letter(char32_t c) { return U_GET_GC_MASK(static_cast<UChar32>(c)) & U_GC_L_MASK; }
bool number(char32_t c) { return U_GET_GC_MASK(static_cast<UChar32>(c)) & U_GC_N_MASK; }

// Windows-1252 for the C1 controls U+0080-U+009F (the five it leaves undefined stay as they are).
constexpr std::array<char32_t, 32> kCp1252 = {0x20AC, 0x0081, 0x201A, 0x0192, 0x201E, 0x2026, 0x2020, 0x2021,
                                              0x02C6, 0x2030, 0x0160, 0x2039, 0x0152, 0x008D, 0x017D, 0x008F,
                                              0x0090, 0x2018, 0x2019, 0x201C, 0x201D, 0x2022, 0x2013, 0x2014,
                                              0x02DC, 0x2122, 0x0161, 0x203A, 0x0153, 0x009D, 0x017E, 0x0178};

const char32_t* ligature(char32_t c) {
  switch (c) {
    case 0x0132:
      return U"IJ";
    case 0x0133:
      return U"ij";
    case 0x0149:
      return U"\u02bcn";
    case 0x01C4:
      return U"D\u017d";
    case 0x01C5:
      return U"D\u017e";
    case 0x01C6:
      return U"d\u017e";
    case 0x01C7:
      return U"LJ";
    case 0x01C8:
      return U"Lj";
    case 0x01C9:
      return U"lj";
    case 0x01CA:
      return U"NJ";
    case 0x01CB:
      return U"Nj";
    case 0x01CC:
      return U"nj";
    case 0xFB00:
      return U"ff";
    case 0xFB01:
      return U"fi";
    case 0xFB02:
      return U"fl";
    case 0xFB03:
      return U"ffi";
    case 0xFB04:
      return U"ffl";
    case 0xFB05:
      return U"\u017ft";
    case 0xFB06:
      return U"st";
    default:
      return nullptr;
  }
}

bool control(char32_t c) {
  return c <= 0x08 || c == 0x0B || (c >= 0x0E && c <= 0x1F) || c == 0x7F || (c >= 0x206A && c <= 0x206F) ||
         c == 0xFEFF || (c >= 0xFFF9 && c <= 0xFFFC) || (c >= 0x1D173 && c <= 0x1D17A) ||
         (c >= 0xE0000 && c <= 0xE007F);
}

const icu::Normalizer2& normalizer(bool compat) {
  UErrorCode st = U_ZERO_ERROR;
  const icu::Normalizer2* n =
      compat ? icu::Normalizer2::getNFKCInstance(st) : icu::Normalizer2::getNFCInstance(st);
  M23_CHECK(U_SUCCESS(st) && n, "ClipTokenizer: ICU normalizer: {}", u_errorName(st));
  return *n;
}

// ftfy.fix_text's steps for text that is not mojibake (clip_tokenizer.h).
std::u32string fix_text(std::u32string_view in) {
  std::u32string s;
  s.reserve(in.size());
  // Terminal escapes: ESC [ (digits or ;)* letter.
  for (size_t i = 0; i < in.size();) {
    if (in[i] == 0x1B && i + 1 < in.size() && in[i + 1] == U'[') {
      size_t j = i + 2;
      while (j < in.size() && ((in[j] >= U'0' && in[j] <= U'9') || in[j] == U';')) ++j;
      if (j < in.size() && ((in[j] >= U'a' && in[j] <= U'z') || (in[j] >= U'A' && in[j] <= U'Z'))) {
        i = j + 1;
        continue;
      }
    }
    s.push_back(in[i++]);
  }
  std::u32string t;
  t.reserve(s.size());
  const icu::Normalizer2& nfkc = normalizer(true);
  for (char32_t c : s) {
    if (c >= 0x80 && c <= 0x9F) c = kCp1252[c - 0x80];
    if (const char32_t* l = ligature(c)) {
      t.append(l);
      continue;
    }
    if (c == 0x3000) {
      t.push_back(U' ');
      continue;
    }
    if (c >= 0xFF01 && c <= 0xFFEF) {
      UErrorCode st = U_ZERO_ERROR;
      const icu::UnicodeString n = nfkc.normalize(to_icu(std::u32string_view(&c, 1)), st);
      if (U_SUCCESS(st)) {
        t.append(from_icu(n));
        continue;
      }
    }
    if (c == 0x02BC || (c >= 0x2018 && c <= 0x201B)) c = U'\'';
    if (c >= 0x201C && c <= 0x201F) c = U'"';
    t.push_back(c);
  }
  std::u32string u;
  u.reserve(t.size());
  for (size_t i = 0; i < t.size(); ++i) {
    char32_t c = t[i];
    if (c == U'\r' && i + 1 < t.size() && t[i + 1] == U'\n') continue;  // \r\n -> \n
    if (c == U'\r' || c == 0x2028 || c == 0x2029 || c == 0x85) c = U'\n';
    if (control(c)) continue;
    u.push_back(c);
  }
  UErrorCode st = U_ZERO_ERROR;
  const icu::UnicodeString n = normalizer(false).normalize(to_icu(u), st);
  M23_CHECK(U_SUCCESS(st), "ClipTokenizer: NFC: {}", u_errorName(st));
  return from_icu(n);
}

std::u32string strip(std::u32string_view s) {
  size_t b = 0, e = s.size();
  while (b < e && py_space(s[b])) ++b;
  while (e > b && py_space(s[e - 1])) --e;
  return std::u32string(s.substr(b, e - b));
}

// Simple case folding, as the split pattern's IGNORECASE compares characters.
char32_t fold(char32_t c) {
  return static_cast<char32_t>(u_foldCase(static_cast<UChar32>(c), U_FOLD_CASE_DEFAULT));
}

// Whether `lit` (ASCII) matches s at i under case folding.
bool match_at(std::u32string_view s, size_t i, std::u32string_view lit) {
  if (s.size() - i < lit.size()) return false;
  for (size_t k = 0; k < lit.size(); ++k)
    if (fold(s[i + k]) != fold(lit[k])) return false;
  return true;
}

}  // namespace

std::string ClipTokenizer::clean(std::string_view text) {
  check_utf8(text, "CLIP tokenizer: the text");
  std::u32string s = fix_text(to_utf32(text));
  s = html_unescape(html_unescape(s));
  s = strip(s);
  std::u32string w;
  w.reserve(s.size());
  for (size_t i = 0; i < s.size();) {
    if (py_space(s[i])) {
      while (i < s.size() && py_space(s[i])) ++i;
      w.push_back(U' ');
    } else {
      w.push_back(s[i++]);
    }
  }
  w = strip(w);
  icu::UnicodeString u = to_icu(w);
  u.toLower(icu::Locale::getRoot());
  return to_utf8(from_icu(u));
}

std::vector<std::string> ClipTokenizer::split(std::string_view cleaned) {
  check_utf8(cleaned, "CLIP tokenizer: the text");
  const std::u32string s = to_utf32(cleaned);
  static constexpr std::u32string_view kAlternatives[] = {
      U"<|startoftext|>", U"<|endoftext|>", U"'s", U"'t", U"'re", U"'ve", U"'m", U"'ll", U"'d"};
  std::vector<std::string> out;
  for (size_t i = 0; i < s.size();) {
    bool done = false;
    for (std::u32string_view lit : kAlternatives)
      if (match_at(s, i, lit)) {
        out.push_back(to_utf8(s.substr(i, lit.size())));
        i += lit.size();
        done = true;
        break;
      }
    if (done) continue;
    size_t j = i;
    if (letter(s[i])) {
      while (j < s.size() && letter(s[j])) ++j;
    } else if (number(s[i])) {
      j = i + 1;
    } else if (!py_space(s[i])) {
      while (j < s.size() && !py_space(s[j]) && !letter(s[j]) && !number(s[j])) ++j;
    } else {
      ++i;  // white space between pieces
      continue;
    }
    out.push_back(to_utf8(s.substr(i, j - i)));
    i = j;
  }
  return out;
}

namespace {

// A file's bytes (gunzipped if gzip), at most kMaxVocabBytes.
std::string read_vocab_text(const std::filesystem::path& path) {
  const std::string src = path.string();
  std::error_code ec;
  M23_CHECK(std::filesystem::is_regular_file(path, ec), "ClipTokenizer: {}: no such file", src);
  gzFile f = gzopen(src.c_str(), "rb");  // reads gzip, and plain text as it is
  M23_CHECK(f, "ClipTokenizer: {}: cannot open", src);
  std::string text;
  std::array<char, 1 << 16> buf;
  while (true) {
    const int n = gzread(f, buf.data(), static_cast<unsigned>(buf.size()));
    if (n < 0) {
      int code = 0;
      const std::string why = gzerror(f, &code);
      gzclose(f);
      throw Error(fmt::format("ClipTokenizer: {}: cannot read: {}", src, why));
    }
    if (n == 0) break;
    text.append(buf.data(), static_cast<size_t>(n));
    if (text.size() > kMaxVocabBytes) {
      gzclose(f);
      throw Error(fmt::format("ClipTokenizer: {}: more than {} MB of text: not a CLIP vocabulary", src,
                              kMaxVocabBytes >> 20));
    }
  }
  gzclose(f);
  return text;
}

}  // namespace

ClipTokenizer::ClipTokenizer(const std::filesystem::path& vocab) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path json, merges;
  if (fs::is_directory(vocab, ec)) {
    json = vocab / "vocab.json";
    merges = vocab / "merges.txt";
  } else if (vocab.filename() == "vocab.json" || vocab.filename() == "merges.txt") {
    json = vocab.parent_path() / "vocab.json";
    merges = vocab.parent_path() / "merges.txt";
  }
  if (!json.empty()) {
    M23_CHECK(fs::is_regular_file(json, ec) && fs::is_regular_file(merges, ec),
              "ClipTokenizer: {}: Hugging Face's tokenizer needs vocab.json and merges.txt side by side",
              vocab.string());
    *this = from_hf(read_vocab_text(json), read_vocab_text(merges), json.string());
    return;
  }
  *this = from_merges(read_vocab_text(vocab), vocab.string());
}

ClipTokenizer ClipTokenizer::from_hf(std::string_view vocab_json, std::string_view merges_txt,
                                     std::string_view source) {
  ClipTokenizer t = from_merges(merges_txt, source);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(vocab_json);
  } catch (const nlohmann::json::exception& e) {
    throw Error(fmt::format("ClipTokenizer: {}: not JSON: {}", source, e.what()));
  }
  M23_CHECK(j.is_object(), "ClipTokenizer: {}: not a JSON object of symbol -> id", source);
  M23_CHECK(j.size() == t.vocab_.size(), "ClipTokenizer: {}: {} entries; CLIP's vocabulary has {}", source,
            j.size(), t.vocab_.size());
  for (const auto& item : j.items()) {
    const std::string sym = item.key();
    const nlohmann::json& id = item.value();
    if (id.is_number_integer() && id.get<int64_t>() >= 0 &&
        id.get<int64_t>() < static_cast<int64_t>(t.vocab_.size()) &&
        t.vocab_[static_cast<size_t>(id.get<int64_t>())] == sym)
      continue;
    std::string want = "none (not a symbol of these merges)";
    for (size_t k = 0; k < t.vocab_.size(); ++k)
      if (t.vocab_[k] == sym) {
        want = std::to_string(k);
        break;
      }
    throw Error(fmt::format("ClipTokenizer: {}: '{}' -> {}, where the merges give it id {}", source, sym,
                            id.dump(), want));
  }
  return t;
}

ClipTokenizer ClipTokenizer::from_merges(std::string_view text, std::string_view source) {
  ClipTokenizer t;
  // GPT-2's byte symbols: printable bytes stand for themselves, the others for U+0100 + n.
  std::vector<int> bs;
  for (int b = '!'; b <= '~'; ++b) bs.push_back(b);
  for (int b = 0xA1; b <= 0xAC; ++b) bs.push_back(b);
  for (int b = 0xAE; b <= 0xFF; ++b) bs.push_back(b);
  std::vector<char32_t> cs(bs.begin(), bs.end());
  for (int b = 0, n = 0; b < 256; ++b)
    if (std::find(bs.begin(), bs.begin() + 188, b) == bs.begin() + 188) {
      bs.push_back(b);
      cs.push_back(static_cast<char32_t>(256 + n++));
    }
  t.byte_id_.assign(256, 0);
  for (size_t k = 0; k < 256; ++k) {
    t.byte_id_[static_cast<size_t>(bs[k])] = static_cast<int32_t>(k);
    std::string sym;
    append_utf8(sym, cs[k]);
    t.vocab_.push_back(sym);
  }
  for (size_t k = 0; k < 256; ++k) t.vocab_.push_back(t.vocab_[k] + "</w>");
  // The merges, in rank order.
  std::vector<std::pair<std::string, std::string>> merges;
  size_t pos = text.find('\n');
  M23_CHECK(pos != std::string_view::npos, "ClipTokenizer: {}: no version line", source);
  ++pos;
  for (int line = 2; static_cast<int>(merges.size()) < kMerges; ++line) {
    M23_CHECK(pos < text.size(), "ClipTokenizer: {}: {} merges, fewer than the {} CLIP uses", source,
              merges.size(), kMerges);
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view l = text.substr(pos, end - pos);
    pos = end + 1;
    const size_t sp = l.find(' ');
    M23_CHECK(sp != std::string_view::npos && sp > 0 && sp + 1 < l.size() &&
                  l.find(' ', sp + 1) == std::string_view::npos,
              "ClipTokenizer: {}: line {}: not a merge (two symbols separated by one space): '{}'", source,
              line, std::string(l.substr(0, 60)));
    merges.emplace_back(std::string(l.substr(0, sp)), std::string(l.substr(sp + 1)));
  }
  for (const auto& [a, b] : merges) t.vocab_.push_back(a + b);
  t.vocab_.push_back("<|startoftext|>");
  t.vocab_.push_back("<|endoftext|>");
  // A symbol's id is its last position in the table (a Python dict built from it).
  std::unordered_map<std::string, int32_t> id;
  for (size_t k = 0; k < t.vocab_.size(); ++k) id[t.vocab_[k]] = static_cast<int32_t>(k);
  for (size_t k = 0; k < 256; ++k) t.byte_id_[static_cast<size_t>(bs[k])] = id.at(t.vocab_[k]);
  for (size_t r = 0; r < merges.size(); ++r) {
    const auto a = id.find(merges[r].first);
    const auto b = id.find(merges[r].second);
    M23_CHECK(a != id.end() && b != id.end(),
              "ClipTokenizer: {}: merge {} ('{} {}') names a symbol no earlier merge made", source, r + 1,
              merges[r].first, merges[r].second);
    const uint64_t key = pair_key(a->second, b->second);
    t.rank_[key] = static_cast<int32_t>(r);
    t.merged_[key] = id.at(merges[r].first + merges[r].second);
  }
  return t;
}

std::vector<int64_t> ClipTokenizer::bpe(std::string_view piece) const {
  if (piece == "<|startoftext|>") return {kStartOfText};
  if (piece == "<|endoftext|>") return {kEndOfText};
  std::vector<int32_t> w;
  w.reserve(piece.size());
  for (char c : piece) w.push_back(byte_id_[static_cast<unsigned char>(c)]);
  if (w.empty()) return {};
  // The last symbol with "</w>": the "</w>" form of byte symbol k is id 256 + k.
  w.back() = 256 + byte_id_[static_cast<unsigned char>(piece.back())];
  std::vector<int32_t> next;
  while (w.size() > 1) {
    int32_t best = INT32_MAX;
    uint64_t best_key = 0;
    for (size_t i = 0; i + 1 < w.size(); ++i) {
      const auto it = rank_.find(pair_key(w[i], w[i + 1]));
      if (it != rank_.end() && it->second < best) {
        best = it->second;
        best_key = it->first;
      }
    }
    if (best == INT32_MAX) break;
    const auto a = static_cast<int32_t>(best_key >> 32);
    const auto b = static_cast<int32_t>(best_key & 0xffffffffu);
    const int32_t m = merged_.at(best_key);
    next.clear();
    for (size_t i = 0; i < w.size();) {
      if (w[i] == a && i + 1 < w.size() && w[i + 1] == b) {
        next.push_back(m);
        i += 2;
      } else {
        next.push_back(w[i++]);
      }
    }
    w.swap(next);
  }
  return {w.begin(), w.end()};
}

std::vector<int64_t> ClipTokenizer::encode(std::string_view text) const {
  std::vector<int64_t> ids;
  for (const std::string& piece : split(clean(text))) {
    const std::vector<int64_t> p = bpe(piece);
    ids.insert(ids.end(), p.begin(), p.end());
  }
  return ids;
}

std::vector<int64_t> ClipTokenizer::tokenize(std::string_view text, bool truncate, int context,
                                             std::string_view what, bool* truncated) const {
  M23_CHECK(context >= 2, "ClipTokenizer::tokenize: a context of {} (at least 2)", context);
  std::vector<int64_t> ids{kStartOfText};
  const std::vector<int64_t> body = encode(text);
  ids.insert(ids.end(), body.begin(), body.end());
  ids.push_back(kEndOfText);
  const auto n = static_cast<size_t>(context);
  if (truncated) *truncated = ids.size() > n;
  if (ids.size() > n) {
    M23_CHECK(
        truncate,
        "{}: {} tokens with start- and end-of-text, more than CLIP's context of {} (--truncate cuts it)",
        what, ids.size(), context);
    ids.resize(n);
    ids.back() = kEndOfText;
  }
  ids.resize(n, 0);
  return ids;
}

const std::string& ClipTokenizer::token(int64_t id) const {
  M23_CHECK(id >= 0 && id < static_cast<int64_t>(vocab_.size()),
            "ClipTokenizer: id {} outside the vocabulary of {}", id, vocab_.size());
  return vocab_[static_cast<size_t>(id)];
}

}  // namespace m23::text
