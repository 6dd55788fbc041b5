#pragma once
// Internals of the dataset layouts (data/layout.cpp), shared with the batcher and the
// stats command: the layouts written into a staging directory, text files, and the switch to m23::text.
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "data/layout.h"

namespace m23::data::detail {

// The layouts' files written into `staging`, an empty directory of a StagingDir (data/stager.h),
// after checking the clips and splits as write_dataset3d / write_dataset2d do (errors start with
// "write_dataset3d" / "write_dataset2d"). write_dataset3d/2d are these inside one StagingDir; the
// importers' write_imported adds holdout.txt and licence.txt inside the same one.
void write_dataset3d_files(const std::filesystem::path& staging, const std::vector<Clip3D>& clips,
                           const Splits& splits);
void write_dataset2d_files(const std::filesystem::path& staging, const std::vector<Clip2D>& clips,
                           const Splits& splits);

void check_name(const std::string& name, std::string_view op);
// Plain writes, for files inside a StagingDir (data/stager.h) (errors name the file).
void write_text_file(const std::filesystem::path& path, std::string_view op, const std::string& content);
void write_npy_file(const std::filesystem::path& path, std::string_view op, const Tensor& t);
std::string read_text_file(const std::filesystem::path& path, std::string_view op);

// The caption text the layouts write, from m23::text (text/tokenize.h; data/mirror.cpp):
// HumanML3D's `word/POS` field, and the caption of a mirrored clip.
std::string caption_pos_tokens(std::string_view caption);
std::string caption_mirror(std::string_view caption);

}  // namespace m23::data::detail
