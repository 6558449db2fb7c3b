#include "nodes/common/tracker.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <mutex>
#include <stdexcept>

#include <ceres/ceres.h>
#include <opencv2/imgproc.hpp>

#include "nodes/common/least_squares.h"
#include "nodes/common/pixels.h"

namespace swg::figure {

namespace {

cv::Vec2d normal(const cv::Vec2d& d) { return {-d[1], d[0]}; }

cv::Vec2d sample_point(const Posed& p, const Sample& s) {
  return p.joint[s.link] + p.direction[s.link] * (s.f * p.length[s.link]) + normal(p.direction[s.link]) * s.b;
}

double blur_sigma(int level) { return level == 0 ? 0.0 : std::ldexp(1.0, level); }

double segment_distance(const cv::Vec2d& x, const cv::Vec2d& a, const cv::Vec2d& b) {
  const cv::Vec2d ab = b - a;
  const double len2 = ab.dot(ab);
  const double t = len2 > 0 ? std::clamp((x - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return cv::norm(x - (a + ab * t));
}

// Pixels the figure's capsules cover, padded by `pad`, clipped to the frame.
cv::Rect figure_box(const Skeleton& sk, const Posed& p, double pad, cv::Size frame) {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (size_t i = 0; i < sk.links.size(); ++i) {
    const double r = sk.links[i].width / 2 + pad;
    for (const cv::Vec2d& q : {p.joint[i], p.end(int(i))}) {
      x0 = std::min(x0, q[0] - r); y0 = std::min(y0, q[1] - r);
      x1 = std::max(x1, q[0] + r); y1 = std::max(y1, q[1] + r);
    }
  }
  if (!(x0 <= x1 && y0 <= y1) || !std::isfinite(x0 + y0 + x1 + y1)) return {};
  const cv::Rect box(cv::Point(int(std::floor(std::max(x0, -1e6))), int(std::floor(std::max(y0, -1e6)))),
                     cv::Point(int(std::ceil(std::min(x1, 1e6))) + 1, int(std::ceil(std::min(y1, 1e6))) + 1));
  return box & cv::Rect(0, 0, frame.width, frame.height);
}

// One blur level of an image region, ready for bilinear sampling of value and gradient.
struct Plane {
  cv::Mat value, gx, gy;  // CV_32FC(channels)
  cv::Point origin;
  int channels = 0;

  Plane() = default;
  Plane(const cv::Mat& region, cv::Point at, double sigma) : origin(at), channels(region.channels()) {
    // (Over row bands in parallel: the same pixels as one call.)
    if (sigma > 0) {
      value.create(region.size(), region.type());
      pixels::parallel_filter(region, value, [&](const cv::Mat& in, cv::Mat& out) {
        cv::GaussianBlur(in, out, cv::Size(), sigma, sigma, cv::BORDER_REPLICATE);
      });
    } else {
      value = region;
    }
    gx.create(value.size(), CV_32FC(channels));
    gy.create(value.size(), CV_32FC(channels));
    pixels::parallel_filter(value, gx, [](const cv::Mat& in, cv::Mat& out) {
      cv::Sobel(in, out, CV_32F, 1, 0, 1, 0.5, 0, cv::BORDER_REPLICATE);
    });
    pixels::parallel_filter(value, gy, [](const cv::Mat& in, cv::Mat& out) {
      cv::Sobel(in, out, CV_32F, 0, 1, 1, 0.5, 0, cv::BORDER_REPLICATE);
    });
  }
  // Bilinear value (and gradient, when asked) at frame position x; false outside.
  bool at(const cv::Vec2d& x, float* v, float* dx = nullptr, float* dy = nullptr) const {
    // Pixel centres sit at +0.5 (as in OpenEXR and Nuke): position x is between pixels x-0.5 and x+0.5.
    const double u = x[0] - 0.5 - origin.x, w = x[1] - 0.5 - origin.y;
    if (!(u >= 0 && w >= 0 && u < value.cols - 1 && w < value.rows - 1)) return false;
    const int iu = int(u), iw = int(w);
    const float a = float(u - iu), b = float(w - iw);
    const float k[4] = {(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b};
    auto mix = [&](const cv::Mat& m, float* out) {
      const float* r0 = m.ptr<float>(iw) + size_t(iu) * channels;
      const float* r1 = m.ptr<float>(iw + 1) + size_t(iu) * channels;
      for (int c = 0; c < channels; ++c)
        out[c] = k[0] * r0[c] + k[1] * r0[c + channels] + k[2] * r1[c] + k[3] * r1[c + channels];
    };
    mix(value, v);
    if (dx) mix(gx, dx);
    if (dy) mix(gy, dy);
    return true;
  }
};

// Forward kinematics shared by every residual block of the mask fit at one state (Ceres
// evaluates them one after another at the same parameters, on one thread),
// and one scratch buffer for a point's Jacobian.
struct PoseCache {
  const Skeleton& sk;
  std::vector<double> state;
  Posed posed;
  std::vector<double> jacobian;
  const Posed& at(const double* s) {
    const size_t n = size_t(sk.dof());
    if (state.size() != n || std::memcmp(state.data(), s, n * sizeof(double)) != 0) {
      state.assign(s, s + n);
      posed = sk.forward(state);
    }
    return posed;
  }
  // d(point)/d(state), 2 x dof row-major, valid until the next call.
  const double* point_jacobian(int link, double f, double b) {
    jacobian.resize(size_t(2 * sk.dof()));
    sk.point_jacobian(posed, link, f, b, jacobian.data());
    return jacobian.data();
  }
};

// One blur level's fit, evaluated straight into the normal equations: every usable template sample's
// colour error (in robust standard deviations) and, with a background, how background-like the pixel
// under it is, as one residual block under the robust loss; plus a weak Gaussian prior towards the
// prediction, which keeps the directions the image cannot see (a textureless link's length) where they
// were. A sample's Jacobian is its image gradients times the point's, and the point's is nonzero only on
// the sample's chain (the root's translation, the chain's angles and scales), so each block adds a few
// dozen Hessian entries. Off the frame, or on a NaN pixel, a sample is no evidence either way.
class TemplateFit {
 public:
  TemplateFit(const Skeleton& sk, const TemplateGrid& grid, const Templates& t, int level, const Plane& image,
              const Plane* evidence, double inv_sigma, double evidence_weight, const ceres::LossFunction& loss,
              const std::vector<double>& prior_mean, const std::vector<double>& prior_inv_sigma,
              const KeypointTerm* keypoints = nullptr)
      : sk_(sk), image_(image), evidence_(evidence), inv_sigma_(inv_sigma), evidence_weight_(evidence_weight),
        loss_(loss), prior_mean_(prior_mean), prior_inv_sigma_(prior_inv_sigma), keypoints_(keypoints) {
    for (size_t k = 0; k < grid.samples.size(); ++k)
      if (t.weight[k] > 0) used_.push_back({grid.samples[k], t.colour[size_t(level)][k]});
  }
  bool empty() const { return used_.empty(); }

  bool operator()(const std::vector<double>& state, lm::NormalEquations& out) const {
    const Posed p = sk_.forward(state);
    const int d = sk_.dof();
    std::vector<int> column(static_cast<size_t>(d));
    std::vector<cv::Vec2d> derivative(column.size()), weighted(column.size());
    double* H = out.hessian.data();  // column-major: entry (i, j) at i + j * d
    double robust = 0;
    for (const Used& u : used_) {
      const cv::Vec2d x = sample_point(p, u.sample);
      float v[3], gx[3], gy[3], e = 0, ex = 0, ey = 0;
      if (!image_.at(x, v, gx, gy) || (evidence_ && !evidence_->at(x, &e, &ex, &ey))) continue;
      // Residuals r and their gradients a (in image coordinates) of this block.
      double r[4], a[4][2];
      int nr = 3;
      for (int c = 0; c < 3; ++c) {
        r[c] = (v[c] - u.colour[c]) * inv_sigma_;
        a[c][0] = inv_sigma_ * gx[c];
        a[c][1] = inv_sigma_ * gy[c];
      }
      if (evidence_) {
        r[3] = evidence_weight_ * (1.0 - e);
        a[3][0] = -evidence_weight_ * ex;
        a[3][1] = -evidence_weight_ * ey;
        nr = 4;
      }
      // The block's squared norm, and its 2 x 2 curvature and gradient in image coordinates.
      double sq = 0, g0 = 0, g1 = 0, c00 = 0, c01 = 0, c11 = 0;
      for (int c = 0; c < nr; ++c) {
        sq += r[c] * r[c];
        g0 += r[c] * a[c][0];
        g1 += r[c] * a[c][1];
        c00 += a[c][0] * a[c][0];
        c01 += a[c][0] * a[c][1];
        c11 += a[c][1] * a[c][1];
      }
      if (!std::isfinite(sq + g0 + g1 + c00 + c11)) continue;  // a NaN pixel under or beside the sample
      double rho[3];
      loss_.Evaluate(sq, rho);
      robust += rho[0];
      // Weighted by the loss, then through the chain.
      const double w = rho[1];
      g0 *= w, g1 *= w, c00 *= w, c01 *= w, c11 *= w;
      const int count = sk_.point_jacobian_columns(p, u.sample.link, u.sample.f, u.sample.b, column.data(),
                                                   derivative.data());
      for (int i = 0; i < count; ++i) {
        const cv::Vec2d& P = derivative[size_t(i)];
        weighted[size_t(i)] = {c00 * P[0] + c01 * P[1], c01 * P[0] + c11 * P[1]};
        out.gradient[column[size_t(i)]] += g0 * P[0] + g1 * P[1];
      }
      for (int j = 0; j < count; ++j) {
        const int cj = column[size_t(j)];
        const cv::Vec2d& W = weighted[size_t(j)];
        for (int i = 0; i < count; ++i) {
          const int ci = column[size_t(i)];
          if (ci <= cj) H[ci + size_t(cj) * d] += derivative[size_t(i)].dot(W);
        }
      }
    }
    if (keypoints_) robust += add_keypoint_term(sk_, p, *keypoints_, out);
    double prior = 0;
    for (int k = 0; k < d; ++k) {
      const double s = prior_inv_sigma_[size_t(k)], r = (state[size_t(k)] - prior_mean_[size_t(k)]) * s;
      prior += r * r;
      out.gradient[k] += s * r;
      H[k + size_t(k) * d] += s * s;
    }
    out.cost = 0.5 * (robust + prior);
    return true;
  }

 private:
  struct Used {
    Sample sample;
    cv::Vec3f colour;
  };
  const Skeleton& sk_;
  const Plane& image_;
  const Plane* evidence_;
  double inv_sigma_, evidence_weight_;
  const ceres::LossFunction& loss_;
  const std::vector<double>& prior_mean_;
  const std::vector<double>& prior_inv_sigma_;
  const KeypointTerm* keypoints_;
  std::vector<Used> used_;
};

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  auto mid = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// Colour errors (RMS over channels) of the usable samples at a state.
std::vector<double> colour_errors(const Skeleton& sk, const TemplateGrid& grid, const Templates& t, int level,
                                  const Plane& image, const std::vector<double>& state, int* inside) {
  const Posed p = sk.forward(state);
  std::vector<double> err;
  int n_inside = 0;
  for (size_t k = 0; k < grid.samples.size(); ++k) {
    if (t.weight[k] <= 0) continue;
    float v[3];
    if (!image.at(sample_point(p, grid.samples[k]), v)) continue;
    ++n_inside;
    const cv::Vec3f& c = t.colour[size_t(level)][k];
    const double e = std::sqrt(((v[0] - c[0]) * (v[0] - c[0]) + (v[1] - c[1]) * (v[1] - c[1]) +
                                (v[2] - c[2]) * (v[2] - c[2])) / 3.0);
    if (std::isfinite(e)) err.push_back(e);  // a NaN pixel is no evidence either way
  }
  if (inside) *inside = n_inside;
  return err;
}

// How unlike the background each pixel is (0: exactly the background, 1: far from it,
// 0.5 where the background was never seen), from the robust spread of the differences.
cv::Mat figure_evidence(const cv::Mat& image, const cv::Mat& background, const cv::Rect& roi) {
  cv::Mat f(roi.size(), CV_32F);
  cv::Mat d2(roi.size(), CV_32F);
  std::vector<double> diffs;  // (the median does not depend on their order: the bands add theirs as they end)
  std::mutex diffs_mutex;
  pixels::parallel_rows(0, roi.height, [&](int y0, int y1) {
    std::vector<double> band;
    for (int y = y0; y < y1; ++y) {
      const cv::Vec3f* im = image.ptr<cv::Vec3f>(roi.y + y) + roi.x;
      const cv::Vec4f* bg = background.ptr<cv::Vec4f>(roi.y + y) + roi.x;
      float* o = d2.ptr<float>(y);
      for (int x = 0; x < roi.width; ++x) {
        o[x] = -1.0f;
        const float a = bg[x][3];
        if (!(a >= 0.5f)) continue;
        float s = 0;
        for (int c = 0; c < 3; ++c) s += (im[x][c] - bg[x][c] / a) * (im[x][c] - bg[x][c] / a);
        if (!std::isfinite(s)) continue;  // unknown: neither figure nor background
        o[x] = s;
        if (((x ^ y) & 3) == 0) band.push_back(std::sqrt(s));
      }
    }
    std::lock_guard<std::mutex> lock(diffs_mutex);
    diffs.insert(diffs.end(), band.begin(), band.end());
  });
  const double spread = std::max(0.01, 3.0 * 1.4826 * median(diffs));
  const float inv = float(1.0 / (2 * spread * spread));
  pixels::parallel_rows(0, roi.height, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y) {
      const float* s = d2.ptr<float>(y);
      float* o = f.ptr<float>(y);
      for (int x = 0; x < roi.width; ++x) o[x] = s[x] >= 0 ? 1.0f - std::exp(-s[x] * inv) : 0.5f;
    }
  });
  return f;
}

// Large motion: before the descent, an exhaustive search on a coarse level
// puts the pose inside the descent's basin: first the whole figure's
// translation, then each link's angle in turn (parents first, each link on
// its own samples, its children carried along). The cost is a truncated
// quadratic on every third usable sample, so occluded samples cannot dominate.
class CoarseSearch {
 public:
  CoarseSearch(const Skeleton& sk, const TemplateGrid& grid, const Templates& t, int level, const Plane& image,
               const Plane* evidence, double evidence_weight)
      : sk_(sk), grid_(grid), t_(t), level_(level), image_(image), evidence_(evidence),
        evidence_weight_(evidence_weight) {
    for (size_t k = 0; k < grid.samples.size(); ++k)
      if (t.weight[k] > 0 && k % 3 == 0) used_.push_back(k);
  }

  // A template sample's texel left of and above it at no shift, its bilinear weights there.
  struct Tap {
    int u, w;
    float k[4];
    size_t sample;
  };
  // The sample's cost with its texel moved to (u, w) of the plane (inside it, with the one right and below).
  double mismatch_at(const Tap& t, int u, int w) const {
    const float* a0 = image_.value.ptr<float>(w) + 3 * size_t(u);
    const float* a1 = image_.value.ptr<float>(w + 1) + 3 * size_t(u);
    float v[3];
    for (int c = 0; c < 3; ++c) v[c] = t.k[0] * a0[c] + t.k[1] * a0[c + 3] + t.k[2] * a1[c] + t.k[3] * a1[c + 3];
    float e = 0;
    if (evidence_) {
      const float* e0 = evidence_->value.ptr<float>(w);
      const float* e1 = evidence_->value.ptr<float>(w + 1);
      e = t.k[0] * e0[u] + t.k[1] * e0[u + 1] + t.k[2] * e1[u] + t.k[3] * e1[u + 1];
    }
    return mismatch(v, t_.colour[size_t(level_)][t.sample], evidence_ ? &e : nullptr);
  }

  // step: px, a whole number (the search's blur sigma), so that every shift moves each sample by whole
  // texels: its bilinear weights are found once and each shift only moves the texels it reads.
  void translation(std::vector<double>& state, double range, int step) const {
    CV_Assert(image_.channels == 3 && (!evidence_ || evidence_->value.size() == image_.value.size()));
    const Posed p = sk_.forward(state);
    std::vector<Tap> taps;
    for (size_t k : used_) {
      const cv::Vec2d x = sample_point(p, grid_.samples[k]);
      const double u = x[0] - 0.5 - image_.origin.x, w = x[1] - 0.5 - image_.origin.y;
      Tap t{kNever, kNever, {0, 0, 0, 0}, k};
      if (std::abs(u) < 1e6 && std::abs(w) < 1e6) {  // (also false for NaN)
        t.u = int(std::floor(u));
        t.w = int(std::floor(w));
        const float a = float(u - t.u), b = float(w - t.w);
        t.k[0] = (1 - a) * (1 - b), t.k[1] = a * (1 - b), t.k[2] = (1 - a) * b, t.k[3] = a * b;
      }
      taps.push_back(t);
    }
    if (taps.empty()) return;
    const int n = int(std::floor(range / step));
    const int last_u = image_.value.cols - 2, last_w = image_.value.rows - 2;  // a bilinear tap reads one more
    // Each row of shifts on its own thread keeps its first minimum; the rows are then compared in
    // order, so the shift chosen is the one a single thread scanning row by row would choose.
    // A shift whose partial total already exceeds a full total of another (the prediction's, then this
    // thread's rows' bests) cannot be the minimum: its sum stops there. Every term is >= 0 (with a
    // non-negative evidence weight), so a partial sum only grows, the minimum's own sum is never stopped,
    // and the shift chosen is the one the whole scan chooses.
    const bool prune = evidence_weight_ >= 0;
    constexpr size_t kPruneEvery = 16;  // samples between the checks
    std::vector<std::pair<double, cv::Vec2d>> row_best(size_t(2 * n + 1), {1e300, cv::Vec2d(0, 0)});
    const double predicted_total = [&] {  // the first bound: no shift, the prediction (usually near the best)
      double sum = 0;
      for (const Tap& t : taps) {
        if (t.w == kNever || t.w < 0 || t.w > last_w || t.u < 0 || t.u > last_u) {
          sum += kCap;
          continue;
        }
        sum += mismatch_at(t, t.u, t.w);
      }
      return sum;
    }();
    pixels::parallel_rows(-n, n + 1, [&](int j0, int j1) {
      std::vector<double> total(size_t(2 * n + 1));
      std::vector<int> alive;  // the shifts of this row still summed, in order
      double bound = predicted_total;
      for (int j = j0; j < j1; ++j) {
        alive.clear();
        for (int i = -n; i <= n; ++i) {
          const cv::Vec2d shift(i * step, j * step);
          total[size_t(i + n)] = 1e-9 * shift.dot(shift);  // ties go to the prediction
          alive.push_back(i);
        }
        for (size_t k = 0; k < taps.size() && !alive.empty(); ++k) {  // each total summed in the samples' order
          const Tap& t = taps[k];
          if (prune && k % kPruneEvery == kPruneEvery - 1)
            alive.erase(std::remove_if(alive.begin(), alive.end(), [&](int i) { return total[size_t(i + n)] > bound; }),
                        alive.end());
          const int w = t.w + j * step;
          if (t.w == kNever || w < 0 || w > last_w) {
            for (int i : alive) total[size_t(i + n)] += kCap;
            continue;
          }
          for (int i : alive) {
            const int u = t.u + i * step;
            total[size_t(i + n)] += u < 0 || u > last_u ? kCap : mismatch_at(t, u, w);
          }
        }
        auto& [best, best_shift] = row_best[size_t(j + n)];
        for (int i : alive)  // summed to the end
          if (total[size_t(i + n)] < best) {
            best = total[size_t(i + n)];
            best_shift = cv::Vec2d(i * step, j * step);
          }
        bound = std::min(bound, best);
      }
    });
    double best = 1e300;
    cv::Vec2d best_shift(0, 0);
    for (const auto& [c, shift] : row_best)
      if (c < best) {
        best = c;
        best_shift = shift;
      }
    state[0] += best_shift[0];
    state[1] += best_shift[1];
  }

  void angles(std::vector<double>& state, double range, double step) const {
    const int n = int(std::floor(range / step));
    for (size_t i = 0; i < sk_.links.size(); ++i) {
      std::vector<size_t> own;
      for (size_t k : used_)
        if (grid_.samples[k].link == int(i)) own.push_back(k);
      if (own.size() < 4) continue;
      const double start = state[2 + i];
      double best = 1e300, best_angle = start;
      for (int j = -n; j <= n; ++j) {
        state[2 + i] = start + j * step;
        const Posed p = sk_.forward(state);
        double c = 1e-9 * j * j;
        for (size_t k : own) c += cost(sample_point(p, grid_.samples[k]), k);
        if (c < best) {
          best = c;
          best_angle = state[2 + i];
        }
      }
      state[2 + i] = best_angle;
    }
  }

 private:
  static constexpr double kCap = 0.15 * 0.15;  // a colour error this large counts as a mismatch, however large
  static constexpr int kNever = -(1 << 29);      // a sample no shift brings onto the plane

  // A sample's cost at colour v (and figure evidence e, with a background).
  double mismatch(const float* v, const cv::Vec3f& c, const float* e) const {
    const double d = ((v[0] - c[0]) * (v[0] - c[0]) + (v[1] - c[1]) * (v[1] - c[1]) + (v[2] - c[2]) * (v[2] - c[2])) / 3.0;
    double total = std::min(d, kCap);
    if (e) total += kCap * evidence_weight_ * (1 - *e) * (1 - *e) / 4;
    return total;
  }
  double cost(const cv::Vec2d& x, size_t k) const {
    float v[3], e = 0.5f;
    if (!image_.at(x, v)) return kCap;
    const bool seen = evidence_ && evidence_->at(x, &e);
    return mismatch(v, t_.colour[size_t(level_)][k], seen ? &e : nullptr);
  }

  const Skeleton& sk_;
  const TemplateGrid& grid_;
  const Templates& t_;
  int level_;
  const Plane& image_;
  const Plane* evidence_;
  double evidence_weight_;
  std::vector<size_t> used_;
};

}  // namespace

TemplateGrid TemplateGrid::make(const Skeleton& sk, double step) {
  TemplateGrid g;
  step = std::max(0.5, step);
  int row = 0;
  for (size_t i = 0; i < sk.links.size(); ++i) {
    const Link& l = sk.links[i];
    const double half = 0.8 * l.width / 2;  // the limb's body: its edges belong to neither layer
    const int nu = std::max(2, int(std::lround(l.length / step)));
    const int nv = std::max(2, int(std::lround(2 * half / step)));
    for (int u = 0; u < nu; ++u)
      for (int v = 0; v < nv; ++v)
        g.samples.push_back({int(i), (u + 0.5) / nu, -half + 2 * half * (v + 0.5) / nv, row + u, v});
    row += nu;
    g.width = std::max(g.width, nv);
  }
  g.height = row;
  return g;
}

Templates capture(const Skeleton& sk, const TemplateGrid& grid, const std::vector<double>& state,
                  const cv::Mat& image, const TrackOptions& opts) {
  const Posed p = sk.forward(state);
  Templates t;
  t.colour.assign(size_t(opts.levels), std::vector<cv::Vec3f>(grid.samples.size(), cv::Vec3f(0, 0, 0)));
  t.weight.assign(grid.samples.size(), 0.0f);
  const cv::Rect roi = figure_box(sk, p, 3 * blur_sigma(opts.levels - 1) + 2, image.size());
  if (roi.empty()) return t;
  for (int l = 0; l < opts.levels; ++l) {
    const Plane plane(image(roi), roi.tl(), blur_sigma(l));
    for (size_t k = 0; k < grid.samples.size(); ++k) {
      float v[3];
      if (!plane.at(sample_point(p, grid.samples[k]), v)) continue;
      t.colour[size_t(l)][k] = cv::Vec3f(v[0], v[1], v[2]);
      if (l == 0) t.weight[k] = (v[0] < opts.saturation && v[1] < opts.saturation && v[2] < opts.saturation) ? 1.0f : 0.0f;
    }
  }
  // A sample whose colour at any blur is not finite (NaN footage read as it is, spread by the blur) is no
  // template: left out, and 0, so the templates carry nothing of it to later frames.
  for (size_t k = 0; k < grid.samples.size(); ++k) {
    bool finite = true;
    for (int l = 0; l < opts.levels; ++l)
      for (int c = 0; c < 3; ++c) finite = finite && std::isfinite(t.colour[size_t(l)][k][c]);
    if (finite) continue;
    t.weight[k] = 0;
    for (int l = 0; l < opts.levels; ++l) t.colour[size_t(l)][k] = cv::Vec3f(0, 0, 0);
  }
  // A sample another link also covers could belong to either: leave it out.
  for (size_t k = 0; k < grid.samples.size(); ++k) {
    if (t.weight[k] <= 0) continue;
    const Sample& s = grid.samples[k];
    const cv::Vec2d x = sample_point(p, s);
    for (size_t j = 0; j < sk.links.size(); ++j)
      if (int(j) != s.link && segment_distance(x, p.joint[j], p.end(int(j))) < sk.links[j].width / 2) {
        t.weight[k] = 0;
        break;
      }
  }
  return t;
}

class FramePlanes {
 public:
  // The plane of image(roi) blurred by sigma: built on first use, the same object after.
  const Plane& get(const cv::Mat& image, const cv::Rect& roi, double sigma) { return get_region(image(roi), roi.tl(), sigma); }
  // The same for a region already cut out, whose first pixel is frame pixel `origin`.
  const Plane& get_region(const cv::Mat& region, cv::Point origin, double sigma) {
    const cv::Rect roi(origin, region.size());
    std::lock_guard<std::mutex> lock(mutex_);
    for (const Entry& e : entries_)
      if (e.roi == roi && e.sigma == sigma) return *e.plane;
    entries_.push_back({roi, sigma, std::make_unique<Plane>(region, origin, sigma)});
    return *entries_.back().plane;
  }

 private:
  struct Entry {
    cv::Rect roi;
    double sigma;
    std::unique_ptr<const Plane> plane;  // (held by pointer: a reference handed out stays valid)
  };
  std::mutex mutex_;
  std::vector<Entry> entries_;  // a few a frame: the search's blur and each level's
};

std::shared_ptr<FramePlanes> make_frame_planes() { return std::make_shared<FramePlanes>(); }

TrackResult track(const Skeleton& sk, const TemplateGrid& grid, const Templates& templates, const cv::Mat& image,
                  const cv::Mat& background, const std::vector<double>& predicted, const TrackOptions& opts,
                  FramePlanes* planes, const std::vector<Keypoint>* keypoints) {
  FramePlanes own;
  FramePlanes& frame_planes = planes ? *planes : own;
  const int d = sk.dof();
  const size_t n = sk.links.size();
  TrackResult res;
  res.state = predicted;
  sk.clamp_scales(res.state, opts.min_scale, opts.max_scale);
  const bool placed = keypoints && keypoints->size() >= kKeypointsToPlace && opts.keypoint_weight > 0;
  if (placed)
    res.state = fit_to_keypoints(sk, *keypoints, res.state, opts.keypoint_sigma, opts.min_scale, opts.max_scale);
  const std::vector<double> start = res.state;  // (and the weak prior's mean)
  const cv::Rect roi = figure_box(sk, sk.forward(start), opts.margin + 3 * blur_sigma(opts.levels - 1), image.size());
  if (roi.empty()) return res;  // the figure left the frame: nothing to fit

  cv::Mat evidence;
  if (!background.empty()) evidence = figure_evidence(image, background, roi);
  FramePlanes evidence_planes;  // (the search and the coarsest level share a blur, the finest level and the scoring)
  std::vector<double> inv_prior(size_t(d), 1.0 / opts.prior_angle);
  inv_prior[0] = inv_prior[1] = 1.0 / opts.prior_position;
  for (size_t k = 2 + n; k < size_t(d); ++k) inv_prior[k] = 1.0 / opts.prior_scale;

  if (placed) {
    // The detected keypoints put the descent in its basin: no search.
  } else if (opts.search > 0 || opts.angle_search > 0) {
    const int l = opts.levels - 1;
    const double sigma = std::max(2.0, blur_sigma(l));
    const Plane& plane = frame_planes.get(image, roi, sigma);
    const Plane* ev = evidence.empty() ? nullptr : &evidence_planes.get_region(evidence, roi.tl(), sigma);
    const CoarseSearch search(sk, grid, templates, l, plane, ev, opts.background_weight);
    if (opts.search > 0) search.translation(res.state, opts.search, int(sigma));  // (sigma: 2, 4, 8...)
    if (opts.angle_search > 0) search.angles(res.state, opts.angle_search, 0.05);
  }

  res.solved = true;
  Plane finest;
  for (int l = opts.levels - 1; l >= 0; --l) {
    const Plane& plane = frame_planes.get(image, roi, blur_sigma(l));
    const Plane* evidence_plane = evidence.empty() ? nullptr : &evidence_planes.get_region(evidence, roi.tl(), blur_sigma(l));
    // The noise scale the loss is measured in: robust spread of the errors where this level starts.
    const double sigma =
        std::clamp(1.4826 * median(colour_errors(sk, grid, templates, l, plane, res.state, nullptr)), 0.004, 0.3);
    const std::unique_ptr<ceres::LossFunction> loss(
        opts.loss == "cauchy"  ? static_cast<ceres::LossFunction*>(new ceres::CauchyLoss(opts.huber))
        : opts.loss == "tukey" ? static_cast<ceres::LossFunction*>(new ceres::TukeyLoss(3.5 * opts.huber))
                               : new ceres::HuberLoss(opts.huber));
    KeypointTerm term;
    term.targets = keypoints;
    term.sigma = opts.keypoint_sigma;
    term.weight = opts.keypoint_weight;
    const TemplateFit fit(sk, grid, templates, l, plane, evidence_plane, 1.0 / sigma, opts.background_weight, *loss,
                          placed ? start : predicted, inv_prior, keypoints && !keypoints->empty() ? &term : nullptr);
    if (fit.empty()) break;
    // The scales' bounds are applied to each level's result, not inside the solver: the prior holds the
    // scales near the prediction while it runs (bounds made Ceres run a projected line search, a second
    // Jacobian evaluation, every iteration).
    lm::Options so;
    so.max_iterations = opts.iterations;
    so.function_tolerance = 1e-5;
    const std::vector<double> before = res.state;
    const lm::Summary summary = lm::solve(res.state, std::cref(fit), so);
    bool finite = true;
    for (double v : res.state) finite = finite && std::isfinite(v);
    if (!summary.usable || !finite) {
      res.state = before;
      res.solved = false;
    }
    sk.clamp_scales(res.state, opts.min_scale, opts.max_scale);
    res.iterations += summary.iterations;
    if (l == 0) finest = plane;
  }
  if (finest.value.empty()) finest = frame_planes.get(image, roi, 0.0);
  int inside = 0;
  res.residual = median(colour_errors(sk, grid, templates, 0, finest, res.state, &inside));
  int usable = 0;
  for (float w : templates.weight) usable += w > 0;
  res.usable = usable ? double(inside) / usable : 0.0;
  {
    const Posed p = sk.forward(res.state);
    double sum = 0;
    int count = 0;
    for (size_t k = 0; k < grid.samples.size(); ++k) {
      float v[3], gx[3], gy[3];
      if (templates.weight[k] <= 0 || !finest.at(sample_point(p, grid.samples[k]), v, gx, gy)) continue;
      double g = 0;
      for (int c = 0; c < 3; ++c) g += std::hypot(gx[c], gy[c]) / 3;
      if (!std::isfinite(g)) continue;
      sum += g;
      ++count;
    }
    res.structure = count ? sum / count : 0.0;
  }
  if (!evidence.empty()) {
    const Plane& ev = evidence_planes.get_region(evidence, roi.tl(), 0.0);
    const Posed p = sk.forward(res.state);
    double sum = 0;
    int count = 0;
    for (size_t k = 0; k < grid.samples.size(); ++k) {
      float e;
      if (templates.weight[k] > 0 && ev.at(sample_point(p, grid.samples[k]), &e)) { sum += e; ++count; }
    }
    res.evidence = count ? sum / count : 0.0;
  }
  return res;
}

namespace {

// A weak Gaussian prior towards a mean state.
class PriorCost final : public ceres::CostFunction {
 public:
  PriorCost(std::vector<double> mean, std::vector<double> inv_sigma)
      : mean_(std::move(mean)), inv_sigma_(std::move(inv_sigma)) {
    set_num_residuals(int(mean_.size()));
    mutable_parameter_block_sizes()->push_back(int(mean_.size()));
  }
  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    const size_t n = mean_.size();
    for (size_t k = 0; k < n; ++k) residuals[k] = (params[0][k] - mean_[k]) * inv_sigma_[k];
    if (jacobians && jacobians[0]) {
      std::fill(jacobians[0], jacobians[0] + n * n, 0.0);
      for (size_t k = 0; k < n; ++k) jacobians[0][k * n + k] = inv_sigma_[k];
    }
    return true;
  }

 private:
  std::vector<double> mean_, inv_sigma_;
};

// A template sample should lie inside the mask: its distance to the mask, in units of 4 px.
class InsideCost final : public ceres::CostFunction {
 public:
  InsideCost(PoseCache& cache, const Sample& s, const Plane& outside) : cache_(cache), s_(s), outside_(outside) {
    set_num_residuals(1);
    mutable_parameter_block_sizes()->push_back(cache.sk.dof());
  }
  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    const Posed& p = cache_.at(params[0]);
    const int d = cache_.sk.dof();
    float v = 0, gx = 0, gy = 0;
    if (!outside_.at(sample_point(p, s_), &v, &gx, &gy)) v = 50, gx = gy = 0;  // far outside the canvas
    residuals[0] = v / 4;
    if (jacobians && jacobians[0]) {
      const double* J = cache_.point_jacobian(s_.link, s_.f, s_.b);
      for (int k = 0; k < d; ++k) jacobians[0][k] = (gx * J[k] + gy * J[d + k]) / 4;
    }
    return true;
  }

 private:
  PoseCache& cache_;
  Sample s_;
  const Plane& outside_;
};

// A mask pixel should be covered: its distance outside the nearest capsule, in units of 4 px.
class CoverCost final : public ceres::CostFunction {
 public:
  CoverCost(PoseCache& cache, cv::Vec2d m) : cache_(cache), m_(m) {
    set_num_residuals(1);
    mutable_parameter_block_sizes()->push_back(cache.sk.dof());
  }
  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    const Posed& p = cache_.at(params[0]);
    const Skeleton& sk = cache_.sk;
    const int d = sk.dof();
    double best = 1e300, best_f = 0;
    int link = 0;
    for (size_t i = 0; i < sk.links.size(); ++i) {
      const cv::Vec2d ab = p.end(int(i)) - p.joint[i];
      const double len2 = ab.dot(ab);
      const double f = len2 > 0 ? std::clamp((m_ - p.joint[i]).dot(ab) / len2, 0.0, 1.0) : 0.0;
      const double gap = cv::norm(m_ - (p.joint[i] + ab * f)) - sk.links[i].width / 2;
      if (gap < best) { best = gap; best_f = f; link = int(i); }
    }
    residuals[0] = std::max(0.0, best) / 4;
    if (jacobians && jacobians[0]) {
      std::fill(jacobians[0], jacobians[0] + d, 0.0);
      if (best > 0) {
        const cv::Vec2d c = p.joint[link] + p.direction[link] * (best_f * p.length[link]);
        const cv::Vec2d u = (m_ - c) / std::max(1e-9, cv::norm(m_ - c));
        const double* J = cache_.point_jacobian(link, best_f, 0.0);
        for (int k = 0; k < d; ++k) jacobians[0][k] = -(u[0] * J[k] + u[1] * J[d + k]) / 4;
      }
    }
    return true;
  }

 private:
  PoseCache& cache_;
  cv::Vec2d m_;
};

}  // namespace

std::vector<double> fit_to_mask(const Skeleton& sk, const cv::Mat& mask, const std::vector<double>* start,
                                const TrackOptions& opts, double* cost_out) {
  const size_t n = sk.links.size();
  const int d = sk.dof();
  const cv::Rect box = cv::boundingRect(mask);
  if (box.area() == 0) throw std::runtime_error("the mask is empty: nothing to fit the figure to");
  // Distance to the mask outside it, on a canvas padded so links may hang over the frame edge.
  const int pad = 64;
  cv::Mat canvas(mask.rows + 2 * pad, mask.cols + 2 * pad, CV_8U, cv::Scalar(255));
  canvas(cv::Rect(pad, pad, mask.cols, mask.rows)).setTo(0, mask);
  cv::Mat outside;
  cv::distanceTransform(canvas, outside, cv::DIST_L2, 3);
  const Plane outside_plane(outside, cv::Point(-pad, -pad), 1.0);
  std::vector<cv::Vec2d> points;  // mask pixels on a grid of about 800
  const int step = std::max(1, int(std::sqrt(double(cv::countNonZero(mask)) / 800.0)));
  for (int y = box.y; y < box.y + box.height; y += step)
    for (int x = box.x; x < box.x + box.width; x += step)
      if (mask.at<uchar>(y, x)) points.emplace_back(x + 0.5, y + 0.5);
  const TemplateGrid grid = TemplateGrid::make(sk, std::max(opts.step, 4.0));

  std::vector<std::vector<double>> starts;
  if (start) {
    starts.push_back(*start);
  } else {
    // Upright, hips near the middle of the mask; arms down, out or up, legs together or apart.
    const double cx = box.x + box.width / 2.0, cy = box.y + 0.5 * box.height;
    const double kPi = 3.14159265358979323846;
    for (double arms : {0.0, 75.0, 145.0})
      for (double legs : {0.0, 25.0}) {
        std::vector<double> s = sk.rest_state(cx, cy);
        for (size_t i = 0; i < n; ++i) {
          const Link& l = sk.links[i];
          if (l.parent != 0 || std::abs(l.angle) < kPi / 2) continue;  // limbs on the torso only
          const double side = l.angle > 0 ? -1 : 1;  // which way this limb turns away from the torso
          if (l.length < sk.links[0].length && l.along > 0.5) s[2 + i] += side * arms * kPi / 180;  // an arm
          else if (l.along < 0.5) s[2 + i] += side * legs * kPi / 180;                                // a leg
        }
        starts.push_back(s);
      }
  }
  std::vector<double> best_state;
  double best_cost = 1e300;
  for (std::vector<double> state : starts) {
    sk.clamp_scales(state, opts.min_scale, opts.max_scale);
    PoseCache cache{sk, {}, {}};
    ceres::Problem problem;
    ceres::LossFunction* loss = new ceres::HuberLoss(1.0);
    for (const Sample& smp : grid.samples) problem.AddResidualBlock(new InsideCost(cache, smp, outside_plane), loss, state.data());
    for (const cv::Vec2d& m : points) problem.AddResidualBlock(new CoverCost(cache, m), loss, state.data());
    std::vector<double> inv(size_t(d), 0.0), mean = state;
    for (size_t k = 2 + n; k < size_t(d); ++k) { inv[k] = 1.0 / 0.5; mean[k] = 1.0; }  // lengths: near the skeleton's
    for (size_t k = 2; k < 2 + n; ++k) inv[k] = 1.0 / 3.0;
    problem.AddResidualBlock(new PriorCost(mean, inv), nullptr, state.data());
    for (const Link& l : sk.links)
      if (l.scale_index >= 0) {
        problem.SetParameterLowerBound(state.data(), int(2 + n) + l.scale_index, opts.min_scale);
        problem.SetParameterUpperBound(state.data(), int(2 + n) + l.scale_index, opts.max_scale);
      }
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
    so.max_num_iterations = 100;
    so.num_threads = 1;
    so.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    bool finite = true;
    for (double v : state) finite = finite && std::isfinite(v);
    if (summary.IsSolutionUsable() && finite && summary.final_cost < best_cost) {
      best_cost = summary.final_cost;
      best_state = state;
    }
  }
  if (best_state.empty()) throw std::runtime_error("the figure could not be fitted to the mask");
  if (cost_out) *cost_out = best_cost;
  return best_state;
}

cv::Mat render_matte_window(const Skeleton& sk, const std::vector<double>& state, cv::Size size, cv::Rect* box) {
  const Posed p = sk.forward(state);
  std::vector<cv::Rect> link_box(sk.links.size());
  cv::Rect covered;
  for (size_t i = 0; i < sk.links.size(); ++i) {
    const double r = sk.links[i].width / 2;
    const cv::Vec2d a = p.joint[i], b = p.end(int(i));
    link_box[i] = cv::Rect(cv::Point(int(std::floor(std::min(a[0], b[0]) - r - 1)),
                                     int(std::floor(std::min(a[1], b[1]) - r - 1))),
                           cv::Point(int(std::ceil(std::max(a[0], b[0]) + r + 2)),
                                     int(std::ceil(std::max(a[1], b[1]) + r + 2)))) &
                  cv::Rect(0, 0, size.width, size.height);
    if (!link_box[i].empty()) covered = covered.empty() ? link_box[i] : (covered | link_box[i]);
  }
  cv::Mat m(covered.size(), CV_32F, cv::Scalar(0.0f));
  for (size_t i = 0; i < sk.links.size(); ++i) {
    const cv::Rect& lb = link_box[i];
    const double r = sk.links[i].width / 2;
    const cv::Vec2d a = p.joint[i], b = p.end(int(i));
    for (int y = lb.y; y < lb.y + lb.height; ++y) {
      float* o = m.ptr<float>(y - covered.y) - covered.x;
      for (int x = lb.x; x < lb.x + lb.width; ++x) {
        // Coverage of the pixel: 1 inside, 0 outside, linear across the one-pixel edge.
        const float c = float(std::clamp(r - segment_distance({x + 0.5, y + 0.5}, a, b) + 0.5, 0.0, 1.0));
        o[x] = std::max(o[x], c);
      }
    }
  }
  if (box) *box = covered;
  return m;
}

cv::Mat render_matte(const Skeleton& sk, const std::vector<double>& state, cv::Size size, cv::Rect* box) {
  cv::Rect covered;
  const cv::Mat inside = render_matte_window(sk, state, size, &covered);
  cv::Mat m(size, CV_32F, cv::Scalar(0.0f));
  inside.copyTo(m(covered));
  if (box) *box = covered;
  return m;
}

}  // namespace swg::figure
