#pragma once
// Checks every m23 tool applies to its command line before parsing it.
//   require_finite_numbers(app): every floating-point option of the app and of its subcommands
//   refuses NaN, infinities and values beyond double's range ("--fps nan", "--azimuth inf",
//   "--lr 1e999"), which CLI11's converters accept and its range checks let through (a NaN
//   compares false with both bounds).
#include <CLI/CLI.hpp>
#include <cerrno>
#include <cmath>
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

inline void require_finite_numbers(CLI::App& app) {
  const CLI::Validator finite([](std::string& s) { return finite_number_error(s); }, "", "finite");
  for (CLI::Option* o : app.get_options())
    if (o->get_type_name().find("FLOAT") != std::string::npos) o->check(finite);
  for (CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) require_finite_numbers(*sub);
}

}  // namespace m23::apps
