#pragma once
// Checks every m23 tool applies to its command line before parsing it.
//   require_finite_numbers(app): every floating-point option of the app and of its subcommands
//   refuses NaN, infinities and values beyond double's range ("--fps nan", "--azimuth inf",
//   "--lr 1e999"), which CLI11's converters accept and its range checks let through (a NaN
//   compares false with both bounds), and every integer option values that do not fit 64 bits.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>

namespace m23::apps {

// Passes what does not read as a number (CLI11's conversion then reports it as it does).
inline std::string finite_number_error(const std::string& s) {
  if (s.empty()) return {};
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end == s.c_str() || *end != '\0') return {};
  if (errno == ERANGE && std::isinf(v))
    return "must be a finite number, got '" + s + "' (beyond double's range)";
  if (!std::isfinite(v)) return "must be a finite number, got '" + s + "'";
  return {};
}

// CLI11's PositiveNumber / NonNegativeNumber, but NaN and infinities are refused with a sentence
// (CLI11's say "Value inf not in range 0.000000 to 1797693134862315708145...").
inline std::string sign_error(const std::string& s, bool zero_ok) {
  if (std::string e = finite_number_error(s); !e.empty()) return e;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end == s.c_str() || *end != '\0') return {};  // not a number: CLI11's conversion says so
  if (zero_ok ? v >= 0 : v > 0) return {};
  return std::string("must be ") + (zero_ok ? ">= 0" : "> 0") + ", got '" + s + "'";
}
inline const CLI::Validator kPositive([](std::string& s) { return sign_error(s, false); }, "> 0", "positive");
inline const CLI::Validator kNonNegative([](std::string& s) { return sign_error(s, true); }, ">= 0",
                                         "non-negative");

// Integers past 64 bits, which CLI11 clamps ("--seed 18446744073709551616" became 2^64 - 1), and
// negative values for unsigned options (which it wraps or refuses depending on the type).
inline std::string integer_error(const std::string& s, bool is_unsigned) {
  if (s.empty()) return {};
  const char* b = s.c_str();
  const char* e = b + s.size();
  const char* digits = (*b == '+' || *b == '-') ? b + 1 : b;
  if (digits == e || !std::all_of(digits, e, [](char c) { return c >= '0' && c <= '9'; }))
    return {};  // not a plain decimal integer: CLI11's conversion judges it
  if (is_unsigned && *b == '-') return "must be >= 0, got '" + s + "'";
  if (is_unsigned) {
    uint64_t v = 0;
    const auto r = std::from_chars(digits, e, v);
    if (r.ec == std::errc::result_out_of_range)
      return "'" + s + "' is out of range (at most 18446744073709551615)";
  } else {
    int64_t v = 0;
    const auto r = std::from_chars(*b == '+' ? b + 1 : b, e, v);
    if (r.ec == std::errc::result_out_of_range) return "'" + s + "' is out of range for a 64-bit integer";
  }
  return {};
}

inline void require_finite_numbers(CLI::App& app) {
  const CLI::Validator finite([](std::string& s) { return finite_number_error(s); }, "", "finite");
  const CLI::Validator whole_signed([](std::string& s) { return integer_error(s, false); }, "", "int64");
  const CLI::Validator whole_unsigned([](std::string& s) { return integer_error(s, true); }, "", "uint64");
  for (CLI::Option* o : app.get_options()) {
    const std::string type = o->get_type_name();
    if (type.find("FLOAT") != std::string::npos)
      o->check(finite);
    else if (type.find("UINT") != std::string::npos)
      o->check(whole_unsigned);
    else if (type.find("INT") != std::string::npos)
      o->check(whole_signed);
  }
  for (CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) require_finite_numbers(*sub);
}

}  // namespace m23::apps
