#pragma once
// A progress line for long work on stderr: "[#####.....] 120/1000 loss 0.234  3.2 it/s  ETA 4m35s".
// Redrawn in place on a terminal (at most 10 times a second); on a pipe or file one line every
// `every` steps, so that logs stay readable.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>

#include <fmt/format.h>

namespace m23::apps {

class Progress {
 public:
  Progress(std::string what, int64_t total, int64_t start = 0, int64_t every = 50)
      : what_(std::move(what)),
        total_(total),
        start_(start),
        every_(every),
        tty_(::isatty(2) != 0),
        t0_(std::chrono::steady_clock::now()) {}

  // `done` of `total` finished; `extra` is shown after the counts (e.g. "loss 0.234").
  void update(int64_t done, const std::string& extra = "") {
    const auto now = std::chrono::steady_clock::now();
    const double secs = std::chrono::duration<double>(now - t0_).count();
    const bool last = done >= total_;
    if (tty_) {
      if (!last && std::chrono::duration<double>(now - drawn_).count() < 0.1) return;
    } else if (!last && (done - start_) % every_ != 0) {
      return;
    }
    drawn_ = now;
    const double rate = secs > 0 ? double(done - start_) / secs : 0;
    const double eta = rate > 0 ? double(total_ - done) / rate : 0;
    constexpr int kWidth = 24;
    const int fill = total_ > 0 ? static_cast<int>(kWidth * double(done) / double(total_)) : kWidth;
    const std::string bar =
        std::string(static_cast<size_t>(fill), '#') + std::string(static_cast<size_t>(kWidth - fill), '.');
    std::fprintf(stderr, "%s%s [%s] %lld/%lld %s  %.2f it/s  %s %s%s", tty_ ? "\r" : "", what_.c_str(),
                 bar.c_str(), static_cast<long long>(done), static_cast<long long>(total_), extra.c_str(),
                 rate, last ? "took" : "ETA", duration(last ? secs : eta).c_str(),
                 tty_ && !last ? "   " : "\n");
    std::fflush(stderr);
  }

  static std::string duration(double s) {
    if (s < 60) return fmt::format("{:.0f}s", s);
    if (s < 3600) return fmt::format("{:.0f}m{:02.0f}s", std::floor(s / 60), std::fmod(s, 60));
    return fmt::format("{:.0f}h{:02.0f}m", std::floor(s / 3600), std::fmod(s / 60, 60));
  }

 private:
  std::string what_;
  int64_t total_, start_, every_;
  bool tty_;
  std::chrono::steady_clock::time_point t0_, drawn_{};
};

}  // namespace m23::apps
