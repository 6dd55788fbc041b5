#include "nn/kernels/gru.h"

#include <algorithm>
#include <string>
#include <vector>

#include "tensor/autograd.h"
#include "tensor/error.h"
#include "tensor/kernels/gemm.h"
#include "tensor/kernels/vmath.h"
#include "tensor/ops.h"
#include "tensor/shape_str.h"
#include "tensor/threads.h"

namespace m23::nn::detail {

namespace {

struct GRUDims {
  int64_t B = 0, T = 0, H = 0, Tmax = 0;
};

GRUDims check_direction(const Tensor& gx, const Tensor& h_init, const Tensor& w_hh, const Tensor& b_hh,
                        std::span<const int64_t> lengths, const char* op) {
  M23_CHECK(gx.defined() && h_init.defined() && w_hh.defined() && b_hh.defined(), "{}: undefined input", op);
  M23_CHECK(gx.ndim() == 3 && gx.size(2) % 3 == 0 && gx.size(0) > 0 && gx.size(1) > 0,
            "{}: gx {} must be (B, T, 3H)", op, shape_str(gx));
  GRUDims d;
  d.B = gx.size(0);
  d.T = gx.size(1);
  d.H = gx.size(2) / 3;
  M23_CHECK(h_init.shape() == Shape({d.B, d.H}) && w_hh.shape() == Shape({3 * d.H, d.H}) &&
                b_hh.shape() == Shape({3 * d.H}),
            "{}: h_init {}, w_hh {}, b_hh {} must be ({}, {}), ({}, {}), ({}) for gx {}", op,
            shape_str(h_init), shape_str(w_hh), shape_str(b_hh), d.B, d.H, 3 * d.H, d.H, 3 * d.H,
            shape_str(gx));
  M23_CHECK(static_cast<int64_t>(lengths.size()) == d.B, "{}: {} lengths for a batch of {}", op,
            lengths.size(), d.B);
  for (size_t b = 0; b < lengths.size(); ++b) {
    M23_CHECK(lengths[b] >= 1 && lengths[b] <= d.T, "{}: length {} of sample {} is outside [1, T = {}]", op,
              lengths[b], b, d.T);
    d.Tmax = std::max(d.Tmax, lengths[b]);
  }
  return d;
}

// Saved per step t (indexed by time, (Tmax, B, H) each): the state before the step, the gates r, z,
// the candidate n and W_hn h + b_hn. Rows of samples that skip a step stay 0.
struct GRUDirectionNode final : Node {  // inputs {gx, h_init, w_hh, b_hh}
  GRUDims d;
  bool reverse = false;
  std::vector<int64_t> lengths;
  Saved w_hh;
  Tensor hprev, r, z, n, ghn;
  const char* name() const override { return "gru_direction"; }
  void release() override {
    w_hh.reset();
    hprev = r = z = n = ghn = Tensor();
  }
  void backward(const Tensor& g_in) override {
    const char* nm = name();
    M23_CHECK(hprev.defined(),
              "{} backward: the saved state was already freed (second backward without "
              "retain_graph?)",
              nm);
    const Tensor g = g_in.contiguous();  // (B, T + 1, H)
    const Tensor& W = w_hh.get(nm);
    const int64_t B = d.B, T = d.T, H = d.H, Tmax = d.Tmax;
    Tensor dh = g.select(1, T).contiguous().clone();  // dL/d(state), running backwards
    Tensor dgh = Tensor::zeros({Tmax, B, 3 * H});     // dL/d(h W_hh^T + b_hh) per step
    const bool want_gx = needs_grad(0);
    Tensor dgx = want_gx ? Tensor::zeros({B, T, 3 * H}) : Tensor();
    const float *gp = g.data(), *hp = hprev.data(), *rp = r.data(), *zp = z.data(), *np = n.data(),
                *gnp = ghn.data();
    float *dhp = dh.data(), *dghp = dgh.data(), *dgxp = want_gx ? dgx.data() : nullptr;
    for (int64_t s = Tmax - 1; s >= 0; --s) {
      const int64_t t = reverse ? Tmax - 1 - s : s;
#pragma omp parallel for schedule(static) if (B * H >= 16384) num_threads(num_threads())
      for (int64_t b = 0; b < B; ++b) {
        if (lengths[static_cast<size_t>(b)] <= t) continue;  // skipped step: the state passes through
        const int64_t o = (t * B + b) * H;
        const float* gt = gp + (b * (T + 1) + t) * H;
        float* dhb = dhp + b * H;
        float* dghb = dghp + (t * B + b) * 3 * H;
        float* dgxb = want_gx ? dgxp + (b * T + t) * 3 * H : nullptr;
        for (int64_t j = 0; j < H; ++j) {
          const float dht = dhb[j] + gt[j];
          const float zz = zp[o + j], nn = np[o + j], rr = rp[o + j];
          const float dn = dht * (1.0f - zz), dz = dht * (hp[o + j] - nn);
          const float dan = dn * (1.0f - nn * nn);
          const float dar = dan * gnp[o + j] * rr * (1.0f - rr), daz = dz * zz * (1.0f - zz);
          dghb[j] = dar;
          dghb[H + j] = daz;
          dghb[2 * H + j] = dan * rr;
          if (dgxb) {
            dgxb[j] = dar;
            dgxb[H + j] = daz;
            dgxb[2 * H + j] = dan;
          }
          dhb[j] = dht * zz;
        }
      }
      // dh += dgh_t W_hh (rows of samples that skipped the step are 0).
      kernels::gemm(false, false, B, H, 3 * H, 1.0f, dghp + t * B * 3 * H, 3 * H, W.data(), H, 1.0f, dhp, H);
    }
    if (needs_grad(3)) accumulate(3, sum(dgh.view({Tmax * B, 3 * H}), {0}));
    if (needs_grad(2)) {
      Tensor dw = Tensor::empty({3 * H, H});
      kernels::gemm(true, false, 3 * H, H, Tmax * B, 1.0f, dghp, 3 * H, hp, H, 0.0f, dw.data(), H);
      accumulate(2, std::move(dw));
    }
    if (needs_grad(1)) accumulate(1, std::move(dh));
    if (want_gx) accumulate(0, std::move(dgx));
  }
};

}  // namespace

Tensor gru_direction(const Tensor& gx_in, const Tensor& h_init, const Tensor& w_hh_in, const Tensor& b_hh_in,
                     std::span<const int64_t> lengths, bool reverse) {
  const GRUDims d = check_direction(gx_in, h_init, w_hh_in, b_hh_in, lengths, "gru_direction");
  const int64_t B = d.B, T = d.T, H = d.H, Tmax = d.Tmax;
  auto node = make_node<GRUDirectionNode>({&gx_in, &h_init, &w_hh_in, &b_hh_in});
  const Tensor gx = gx_in.detach().contiguous(), W = w_hh_in.detach().contiguous(),
               bh = b_hh_in.detach().contiguous();
  Tensor h = h_init.detach().contiguous().clone();  // the running state (B, H)
  Tensor out = Tensor::zeros({B, T + 1, H});
  Tensor gh = Tensor::empty({B, 3 * H});
  Tensor hprev, r, z, n, ghn;
  if (node) {
    for (Tensor* t : {&hprev, &r, &z, &n, &ghn}) *t = Tensor::zeros({Tmax, B, H});
  }
  const float *gxp = gx.data(), *bp = bh.data();
  float *hp = h.data(), *op = out.data(), *ghp = gh.data();
  float *sh = node ? hprev.data() : nullptr, *sr = node ? r.data() : nullptr, *sz = node ? z.data() : nullptr,
        *sn = node ? n.data() : nullptr, *sg = node ? ghn.data() : nullptr;
  for (int64_t s = 0; s < Tmax; ++s) {
    const int64_t t = reverse ? Tmax - 1 - s : s;
    kernels::gemm(false, true, B, 3 * H, H, 1.0f, hp, H, W.data(), H, 0.0f, ghp, 3 * H);  // h W_hh^T
#pragma omp parallel for schedule(static) if (B * H >= 16384) num_threads(num_threads())
    for (int64_t b = 0; b < B; ++b) {
      if (lengths[static_cast<size_t>(b)] <= t) continue;  // this sample's state stays; its output is 0
      const float* gxb = gxp + (b * T + t) * 3 * H;
      const float* ghb = ghp + b * 3 * H;
      float* hb = hp + b * H;
      float* ob = op + (b * (T + 1) + t) * H;
      const int64_t o = (t * B + b) * H;
      for (int64_t j = 0; j < H; ++j) {
        const float rr = vmath::vsigmoid(gxb[j] + (ghb[j] + bp[j]));
        const float zz = vmath::vsigmoid(gxb[H + j] + (ghb[H + j] + bp[H + j]));
        const float gn = ghb[2 * H + j] + bp[2 * H + j];
        const float nn = vmath::vtanh(gxb[2 * H + j] + rr * gn);
        const float hv = nn + zz * (hb[j] - nn);  // (1 - z) n + z h
        if (sh) {
          sh[o + j] = hb[j];
          sr[o + j] = rr;
          sz[o + j] = zz;
          sn[o + j] = nn;
          sg[o + j] = gn;
        }
        ob[j] = hv;
        hb[j] = hv;
      }
    }
  }
  for (int64_t b = 0; b < B; ++b) std::copy(hp + b * H, hp + (b + 1) * H, op + (b * (T + 1) + T) * H);
  if (node) {
    node->d = d;
    node->reverse = reverse;
    node->lengths.assign(lengths.begin(), lengths.end());
    node->w_hh = W;
    node->hprev = hprev;
    node->r = r;
    node->z = z;
    node->n = n;
    node->ghn = ghn;
    attach(out, node);
  }
  return out;
}

Tensor gru_direction_composed(const Tensor& gx, const Tensor& h_init, const Tensor& w_hh, const Tensor& b_hh,
                              std::span<const int64_t> lengths, bool reverse) {
  const GRUDims d = check_direction(gx, h_init, w_hh, b_hh, lengths, "gru_direction_composed");
  const int64_t B = d.B, H = d.H, Tmax = d.Tmax, T = d.T;
  std::vector<Tensor> outs(static_cast<size_t>(Tmax));
  Tensor h = h_init;  // (B, H)
  for (int64_t s = 0; s < Tmax; ++s) {
    const int64_t t = reverse ? Tmax - 1 - s : s;
    // Samples with length <= t do not take this step: their state stays and their output is 0.
    std::vector<float> active(static_cast<size_t>(B));
    bool all = true;
    for (int64_t b = 0; b < B; ++b) {
      active[static_cast<size_t>(b)] = lengths[static_cast<size_t>(b)] > t ? 1.0f : 0.0f;
      all = all && lengths[static_cast<size_t>(b)] > t;
    }
    const Tensor gh = linear(h, w_hh, b_hh);  // (B, 3H)
    const Tensor gxt = gx.select(1, t);       // (B, 3H)
    const Tensor rz = sigmoid(add(gxt.slice(1, 0, 2 * H), gh.slice(1, 0, 2 * H)));
    const Tensor r = rz.slice(1, 0, H), z = rz.slice(1, H, 2 * H);
    const Tensor n = tanh(add(gxt.slice(1, 2 * H, 3 * H), mul(r, gh.slice(1, 2 * H, 3 * H))));
    const Tensor hn = add(n, mul(z, sub(h, n)));  // (1 - z) n + z h
    if (all) {
      h = hn;
      outs[static_cast<size_t>(t)] = hn;
    } else {
      const Tensor m = Tensor::from_vector({B, 1}, active);
      h = where(m, hn, h);
      outs[static_cast<size_t>(t)] = mul(hn, m);
    }
  }
  std::vector<Tensor> parts = {stack(outs, 1)};  // (B, Tmax, H)
  if (Tmax < T) parts.push_back(Tensor::zeros({B, T - Tmax, H}));
  parts.push_back(h.unsqueeze(1));
  return concat(parts, 1);
}

}  // namespace m23::nn::detail
