#include "apps/train/evaluator_run.h"

#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <vector>

#include "apps/progress.h"
#include "apps/train/loss_plot.h"
#include "data/layout.h"
#include "eval/metrics.h"
#include "pipeline/evaluation.h"
#include "tensor/error.h"
#include "tensor/io_common.h"

namespace m23::apps {
namespace fs = std::filesystem;

namespace {

struct Row {
  int64_t step;
  pipeline::EvaluatorStep s;
  double seconds;
  std::string val;  // "top1,top3,mm" or ",,"
};

// R-Precision / MM Dist of the evaluator on the validation items (every caption, whole batches).
std::string validate(pipeline::Evaluator& ev, const std::vector<pipeline::EvalItem>& items, int64_t batch,
                     int64_t max_rows, std::string* summary) {
  std::vector<std::string> tokens;
  std::vector<Tensor> feats;
  for (const auto& it : items)
    for (const auto& t : it.tokens) {
      tokens.push_back(t);
      feats.push_back(it.features.size(0) > max_rows ? it.features.slice(0, 0, max_rows) : it.features);
    }
  if (static_cast<int64_t>(tokens.size()) < batch) return ",,";
  ev.train(false);
  const Tensor te = ev.embed_texts(tokens), me = ev.embed_features(feats);
  ev.train(true);
  const eval::MatchingScores ms = eval::matching_scores(te, me, batch, 3);
  *summary =
      fmt::format("val top1 {:.3f} top3 {:.3f} mm {:.3f}", ms.r_precision[0], ms.r_precision[2], ms.mm_dist);
  return fmt::format("{:.6f},{:.6f},{:.6f}", ms.r_precision[0], ms.r_precision[2], ms.mm_dist);
}

void write_log(const fs::path& path, const std::vector<Row>& rows) {
  std::string text =
      "step,loss,loss_pos,loss_neg,batch_top1,grad_norm,seconds,val_top1,val_top3,val_mm_dist\n";
  for (const auto& r : rows)
    text += fmt::format("{},{:.6f},{:.6f},{:.6f},{:.4f},{:.4f},{:.3f},{}\n", r.step, r.s.loss, r.s.loss_pos,
                        r.s.loss_neg, r.s.top1, r.s.grad_norm, r.seconds, r.val);
  write_text_atomic(path, text, "m23-train");
}

}  // namespace

fs::path run_evaluator_training(const EvaluatorRunOptions& o) {
  M23_CHECK(!o.data.empty(), "--stage evaluator needs --data (a 3D dataset)");
  M23_CHECK(fs::is_directory(o.data), "--data {}: no such directory", o.data);
  const fs::path ckpt = o.out / "evaluator.safetensors";
  M23_CHECK(!fs::exists(ckpt), "{} exists: the evaluator stage does not resume; choose another -o",
            ckpt.string());
  const auto clips = data::read_clips3d(o.data, o.split);
  M23_CHECK(!clips.empty(), "--data {}: split '{}' has no clips", o.data, o.split);
  std::vector<pipeline::EvalItem> val;
  if (fs::exists(fs::path(o.data) / (o.val_split + ".txt")))
    val = pipeline::evaluation_items(data::read_clips3d(o.data, o.val_split), 4);
  pipeline::EvaluatorConfig cfg = o.cfg;
  cfg.data = fs::absolute(o.data).lexically_normal().string();
  cfg.split = o.split;
  pipeline::EvaluatorTrainer tr(cfg, clips);
  fs::create_directories(o.out);
  std::fprintf(
      stderr,
      "m23-train: %s: evaluator '%s' (%lld parameters, %lld words) on %lld clips of %s (%s), batch %lld, "
      "lr %g, %lld steps; validation on %zu clips of '%s'\n",
      o.out.string().c_str(), cfg.size.c_str(),
      static_cast<long long>(tr.evaluator().module().num_parameters(true)),
      static_cast<long long>(tr.evaluator().vocabulary().size()), static_cast<long long>(tr.clips_used()),
      o.data.c_str(), o.split.c_str(), static_cast<long long>(cfg.batch), cfg.lr,
      static_cast<long long>(o.steps), val.size(), o.val_split.c_str());
  Progress bar("evaluator", o.steps, 0, 50);
  std::vector<Row> rows;
  const auto t0 = std::chrono::steady_clock::now();
  double avg = 0;
  std::string vsum;
  while (tr.steps_done() < o.steps) {
    const pipeline::EvaluatorStep s = tr.step();
    M23_CHECK(std::isfinite(s.loss), "evaluator: the loss is not finite at step {}", tr.steps_done());
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    avg = rows.empty() ? s.loss : 0.98 * avg + 0.02 * s.loss;
    rows.push_back({tr.steps_done(), s, secs, ",,"});
    const bool save = tr.steps_done() % o.save_every == 0 || tr.steps_done() == o.steps;
    if (save) {
      if (!val.empty()) rows.back().val = validate(tr.evaluator(), val, cfg.batch, cfg.max_frames, &vsum);
      tr.save(ckpt);
      write_log(o.out / "log.csv", rows);
      std::vector<int64_t> steps;
      std::vector<double> losses;
      for (const auto& r : rows) steps.push_back(r.step), losses.push_back(r.s.loss);
      write_loss_plot(o.out / "loss.png", steps, losses);
    }
    bar.update(tr.steps_done(), fmt::format("loss {:.3f} (avg {:.3f}) top1 {:.2f}{}{}", s.loss, avg, s.top1,
                                            vsum.empty() ? "" : "  ", vsum));
  }
  return ckpt;
}

}  // namespace m23::apps
