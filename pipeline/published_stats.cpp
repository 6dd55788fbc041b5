#include "pipeline/published.h"

// The published code's statistics of its released model, ALL_200H_NR (zju3dv/Motion-2-to-3,
// hmr4d/network/mas/statistics.py at commit b3f1f1aaf87ffdcbb0d4594eec2064699bbb029a), as numbers:
// mean then std of the 44 model channels, point by point, x then y (image y points down: the feet
// have the largest mean y). SPEC §1's channel order, which m23's own statistics share.

namespace m23::pipeline {
namespace {

constexpr float kMean[44] = {
    1.0140e-02f,  7.7683e-02f,  -8.5959e-03f, 7.7307e-02f,   // joint 1, joint 2 (x, y)
    -3.2972e-05f, -9.7540e-02f, 2.2133e-02f,  3.5581e-01f,   // joint 3, joint 4 (x, y)
    -1.5551e-02f, 3.5314e-01f,  -1.4800e-03f, -2.0939e-01f,  // joint 5, joint 6 (x, y)
    2.2593e-02f,  6.4028e-01f,  -1.1012e-02f, 6.3583e-01f,   // joint 7, joint 8 (x, y)
    -2.3431e-03f, -2.4832e-01f, 2.2495e-02f,  6.9542e-01f,   // joint 9, joint 10 (x, y)
    -1.6668e-02f, 6.9320e-01f,  -5.1297e-03f, -4.3888e-01f,  // joint 11, joint 12 (x, y)
    7.3477e-03f,  -3.5563e-01f, -1.4378e-02f, -3.5695e-01f,  // joint 13, joint 14 (x, y)
    -6.2443e-03f, -4.5502e-01f, 2.0489e-02f,  -3.6767e-01f,  // joint 15, joint 16 (x, y)
    -2.6749e-02f, -3.7113e-01f, 2.9194e-02f,  -1.7034e-01f,  // joint 17, joint 18 (x, y)
    -3.7624e-02f, -1.7986e-01f, 1.5646e-02f,  -1.0950e-01f,  // joint 19, joint 20 (x, y)
    -2.8607e-02f, -1.1651e-01f, 1.5392e-05f,  -1.7693e-05f,  // joint 21, next root (x, y)
};
constexpr float kStd[44] = {
    0.0525f, 0.0284f, 0.0544f, 0.0275f,  // joint 1, joint 2 (x, y)
    0.0316f, 0.0265f, 0.1647f, 0.1302f,  // joint 3, joint 4 (x, y)
    0.1678f, 0.1268f, 0.0413f, 0.0566f,  // joint 5, joint 6 (x, y)
    0.1732f, 0.1590f, 0.1820f, 0.1558f,  // joint 7, joint 8 (x, y)
    0.0533f, 0.0702f, 0.2346f, 0.1831f,  // joint 9, joint 10 (x, y)
    0.2423f, 0.1714f, 0.0988f, 0.1288f,  // joint 11, joint 12 (x, y)
    0.1007f, 0.1038f, 0.0956f, 0.1059f,  // joint 13, joint 14 (x, y)
    0.1486f, 0.1410f, 0.1670f, 0.1178f,  // joint 15, joint 16 (x, y)
    0.1581f, 0.1222f, 0.2133f, 0.1276f,  // joint 17, joint 18 (x, y)
    0.2113f, 0.1354f, 0.2552f, 0.2172f,  // joint 19, joint 20 (x, y)
    0.2539f, 0.2272f, 0.0112f, 0.0063f,  // joint 21, next root (x, y)
};

}  // namespace

ChannelStats published_channel_stats() {
  ChannelStats s;
  s.mean = Tensor::from_data({44}, kMean);
  s.std = Tensor::from_data({44}, kStd);
  return s;
}

}  // namespace m23::pipeline
