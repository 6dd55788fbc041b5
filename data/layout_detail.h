#pragma once
// Internals of the dataset layouts (data/layout.cpp), shared with the batcher and the
// stats command: atomic dataset directories, text files, and the switch to m23::text.
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "data/layout.h"

namespace m23::data::detail {

// A dataset directory written atomically: everything goes to "<dir>.tmp.<pid>.<n>", which commit()
// renames to `dir`; the destructor removes it unless committed. `dir` must not exist or be an empty
// directory (checked in the constructor, before anything is written).
class StagingDir {
 public:
  StagingDir(const std::filesystem::path& dir, std::string_view op);
  ~StagingDir();
  StagingDir(const StagingDir&) = delete;
  StagingDir& operator=(const StagingDir&) = delete;
  const std::filesystem::path& path() const { return tmp_; }
  void commit();

 private:
  std::string op_;
  std::filesystem::path final_, tmp_;
  bool committed_ = false;
};

void check_name(const std::string& name, std::string_view op);
// Plain writes, for files inside a StagingDir (errors name the file).
void write_text_file(const std::filesystem::path& path, std::string_view op, const std::string& content);
void write_npy_file(const std::filesystem::path& path, std::string_view op, const Tensor& t);
std::string read_text_file(const std::filesystem::path& path, std::string_view op);

// The caption text the layouts write, from m23::text (text/tokenize.h; data/mirror.cpp):
// HumanML3D's `word/POS` field, and the caption of a mirrored clip.
std::string caption_pos_tokens(std::string_view caption);
std::string caption_mirror(std::string_view caption);

}  // namespace m23::data::detail
