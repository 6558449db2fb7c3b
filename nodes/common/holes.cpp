#include "nodes/common/holes.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "nodes/common/pixels.h"

namespace swg::ibr {

namespace {

constexpr int kOut = 6;  // R G B A Z L

struct ViewChannels {
  int r, g, b, a, z, l, sx, sy;
};

ViewChannels view_channels(const Image& v) {
  ViewChannels c{v.channel("R"), v.channel("G"), v.channel("B"), v.channel("A"),
                 v.channel("Z"), v.channel("L"), v.channel("sx"), v.channel("sy")};
  if (c.r < 0 || c.g < 0 || c.b < 0 || c.a < 0 || c.z < 0 || c.l < 0 || c.sx < 0 || c.sy < 0)
    throw std::invalid_argument("a view needs channels R G B A Z L sx sy (TrifocalTransfer's image)");
  return c;
}

int layer_id(float l) { return int(std::lround(l)); }

// The local affine map from view pixels to reference pixels (and depth) at a hole pixel, fitted by weighted
// least squares to the covered pixels of its layer nearby. False where there are too few of them.
struct LocalMap {
  cv::Vec2d source;
  cv::Matx22d J;  // d(source) / d(view pixel)
  double depth;
};

bool fit_local_map(const Image& view, const ViewChannels& c, int x, int y, int layer, int search, LocalMap& out) {
  const int nc = view.nchannels();
  for (int r = 2; r <= std::max(2, search); r *= 2) {
    cv::Matx33d N = cv::Matx33d::zeros();
    cv::Matx33d rhs = cv::Matx33d::zeros();  // columns: sx, sy, Z
    int count = 0;
    const double s2 = 0.5 * r * r;
    for (int yy = std::max(0, y - r); yy <= std::min(view.height - 1, y + r); ++yy) {
      const float* row = view.row(yy);
      for (int xx = std::max(0, x - r); xx <= std::min(view.width - 1, x + r); ++xx) {
        const float* p = row + size_t(xx) * nc;
        if (!(p[c.a] > 0) || layer_id(p[c.l]) != layer) continue;
        const double dx = xx - x, dy = yy - y, w = std::exp(-(dx * dx + dy * dy) / (2 * s2));
        const cv::Vec3d f(1, dx, dy);
        N += w * f * f.t();
        const cv::Vec3d v(p[c.sx], p[c.sy], p[c.z]);
        rhs += w * f * v.t();
        ++count;
      }
    }
    if (count < 6) continue;
    const double det = cv::determinant(N);
    if (!(det > 1e-9 * std::pow(cv::trace(N), 3))) continue;  // samples on a line: look wider
    const cv::Matx33d coef = N.inv() * rhs;  // rows: value, d/dx, d/dy
    out.source = cv::Vec2d(coef(0, 0), coef(0, 1));
    out.J = cv::Matx22d(coef(1, 0), coef(2, 0), coef(1, 1), coef(2, 1));
    out.depth = coef(0, 2);
    if (!(out.depth > 0)) {  // an extrapolated depth past the camera: the neighbours' own, weighted
      out.depth = rhs(0, 2) / N(0, 0);
    }
    return std::isfinite(out.source[0]) && std::isfinite(out.source[1]) && out.depth > 0;
  }
  return false;
}

// EWA of the reference layer's texels of `layer` under the Gaussian footprint of the map. Writes
// premultiplied R G B A (texels of other layers are left out; A = 0 texels of the layer count, so edges
// stay premultiplied). False if no texel of the layer is under the footprint.
bool ewa(const Image& ref, int rr, int rg, int rb, int ra, int rl, const LocalMap& m, int layer, double max_radius,
         float* rgba) {
  // Footprint: the view pixel (unit variance of 1/4) mapped back, plus the same reconstruction filter.
  cv::Matx22d V = 0.25 * (m.J * m.J.t() + cv::Matx22d::eye());
  cv::Matx21d eval;
  cv::Matx22d evec;
  cv::eigen(V, eval, evec);
  const double lo = 0.25, hi = max_radius * max_radius;  // axes (sigma) in [0.5, max_radius] px
  const double l0 = std::clamp(eval(0), lo, hi), l1 = std::clamp(eval(1), lo, hi);
  // Clamped covariance, inverted through its eigenvectors (rows of evec).
  const cv::Vec2d e0(evec(0, 0), evec(0, 1)), e1(evec(1, 0), evec(1, 1));
  const cv::Matx22d Q = (1 / l0) * cv::Matx22d(e0[0] * e0[0], e0[0] * e0[1], e0[0] * e0[1], e0[1] * e0[1]) +
                        (1 / l1) * cv::Matx22d(e1[0] * e1[0], e1[0] * e1[1], e1[0] * e1[1], e1[1] * e1[1]);
  const double extent = 3 * std::sqrt(std::max(l0, l1));
  const int nc = ref.nchannels();
  const Box& win = ref.data;
  const int x0 = std::max(win.x0, int(std::floor(m.source[0] - extent))),
            x1 = std::min(win.x1 - 1, int(std::ceil(m.source[0] + extent)));
  const int y0 = std::max(win.y0, int(std::floor(m.source[1] - extent))),
            y1 = std::min(win.y1 - 1, int(std::ceil(m.source[1] + extent)));
  double sum[4] = {0, 0, 0, 0}, wsum = 0;
  for (int y = y0; y <= y1; ++y) {
    const float* row = ref.row(y);
    for (int x = x0; x <= x1; ++x) {
      const float* p = row + size_t(x - win.x0) * nc;
      if (rl >= 0 && layer_id(p[rl]) != layer) continue;
      const double dx = x + 0.5 - m.source[0], dy = y + 0.5 - m.source[1];
      const double q = Q(0, 0) * dx * dx + 2 * Q(0, 1) * dx * dy + Q(1, 1) * dy * dy;
      if (q > 9) continue;
      const double w = std::exp(-0.5 * q);
      sum[0] += w * p[rr];
      sum[1] += w * p[rg];
      sum[2] += w * p[rb];
      sum[3] += w * (ra >= 0 ? p[ra] : 1.0);
      wsum += w;
    }
  }
  if (!(wsum > 1e-12)) return false;
  for (int i = 0; i < 4; ++i) rgba[i] = float(sum[i] / wsum);
  return true;
}

}  // namespace

Image fill_holes(const Image& view, const Image& reference, const Image* exposed, const HoleFillOptions& o,
                 cv::Mat* kinds_out, HoleFillSummary* summary) {
  const ViewChannels c = view_channels(view);
  if (!(view.data == Box{0, 0, view.width, view.height}))
    throw std::invalid_argument("the view's data window must be its whole format");
  const int rr = reference.channel("R"), rg = reference.channel("G"), rb = reference.channel("B"),
            ra = reference.channel("A"), rl = reference.channel("L");
  if (rr < 0 || rg < 0 || rb < 0) throw std::invalid_argument("the reference has no R, G and B channels");
  ViewChannels e{};
  if (exposed) {
    e = view_channels(*exposed);
    if (exposed->width != view.width || exposed->height != view.height)
      throw std::invalid_argument("the exposed pixels' format differs from the view's");
  }
  if (!(o.max_radius >= 0.5 && std::isfinite(o.max_radius)))
    throw std::invalid_argument("max_radius must be at least 0.5 px");
  const int w = view.width, h = view.height, nc = view.nchannels();

  // Holes and their components; a component's kind from the layers on its border.
  cv::Mat hole(h, w, CV_8U);
  for (int y = 0; y < h; ++y) {
    const float* row = view.row(y);
    for (int x = 0; x < w; ++x) hole.at<uchar>(y, x) = row[size_t(x) * nc + c.a] > 0 ? 0 : 255;
  }
  cv::Mat labels;
  const int n = cv::connectedComponents(hole, labels, 8, CV_32S);
  std::vector<int> border_layer(size_t(n), -1);  // -1: none seen yet
  std::vector<char> mixed(size_t(n), 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int lab = labels.at<int>(y, x);
      if (lab == 0) continue;
      const int nx[4] = {x - 1, x + 1, x, x}, ny[4] = {y, y, y - 1, y + 1};
      for (int k = 0; k < 4; ++k) {
        if (nx[k] < 0 || nx[k] >= w || ny[k] < 0 || ny[k] >= h || labels.at<int>(ny[k], nx[k]) != 0) continue;
        const int id = layer_id(view.row(ny[k])[size_t(nx[k]) * nc + c.l]);
        int& b = border_layer[size_t(lab)];
        if (b < 0) b = id;
        else if (b != id) mixed[size_t(lab)] = 1;
      }
    }

  Image out(w, h, Box{0, 0, w, h}, {"R", "G", "B", "A", "Z", "L"});
  cv::Mat kinds(h, w, CV_8U, cv::Scalar(kCovered));
  std::atomic<int> filled_intra{0}, filled_inter{0};
  pixels::parallel_rows(0, h, [&](int y0, int y1) {
    int fi = 0, fe = 0;
    for (int y = y0; y < y1; ++y) {
      const float* in = view.row(y);
      float* o6 = out.row(y);
      for (int x = 0; x < w; ++x, o6 += kOut) {
        const float* p = in + size_t(x) * nc;
        const int lab = labels.at<int>(y, x);
        if (lab == 0) {
          o6[0] = p[c.r], o6[1] = p[c.g], o6[2] = p[c.b], o6[3] = p[c.a], o6[4] = p[c.z], o6[5] = p[c.l];
          continue;
        }
        const int layer = border_layer[size_t(lab)];
        uchar& kind = kinds.at<uchar>(y, x);
        if (layer < 0) {
          kind = kOpen;
        } else if (mixed[size_t(lab)]) {
          kind = kInterlayer;
          const float* q = exposed ? exposed->row(y) + size_t(x) * exposed->nchannels() : nullptr;
          if (o.interlayer && q && q[e.a] > 0) {
            o6[0] = q[e.r], o6[1] = q[e.g], o6[2] = q[e.b], o6[3] = q[e.a], o6[4] = q[e.z], o6[5] = q[e.l];
            ++fe;
            continue;
          }
        } else {
          kind = kIntralayer;
          LocalMap m;
          if (o.intralayer && fit_local_map(view, c, x, y, layer, o.search, m) &&
              ewa(reference, rr, rg, rb, ra, rl, m, layer, o.max_radius, o6)) {
            o6[4] = float(m.depth);
            o6[5] = float(layer);
            ++fi;
            continue;
          }
        }
        // Left open: 0 everywhere; the kind map says it was not filled.
        kind = kind == kInterlayer || kind == kIntralayer ? uchar(kind | 0x80) : kind;
      }
    }
    filled_intra += fi;
    filled_inter += fe;
  });

  HoleFillSummary s;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      uchar& k = kinds.at<uchar>(y, x);
      const bool open = (k & 0x80) || k == kOpen;
      const uchar base = uchar(k & 0x7f);
      if (base == kIntralayer) ++s.intralayer;
      if (base == kInterlayer) ++s.interlayer;
      if (open) {
        ++s.open;
        k = kOpen;
      }
    }
  s.filled_intralayer = filled_intra;
  s.filled_interlayer = filled_inter;
  if (kinds_out) *kinds_out = kinds;
  if (summary) *summary = s;
  return out;
}

}  // namespace swg::ibr
