#pragma once
// The directory stager: the one way a dataset directory is written (data/layout.h's writers, the
// importers' write_imported). Everything goes to a sibling temporary "<dir>.tmp.<pid>.<n>";
// commit() flushes the file system once (syncfs) and renames it to `dir`; the destructor removes it
// unless committed, so a failure leaves nothing behind. `dir` must not exist or be an empty
// directory (checked in the constructor, before anything is written; a non-empty directory is
// refused untouched). Errors start with `op` and name the directory.
#include <filesystem>
#include <string>
#include <string_view>

namespace m23::data {

class StagingDir {
 public:
  StagingDir(const std::filesystem::path& dir, std::string_view op);
  ~StagingDir();
  StagingDir(const StagingDir&) = delete;
  StagingDir& operator=(const StagingDir&) = delete;
  // The temporary directory to write into (exists, empty at construction).
  const std::filesystem::path& path() const { return tmp_; }
  void commit();

 private:
  std::string op_;
  std::filesystem::path final_, tmp_;
  bool committed_ = false;
};

}  // namespace m23::data
