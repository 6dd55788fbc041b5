#include "data/stager.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <atomic>

#include "tensor/error.h"

namespace m23::data {

namespace fs = std::filesystem;

StagingDir::StagingDir(const fs::path& dir, std::string_view op) : op_(op) {
  M23_CHECK(!dir.empty(), "{}: empty output directory", op);
  final_ = fs::absolute(dir).lexically_normal();
  if (final_.filename().empty()) final_ = final_.parent_path();  // "out/" -> "out"
  std::error_code ec;
  if (fs::exists(final_, ec)) {
    M23_CHECK(fs::is_directory(final_, ec), "{}: {}: exists and is not a directory (nothing was written)", op,
              final_.string());
    M23_CHECK(fs::is_empty(final_, ec),
              "{}: {}: exists and is not empty (refusing to write a dataset into what is not an empty "
              "directory; nothing was written)",
              op, final_.string());
  }
  static std::atomic<int> counter{0};
  tmp_ = final_;
  tmp_ += fmt::format(".tmp.{}.{}", static_cast<long>(::getpid()), counter++);
  fs::remove_all(tmp_, ec);  // a leftover of a killed process with the same pid
  fs::create_directories(tmp_, ec);
  M23_CHECK(!ec, "{}: {}: cannot create: {}", op, tmp_.string(), ec.message());
}

StagingDir::~StagingDir() {
  if (committed_) return;
  std::error_code ec;
  fs::remove_all(tmp_, ec);  // a failed write leaves nothing behind
}

void StagingDir::commit() {
  std::error_code ec;
  // One flush of the file system for every file written, before the directory appears.
  const int fd = ::open(tmp_.c_str(), O_RDONLY | O_DIRECTORY);
  M23_CHECK(fd >= 0, "{}: {}: cannot open to flush", op_, tmp_.string());
  const int rc = ::syncfs(fd);
  ::close(fd);
  M23_CHECK(rc == 0, "{}: {}: cannot flush to disk", op_, tmp_.string());
  if (fs::exists(final_, ec)) {
    M23_CHECK(fs::is_empty(final_, ec), "{}: {}: became non-empty while writing", op_, final_.string());
    fs::remove(final_, ec);
  }
  fs::rename(tmp_, final_, ec);
  M23_CHECK(!ec, "{}: cannot rename {} to {}: {}", op_, tmp_.string(), final_.string(), ec.message());
  committed_ = true;
}

}  // namespace m23::data
