#include "tests/fixture.h"

#include <map>
#include <mutex>

#include "tensor/error.h"

namespace m23::testing {
namespace {

std::string full_key(const std::string& name, std::string_view key) { return name + "__" + std::string(key); }

}  // namespace

std::filesystem::path Fixture::path(std::string_view area, std::string_view name) {
  return std::filesystem::path(M23_FIXTURES_DIR) / area / (std::string(name) + ".safetensors");
}

bool Fixture::exists(std::string_view area, std::string_view name) {
  return std::filesystem::is_regular_file(path(area, name));
}

Fixture::Fixture(std::string_view area, std::string_view name) : name_(name), path_(path(area, name)) {
  static std::mutex mutex;
  static std::map<std::filesystem::path, std::shared_ptr<const SafeTensorsFile>> cache;
  const std::lock_guard lock(mutex);
  auto& slot = cache[path_];
  if (!slot) slot = std::make_shared<const SafeTensorsFile>(read_safetensors(path_));
  file_ = slot;
}

const HostArray& Fixture::array(std::string_view key) const {
  const HostArray* a = file_->find(full_key(name_, key));
  M23_CHECK(a, "fixture {}: no tensor '{}'", path_.string(), full_key(name_, key));
  return *a;
}

bool Fixture::has(std::string_view key) const { return file_->find(full_key(name_, key)) != nullptr; }

Tensor Fixture::operator()(std::string_view key) const { return array(key).to_tensor(); }

std::vector<int64_t> Fixture::ints(std::string_view key) const { return array(key).to_int64(); }

std::vector<std::string> Fixture::keys() const {
  const std::string prefix = name_ + "__";
  std::vector<std::string> out;
  for (const auto& [k, a] : file_->tensors)
    if (k.rfind(prefix, 0) == 0) out.push_back(k.substr(prefix.size()));
  return out;
}

}  // namespace m23::testing
