#include "nodes/common/holes.h"

#include <algorithm>
#include <array>
#include <mutex>
#include <optional>
#include <tuple>
#include <atomic>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include <opencv2/imgproc.hpp>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "nodes/common/pixels.h"

namespace swg::ibr {

namespace {

constexpr int kOut = 6;  // R G B A Z L

struct ViewChannels {
  int r, g, b, a, z, l, sx, sy;
};

ViewChannels view_channels(const Image& v, const char* port) {
  ViewChannels c{v.channel("R"), v.channel("G"), v.channel("B"), v.channel("A"),
                 v.channel("Z"), v.channel("L"), v.channel("sx"), v.channel("sy")};
  if (c.r < 0 || c.g < 0 || c.b < 0 || c.a < 0 || c.z < 0 || c.l < 0 || c.sx < 0 || c.sy < 0)
    throw BadHoleInput(port, "a view needs channels R G B A Z L sx sy (TrifocalTransfer's image)");
  return c;
}

int layer_id(float l) { return int(l + 0.5f); }  // ids are small non-negative integers

// floor and ceil to int without a libm call (x86-64's baseline has no rounding instruction), for
// coordinates, clamped far beyond any frame first.
inline double within_ints(double v) { return v > -1e9 ? (v < 1e9 ? v : 1e9) : -1e9; }  // NaN: -1e9
inline int floor_int(double v) {
  v = within_ints(v);
  const int i = int(v);
  return i - (v < i);
}
inline int ceil_int(double v) {
  v = within_ints(v);
  const int i = int(v);
  return i + (v > i);
}

// The local affine map from view pixels to reference pixels (and depth) at a hole pixel, fitted by weighted
// least squares to the covered pixels of its layer nearby. Where those straddle a depth jump (a
// disocclusion inside one layer) only the farther surface's are used. The reference depths of the texels
// the fit's pixels came from bound the surface's (`reference_depth`, widened by the depth jump): covers()
// and EWA take only the layer's texels within them, so a surface of the same layer at another depth (the
// nearer side of a step, which hides the fitted one in the reference) is never smeared into the hole.
// False where there are too few neighbours.
// A texel's depth is known where it is positive and finite: elsewhere (no depth measured there, as the
// ground truth's unknown disparities) any range contains it.
inline bool known_depth(double z) { return z > 0 && z < HUGE_VAL; }
struct DepthRange {
  double lo = 0, hi = HUGE_VAL;  // any, without the reference's depth
  bool contains(float z) const { return !known_depth(z) || (z >= lo && z <= hi); }
};
struct LocalMap {
  cv::Vec2d source;
  cv::Matx22d J;  // d(source) / d(view pixel)
  double depth;
  cv::Vec2d depth_gradient{0, 0};  // d(depth) / d(view pixel)
  DepthRange reference_depth;
  // Where in the reference the fitted surface is known to be: the texel of the fit's sample nearest the
  // pixel it was fitted for (NaN: none, as a crack's map, whose two neighbours lie either side of it).
  // covers() walks from it to the mapped-back position: a continuation that passes over a nearer surface's
  // texels has crossed that surface's silhouette, whatever (unknown depths) lies beyond.
  cv::Vec2d anchor{NAN, NAN};
};

// The reference's depth at the texel under a source position (clamped to its data window).
inline float reference_depth_at(const Image& ref, int ref_z, double sx, double sy) {
  const int ix = std::clamp(floor_int(sx), ref.data.x0, ref.data.x1 - 1), iy = std::clamp(floor_int(sy), ref.data.y0, ref.data.y1 - 1);
  return ref.row(iy)[size_t(ix - ref.data.x0) * ref.nchannels() + ref_z];
}

// The known depths [lo, hi] of a surface's texels, widened by the relative step that marks a jump; any
// where none was known (lo > hi).
DepthRange widened(double lo, double hi, double depth_jump) {
  return lo <= hi ? DepthRange{lo / (1 + depth_jump), hi * (1 + depth_jump)} : DepthRange{};
}

// The known reference depths of a surface's texels, gathered one at a time.
struct KnownDepths {
  double lo = HUGE_VAL, hi = 0;
  void add(double z) {
    if (known_depth(z)) lo = std::min(lo, z), hi = std::max(hi, z);
  }
};

// A layer's local map fitted for one cell of hole pixels, kCellWidth x 2 (fill_holes shares it in the cell).
struct CellFit {
  uint64_t stamp = 0;  // the fill_holes call and pair of rows it was fitted for (0: none)
  int layer = -1, x = 0, y = 0;
  bool ok = false;
  LocalMap m;
};

// The same map seen from the pixel (dx, dy) away.
LocalMap moved(const LocalMap& m, int dx, int dy) {
  LocalMap n = m;
  n.source = m.source + m.J * cv::Vec2d(dx, dy);
  const double depth = m.depth + m.depth_gradient.dot(cv::Vec2d(dx, dy));
  if (depth > 0) n.depth = depth;
  return n;
}

// exp(-q / 2) for q in [0, 4] (EWA's footprint is cut at q = 4), tabulated at steps of 1/1024 and read at
// the nearest (a weight off by 2.5e-4 of itself at most; the weights are normalised): EWA evaluates it per
// texel. The table is a namespace-scope constant, so no call tests a guard for its initialisation.
const std::array<float, 4097> kGaussianOfQ = [] {
  std::array<float, 4097> t{};
  for (size_t i = 0; i < t.size(); ++i) t[i] = float(std::exp(-0.5 * double(i) / 1024));
  return t;
}();
inline float gaussian_of_q(double q) { return kGaussianOfQ[size_t(std::min(4096, int(q * 1024 + 0.5)))]; }

struct Sample {
  float dx, dy, sx, sy, z;  // exact as floats (small integer offsets and the view's own floats)
};

// The sample nearest the fitted pixel (the first of equals).
struct NearestInView {
  Sample q{0, 0, NAN, NAN, 0};
  float d2 = HUGE_VALF;
  void add(const Sample& s) {
    const float e = s.dx * s.dx + s.dy * s.dy;
    if (e < d2) d2 = e, q = s;
  }
};

// The nearest and the farthest of the samples gathered (the first of equals).
struct NearestAndFarthest {
  Sample nearest{0, 0, 0, 0, HUGE_VALF}, farthest{0, 0, 0, 0, 0};
  void add(const Sample& q) {
    if (q.z < nearest.z) nearest = q;
    if (q.z > farthest.z) farthest = q;
  }
};

// `ids`: the view's layer id per pixel (kNoLayer at holes), compact so that scanning it stays in cache.
constexpr uchar kNoLayer = 255;

// Normal equations of the weighted fit of (sx, sy, Z) to (1, dx, dy), accumulated as scalars.
struct NormalEquations {
  double w0 = 0, wx = 0, wy = 0, wxx = 0, wxy = 0, wyy = 0;
  double b[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};  // b[feature][value]
  int count = 0;
  void add(double w, const Sample& q) {
    const double dx = q.dx, dy = q.dy;
    const double wdx = w * dx, wdy = w * dy;
    w0 += w, wx += wdx, wy += wdy, wxx += wdx * dx, wxy += wdx * dy, wyy += wdy * dy;
    const double v[3] = {q.sx, q.sy, q.z};
    for (int k = 0; k < 3; ++k) b[0][k] += w * v[k], b[1][k] += wdx * v[k], b[2][k] += wdy * v[k];
    ++count;
  }
};

// The fit's Cauchy weight of scale r, 1 / (1 + d^2 / r^2), by the squared offset d^2 (no division per
// sample); r is a power of two.
const double* cauchy_weights(int r) {
  thread_local std::vector<std::vector<double>> tables(32);
  int level = 0;
  while ((1 << level) < r) ++level;
  std::vector<double>& t = tables[size_t(level)];
  if (t.empty()) {
    const double inv_r2 = 1.0 / (double(r) * r);
    t.resize(size_t(2 * r * r) + 1);
    for (size_t d2 = 0; d2 < t.size(); ++d2) t[d2] = 1 / (1 + double(d2) * inv_r2);
  }
  return t.data();
}

bool fit_local_map(const Image& view, const ViewChannels& c, const cv::Mat& ids, const Image& ref, int ref_z, int x,
                   int y, int layer, int first_radius, int search, double depth_jump, LocalMap& out) {
  const int nc = view.nchannels();
  for (int r = std::max(1, first_radius); r <= std::max(1, search); r *= 2) {  // a crack's 3 x 3 first
    const double* weight = cauchy_weights(r);
    // A wide window is sampled sparsely: an affine fit needs a spread of points, not all of them.
    const int step = std::max(1, r / 4);
    const int xs = std::max(0, x - r), xe = std::min(view.width - 1, x + r);
    // visit(sample) for the layer's pixels of the window, row by row, in order.
    auto for_each_sample = [&](auto&& visit) {
      for (int yy = std::max(0, y - r); yy <= std::min(view.height - 1, y + r); yy += step) {
        const float* row = view.row(yy);
        const uchar* id_row = ids.ptr<uchar>(yy);
        const int ddy = yy - y;
        auto take = [&](int xx) {
          const float* p = row + size_t(xx) * nc;
          visit(Sample{float(xx - x), float(ddy), p[c.sx], p[c.sy], p[c.z]});
        };
#if defined(__SSE2__)
        if (step <= 16) {  // 16 ids compared at once; the matches at the step's positions, in order
          const __m128i want = _mm_set1_epi8(char(layer));
          const unsigned pattern = step == 1 ? 0xffffu : step == 2 ? 0x5555u : step == 4 ? 0x1111u : step == 8 ? 0x0101u : 0x0001u;
          for (int base = xs; base <= xe; base += 16) {
            unsigned bits = unsigned(_mm_movemask_epi8(
                                _mm_cmpeq_epi8(_mm_loadu_si128(reinterpret_cast<const __m128i*>(id_row + base)), want))) &
                            pattern;
            if (xe - base < 15) bits &= (2u << (xe - base)) - 1;
            for (; bits; bits &= bits - 1) take(base + __builtin_ctz(bits));
          }
          continue;
        }
#endif
        for (int xx = xs; xx <= xe; xx += step)
          if (id_row[xx] == layer) take(xx);
      }
    };
    // Every sample's terms as they are gathered: without a depth jump among them (the common case) these
    // are the fit's; across a jump (rare) the window is gathered again for the farther surface's.
    NearestAndFarthest all_depths;
    NormalEquations all;
    NearestInView all_closest;
    for_each_sample([&](const Sample& q) {
      all.add(weight[int(q.dx * q.dx + q.dy * q.dy)], q);
      all_depths.add(q);
      all_closest.add(q);
    });
    if (all.count < 6) continue;
    const double zmin = all_depths.nearest.z, zmax = all_depths.farthest.z;
    const bool jump = zmax > zmin * (1 + depth_jump);
    const double split = std::sqrt(zmin * zmax);
    NormalEquations far;  // across a jump: the farther surface's samples only
    NearestAndFarthest far_depths;
    NearestInView far_closest;
    if (jump)
      for_each_sample([&](const Sample& q) {
        if (q.z < split) return;
        far.add(weight[int(q.dx * q.dx + q.dy * q.dy)], q);
        far_depths.add(q);
        far_closest.add(q);
      });
    // The surface's reference depths: those of the texels its nearest and farthest samples came from (two
    // lookups, not one per sample: within a window without a jump the two views order depths alike).
    const NearestAndFarthest& fitted = jump ? far_depths : all_depths;
    KnownDepths ref_depths;
    if (ref_z >= 0)
      for (const Sample* q : {&fitted.nearest, &fitted.farthest}) ref_depths.add(reference_depth_at(ref, ref_z, q->sx, q->sy));
    const NormalEquations& e = jump ? far : all;
    if (e.count < 6) continue;
    const cv::Matx33d N(e.w0, e.wx, e.wy, e.wx, e.wxx, e.wxy, e.wy, e.wxy, e.wyy);
    const auto& b = e.b;
    const cv::Matx33d rhs(b[0][0], b[0][1], b[0][2], b[1][0], b[1][1], b[1][2], b[2][0], b[2][1], b[2][2]);
    const double det = cv::determinant(N);
    const double trace = cv::trace(N);
    if (!(det > 1e-9 * trace * trace * trace)) continue;  // samples on a line: look wider
    const cv::Matx33d coef = N.inv() * rhs;  // rows: value, d/dx, d/dy
    out.source = cv::Vec2d(coef(0, 0), coef(0, 1));
    out.J = cv::Matx22d(coef(1, 0), coef(2, 0), coef(1, 1), coef(2, 1));
    out.depth = coef(0, 2);
    out.depth_gradient = cv::Vec2d(coef(1, 2), coef(2, 2));
    if (!(out.depth > 0)) out.depth = rhs(0, 2) / N(0, 0);  // extrapolated past the camera: the mean
    out.reference_depth = widened(ref_depths.lo, ref_depths.hi, depth_jump);
    const Sample& closest = (jump ? far_closest : all_closest).q;
    out.anchor = cv::Vec2d(closest.sx, closest.sy);
    return std::isfinite(out.source[0]) && std::isfinite(out.source[1]) && out.depth > 0;
  }
  return false;
}

// Four floats as one SIMD register (GCC and Clang lower it to whatever the target has): EWA accumulates a
// texel's R G B A at once, in float (at most a few dozen terms, each weight at least e^-2 of the largest),
// 0.3 ms per frame faster than four double sums.
using Float4 = float __attribute__((vector_size(16)));

// EWA of the reference layer's texels of `layer` under the Gaussian footprint of the map. Writes
// premultiplied R G B A (texels of other layers are left out; A = 0 texels of the layer count, so edges
// stay premultiplied). False if no texel of the layer is under the footprint.
bool ewa(const Image& ref, int rr, int rg, int rb, int ra, int rl, int rz, const LocalMap& m, int layer,
         double max_radius, float* rgba) {
  // Footprint: the view pixel (unit variance of 1/4) mapped back, plus the same reconstruction filter:
  // V = (J J' + I) / 4, written out (as cv::Matx it went through temporaries on the stack).
  const cv::Matx22d& J = m.J;
  const double a = (J(0, 0) * J(0, 0) + J(0, 1) * J(0, 1) + 1) * 0.25, b = (J(0, 0) * J(1, 0) + J(0, 1) * J(1, 1)) * 0.25,
               d = (J(1, 0) * J(1, 0) + J(1, 1) * J(1, 1) + 1) * 0.25;
  // The footprint is cut at 2 sigma (q <= 4, weight e^-2): its texels' centres lie within 2 sqrt(S_xx) in x
  // and 2 sqrt(S_yy) in y of the source, S the (clamped) covariance, widened by a hair against rounding (the
  // test on q below still decides each texel). A crack's box is then 3 x 3 texels.
  const double hi = max_radius * max_radius;
  double A, B, C, extent_x, extent_y;  // q = A dx^2 + 2 B dx dy + C dy^2: S's inverse
  if (a + d <= hi) {
    // Both axes within [0.5, max_radius] px (the larger eigenvalue is at most the trace, and V >= I / 4):
    // nothing to clamp, V inverted as it is (the common case, without the eigen-decomposition's roots).
    const double inv_det = 1 / (a * d - b * b);
    A = d * inv_det, B = -b * inv_det, C = a * inv_det;
    extent_x = 2 * std::sqrt(a) + 1e-9, extent_y = 2 * std::sqrt(d) + 1e-9;
  } else {
    // The eigen-decomposition in closed form (symmetric 2 x 2), axes clamped to [0.5, max_radius] px.
    const double mean = 0.5 * (a + d), diff = std::sqrt(0.25 * (a - d) * (a - d) + b * b);
    const double lo = 0.25;
    const double l0 = std::clamp(mean + diff, lo, hi), l1 = std::clamp(mean - diff, lo, hi);
    double ex = b, ey = mean + diff - a;  // eigenvector of the larger eigenvalue
    if (std::abs(ex) + std::abs(ey) < 1e-12) ex = a >= d ? 1 : 0, ey = a >= d ? 0 : 1;
    const double en = 1 / std::sqrt(ex * ex + ey * ey);
    ex *= en, ey *= en;
    // Inverse of the clamped covariance: e e'/l0 + f f'/l1 with f the perpendicular of e.
    const double il0 = 1 / l0, il1 = 1 / l1;
    A = ex * ex * il0 + ey * ey * il1, B = ex * ey * (il0 - il1), C = ey * ey * il0 + ex * ex * il1;
    extent_x = 2 * std::sqrt(ex * ex * l0 + ey * ey * l1) + 1e-9;
    extent_y = 2 * std::sqrt(ey * ey * l0 + ex * ex * l1) + 1e-9;
  }
  const int nc = ref.nchannels();
  const Box& win = ref.data;
  const double cx = m.source[0] - 0.5, cy = m.source[1] - 0.5;  // the source in texel indices
  const int x0 = std::max(win.x0, ceil_int(cx - extent_x)), x1 = std::min(win.x1 - 1, floor_int(cx + extent_x));
  const int y0 = std::max(win.y0, ceil_int(cy - extent_y)), y1 = std::min(win.y1 - 1, floor_int(cy + extent_y));
  Float4 sum = {0, 0, 0, 0};
  float wsum = 0;
  const bool rgba_adjacent = rg == rr + 1 && rb == rr + 2 && ra == rr + 3;
  // A small box (a crack's is 3 x 3) is scanned whole, each texel's q tested before any of its channels is
  // read (27% faster than bounding each row by a square root); a large one row by row between the
  // ellipse's bounds. The same texels either way, in the same order.
  const bool small_box = (x1 - x0 + 1) * (y1 - y0 + 1) <= 64;
  const double inv_A = small_box ? 0 : 1 / A;
  for (int y = y0; y <= y1; ++y) {
    const float* row = ref.row(y);
    const double dy = y + 0.5 - m.source[1];
    int xa = x0, xb = x1;
    if (!small_box) {
      // The texels of the row whose centres lie inside the ellipse q <= 4 (A dx^2 + 2 B dx dy + C dy^2 <= 4,
      // A > 0), widened by a hair against rounding: the test below still decides each texel.
      const double disc = B * B * dy * dy - A * (C * dy * dy - 4);
      if (disc < -1e-9) continue;
      const double half = std::sqrt(std::max(disc, 0.0)) * inv_A + 1e-6, mid = m.source[0] - 0.5 - B * dy * inv_A;
      xa = std::max(x0, ceil_int(mid - half)), xb = std::min(x1, floor_int(mid + half));
    }
    const double q_row = C * dy * dy, q_lin = 2 * B * dy;
    for (int x = xa; x <= xb; ++x) {
      const double dx = x + 0.5 - m.source[0];
      const double q = (A * dx + q_lin) * dx + q_row;
      if (q > 4) continue;
      const float* p = row + size_t(x - win.x0) * nc;
      if (rl >= 0 && layer_id(p[rl]) != layer) continue;
      if (rz >= 0 && !m.reference_depth.contains(p[rz])) continue;
      const float w = gaussian_of_q(q);
      Float4 texel;
      if (rgba_adjacent) {
        std::memcpy(&texel, p + rr, sizeof texel);
      } else {
        texel = Float4{p[rr], p[rg], p[rb], ra >= 0 ? p[ra] : 1.0f};
      }
      sum += w * texel;
      wsum += w;
    }
  }
  if (!(wsum > 1e-12f)) return false;
  const float inv_wsum = 1 / wsum;  // (one division, not four)
  for (int i = 0; i < 4; ++i) rgba[i] = sum[i] * inv_wsum;
  return true;
}

// The local map at a one-pixel crack from its two opposite neighbours (left and right, or above and below),
// when they are of one layer at one depth; false otherwise (the general fit decides).
bool crack_map(const Image& view, const ViewChannels& c, const cv::Mat& ids, const Image& ref, int ref_z, int x, int y,
               double depth_jump, LocalMap& m, int& layer) {
  const int w = view.width, h = view.height, nc = view.nchannels();
  auto at = [&](int xx, int yy) { return view.row(yy) + size_t(xx) * nc; };
  auto id = [&](int xx, int yy) { return xx >= 0 && xx < w && yy >= 0 && yy < h ? int(ids.at<uchar>(yy, xx)) : int(kNoLayer); };
  for (int axis = 0; axis < 2; ++axis) {
    const int ax = axis == 0 ? 1 : 0, ay = axis == 0 ? 0 : 1;  // along the pair
    const int a = id(x - ax, y - ay), b = id(x + ax, y + ay);
    if (a == kNoLayer || a != b) continue;
    const float* pa = at(x - ax, y - ay);
    const float* pb = at(x + ax, y + ay);
    if (std::abs(pa[c.z] - pb[c.z]) > depth_jump * std::min(pa[c.z], pb[c.z])) continue;
    // Across the pair: the first neighbour's own neighbours that way, else the same scale turned.
    const cv::Vec2d along(0.5 * (pb[c.sx] - pa[c.sx]), 0.5 * (pb[c.sy] - pa[c.sy]));
    cv::Vec2d across(-along[1], along[0]);
    const int px0 = x - ax - ay, py0 = y - ay - ax, px1 = x - ax + ay, py1 = y - ay + ax;
    if (id(px0, py0) == a && id(px1, py1) == a) {
      const float* q0 = at(px0, py0);
      const float* q1 = at(px1, py1);
      across = cv::Vec2d(0.5 * (q1[c.sx] - q0[c.sx]), 0.5 * (q1[c.sy] - q0[c.sy]));
    }
    m.source = cv::Vec2d(0.5 * (pa[c.sx] + pb[c.sx]), 0.5 * (pa[c.sy] + pb[c.sy]));
    m.J = axis == 0 ? cv::Matx22d(along[0], across[0], along[1], across[1])
                    : cv::Matx22d(across[0], along[0], across[1], along[1]);
    m.depth = 0.5 * (pa[c.z] + pb[c.z]);
    m.reference_depth = DepthRange{};
    if (ref_z >= 0) {  // the two neighbours' texels bound the surface's depth
      KnownDepths ends;
      ends.add(reference_depth_at(ref, ref_z, pa[c.sx], pa[c.sy]));
      ends.add(reference_depth_at(ref, ref_z, pb[c.sx], pb[c.sy]));
      m.reference_depth = widened(ends.lo, ends.hi, depth_jump);
    }
    layer = a;
    return true;
  }
  return false;
}

// Does the layer's surface, mapped back through m, land on its own texels in the reference?
bool covers(const Image& ref, int rl, int ra, int rz, const LocalMap& m, int layer) {
  // The texels around the mapped-back position, not only the one under it: a surface continued past its
  // own silhouette by the fit's extrapolation must not count as covering (it would fatten the layer).
  const int ix = floor_int(m.source[0] - 0.5), iy = floor_int(m.source[1] - 0.5);
  for (int y = iy; y <= iy + 1; ++y)
    for (int x = ix; x <= ix + 1; ++x) {
      if (x < ref.data.x0 || x >= ref.data.x1 || y < ref.data.y0 || y >= ref.data.y1) return false;
      const float* p = ref.row(y) + size_t(x - ref.data.x0) * ref.nchannels();
      if (ra >= 0 && !(p[ra] > 0)) return false;
      if (rl >= 0 && layer_id(p[rl]) != layer) return false;
      if (rz >= 0 && !m.reference_depth.contains(p[rz])) return false;
    }
  // The way there from where the surface is known (its sample nearest the pixel) must not cross a nearer
  // surface of the layer: texels nearer than the fitted surface's depths on it mean the continuation passed
  // that surface's silhouette (a disocclusion beside it, filled from the farther side only), even where
  // what lies beyond has no depth (an unknown disparity, a texel no view pixel came from).
  if (rz >= 0 && std::isfinite(m.anchor[0]) && std::isfinite(m.anchor[1]) && m.reference_depth.lo > 0) {
    const cv::Vec2d d = m.source - m.anchor;
    const int n = std::min(1024, ceil_int(2 * std::max(std::abs(d[0]), std::abs(d[1]))));
    for (int i = 1; i <= n; ++i) {
      const cv::Vec2d at = m.anchor + d * (double(i) / n);
      const int x = floor_int(at[0]), y = floor_int(at[1]);
      if (x < ref.data.x0 || x >= ref.data.x1 || y < ref.data.y0 || y >= ref.data.y1) continue;
      const float* p = ref.row(y) + size_t(x - ref.data.x0) * ref.nchannels();
      if (rl >= 0 && layer_id(p[rl]) != layer) continue;  // another layer's texels: not this layer's surface
      if (known_depth(p[rz]) && p[rz] < m.reference_depth.lo) return false;
    }
  }
  return true;
}

// See-through pixels: a farther surface's pixel that landed in a crack of a nearer, magnified one
// (between two nearer pixels, across, down or diagonally). It belongs to the hole it showed through.
// `depth` holds +inf at holes, so a hole is never a nearer pixel (and a hole marked is one already): the
// test is branch-free and vectorised.
void remove_see_through(cv::Mat& ids, const cv::Mat& depth, double depth_jump) {
  const int w = ids.cols, h = ids.rows;
  cv::Mat see_through(h, w, CV_8U, cv::Scalar(0));
  const float nearer_by = float(1 / (1 + depth_jump));
  pixels::parallel_rows(1, h - 1, [&depth, &see_through, w_ = w, nearer_by_ = nearer_by](int y0, int y1) {
    const int w = w_;
    const float nearer_by = nearer_by_;  // (locals: through the closure, read again after every byte stored)
    for (int y = y0; y < y1; ++y) {
      const float* up = depth.ptr<float>(y - 1);
      const float* mid = depth.ptr<float>(y);
      const float* down = depth.ptr<float>(y + 1);
      uchar* out = see_through.ptr<uchar>(y);
      for (int x = 1; x < w - 1; ++x) {
        const float limit = mid[x] * nearer_by;
        out[x] = uchar(((mid[x - 1] < limit) & (mid[x + 1] < limit)) | ((up[x] < limit) & (down[x] < limit)) |
                       ((up[x - 1] < limit) & (down[x + 1] < limit)) | ((up[x + 1] < limit) & (down[x - 1] < limit)));
      }
    }
  });
  ids.setTo(kNoLayer, see_through);
}

// A silhouette's mixed pixels: the reference's texels beside a nearer surface hold some of its colour while
// their correspondence or depth is the farther surface's, so where the new view opens a gap beside the
// silhouette they stand at the gap's far edge as a line of the nearer surface's colour, and every pass that
// fills from the farther side spreads it into the gap (ghost contours). Covered view pixels within
// `margin` + 1 px of a hole whose texel lies within `margin` px of a nearer texel (by more than depth_jump)
// are made holes, filled as the gap is. Texels of unknown depth are never the nearer surface. `derived`: the
// reference when its depths came from the view (with_depth_from_view): a depth that came from a dropped
// pixel is then the farther surface's only by that pixel's correspondence, so it becomes unknown.
void drop_ghost_contours(cv::Mat& ids, const Image& view, const ViewChannels& c, const Image& reference, int rz,
                         int margin, double depth_jump, Image* derived) {
  const Box win = reference.data.intersected(Box{0, 0, reference.width, reference.height});
  if (margin <= 0 || rz < 0 || win.empty()) return;
  const int nr = reference.nchannels();
  auto texel_z = [&](int x, int y) { return reference.row(y)[size_t(x - reference.data.x0) * nr + rz]; };
  // Beside a gap, not a crack: within margin + 1 px of a hole pixel whose 8 neighbours are holes too (a
  // magnified surface's one-pixel cracks, everywhere on it, are filled from its own texels).
  cv::Mat core, near_hole;
  cv::erode(ids == kNoLayer, core, cv::Mat::ones(3, 3, CV_8U), cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  const cv::Mat reach = cv::Mat::ones(2 * margin + 5, 2 * margin + 5, CV_8U);
  cv::dilate(core, near_hole, reach, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  const float beyond = float(1 + depth_jump);
  cv::Mat drop(ids.size(), CV_8U, cv::Scalar(0));
  std::atomic<bool> any{false};
  pixels::parallel_rows(0, ids.rows, [&](int y0, int y1) {
    bool found = false;
    for (int y = y0; y < y1; ++y) {
      const uchar* id = ids.ptr<uchar>(y);
      const uchar* nh = near_hole.ptr<uchar>(y);
      uchar* d = drop.ptr<uchar>(y);
      const float* p = view.row(y);
      for (int x = 0; x < ids.cols; ++x) {
        if (!nh[x] || id[x] == kNoLayer) continue;
        const float* q = p + size_t(x) * view.nchannels();
        const double sx = q[c.sx], sy = q[c.sy];
        if (!(sx >= win.x0 && sx < win.x1 && sy >= win.y0 && sy < win.y1)) continue;
        const int tx = floor_int(sx), ty = floor_int(sy);
        const float zt = texel_z(tx, ty);
        if (!known_depth(zt)) continue;
        // A texel within `margin` nearer by more than depth_jump (one of unknown depth never is).
        const float limit = zt / beyond;
        bool edge = false;
        for (int yy = std::max(win.y0, ty - margin); yy <= std::min(win.y1 - 1, ty + margin) && !edge; ++yy)
          for (int xx = std::max(win.x0, tx - margin); xx <= std::min(win.x1 - 1, tx + margin); ++xx) {
            const float zn = texel_z(xx, yy);
            if (known_depth(zn) && zn < limit) {
              edge = true;
              break;
            }
          }
        d[x] = uchar(edge);
        found |= edge;
      }
    }
    if (found) any = true;
  });
  if (!any) return;
  ids.setTo(kNoLayer, drop);
  if (!derived) return;
  for (int y = 0; y < ids.rows; ++y) {  // (serial: several view pixels may share a texel)
    const uchar* d = drop.ptr<uchar>(y);
    const float* p = view.row(y);
    for (int x = 0; x < ids.cols; ++x) {
      if (!d[x]) continue;
      const float* q = p + size_t(x) * view.nchannels();
      derived->row(floor_int(q[c.sy]))[size_t(floor_int(q[c.sx]) - derived->data.x0) * nr + rz] = 0;
    }
  }
}

}  // namespace

cv::Mat city_block_distance(const cv::Mat& ids, uchar empty, int limit) {
  CV_Assert(ids.type() == CV_8U);
  CV_Assert(limit >= 1 && limit <= 254);
  const int w = ids.cols, h = ids.rows, cap = limit + 1;
  cv::Mat d(h, w, CV_8U);
  // (What the loops read is copied into locals of each task: through the closure, read again after every
  // byte stored, it kept them from vectorising.)
  pixels::parallel_rows(0, h, [&ids, &d, w_ = w, limit_ = limit, cap_ = cap, empty_ = empty](int y0, int y1) {
    const int w = w_, limit = limit_, cap = cap_;
    const uchar empty = empty_;
    // Along rows. A small limit (a hole's search) by `limit` steps of a 3-tap minimum over the row, which
    // vectorise; the two sweeps of a large one carry a dependency from pixel to pixel (with the column
    // passes vectorised too, HoleFill 0.65 ms faster for search 8 than by the sweeps).
    std::vector<uchar> a(size_t(w) + 2, uchar(cap)), b(size_t(w) + 2, uchar(cap));  // (padded at both ends)
    for (int y = y0; y < y1; ++y) {
      const uchar* id = ids.ptr<uchar>(y);
      uchar* r = d.ptr<uchar>(y);
      if (limit <= 32) {
        for (int x = 0; x < w; ++x) a[size_t(x) + 1] = id[x] != empty ? 0 : uchar(cap);
        for (int step = 0; step < limit; ++step) {
          const uchar* __restrict in = a.data();
          uchar* __restrict out = b.data();
          for (int x = 1; x <= w; ++x) {
            const uchar side = in[x - 1] < in[x + 1] ? in[x - 1] : in[x + 1];
            const uchar via = uchar(side + 1);
            out[x] = in[x] < via ? in[x] : via;
          }
          a.swap(b);
        }
        std::copy(a.begin() + 1, a.begin() + 1 + w, r);
        continue;
      }
      int run = cap;
      for (int x = 0; x < w; ++x) r[x] = uchar(run = id[x] != empty ? 0 : std::min(run + 1, cap));
      run = cap;
      for (int x = w - 1; x >= 0; --x) r[x] = uchar(run = std::min(int(r[x]), std::min(run + 1, cap)));
    }
  });
  constexpr int kColumns = 64;  // a block of columns per task, scanned a row at a time
  pixels::parallel_rows(0, (w + kColumns - 1) / kColumns, [&d, w, h_ = h, cap_ = cap](int b0, int b1) {
    const int x0 = b0 * kColumns, x1 = std::min(w, b1 * kColumns), h = h_, cap = cap_;
    for (int y = 1; y < h; ++y) {
      const uchar* above = d.ptr<uchar>(y - 1);
      uchar* r = d.ptr<uchar>(y);
      for (int x = x0; x < x1; ++x) r[x] = std::min(r[x], uchar(std::min(above[x] + 1, cap)));
    }
    for (int y = h - 2; y >= 0; --y) {
      const uchar* below = d.ptr<uchar>(y + 1);
      uchar* r = d.ptr<uchar>(y);
      for (int x = x0; x < x1; ++x) r[x] = std::min(r[x], uchar(std::min(below[x] + 1, cap)));
    }
  });
  return d;
}

int ray_distance_along_row(const uchar* row, int width, uchar empty, int x, int dx, int limit) {
  const int steps = std::min(limit, dx < 0 ? x : width - 1 - x);  // to the frame's edge at most
  const uint64_t empties = uint64_t(empty) * 0x0101010101010101ull;
  for (int first = 1; first <= steps; first += 8) {  // steps first .. first + 7, as one word
    const int n = std::min(8, steps - first + 1);
    if (n == 8) {
      // The word's bytes in memory order: steps first .. first + 7 to the right, first + 7 .. first to
      // the left. A byte's top bit marks it not empty (set where any bit differs from empty's).
      uint64_t word;
      std::memcpy(&word, row + (dx > 0 ? x + first : x - first - 7), 8);
      const uint64_t differ = word ^ empties, low7 = 0x7f7f7f7f7f7f7f7full;
      const uint64_t taken = (((differ & low7) + low7) | differ) & ~low7;
      if (taken) return dx > 0 ? first + __builtin_ctzll(taken) / 8 : first + 7 - (63 - __builtin_clzll(taken)) / 8;
      continue;
    }
    for (int s = first; s < first + n; ++s)  // the last few before the edge or the limit
      if (row[x + dx * s] != empty) return s;
  }
  return limit + 1;
}

std::array<cv::Mat, 6> ray_distances_across_rows(const cv::Mat& labels, uchar empty, int limit) {
  CV_Assert(labels.type() == CV_8U);
  CV_Assert(limit >= 1 && limit <= 254);
  const int w = labels.cols, h = labels.rows;
  std::array<cv::Mat, 6> rays;
  for (cv::Mat& r : rays) r.create(h, w, CV_8U);
  // A row from the one before it along the ray: d = 1 where that row's pixel one step along is not empty,
  // else that pixel's d + 1 (saturated). The loop vectorises (what it reads copied into locals: through the
  // closure, read again after every byte stored).
  pixels::parallel_rows(0, 6, [&labels, &rays, w_ = w, h_ = h, limit_ = limit, empty_ = empty](int task0, int task1) {
    const int w = w_, h = h_;
    const uchar empty = empty_, none = uchar(limit_ + 1);
    for (int task = task0; task < task1; ++task) {  // a task per direction
      const int dx = kRayDx[task + 2], dy = kRayDy[task + 2];
      const int first = dy < 0 ? 0 : h - 1, end = dy < 0 ? h : -1;
      const int xa = std::max(0, -dx), xb = std::min(w, w - dx);  // x + dx within the frame
      cv::Mat& plane = rays[size_t(task)];
      std::fill(plane.ptr<uchar>(first), plane.ptr<uchar>(first) + w, none);
      for (int y = first - dy; y != end; y -= dy) {
        uchar* __restrict out = plane.ptr<uchar>(y);
        const uchar* __restrict lab = labels.ptr<uchar>(y + dy);
        const uchar* __restrict before = plane.ptr<uchar>(y + dy);
        for (int x = 0; x < xa; ++x) out[x] = none;
        for (int x = xb; x < w; ++x) out[x] = none;
        for (int x = xa; x < xb; ++x) {
          const uchar via = before[x + dx] < none ? uchar(before[x + dx] + 1) : none;
          out[x] = lab[x + dx] != empty ? uchar(1) : via;
        }
      }
    }
  });
  return rays;
}

namespace {

// A step ratio no two depths exceed (any product with it is infinite or NaN, never below a depth): the
// plain bilinear and push.
constexpr float kNoStep = HUGE_VALF;

// What neither pass could fill (nothing of any layer maps there) is interpolated from what was filled by
// pull-push (Gortler et al.'s Lumigraph): weighted sums of 2 x 2 blocks (level 1), coarser levels by area
// resizes until no cell is empty, then back up, each level's cells blended toward the coarser estimate by
// how empty they are; each open pixel takes level 1 at its position, bilinearly. Smooth, in float, and
// marked as such (`kinds`). Weights favour the farther surface, (Z / z_max)^far_bias, so that a gap a
// nearer surface uncovered is filled from what lies behind it rather than smeared from the surface that
// moved away; and where neighbouring cells differ in depth by a step (a ratio a surface within `depth_jump`
// per pixel cannot make over the cells' spacing, at most `inpaint_step`: 1.21 for level 1's cells), the
// push keeps to the farther side: its bilinear taps leave the nearer out, and a partly empty cell nearer
// than the coarser estimate takes that estimate for its empty part (the gap beside a surface is what lay
// behind it). Level 1 is summed by the caller, row by row while the view's rows are in cache (add_row);
// finish() does the rest.
class PullPush {
 public:
  PullPush(int width, int height, double z_max, int far_bias, double step, double fine, bool surface_holes_plain)
      : w_(width), h_(height), inv_z_max_(float(1 / (z_max > 0 ? z_max : 1))), far_bias_(far_bias),
        step_(float(step)), fine_(float(fine)), surface_holes_plain_(surface_holes_plain) {
    pyramid_.resize(1);
    pyramid_[0].rgba.create((h_ + 1) / 2, (w_ + 1) / 2, CV_32FC4);
    pyramid_[0].zlwc.create((h_ + 1) / 2, (w_ + 1) / 2, CV_32FC4);
    open_cells_.create((h_ + 1) / 2, (w_ + 1) / 2, CV_8U);
  }

  // Level 1's row y from the filled rows 2y and 2y + 1 (those below h left out); one thread per row. Each
  // cell is summed in registers, R G B A and Z L W C as two Float4s, and stored once.
  void add_row(const Image& out, const cv::Mat& open, int y) {
    const int w1 = pyramid_[0].rgba.cols, rows = std::min(h_, 2 * y + 2) - 2 * y;
    cv::Vec4f* sums = pyramid_[0].rgba.ptr<cv::Vec4f>(y);
    cv::Vec4f* rest = pyramid_[0].zlwc.ptr<cv::Vec4f>(y);
    const float* filled[2] = {out.row(2 * y), out.row(2 * y + rows - 1)};
    const uchar* is_open[2] = {open.ptr<uchar>(2 * y), open.ptr<uchar>(2 * y + rows - 1)};
    const Float4 coverage = {0, 0, 0, 0.25f};
    thread_local std::vector<float> weights;  // the two rows' pixels' weights, a quarter of far_weight
    weights.resize(2 * size_t(w_));
    for (int r = 0; r < rows; ++r) quarter_far_weights(filled[r], weights.data() + size_t(r) * w_);
    uchar* open_cells = open_cells_.ptr<uchar>(y);
    bool any_empty = false;
    for (int x = 0; x < w1; ++x) {
      Float4 colour = {0, 0, 0, 0}, other = {0, 0, 0, 0};  // R G B A; Z L W C
      bool any_open = false;
      for (int r = 0; r < rows; ++r) {
        Float4 row_colour = {0, 0, 0, 0}, row_other = {0, 0, 0, 0};
        for (int xx = 2 * x; xx < std::min(w_, 2 * x + 2); ++xx) {
          if (is_open[r][xx]) {
            any_open = true;
            continue;
          }
          const float* q = filled[r] + size_t(xx) * kOut;
          const float wz = weights[size_t(r) * w_ + xx];
          Float4 c;
          std::memcpy(&c, q, sizeof c);
          row_colour += wz * c;
          row_other += wz * Float4{q[4], q[5], 1, 0};
          row_other += coverage;
        }
        colour += row_colour, other += row_other;
      }
      std::memcpy(&sums[x], &colour, sizeof colour);
      std::memcpy(&rest[x], &other, sizeof other);
      any_empty |= other[3] == 0;
      open_cells[x] = any_open;
    }
    if (any_empty) any_empty_ = true;
  }

  void finish(Image& out, const cv::Mat& open, cv::Mat& kinds);

 private:
  // A level: premultiplied sums R G B A and Z L, the weight W and the coverage C, as two 4-channel planes
  // (OpenCV resizes at most 4 channels at a time).
  struct Level {
    cv::Mat rgba, zlwc;
  };
  static void push(std::vector<Level>& pyramid, float step, float fine, const cv::Mat& read_at_level_1);
  // A quarter of (Z / z_max)^bias (each pixel's share of its cell) for a row of filled pixels, by repeated
  // squaring over the whole row at once: these loops vectorise, where the exponent's loop per pixel cost
  // as much as the rest of level 1's sums.
  void quarter_far_weights(const float* filled, float* weight) const {
    const int w = w_, bias = far_bias_;
    const float inv_z_max = inv_z_max_;
    thread_local std::vector<float> base_buffer;
    base_buffer.resize(size_t(w));
    float* __restrict base = base_buffer.data();
    float* __restrict power = weight;
    for (int x = 0; x < w; ++x) base[x] = std::max(filled[size_t(x) * kOut + 4], 0.0f) * inv_z_max, power[x] = 1;
    for (int e = bias; e > 0; e >>= 1) {
      if (e & 1)
        for (int x = 0; x < w; ++x) power[x] *= base[x];
      if (e > 1)
        for (int x = 0; x < w; ++x) base[x] *= base[x];
    }
    for (int x = 0; x < w; ++x) power[x] = 0.25f * (power[x] + 1e-30f);
  }
  int w_, h_;
  float inv_z_max_;
  int far_bias_;
  float step_;  // a depth ratio beyond it is a step (HoleFillOptions::inpaint_step)
  float fine_;  // and between neighbouring pixels (1 + depth_jump): at level l, cells 2^(l+1) px apart
  // A step between neighbouring cells of level l: a ratio no surface within `fine` per pixel makes over
  // their spacing, and never more than `step`.
  static float level_step(float step, float fine, int l) {
    if (!(fine < kNoStep)) return step;
    return std::min(step, float(std::pow(double(fine), double(2 << l))));
  }
  bool surface_holes_plain_;  // open pixels within a layer filled without keeping to the farther side
  std::vector<Level> pyramid_;
  cv::Mat open_cells_;  // level 1's cells with an open pixel (add_row)
  std::atomic<bool> any_empty_{false};
};

// Pull-push levels with fewer cells than this run on one thread: the coarser levels are too small to be
// worth waking a second one for.
constexpr size_t kParallelCells = 10000;

// The taps of an area reduction from n samples to m: output i averages the input over [i s, (i + 1) s),
// s = n / m, each input sample weighted by its overlap (the weights cv::resize's INTER_AREA uses).
struct AreaTaps {
  std::vector<int> first;                    // per output: its first input sample
  std::vector<std::array<float, 3>> weight;  // per output: the weights of inputs first, first + 1, first + 2
};
AreaTaps area_taps(int n, int m) {
  AreaTaps t;
  t.first.resize(size_t(m));
  t.weight.assign(size_t(m), {0, 0, 0});
  const double scale = double(n) / m;  // at most 2 here, so no output spans more than three inputs
  for (int i = 0; i < m; ++i) {
    const double a = i * scale, b = std::min(a + scale, double(n)), width = b - a;
    const int lo = floor_int(a);
    t.first[size_t(i)] = lo;
    for (int k = 0; k < 3 && lo + k < n; ++k) {
      const double overlap = std::min(b, double(lo + k + 1)) - std::max(a, double(lo + k));
      if (overlap > 1e-9) t.weight[size_t(i)][size_t(k)] = float(overlap / width);
    }
  }
  return t;
}

// Bilinear resampling of a level up to a finer one, as cv::resize's INTER_LINEAR: output sample i sits at
// (i + 0.5) scale - 0.5 of the input, edges replicated.
struct LinearTap {
  int i0 = 0, i1 = 0;
  float u = 0;  // the weight of i1
};
LinearTap linear_tap(int i, double scale, int n) {
  const double f = (i + 0.5) * scale - 0.5;
  LinearTap t;
  t.i0 = floor_int(f);
  t.u = float(f - t.i0);
  if (t.i0 < 0) t.i0 = 0, t.u = 0;
  if (t.i0 >= n - 1) t.i0 = n - 1, t.u = 0;
  t.i1 = std::min(t.i0 + 1, n - 1);
  return t;
}

// The bilinear resampling of a level's means (R G B A, and Z L W C) that keeps to the farthest surface under
// its taps: a tap nearer than the farthest by more than the step ratio `jump` is left out (the rest
// renormalised), so that across a depth step the gap is filled from behind, not from the surface that moved
// off it. Elsewhere (taps within the ratio: a smooth surface, even a slanted one across coarse cells) the
// plain bilinear.
void far_bilinear(const cv::Mat& rgba_plane, const cv::Mat& zlwc_plane, const LinearTap& tx, const LinearTap& ty, float jump,
                  cv::Vec4f& rgba, cv::Vec4f& zl) {
  const cv::Vec4f* r0 = rgba_plane.ptr<cv::Vec4f>(ty.i0);
  const cv::Vec4f* r1 = rgba_plane.ptr<cv::Vec4f>(ty.i1);
  const cv::Vec4f* z0 = zlwc_plane.ptr<cv::Vec4f>(ty.i0);
  const cv::Vec4f* z1 = zlwc_plane.ptr<cv::Vec4f>(ty.i1);
  const cv::Vec4f* c[4] = {&r0[tx.i0], &r0[tx.i1], &r1[tx.i0], &r1[tx.i1]};
  const cv::Vec4f* d[4] = {&z0[tx.i0], &z0[tx.i1], &z1[tx.i0], &z1[tx.i1]};
  float wt[4] = {(1 - ty.u) * (1 - tx.u), (1 - ty.u) * tx.u, ty.u * (1 - tx.u), ty.u * tx.u};
  float z_far = 0, z_near = HUGE_VALF;
  for (int i = 0; i < 4; ++i)
    if (wt[i] > 0) z_far = std::max(z_far, (*d[i])[0]), z_near = std::min(z_near, (*d[i])[0]);
  float kept = 1;
  if (z_near * jump < z_far) {  // a step under the taps (rare): the nearer ones left out
    kept = 0;
    for (int i = 0; i < 4; ++i) {
      if (wt[i] > 0 && (*d[i])[0] * jump < z_far) wt[i] = 0;
      kept += wt[i];
    }
  }
  rgba = cv::Vec4f::all(0), zl = cv::Vec4f::all(0);
  if (!(kept > 0)) return;
  const float inv_kept = 1 / kept;
  for (int i = 0; i < 4; ++i) {
    const float u = wt[i] * inv_kept;
    rgba += u * *c[i], zl += u * *d[i];
  }
}

// A CV_32FC4 plane reduced to half its size (rounded up) by area, separably: what cv::resize with
// INTER_AREA gives (to float rounding), without its general path's cost at odd sizes (0.37 ms for one
// 427 x 240 plane, a sixth of HoleFill's pull-push).
cv::Mat halve_by_area(const cv::Mat& in) {
  CV_Assert(in.type() == CV_32FC4);
  const int w = (in.cols + 1) / 2, h = (in.rows + 1) / 2;
  const AreaTaps tx = area_taps(in.cols, w), ty = area_taps(in.rows, h);
  cv::Mat out(h, w, CV_32FC4);
  auto rows = [&](int y0, int y1) {
    std::vector<cv::Vec4f> column_sums(size_t(in.cols));
    for (int y = y0; y < y1; ++y) {
      const int r0 = ty.first[size_t(y)];
      const std::array<float, 3>& wy = ty.weight[size_t(y)];
      std::fill(column_sums.begin(), column_sums.end(), cv::Vec4f::all(0));
      for (int k = 0; k < 3; ++k) {
        if (wy[size_t(k)] == 0) continue;
        const cv::Vec4f* row = in.ptr<cv::Vec4f>(r0 + k);
        for (int x = 0; x < in.cols; ++x) column_sums[size_t(x)] += wy[size_t(k)] * row[x];
      }
      cv::Vec4f* o = out.ptr<cv::Vec4f>(y);
      for (int x = 0; x < w; ++x) {
        const int c0 = tx.first[size_t(x)];
        const std::array<float, 3>& wx = tx.weight[size_t(x)];
        cv::Vec4f sum = wx[0] * column_sums[size_t(c0)];
        for (int k = 1; k < 3; ++k)
          if (wx[size_t(k)] != 0) sum += wx[size_t(k)] * column_sums[size_t(c0 + k)];
        o[x] = sum;
      }
    }
  };
  if (in.total() >= kParallelCells) {
    pixels::parallel_rows(0, h, rows);
  } else {
    rows(0, h);
  }
  return out;
}

void PullPush::finish(Image& out, const cv::Mat& open, cv::Mat& kinds) {
  const int w = w_, h = h_, w1 = pyramid_[0].rgba.cols, h1 = pyramid_[0].rgba.rows;
  std::vector<Level>& pyramid = pyramid_;
  bool any_empty = any_empty_;
  // Coarser levels by area, until no cell is empty (or one is left).
  while (any_empty && (pyramid.back().rgba.cols > 1 || pyramid.back().rgba.rows > 1)) {
    const cv::Size half((pyramid.back().rgba.cols + 1) / 2, (pyramid.back().rgba.rows + 1) / 2);
    Level next;
    next.rgba = halve_by_area(pyramid.back().rgba);
    next.zlwc = halve_by_area(pyramid.back().zlwc);
    any_empty = false;
    for (int y = 0; y < half.height && !any_empty; ++y)
      for (int x = 0; x < half.width && !any_empty; ++x) any_empty = next.zlwc.at<cv::Vec4f>(y, x)[3] == 0;
    pyramid.push_back(std::move(next));
  }
  // Which open pixels there are: with EWA off, those within a layer are a surface's holes (a crack of a
  // nearer surface is that surface's: filled plainly, not from behind it), and the others (disocclusions,
  // gaps) are filled from the farther side of any step; both kinds at once push the pyramid twice. With EWA
  // on, an open pixel within a layer is one EWA found no texel of its surface for (beyond the reference's
  // frame): nothing of that surface to keep to, so it goes with the others.
  bool any_within = false, any_between = !surface_holes_plain_;  // (finish runs only with open pixels)
  for (int y = 0; y < h && surface_holes_plain_ && !(any_within && any_between); ++y) {
    const uchar* is_open = open.ptr<uchar>(y);
    const uchar* kind = kinds.ptr<uchar>(y);
    for (int x = 0; x < w; ++x)
      if (is_open[x]) (kind[x] == kIntralayer ? any_within : any_between) = true;
  }
  std::vector<Level> plain;
  if (any_within && any_between)
    for (const Level& l : pyramid) plain.push_back(Level{l.rgba.clone(), l.zlwc.clone()});
  if (any_within && !any_between) plain.swap(pyramid);
  // Level 1 is read only under the open pixels' bilinear taps: the cells within one of a cell with an open
  // pixel (a pixel's taps are the cells under it and beside it). Elsewhere (most of it: 3-20% of the room's
  // cells are read) its push is not needed.
  cv::Mat read_at_level_1;
  cv::dilate(open_cells_, read_at_level_1, cv::Mat::ones(3, 3, CV_8U));
  if (!plain.empty()) push(plain, kNoStep, kNoStep, read_at_level_1);
  if (!pyramid.empty()) push(pyramid, step_, fine_, read_at_level_1);
  // Level 0: each open pixel takes level 1 at its position, bilinearly (pixel centres).
  const float first_step = level_step(step_, fine_, 0);
  pixels::parallel_rows(0, h, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y) {
      const uchar* is_open = open.ptr<uchar>(y);
      const LinearTap ty = linear_tap(y, 0.5, h1);
      for (int x = 0; x < w; ++x) {
        if (!is_open[x]) continue;
        const LinearTap tx = linear_tap(x, 0.5, w1);
        const bool within = surface_holes_plain_ && kinds.at<uchar>(y, x) == kIntralayer;
        const Level& first = within ? plain[0] : pyramid[0];
        cv::Vec4f rgba, zl;
        far_bilinear(first.rgba, first.zlwc, tx, ty, within ? kNoStep : first_step, rgba, zl);
        float* o6 = out.row(y) + size_t(x) * kOut;
        for (int k = 0; k < 4; ++k) o6[k] = rgba[k];
        o6[4] = zl[0];
        o6[5] = float(layer_id(std::max(0.0f, zl[1])));
        kinds.at<uchar>(y, x) = kInpainted;
      }
    }
  });
}

// Push: each level's sums become means, blended toward the coarser level's by how empty the cells are;
// the coarsest level's means as they are. The coarser level is resized up bilinearly (as cv::resize's
// INTER_LINEAR: centres aligned, edges replicated) at the partly empty cells only: most are full. Across a
// step (neighbouring cells' depths beyond the ratio `jump`) the taps keep to the farther side, and a partly
// empty cell nearer than the coarser estimate takes that estimate for its empty part. Level 1's cells only
// where `read_at_level_1` is set (the others keep their sums).
void PullPush::push(std::vector<Level>& pyramid, float step, float fine, const cv::Mat& read_at_level_1) {
  for (int l = int(pyramid.size()) - 1; l >= 0; --l) {
    const float jump = level_step(step, fine, l);
    Level& here = pyramid[size_t(l)];
    const Level* coarser = l + 1 < int(pyramid.size()) ? &pyramid[size_t(l) + 1] : nullptr;
    const double scale_x = coarser ? double(coarser->rgba.cols) / here.rgba.cols : 0;
    const double scale_y = coarser ? double(coarser->rgba.rows) / here.rgba.rows : 0;
    auto rows = [&](int y0, int y1) {
      for (int y = y0; y < y1; ++y) {
        cv::Vec4f* sums = here.rgba.ptr<cv::Vec4f>(y);
        cv::Vec4f* rest = here.zlwc.ptr<cv::Vec4f>(y);
        const LinearTap ty = coarser ? linear_tap(y, scale_y, coarser->rgba.rows) : LinearTap{};
        const uchar* read = l == 0 ? read_at_level_1.ptr<uchar>(y) : nullptr;
        for (int x = 0; x < here.rgba.cols; ++x) {
          if (read && !read[x]) continue;
          float share = coarser ? std::min(rest[x][3], 1.0f) : 1.0f;
          const float inv = 1 / std::max(rest[x][2], 1e-30f);
          cv::Vec4f up_sums, up_rest;
          if (share < 1) {
            const LinearTap tx = linear_tap(x, scale_x, coarser->rgba.cols);
            far_bilinear(coarser->rgba, coarser->zlwc, tx, ty, jump, up_sums, up_rest);
            if (rest[x][0] * inv * jump < up_rest[0]) share = 0;  // the near side of a step
          }
          sums[x] *= inv * share;
          rest[x][0] *= inv * share, rest[x][1] *= inv * share;
          if (share < 1) {
            sums[x] += up_sums * (1 - share);
            rest[x][0] += up_rest[0] * (1 - share), rest[x][1] += up_rest[1] * (1 - share);
          }
        }
      }
    };
    if (here.rgba.total() >= kParallelCells) {
      pixels::parallel_rows(0, here.rgba.rows, rows);
    } else {
      rows(0, here.rgba.rows);
    }
  }
}

// A reference without a Z channel (an image whose view was transferred by correspondences or disparity)
// with the depth it was transferred at: each covered view pixel's Z at the texel its (sx, sy) came from, the
// nearest where several land on one; texels no view pixel came from (hidden in the view, outside it, or
// never transferred: an unknown disparity) have none (0: unknown). Without depths, covers() and EWA would
// take any texel of the layer, and the farther side's fit, continued across a nearer object's silhouette
// into the disocclusion that object opened, would find the object's own texels there and draw a second,
// offset copy of it. The view's depths are along the virtual camera's axis, not the reference's, but every
// depth the filling compares (the fitted surface's range and the texels tested against it) comes from
// this one plane, and the comparisons are relative (depth_jump).
Image with_depth_from_view(const Image& ref, const Image& view, const ViewChannels& c) {
  std::vector<std::string> names = ref.channels;
  names.push_back("Z");
  const Box& win = ref.data;
  const int nr = ref.nchannels(), n = nr + 1, nv = view.nchannels();
  Image out = Image::uninitialised(ref.width, ref.height, win, names);
  pixels::parallel_rows(win.y0, win.y1, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y) {
      const float* in = ref.row(y);
      float* o = out.row(y);
      for (int x = win.x0; x < win.x1; ++x, in += nr, o += n) {
        std::memcpy(o, in, size_t(nr) * sizeof(float));
        o[nr] = 0;
      }
    }
  });
  // Serial: a texel may receive several view pixels (a magnified surface), and the nearest must win.
  for (int y = 0; y < view.height; ++y) {
    const float* p = view.row(y);
    for (int x = 0; x < view.width; ++x, p += nv) {
      if (!(p[c.a] > 0) || !known_depth(p[c.z])) continue;
      const double sx = p[c.sx], sy = p[c.sy];
      if (!(sx >= win.x0 && sx < win.x1 && sy >= win.y0 && sy < win.y1)) continue;
      float& z = out.row(floor_int(sy))[size_t(floor_int(sx) - win.x0) * n + nr];
      if (z == 0 || p[c.z] < z) z = p[c.z];
    }
  }
  return out;
}

}  // namespace

// The width of the cells of a pair of rows that share their fits (fill_holes).
constexpr int kCellWidth = 4;

Image fill_holes(const Image& view, const Image& given_reference, const Image* exposed, const HoleFillOptions& o,
                 cv::Mat* kinds_out, HoleFillSummary* summary) {
  const ViewChannels c = view_channels(view, "image");
  if (!(view.data == Box{0, 0, view.width, view.height}))
    throw BadHoleInput("image", "the view's data window must be its whole format");
  if (given_reference.data.intersected(Box{0, 0, given_reference.width, given_reference.height}).empty())
    throw BadHoleInput("reference", "the reference holds no pixels (an empty data window)");
  // Without a reference Z, the depths the view was transferred at stand in for it (with_depth_from_view).
  std::optional<Image> derived;
  if (given_reference.channel("Z") < 0 && given_reference.channel("R") >= 0 && given_reference.channel("G") >= 0 &&
      given_reference.channel("B") >= 0)
    derived.emplace(with_depth_from_view(given_reference, view, c));
  const Image& reference = derived ? *derived : given_reference;
  const int rr = reference.channel("R"), rg = reference.channel("G"), rb = reference.channel("B"),
            ra = reference.channel("A"), rl = reference.channel("L"), rz = reference.channel("Z");
  if (rr < 0 || rg < 0 || rb < 0) throw BadHoleInput("reference", "the reference has no R, G and B channels");
  ViewChannels e{};
  if (exposed) {
    e = view_channels(*exposed, "exposed");
    if (exposed->width != view.width || exposed->height != view.height)
      throw BadHoleInput("exposed", "the exposed pixels' format differs from the view's");
  }
  if (!(o.max_radius >= 0.5 && o.max_radius <= 256)) throw BadHoleInput("max_radius", "max_radius must be 0.5 to 256 px");
  if (!(o.depth_jump > 0)) throw BadHoleInput("depth_jump", "depth_jump must be positive");
  if (!(o.inpaint_step > 1)) throw BadHoleInput("inpaint_step", "inpaint_step must be above 1");
  if (o.search < 1 || o.search > 254) throw BadHoleInput("search", "search must be 1 to 254 px");
  if (o.edge_margin < 0 || o.edge_margin > 16) throw BadHoleInput("edge_margin", "edge_margin must be 0 to 16 px");
  const int w = view.width, h = view.height, nc = view.nchannels();
  static std::atomic<uint64_t> calls{0};
  const uint64_t call = ++calls;  // (from 1: a stamp of 0 is no fit's)
  // A covered pixel's R G B A Z L are then the view's first six channels, copied as one block.
  const bool view_is_output_first = c.r == 0 && c.g == 1 && c.b == 2 && c.a == 3 && c.z == 4 && c.l == 5;

  // The view's layer ids and depths as compact planes: every later pass scans them, not the 8-channel view.
  // (ids over a buffer 16 bytes longer: the fit's gather loads 16 ids at a time, past a row's end)
  cv::Mat ids_buffer(1, h * w + 16, CV_8U, cv::Scalar(kNoLayer));
  cv::Mat ids(h, w, CV_8U, ids_buffer.data), depth(h, w, CV_32F);
  std::mutex z_mutex;
  double z_max = 0;  // the farthest covered depth (the pull-push's weights)
  pixels::parallel_rows(0, h, [&](int y0, int y1) {
    // (locals: through the captures, read again after every byte stored)
    const int width = w, channels = nc, ca = c.a, cl = c.l, cz = c.z;
    float band_max = 0;
    for (int y = y0; y < y1; ++y) {
      const float* p = view.row(y);
      uchar* d = ids.ptr<uchar>(y);
      float* z = depth.ptr<float>(y);
      for (int x = 0; x < width; ++x, p += channels) {
        const bool covered = p[ca] > 0;
        d[x] = covered ? uchar(std::min(layer_id(p[cl]), int(kNoLayer) - 1)) : kNoLayer;
        z[x] = covered ? p[cz] : HUGE_VALF;  // a hole is nearer than nothing (the see-through test)
        if (covered) band_max = std::max(band_max, p[cz]);
      }
    }
    std::lock_guard<std::mutex> lock(z_mutex);
    z_max = std::max(z_max, double(band_max));
  });
  remove_see_through(ids, depth, o.depth_jump);
  drop_ghost_contours(ids, view, c, reference, rz, o.edge_margin, o.depth_jump, derived ? &*derived : nullptr);
  // City-block distance to the nearest covered pixel: deeper in a hole than `search`, no layer is near
  // enough to scan for or fit; and how far each hole pixel's first covered pixel lies in each direction with
  // a vertical step. (Only distances up to search are read, and 1 for cracks.)
  const int distance_limit = std::max(o.search, 1);
  const cv::Mat gap = city_block_distance(ids, kNoLayer, distance_limit);
  const std::array<cv::Mat, 6> rays = ray_distances_across_rows(ids, kNoLayer, distance_limit);
  Image out = Image::uninitialised(w, h, Box{0, 0, w, h}, {"R", "G", "B", "A", "Z", "L"});  // all written below
  cv::Mat kinds(h, w, CV_8U, cv::Scalar(kCovered));
  cv::Mat open(h, w, CV_8U, cv::Scalar(0));
  std::atomic<int> n_intra{0}, n_inter{0}, f_intra{0}, f_inter{0}, n_extended{0};
  // Rows two at a time, so that pull-push's level 1 is summed from them while they are in cache.
  std::optional<PullPush> pull_push;
  if (o.inpaint_rest) pull_push.emplace(w, h, z_max, o.far_bias, o.inpaint_step, 1 + o.depth_jump, !o.intralayer);
  pixels::parallel_rows(0, (h + 1) / 2, [&](int pair0, int pair1) {
    int ni = 0, ne = 0, fi = 0, fe = 0, pa = 0;
    // The cells of a pair of rows, kCellWidth pixels wide, share a layer's local map: the first of their
    // pixels to need it fits it, the others take it moved to themselves (an affine map moves exactly), and
    // a fit that found too few samples is not tried again in the cell. Up to two layers per cell. Against
    // a fit per pixel, 2 x 2 cells were as accurate on the room, on the cones' holes 0.15-0.27 dB better
    // between the two real views and up to 0.19 dB worse beyond them; 4 x 2 cells against 2 x 2: 27% fewer
    // fits (0.4 ms per frame), the room's holes within a layer 0.06 dB worse, the cones' 0.00-0.06 better.
    // The fits live in a buffer of the thread's, kept between calls (a task is often a single pair of
    // rows), stamped with the call and the pair they were made for: any other stamp is stale, so nothing is
    // reset or constructed per task.
    thread_local std::vector<CellFit> cell_fits;
    const size_t n_cell_fits = 2 * size_t((w + kCellWidth - 1) / kCellWidth);
    if (cell_fits.size() < n_cell_fits) cell_fits.resize(n_cell_fits);
    for (int pair = pair0; pair < pair1; ++pair) {
      const uint64_t stamp = (call << 32) | uint64_t(pair);
      for (int y = 2 * pair; y < std::min(h, 2 * pair + 2); ++y) {
        const float* in = view.row(y);
        float* o6 = out.row(y);
        const uchar* gap_row = gap.ptr<uchar>(y);
        const uchar* id_row = ids.ptr<uchar>(y);
        for (int x = 0; x < w; ++x, o6 += kOut) {
          const float* p = in + size_t(x) * nc;
          if (id_row[x] != kNoLayer) {
            if (view_is_output_first) {
              std::memcpy(o6, p, kOut * sizeof(float));
            } else {
              o6[0] = p[c.r], o6[1] = p[c.g], o6[2] = p[c.b], o6[3] = p[c.a], o6[4] = p[c.z], o6[5] = p[c.l];
            }
            continue;
          }
          std::fill(o6, o6 + kOut, 0.0f);  // a hole: what no pass below fills stays zero
          uchar& kind = kinds.at<uchar>(y, x);
          // A crack (the common case: a surface magnified): covered neighbours of one layer on opposite sides
          // at one depth. The surface covers the pixel; its map there is the neighbours' mean and their
          // difference, the other direction's from the first neighbour's own neighbours.
          {
            LocalMap m;
            int layer = -1;
            // (gap 1: a covered 4-neighbour, which a crack needs)
            if (o.intralayer && gap_row[x] == 1 && crack_map(view, c, ids, reference, rz, x, y, o.depth_jump, m, layer) &&
                ewa(reference, rr, rg, rb, ra, rl, rz, m, layer, o.max_radius, o6)) {
              kind = kIntralayer;
              o6[4] = float(m.depth);
              o6[5] = float(layer);
              ++ni, ++fi;
              continue;
            }
          }
          // The layers around the hole pixel: the first covered pixel in each of the 8 directions, nearest
          // surface first. A layer whose surface, continued by its local map, covers the pixel (the mapped-back
          // position lands on its own texels in the reference) has a hole within it (paper 3.3: undersampled,
          // surrounded by itself): EWA. Where none does, the pixel is between layers (a disocclusion).
          const int* dx = kRayDx;
          const int* dy = kRayDy;
          std::array<std::tuple<float, int, int, int>, 8> around;  // (depth, layer, distance, direction)
          int n_around = 0;
          for (int k = 0; k < 8 && gap_row[x] <= o.search; ++k) {
            // (as far as `search` or the frame's edge, whichever is nearer)
            const int step = k < 2 ? ray_distance_along_row(id_row, w, kNoLayer, x, dx[k], distance_limit)
                                   : rays[size_t(k - 2)].ptr<uchar>(y)[x];
            if (step > o.search) continue;
            const int xx = x + dx[k] * step, yy = y + dy[k] * step;
            around[size_t(n_around++)] = {depth.ptr<float>(yy)[xx], int(ids.ptr<uchar>(yy)[xx]), step, k};
          }
          for (int i = 1; i < n_around; ++i)  // nearest first (at most 8: insertion)
            for (int j = i; j > 0 && around[size_t(j)] < around[size_t(j - 1)]; --j) std::swap(around[size_t(j)], around[size_t(j - 1)]);
          bool within = false;
          for (int i = 0; i < n_around && !within; ++i) {
            const int layer = std::get<1>(around[size_t(i)]);
            bool tried = false;
            for (int j = 0; j < i; ++j) tried |= std::get<1>(around[size_t(j)]) == layer;
            if (tried) continue;
            // The fit's window starts where this layer's nearest pixel is (nothing nearer to gather).
            int nearest = o.search;
            for (int j = i; j < n_around; ++j)
              if (std::get<1>(around[size_t(j)]) == layer) nearest = std::min(nearest, std::get<2>(around[size_t(j)]));
            int first = 1;
            while (first < nearest) first *= 2;
            if (first > o.search) continue;
            LocalMap m;
            bool fitted;
            CellFit* cell = &cell_fits[size_t(2 * (x / kCellWidth))];
            if (cell[0].stamp == stamp && cell[0].layer == layer) {
              m = moved(cell[0].m, x - cell[0].x, y - cell[0].y), fitted = cell[0].ok;
            } else if (cell[1].stamp == stamp && cell[1].layer == layer) {
              m = moved(cell[1].m, x - cell[1].x, y - cell[1].y), fitted = cell[1].ok;
            } else {
              fitted = fit_local_map(view, c, ids, reference, rz, x, y, layer, first, o.search, o.depth_jump, m);
              CellFit& f = cell[0].stamp != stamp ? cell[0] : cell[1];
              f.stamp = stamp, f.layer = layer, f.x = x, f.y = y, f.ok = fitted, f.m = m;
            }
            if (!fitted || !covers(reference, rl, ra, rz, m, layer)) continue;
            within = true;
            kind = kIntralayer;
            ++ni;
            if (o.intralayer && ewa(reference, rr, rg, rb, ra, rl, rz, m, layer, o.max_radius, o6)) {
              o6[4] = float(m.depth);
              o6[5] = float(layer);
              ++fi;
            }
          }
          if (within) {
            if (o6[3] > 0) continue;
          } else {
            kind = kInterlayer;  // no layer's surface reaches it
            ++ne;
            const Box& eb = exposed ? exposed->data : Box{};
            const float* q = exposed && x >= eb.x0 && x < eb.x1 && y >= eb.y0 && y < eb.y1
                                 ? exposed->row(y) + size_t(x - eb.x0) * exposed->nchannels()
                                 : nullptr;
            if (o.interlayer && q && q[e.a] > 0) {
              o6[0] = q[e.r], o6[1] = q[e.g], o6[2] = q[e.b], o6[3] = q[e.a], o6[4] = q[e.z], o6[5] = q[e.l];
              ++fe;
              continue;
            }
            // Nothing hidden there, but a depth step around it (a nearer surface moved off a farther one):
            // the farther side's nearest pixels, by inverse distance, extend the background into the gap.
            const float z_near = n_around ? std::get<0>(around[0]) : 0.0f;
            const float z_far = n_around ? std::get<0>(around[size_t(n_around - 1)]) : 0.0f;
            if (o.inpaint_rest && n_around >= 2 && z_far > z_near * (1 + o.depth_jump)) {
              const float split = std::sqrt(z_near * z_far);
              double acc[6] = {0, 0, 0, 0, 0, 0}, wsum = 0;
              for (int i = 0; i < n_around; ++i) {
                const auto& [z, id, step, k] = around[size_t(i)];
                if (z < split) continue;
                const float* q2 = view.row(y + dy[k] * step) + size_t(x + dx[k] * step) * nc;
                const double wgt = 1.0 / step;
                acc[0] += wgt * q2[c.r], acc[1] += wgt * q2[c.g], acc[2] += wgt * q2[c.b], acc[3] += wgt * q2[c.a];
                acc[4] += wgt * q2[c.z];
                wsum += wgt;
                (void)id;
              }
              for (int k = 0; k < 5; ++k) o6[k] = float(acc[k] / wsum);
              o6[5] = float(std::get<1>(around[size_t(n_around - 1)]));
              kind = kInpainted;
              ++pa;
              continue;
            }
          }
          open.at<uchar>(y, x) = 255;
        }
      }
      if (pull_push) pull_push->add_row(out, open, pair);
    }
    n_intra += ni, n_inter += ne, f_intra += fi, f_inter += fe, n_extended += pa;
  });

  HoleFillSummary s;
  s.intralayer = n_intra, s.interlayer = n_inter, s.filled_intralayer = f_intra, s.filled_interlayer = f_inter;
  s.open = cv::countNonZero(open);
  s.inpainted = n_extended;
  if (s.open > 0 && s.open < w * h && o.inpaint_rest) {
    pull_push->finish(out, open, kinds);
    s.inpainted += s.open;
    s.open = 0;
  }
  for (int y = 0; y < h && s.open > 0; ++y)
    for (int x = 0; x < w; ++x)
      if (open.at<uchar>(y, x)) kinds.at<uchar>(y, x) = kOpen;
  if (kinds_out) *kinds_out = kinds;
  if (summary) *summary = s;
  return out;
}

}  // namespace swg::ibr
