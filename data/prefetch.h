#pragma once
// Prefetcher<T>: background worker threads preparing items make(first), make(first + 1), ... ahead
// of the consumer, at most `depth` items beyond the one next() waits for. Items come out in index
// order whatever thread made them, so when make(i) is a pure function of i the stream is the same
// for any thread count or depth (the batcher's determinism rests on this).
//
// Errors: an exception thrown by make(i) is stored and rethrown by the next() that reaches item i,
// as m23::Error (other exception types are wrapped into one), never std::terminate; the workers go
// on with later items. Shutdown: the destructor stops the workers, wakes them and joins them (a
// worker finishes the item it is making first); no thread outlives the Prefetcher.
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <thread>
#include <utility>
#include <vector>

#include "tensor/error.h"

namespace m23::data {

template <class T>
class Prefetcher {
 public:
  Prefetcher(std::function<T(int64_t)> make, int64_t first, int threads, int depth)
      : make_(std::move(make)), claim_(first), out_(first), depth_(depth) {
    M23_CHECK(threads >= 1 && depth >= 1, "Prefetcher: threads {} and depth {} must be >= 1", threads, depth);
    try {
      for (int t = 0; t < threads; ++t) workers_.emplace_back([this] { work(); });
    } catch (const std::system_error& e) {
      stop_and_join();
      throw Error(fmt::format("Prefetcher: cannot start a worker thread: {}", e.what()));
    }
  }
  ~Prefetcher() { stop_and_join(); }
  Prefetcher(const Prefetcher&) = delete;
  Prefetcher& operator=(const Prefetcher&) = delete;

  // The next item in index order; blocks until a worker has made it. Rethrows its error.
  T next() {
    std::unique_lock<std::mutex> lock(m_);
    cv_.wait(lock, [&] { return ready_.count(out_) > 0; });
    Slot slot = std::move(ready_.at(out_));
    ready_.erase(out_);
    ++out_;
    lock.unlock();
    cv_.notify_all();  // room for one more item ahead
    if (slot.error) {
      try {
        std::rethrow_exception(slot.error);
      } catch (const Error&) {
        throw;
      } catch (const std::exception& e) {
        throw Error(fmt::format("prefetch worker: {}", e.what()));
      } catch (...) {
        throw Error("prefetch worker: unknown exception");
      }
    }
    return std::move(*slot.value);
  }

  // Index of the item the next call to next() returns.
  int64_t position() const {
    std::lock_guard<std::mutex> lock(m_);
    return out_;
  }

 private:
  struct Slot {
    std::optional<T> value;
    std::exception_ptr error;
  };

  void work() {
    for (;;) {
      int64_t index = 0;
      {
        std::unique_lock<std::mutex> lock(m_);
        cv_.wait(lock, [&] { return stop_ || claim_ < out_ + depth_; });
        if (stop_) return;
        index = claim_++;
      }
      Slot slot;
      try {
        slot.value.emplace(make_(index));
      } catch (...) {
        slot.error = std::current_exception();
      }
      {
        std::lock_guard<std::mutex> lock(m_);
        ready_.emplace(index, std::move(slot));
      }
      cv_.notify_all();
    }
  }

  void stop_and_join() {
    {
      std::lock_guard<std::mutex> lock(m_);
      stop_ = true;
    }
    cv_.notify_all();
    for (auto& t : workers_)
      if (t.joinable()) t.join();
    workers_.clear();
  }

  std::function<T(int64_t)> make_;
  mutable std::mutex m_;
  std::condition_variable cv_;
  std::map<int64_t, Slot> ready_;
  int64_t claim_, out_;
  int depth_;
  bool stop_ = false;
  std::vector<std::thread> workers_;
};

}  // namespace m23::data
