// m23-data convert IN.{ckpt,pt,pth,tar} -o OUT.safetensors [--prefix P] [--select PATH] [--skip G]...
//   A PyTorch file (torch.save's zip or legacy format, or a TorchScript archive) -> its tensors in
//   a .safetensors file under their names (tensor/io_torch.h). Without --select, a Lightning
//   checkpoint's "state_dict" is taken (a dict at the root with that key), otherwise the whole
//   object. The metadata records where the tensors came from and, where the file has them as plain
//   values, Lightning's hyper-parameters, epoch and global step, as JSON.
#include <fmt/format.h>

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "apps/data/command.h"
#include "tensor/error.h"
#include "tensor/io_safetensors.h"
#include "tensor/io_torch.h"

namespace {

struct ConvertArgs {
  std::string in, out, prefix, select;
  bool whole = false;
  std::vector<std::string> skip;
};

void run_convert(const ConvertArgs& a) {
  using namespace m23;
  TorchReadOptions opt;
  opt.skip = a.skip;
  opt.select = a.select;
  if (a.select.empty() && !a.whole) {
    // Lightning's layout: {"state_dict": ..., "hyper_parameters": ..., "optimizer_states": ...}.
    TorchReadOptions tree_only = opt;
    tree_only.tensors = false;
    const TorchFile probe = read_torch(a.in, tree_only);
    const pickle::Value* sd = probe.tree.root->get("state_dict");
    if (sd && sd->kind == pickle::Kind::Dict) opt.select = "state_dict";
  }
  TorchFile f = read_torch(a.in, opt);
  SafeTensorsFile out;
  int64_t bytes = 0;
  std::map<std::string, int> dtypes;
  for (auto& [name, array] : f.tensors) {
    if (!name.starts_with(a.prefix)) continue;
    const std::string key = name.substr(a.prefix.size());
    M23_CHECK(!key.empty(), "convert: {}: tensor '{}' is the prefix itself", a.in, name);
    ++dtypes[f.stored_dtypes[name]];
    bytes += static_cast<int64_t>(array.nbytes());
    out.add(key, std::move(array));
  }
  M23_CHECK(!out.tensors.empty(), "convert: {}: no tensor{} (of {} in '{}')", a.in,
            a.prefix.empty() ? "" : fmt::format(" named {}*", a.prefix), f.tensors.size(),
            opt.select.empty() ? "the whole file" : opt.select);
  out.metadata["m23.source"] = std::filesystem::path(a.in).filename().string();
  out.metadata["m23.torch_format"] = torch_format_name(f.format);
  if (!opt.select.empty()) out.metadata["m23.select"] = opt.select;
  if (!a.prefix.empty()) out.metadata["m23.prefix"] = a.prefix;
  std::vector<std::string> dropped;
  if (const pickle::Value* root = f.tree.root; root && root->kind == pickle::Kind::Dict) {
    for (const char* key : {"hyper_parameters", "epoch", "global_step", "pytorch-lightning_version"})
      if (const pickle::Value* v = root->get(key)) {
        std::vector<std::string> here;
        out.metadata[key] = torch_plain_json(v, &here);
        for (auto& d : here) dropped.push_back(std::string(key) + (d == "(root)" ? "" : "." + d));
      }
  }
  std::string stored;
  for (const auto& [d, n] : dtypes) stored += fmt::format("{}{} {}", stored.empty() ? "" : ", ", n, d);
  write_safetensors(a.out, out);
  fmt::print("convert: {} ({} format{}) -> {}: {} tensors ({}), {:.1f} MB{}\n", a.in,
             torch_format_name(f.format), opt.select.empty() ? "" : ", " + opt.select, a.out,
             out.tensors.size(), stored, bytes / 1e6,
             f.tensors.size() != out.tensors.size()
                 ? fmt::format("; {} of {} outside the prefix left out",
                               f.tensors.size() - out.tensors.size(), f.tensors.size())
                 : "");
  if (!dropped.empty())
    fmt::print("convert: left out of the metadata (not plain values): {}\n", fmt::join(dropped, ", "));
}

const m23::data_cli::Registrar kConvert(
    "convert", "PyTorch .ckpt/.pt/.pth/.tar (zip, legacy, TorchScript) -> .safetensors", [](CLI::App& sub) {
      auto a = std::make_shared<ConvertArgs>();
      sub.add_option("IN", a->in,
                     "a torch.save file (zip or legacy format) or a TorchScript archive; read without "
                     "running any of its code")
          ->required();
      sub.add_option("-o,--output", a->out,
                     ".safetensors to write (atomically); float16/bfloat16 become float32")
          ->required();
      sub.add_option("--prefix", a->prefix,
                     "keep only the tensors whose names start with this, and strip it (e.g. model.)");
      sub.add_option("--select", a->select,
                     "the object to take the tensors of, as dict keys from the root (e.g. state_dict); "
                     "default: a Lightning checkpoint's state_dict, else everything");
      sub.add_flag("--whole", a->whole, "take every tensor of the file, even in a Lightning checkpoint");
      sub.add_option("--skip", a->skip,
                     "a global whose objects are read as opaque values instead of refused (module.name "
                     "or module.*; repeatable), e.g. numpy.core.multiarray.scalar")
          ->take_all();
      sub.callback([a] { run_convert(*a); });
    });

}  // namespace
