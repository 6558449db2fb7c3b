#include "nodes/common/registration.h"

#include <algorithm>
#include <functional>
#include <iterator>
#include <array>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "nodes/common/pixels.h"

namespace swg::registration {

namespace {

constexpr int kMaxParams = 8;

// d(W(x; p))/dp at p = 0 for each model, with W(x; 0) = x:
//   translation  p = (tx, ty)
//   similarity   p = (a, b, tx, ty):  x' = (1+a)x - b y + tx,  y' = b x + (1+a) y + ty
//   affine       p = (a11-1, a12, a21, a22-1, tx, ty)
//   homography   p = (h11-1, h12, h13, h21, h22-1, h23, h31, h32)
inline int jacobian_row(Model m, double x, double y, double gx, double gy, double* sd) {
  switch (m) {
    case Model::Translation:
      sd[0] = gx; sd[1] = gy;
      return 2;
    case Model::Similarity:
      sd[0] = gx * x + gy * y; sd[1] = -gx * y + gy * x; sd[2] = gx; sd[3] = gy;
      return 4;
    case Model::Affine:
      sd[0] = gx * x; sd[1] = gx * y; sd[2] = gy * x; sd[3] = gy * y; sd[4] = gx; sd[5] = gy;
      return 6;
    case Model::Homography:
      sd[0] = gx * x; sd[1] = gx * y; sd[2] = gx; sd[3] = gy * x; sd[4] = gy * y; sd[5] = gy;
      sd[6] = -(gx * x + gy * y) * x; sd[7] = -(gx * x + gy * y) * y;
      return 8;
  }
  return 0;
}

cv::Matx33d warp_of(Model m, const double* p) {
  switch (m) {
    case Model::Translation: return {1, 0, p[0], 0, 1, p[1], 0, 0, 1};
    case Model::Similarity: return {1 + p[0], -p[1], p[2], p[1], 1 + p[0], p[3], 0, 0, 1};
    case Model::Affine: return {1 + p[0], p[1], p[4], p[2], 1 + p[3], p[5], 0, 0, 1};
    case Model::Homography: return {1 + p[0], p[1], p[2], p[3], 1 + p[4], p[5], p[6], p[7], 1};
  }
  return cv::Matx33d::eye();
}

// Largest image-corner displacement caused by a warp (px): a model-independent step size.
double corner_motion(const cv::Matx33d& W, int w, int h) {
  double worst = 0;
  for (cv::Vec3d c : {cv::Vec3d(0, 0, 1), cv::Vec3d(w, 0, 1), cv::Vec3d(0, h, 1), cv::Vec3d(w, h, 1)}) {
    cv::Vec3d q = W * c;
    worst = std::max(worst, std::hypot(q[0] / q[2] - c[0], q[1] / q[2] - c[1]));
  }
  return worst;
}

struct Level {
  cv::Mat ref, ref_mask, cur, cur_mask, gx, gy;
  // Where the fit samples the current frame (rows in order): one pixel per square block (this level's
  // stride), the usable one of strongest gradient. Texture, not a fixed grid, decides which pixels carry
  // the motion; flat pixels add cost and no information. (Block 1: every usable pixel.)
  std::vector<cv::Point> samples;
};

// Visits level L's blocks of `block` px (away from the border) in order: fn(bx, by, x1, y1).
template <class Fn>
void for_blocks(const Level& L, int block, Fn&& fn) {
  const int rows = L.cur.rows, cols = L.cur.cols;
  for (int by = 1; by < rows - 1; by += block)
    for (int bx = 1; bx < cols - 1; bx += block) fn(bx, by, std::min(bx + block, cols - 1), std::min(by + block, rows - 1));
}

// In the block [bx, x1) x [by, y1), the first pixel (rows in order) of largest |gradient|^2 among those
// `usable` admits; false if none.
template <class Usable>
bool strongest(const Level& L, int bx, int by, int x1, int y1, Usable&& usable, cv::Point& at) {
  float best = -1;
  for (int y = by; y < y1; ++y) {
    const float *gx = L.gx.ptr<float>(y), *gy = L.gy.ptr<float>(y);
    for (int x = bx; x < x1; ++x) {
      const float g = gx[x] * gx[x] + gy[x] * gy[x];
      if (g > best && usable(x, y)) {
        best = g;
        at = cv::Point(x, y);
      }
    }
  }
  return best >= 0;
}

// Level L's samples: per block, the usable pixel (away from the border) of largest |gradient|^2. Where
// the block's strongest pixel of all is usable it is that one (the first of the largest: no earlier pixel
// ties it), so only blocks the mask cuts into are searched again.
// `block_best`: the strongest pixel of each block whatever the mask (x < 0: none with a finite gradient),
// or null to search every block.
std::vector<cv::Point> select_samples(const Level& L, int block, const std::vector<cv::Point>* block_best) {
  std::vector<cv::Point> out;
  size_t k = 0;
  for_blocks(L, block, [&](int bx, int by, int x1, int y1) {
    cv::Point at(-1, -1);
    if (block_best) {
      const cv::Point best = (*block_best)[k++];
      if (best.x < 0) return;
      if (L.cur_mask.at<uchar>(best) != 0) {
        out.push_back(best);
        return;
      }
    }
    if (strongest(L, bx, by, x1, y1, [&](int x, int y) { return L.cur_mask.ptr<uchar>(y)[x] != 0; }, at))
      out.push_back(at);
  });
  return out;
}

// Every `stride`-th usable pixel each way (the regular grid the final score is measured on); `positions`:
// how many grid positions there are, usable or not.
std::vector<cv::Point> grid_samples(const Level& L, int stride, int* positions = nullptr) {
  std::vector<cv::Point> out;
  int n = 0;
  for (int y = 1; y < L.cur.rows - 1; y += stride) {
    const uchar* m = L.cur_mask.ptr<uchar>(y);
    for (int x = 1; x < L.cur.cols - 1; x += stride, ++n)
      if (m[x]) out.emplace_back(x, y);
  }
  if (positions) *positions = n;
  return out;
}

cv::Mat mask_or_all(const cv::Mat& m, const cv::Size& s) {
  return m.empty() ? cv::Mat(s, CV_8U, cv::Scalar(255)) : m;
}

// Residuals r = g * ref(H x) + o - cur(x) at the usable pixels of a level,
// sampled every `stride`, with ref sampled bilinearly only where all four
// neighbours are usable. g and o absorb a change of exposure between the frames
// (fitted robustly each time), so lighting drift does not pull the motion.
struct Residuals {
  std::vector<float> warped, templ;  // ref(H x) and cur(x) of each usable sample, in sample order
  std::vector<cv::Point> at;
  std::vector<float> r;  // filled by the pass that uses them (final_residuals, or the normal equations)
  double gain = 1, offset = 0;
  float residual(size_t i) const { return float(gain * warped[i] + offset - templ[i]); }
};

// Work is split into a fixed number of bands (not one per thread) whose results are joined in order, so
// the answer does not depend on the thread count.
constexpr int kBands = 16;
constexpr double kCoarseTolerance = 0.02;  // px at a coarse level: see fit()

// body over the bands: in parallel when there is enough work to pay for waking the threads (a coarse
// level's few thousand samples do not); the bands, and so the answer, are the same either way.
void for_bands(size_t samples, const std::function<void(const cv::Range&)>& body) {
  if (samples >= 8192) cv::parallel_for_(cv::Range(0, kBands), body);
  else body(cv::Range(0, kBands));
}

// fn(i0, i1, band) over the fixed bands of n items.
void over_bands(size_t n, const std::function<void(size_t, size_t, int)>& fn) {
  for_bands(n, [&](const cv::Range& range) {
    for (int band = range.start; band < range.end; ++band) fn(n * size_t(band) / kBands, n * size_t(band + 1) / kBands, band);
  });
}

// The median of |v(i)| over i < n, from at most 4096 evenly spread values: a robust scale needs no more,
// and the full selection was most of the registration's time.
template <class Value>
double median_abs_of(size_t n, Value&& v) {
  if (n == 0) return 0;
  const size_t step = std::max<size_t>(1, n / 4096);
  std::vector<float> a;
  a.reserve(n / step + 1);
  for (size_t i = 0; i < n; i += step) a.push_back(std::fabs(v(i)));
  auto mid = a.begin() + a.size() / 2;
  std::nth_element(a.begin(), mid, a.end());
  return *mid;
}

// The warped reference and the template at the samples that land on usable reference pixels, in order
// (each band gathers into its own stretch of the arrays, then they are closed up); the exposure is not
// fitted yet (gain 1, offset 0).
Residuals gather(const Level& L, const std::vector<cv::Point>& samples, const cv::Matx33d& H) {
  Residuals out;
  const int w = L.ref.cols, h = L.ref.rows;
  const bool affine = H(2, 0) == 0 && H(2, 1) == 0;
  const size_t count = samples.size();
  out.warped.resize(count);
  out.templ.resize(count);
  out.at.resize(count);
  std::array<size_t, kBands> kept{};
  over_bands(count, [&](size_t i0, size_t i1, int band) {
    size_t k = i0;
    for (size_t i = i0; i < i1; ++i) {
      const int x = samples[i].x, y = samples[i].y;
      double u = H(0, 0) * x + H(0, 1) * y + H(0, 2), v = H(1, 0) * x + H(1, 1) * y + H(1, 2);
      if (!affine) {
        double z = H(2, 0) * x + H(2, 1) * y + H(2, 2);
        u /= z;
        v /= z;
      }
      if (!(u >= 0 && v >= 0 && u < w - 1 && v < h - 1)) continue;
      const int x0 = int(u), y0 = int(v);
      const uchar* m0 = L.ref_mask.ptr<uchar>(y0) + x0;
      const uchar* m1 = L.ref_mask.ptr<uchar>(y0 + 1) + x0;
      if (!m0[0] || !m0[1] || !m1[0] || !m1[1]) continue;
      const float fx = float(u - x0), fy = float(v - y0);
      const float* q0 = L.ref.ptr<float>(y0) + x0;
      const float* q1 = L.ref.ptr<float>(y0 + 1) + x0;
      out.warped[k] = (q0[0] * (1 - fx) + q0[1] * fx) * (1 - fy) + (q1[0] * (1 - fx) + q1[1] * fx) * fy;
      out.templ[k] = L.cur.at<float>(y, x);
      out.at[k] = cv::Point(x, y);
      ++k;
    }
    kept[size_t(band)] = k - i0;
  });
  size_t n = 0;
  for (int band = 0; band < kBands; ++band) {
    const size_t i0 = count * size_t(band) / kBands, m = kept[size_t(band)];
    if (n != i0) {
      std::copy_n(out.warped.begin() + i0, m, out.warped.begin() + n);
      std::copy_n(out.templ.begin() + i0, m, out.templ.begin() + n);
      std::copy_n(out.at.begin() + i0, m, out.at.begin() + n);
    }
    n += m;
  }
  out.warped.resize(n);
  out.templ.resize(n);
  out.at.resize(n);
  return out;
}

// Exposure: templ ~ g * warped + o, by least squares reweighted once against outliers (residuals beyond
// 3 robust standard deviations of the first fit left out of the second).
void fit_exposure(Residuals& R) {
  const size_t n = R.warped.size();
  if (n < 16) return;
  double k = std::numeric_limits<double>::infinity();  // the first fit weighs every sample
  for (int pass = 0; pass < 2; ++pass) {
    const double g0 = R.gain, o0 = R.offset;
    std::array<std::array<double, 5>, kBands> part{};  // sw sx sy sxx sxy per band, summed in order
    over_bands(n, [&](size_t i0, size_t i1, int band) {
      double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
      for (size_t i = i0; i < i1; ++i) {
        const double xi = R.warped[i], yi = R.templ[i];
        const double wi = pass == 0 || std::fabs(float(g0 * xi + o0 - yi)) <= k ? 1.0 : 0.0;
        sw += wi; sx += wi * xi; sy += wi * yi; sxx += wi * xi * xi; sxy += wi * xi * yi;
      }
      part[size_t(band)] = {sw, sx, sy, sxx, sxy};
    });
    double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (const auto& q : part) sw += q[0], sx += q[1], sy += q[2], sxx += q[3], sxy += q[4];
    const double det = sw * sxx - sx * sx;
    if (sw <= 0 || std::fabs(det) < 1e-12 * sw * sw) break;  // flat image: no exposure to fit
    R.gain = std::clamp((sw * sxy - sx * sy) / det, 0.5, 2.0);
    R.offset = (sy - R.gain * sx) / sw;
    if (pass == 0) k = 3.0 * std::max(1.4826 * median_abs_of(n, [&](size_t i) { return R.residual(i); }), 1e-4);
  }
}

// The exposure-corrected residuals of every gathered sample, in R.r.
void final_residuals(Residuals& R) {
  const size_t n = R.warped.size();
  R.r.resize(n);
  over_bands(n, [&](size_t i0, size_t i1, int) {
    for (size_t i = i0; i < i1; ++i) R.r[i] = R.residual(i);
  });
}

// Gathered, exposure fitted, residuals made: what the final score reads.
Residuals residuals(const Level& L, const std::vector<cv::Point>& samples, const cv::Matx33d& H) {
  Residuals R = gather(L, samples, H);
  fit_exposure(R);
  final_residuals(R);
  return R;
}

// The residuals' robust standard deviation; never zero: a perfect match is still noisy data.
double robust_sigma(const Residuals& R) {
  return std::max(1.4826 * median_abs_of(R.warped.size(), [&](size_t i) { return R.residual(i); }), 1e-4);
}

// Robust weights: Huber while far from the answer (coarse levels), then Tukey's
// biweight at full resolution, which gives no weight at all to pixels of another
// motion (a nearer object with parallax) instead of merely less.
inline double robust_weight(double r, double sigma, double huber, bool redescending) {
  const double a = std::fabs(r);
  if (!redescending) {
    const double k = huber * sigma;
    return a <= k ? 1.0 : k / a;
  }
  const double c = 4.685 * sigma;
  if (a >= c) return 0.0;
  const double q = 1.0 - (a / c) * (a / c);
  return q * q;
}

// The member of a model's family closest to H, judged on where the image corners go (least squares):
// a fit of one model must not inherit another model's freedom through its starting point.
cv::Matx33d project(const cv::Matx33d& H, Model m, int w, int h) {
  if (m == Model::Homography) return H;
  const double xs[4] = {0.0, double(w), 0.0, double(w)}, ys[4] = {0.0, 0.0, double(h), double(h)};
  double u[4], v[4];
  for (int i = 0; i < 4; ++i) {
    cv::Vec3d q = H * cv::Vec3d(xs[i], ys[i], 1);
    u[i] = q[0] / q[2];
    v[i] = q[1] / q[2];
  }
  const double cx = w / 2.0, cy = h / 2.0;
  double mu = 0, mv = 0;
  for (int i = 0; i < 4; ++i) { mu += u[i] / 4; mv += v[i] / 4; }
  if (m == Model::Translation) return {1, 0, mu - cx, 0, 1, mv - cy, 0, 0, 1};
  if (m == Model::Similarity) {
    // u' = a x' - b y', v' = b x' + a y' about the centres, least squares.
    double sab = 0, sb = 0, n = 0;
    for (int i = 0; i < 4; ++i) {
      const double x = xs[i] - cx, y = ys[i] - cy, du = u[i] - mu, dv = v[i] - mv;
      sab += x * du + y * dv;
      sb += x * dv - y * du;
      n += x * x + y * y;
    }
    const double a = sab / n, b = sb / n;
    return {a, -b, mu - a * cx + b * cy, b, a, mv - b * cx - a * cy, 0, 0, 1};
  }
  // Affine: the least-squares affine map of the four corners (the normal equations are separable).
  cv::Matx<double, 4, 3> X;
  cv::Vec4d U, V;
  for (int i = 0; i < 4; ++i) {
    X(i, 0) = xs[i]; X(i, 1) = ys[i]; X(i, 2) = 1;
    U[i] = u[i]; V[i] = v[i];
  }
  cv::Matx33d XtX = X.t() * X;
  cv::Vec3d pu = XtX.solve(X.t() * U, cv::DECOMP_CHOLESKY), pv = XtX.solve(X.t() * V, cv::DECOMP_CHOLESKY);
  return {pu[0], pu[1], pu[2], pv[0], pv[1], pv[2], 0, 0, 1};
}

}  // namespace

const char* model_name(Model m) {
  switch (m) {
    case Model::Translation: return "translation";
    case Model::Similarity: return "similarity";
    case Model::Affine: return "affine";
    case Model::Homography: return "homography";
  }
  return "?";
}

bool parse_model(const std::string& name, Model& out) {
  for (Model m : {Model::Translation, Model::Similarity, Model::Affine, Model::Homography})
    if (name == model_name(m)) {
      out = m;
      return true;
    }
  return false;
}

int parameter_count(Model m) { return 2 * (int(m) + 1); }  // 2, 4, 6, 8

namespace {

// Both images and their masks, blurred and reduced level by level, with the current frame's gradients
// and where each level samples it; and the regular grid the final score is measured on.
struct Pyramid {
  std::vector<Level> levels;
  std::vector<cv::Point> score_grid;
  int score_positions = 0;  // the grid's positions in the frame, usable or not
  int stride = 1;  // the full-resolution stride used (opts' unless the frame is too small for it)
};

// The stride, halved while a frame of this size would give fewer than 4096 blocks: a small frame (a
// proxy, a test image) keeps enough samples for the robust weights to outvote what moves differently.
int stride_for(const Options& opts, cv::Size size) {
  int stride = std::max(1, opts.finest_stride);
  while (stride > 1 && double(size.width / stride) * double(size.height / stride) < 4096) stride /= 2;
  return stride;
}

}  // namespace

struct PreparedImages {
  std::vector<Level> levels;  // ref, ref_mask, cur, gx, gy of each level (no current mask, no samples)
  // Per level sampled by blocks (stride >> level > 1), each block's strongest pixel whatever the mask, in
  // select_samples' order: found once for the frame, whatever masks a coupled group's passes bring.
  std::vector<std::vector<cv::Point>> block_best;
  int stride = 1;
};

std::shared_ptr<const PreparedImages> prepare_images(const cv::Mat& reference, const cv::Mat& reference_mask,
                                                     const cv::Mat& current, const Options& opts) {
  CV_Assert(reference.type() == CV_32F && current.type() == CV_32F && reference.size() == current.size());
  auto out = std::make_shared<PreparedImages>();
  std::vector<Level>& pyr = out->levels;
  pyr.resize(size_t(std::max(1, opts.levels)));
  // A little blur first: resampled texture near the Nyquist limit is not shift-consistent between
  // frames (it aliases differently at each sub-pixel phase), and would pull the estimate around.
  auto blur = [&](const cv::Mat& in, cv::Mat& out) { cv::GaussianBlur(in, out, cv::Size(5, 5), opts.blur); };
  pyr[0].ref.create(reference.size(), CV_32F);
  pyr[0].cur.create(current.size(), CV_32F);
  pixels::parallel_filter(reference, pyr[0].ref, blur);
  pixels::parallel_filter(current, pyr[0].cur, blur);
  pyr[0].ref_mask = mask_or_all(reference_mask, reference.size());
  for (size_t l = 1; l < pyr.size(); ++l) {
    cv::pyrDown(pyr[l - 1].ref, pyr[l].ref);
    cv::pyrDown(pyr[l - 1].cur, pyr[l].cur);
    // A coarse pixel is usable only if every fine pixel under it is.
    cv::Mat rm;
    cv::erode(pyr[l - 1].ref_mask, rm, cv::Mat(), cv::Point(-1, -1), 1);
    cv::resize(rm, pyr[l].ref_mask, pyr[l].ref.size(), 0, 0, cv::INTER_NEAREST);
  }
  out->stride = stride_for(opts, current.size());
  for (size_t l = 0; l < pyr.size(); ++l) {
    Level& L = pyr[l];
    L.gx.create(L.cur.size(), CV_32F);
    L.gy.create(L.cur.size(), CV_32F);
    pixels::parallel_filter(L.cur, L.gx, [](const cv::Mat& in, cv::Mat& out) { cv::Sobel(in, out, CV_32F, 1, 0, 3, 1.0 / 8); });
    pixels::parallel_filter(L.cur, L.gy, [](const cv::Mat& in, cv::Mat& out) { cv::Sobel(in, out, CV_32F, 0, 1, 3, 1.0 / 8); });
    const int block = std::max(1, out->stride >> int(l));  // as build_pyramid samples the level
    std::vector<cv::Point>& best = out->block_best.emplace_back();
    if (block > 1)
      for_blocks(L, block, [&](int bx, int by, int x1, int y1) {
        cv::Point at(-1, -1);
        strongest(L, bx, by, x1, y1, [](int, int) { return true; }, at);
        best.push_back(at);
      });
  }
  return out;
}

int prepared_levels(const PreparedImages& prepared) { return int(prepared.levels.size()); }

namespace {

// The pyramid of prepared images with the current frame's mask, over their first `levels` levels (the
// images' data shared, not copied).
Pyramid build_pyramid(const PreparedImages& prepared, const cv::Mat& current_mask, int levels) {
  Pyramid out;
  std::vector<Level>& pyr = out.levels;
  pyr.assign(prepared.levels.begin(), prepared.levels.begin() + std::clamp(levels, 1, prepared_levels(prepared)));
  pyr[0].cur_mask = mask_or_all(current_mask, pyr[0].cur.size());
  for (size_t l = 1; l < pyr.size(); ++l) {
    cv::Mat cm;
    cv::erode(pyr[l - 1].cur_mask, cm, cv::Mat(), cv::Point(-1, -1), 1);
    cv::resize(cm, pyr[l].cur_mask, pyr[l].cur.size(), 0, 0, cv::INTER_NEAREST);
  }
  const int stride = out.stride = prepared.stride;
  for (size_t l = 0; l < pyr.size(); ++l) {
    // The sampling density falls with the stride at full resolution and rises by 4 per coarser level
    // (down to every pixel): each level keeps about as many samples as its finer neighbour.
    const int block = std::max(1, stride >> int(l));  // block 1: every usable pixel
    pyr[l].samples = select_samples(pyr[l], block, block > 1 ? &prepared.block_best[l] : nullptr);
  }
  out.score_grid = grid_samples(pyr[0], stride, &out.score_positions);
  return out;
}

// One band's weighted normal equations (upper triangle), N parameters: samples i0..i1 in order.
template <int N>
void accumulate(Model model, const Residuals& R, const Level& L, size_t i0, size_t i1, double sigma, double huber,
                bool redescending, cv::Matx<double, kMaxParams, kMaxParams>& A, cv::Vec<double, kMaxParams>& b) {
  double sd[kMaxParams];
  for (size_t i = i0; i < i1; ++i) {
    const double r = R.residual(i);
    const double w = robust_weight(r, sigma, huber, redescending);
    if (w == 0.0) continue;
    const cv::Point p = R.at[i];
    jacobian_row(model, p.x, p.y, L.gx.at<float>(p), L.gy.at<float>(p), sd);
    for (int a = 0; a < N; ++a) {
      b[a] += w * sd[a] * r;
      for (int c = a; c < N; ++c) A(a, c) += w * sd[a] * sd[c];
    }
  }
}

// register_images on a built pyramid, from its level `levels` - 1 down, also handing back the final
// full-resolution residuals (for model selection).
Result fit(const Pyramid& pyramid, int levels, Model model, const cv::Matx33d& initial, const Options& opts,
           Residuals* final_residuals) {
  const std::vector<Level>& pyr = pyramid.levels;
  levels = std::clamp(levels, 1, int(pyr.size()));
  const cv::Mat& current = pyr[0].cur;
  // Model parameters are in pixels of a level: move H between levels by S H S^-1.
  auto to_level = [](const cv::Matx33d& H, int l) {  // l < 0 goes back up
    double s = std::ldexp(1.0, -l);
    cv::Matx33d S(s, 0, 0, 0, s, 0, 0, 0, 1), Si(1 / s, 0, 0, 0, 1 / s, 0, 0, 0, 1);
    return S * H * Si;
  };
  cv::Matx33d H = project(initial, model, current.cols, current.rows);
  Result res;
  res.model = model;
  const int finest = std::clamp(opts.finest_level, 0, levels - 1);
  size_t last_samples = 0;  // the last step's usable samples
  for (int l = levels - 1; l >= finest; --l) {
    const Level& L = pyr[l];
    cv::Matx33d Hl = to_level(H, l);
    bool converged = false;
    for (int it = 0; it < opts.iterations; ++it) {
      Residuals R = gather(L, L.samples, Hl);
      last_samples = R.warped.size();
      if (R.warped.size() < size_t(4 * kMaxParams)) break;  // too little to go on at this level
      fit_exposure(R);
      // The residuals themselves are made where the normal equations read them (one pass fewer).
      const double sigma = robust_sigma(R);
      const bool redescending = l == 0 && it >= 2;
      // The weighted normal equations, in fixed bands of the samples summed in order.
      using Normal = std::pair<cv::Matx<double, kMaxParams, kMaxParams>, cv::Vec<double, kMaxParams>>;
      std::vector<Normal> parts(kBands, Normal(cv::Matx<double, kMaxParams, kMaxParams>::zeros(),
                                               cv::Vec<double, kMaxParams>::all(0)));
      const int n = parameter_count(model);
      const size_t count = R.warped.size();
      over_bands(count, [&](size_t i0, size_t i1, int band) {
        auto& [Ab, bb] = parts[size_t(band)];
        switch (model) {  // the parameter count known to the compiler: the loops unroll
          case Model::Translation: accumulate<2>(model, R, L, i0, i1, sigma, opts.huber, redescending, Ab, bb); break;
          case Model::Similarity: accumulate<4>(model, R, L, i0, i1, sigma, opts.huber, redescending, Ab, bb); break;
          case Model::Affine: accumulate<6>(model, R, L, i0, i1, sigma, opts.huber, redescending, Ab, bb); break;
          case Model::Homography: accumulate<8>(model, R, L, i0, i1, sigma, opts.huber, redescending, Ab, bb); break;
        }
      });
      cv::Matx<double, kMaxParams, kMaxParams> A = cv::Matx<double, kMaxParams, kMaxParams>::zeros();
      cv::Vec<double, kMaxParams> b = cv::Vec<double, kMaxParams>::all(0);
      for (const auto& [Ab, bb] : parts) {
        A += Ab;
        b += bb;
      }
      for (int a = 0; a < n; ++a)
        for (int c = 0; c < a; ++c) A(a, c) = A(c, a);
      cv::Mat Am(n, n, CV_64F), bm(n, 1, CV_64F), dp;
      for (int a = 0; a < n; ++a) {
        bm.at<double>(a) = b[a];
        for (int c = 0; c < n; ++c) Am.at<double>(a, c) = A(a, c) + (a == c ? 1e-9 * (1 + A(a, a)) : 0.0);
      }
      if (!cv::solve(Am, bm, dp, cv::DECOMP_CHOLESKY)) break;  // rank lost: keep what we have
      double step[kMaxParams] = {0};
      for (int a = 0; a < n; ++a) step[a] = dp.at<double>(a);
      // Inverse compositional: x_ref = H W(dp)^-1 x_cur.
      cv::Matx33d W = warp_of(model, step);
      cv::Matx33d next = Hl * W.inv();
      next *= 1.0 / next(2, 2);
      double moved = corner_motion(W, L.cur.cols, L.cur.rows);
      if (!std::isfinite(moved)) break;
      Hl = next;
      ++res.steps;
      // A coarse level only has to hand the next one a start well inside its basin: 0.02 px there (at
      // least 0.04 px at full resolution) is plenty, and iterating on to the finest level's tolerance was
      // a third of the time for the same answer (docs/register.md).
      if (moved < (l > 0 ? std::max(opts.tolerance, kCoarseTolerance) : opts.tolerance) && (l > 0 || redescending)) {
        converged = true;
        break;
      }
    }
    H = to_level(Hl, -l);
    if (l == finest) res.converged = converged;
  }
  res.H = H;
  if (!opts.score) {
    res.usable = int(last_samples);
    return res;
  }
  // Score at full resolution: robust scale and inliers.
  Residuals R = residuals(pyr[0], pyramid.score_grid, H);
  res.usable = int(R.r.size());
  res.usable_fraction = pyramid.score_positions > 0 ? double(res.usable) / pyramid.score_positions : 0.0;
  if (!R.r.empty()) {
    res.sigma = robust_sigma(R);
    int inliers = 0;
    for (float r : R.r) inliers += std::fabs(r) <= 3.0 * res.sigma;
    res.inliers = double(inliers) / R.r.size();
  }
  if (final_residuals) *final_residuals = std::move(R);
  return res;
}

}  // namespace

Result register_images(const PreparedImages& prepared, const cv::Mat& current_mask, Model model,
                       const cv::Matx33d& initial, const Options& opts) {
  const Pyramid pyr = build_pyramid(prepared, current_mask, opts.levels);
  return fit(pyr, int(pyr.levels.size()), model, initial, opts, nullptr);
}

Result register_images(const cv::Mat& reference, const cv::Mat& reference_mask, const cv::Mat& current,
                       const cv::Mat& current_mask, Model model, const cv::Matx33d& initial, const Options& opts) {
  return register_images(*prepare_images(reference, reference_mask, current, opts), current_mask, model, initial,
                         opts);
}

namespace {

// Neighbouring residuals are not independent evidence: estimate how many
// samples one independent sample spans from the residuals' correlation with
// their right-hand neighbour (an exponential correlation exp(-d / l) spans
// about (1 + 2 l)^2 samples).
double effective_fraction(const Residuals& R, int stride) {
  double sxx = 0, sxy = 0, sx = 0, n = 0;
  for (size_t i = 0; i + 1 < R.r.size(); ++i) {
    if (R.at[i + 1].y != R.at[i].y || R.at[i + 1].x != R.at[i].x + stride) continue;
    sx += R.r[i];
    sxx += double(R.r[i]) * R.r[i];
    sxy += double(R.r[i]) * R.r[i + 1];
    ++n;
  }
  if (n < 16) return 1.0;
  const double mean = sx / n, var = sxx / n - mean * mean;
  const double rho = std::clamp(var > 0 ? (sxy / n - mean * mean) / var : 0.0, 0.0, 0.99);
  const double l = rho > 1e-6 ? -1.0 / std::log(rho) : 0.0;
  return 1.0 / ((1 + 2 * l) * (1 + 2 * l));
}

}  // namespace

Result register_auto(const cv::Mat& reference, const cv::Mat& reference_mask, const cv::Mat& current,
                     const cv::Mat& current_mask, const cv::Matx33d& initial, const Options& opts,
                     std::vector<Result>* all) {
  return register_auto(*prepare_images(reference, reference_mask, current, opts), current_mask, initial, opts, all);
}

Result register_auto(const PreparedImages& prepared, const cv::Mat& current_mask, const cv::Matx33d& initial,
                     const Options& opts, std::vector<Result>* all) {
  std::vector<Result> fits;
  std::vector<Residuals> scored;
  cv::Matx33d start = initial;
  const Pyramid pyr = build_pyramid(prepared, current_mask, opts.levels);  // one for all four
  Options scored_opts = opts;
  scored_opts.score = true;  // the choice is made on the scores
  int levels = int(pyr.levels.size());
  for (Model m : {Model::Translation, Model::Similarity, Model::Affine, Model::Homography}) {
    scored.emplace_back();
    fits.push_back(fit(pyr, levels, m, start, scored_opts, &scored.back()));
    start = fits.back().H;
    // The translation fit has crossed the large motion: richer models refine it on fewer levels.
    levels = std::min(levels, 2);
  }
  // One noise scale for every model (the most general one's), and one correlation length, from the
  // same model's residuals (the nearest to pure noise; a simpler model's misfit is smooth and must not
  // count as fewer samples): GRIC then compares like with like. Torr's GRIC for residuals of dimension
  // r = 1: the d*n term is the same for every model here and drops out; lambda2 = log(n_eff) per
  // parameter; lambda3 caps what one outlier can cost.
  const double sigma = std::max(fits.back().sigma, 1e-4);
  const double lambda3 = 4.0;
  const double frac = effective_fraction(scored.back(), pyr.stride);
  for (size_t i = 0; i < fits.size(); ++i) {
    double data = 0;
    for (float r : scored[i].r) data += std::min(double(r) * r / (sigma * sigma), lambda3);
    const double n_eff = std::max(1.0, frac * scored[i].r.size());
    fits[i].effective_samples = n_eff;
    fits[i].gric = data * frac + std::log(n_eff) * parameter_count(fits[i].model);
  }
  size_t best = 0;
  for (size_t i = 1; i < fits.size(); ++i)
    if (fits[i].gric < fits[best].gric) best = i;
  if (all) *all = fits;
  return fits[best];
}

namespace {
// What consecutive video frames do not do, whatever the clip (implausible()):
constexpr double kMaxJump = 0.25;   // of the frame's diagonal: a corner's distance from where the previous
                                    // motion puts it (a frame that moves further is more likely a cut)
constexpr double kMaxScale = 1.25;  // the local scale along either axis at the centre, and the perspective
                                    // divisor at the corners, within [1 / 1.25, 1.25]
}  // namespace

const char* implausible(const cv::Matx33d& motion, const cv::Matx33d& previous_motion, int w, int h) {
  for (double v : motion.val)
    if (!std::isfinite(v)) return "not finite";
  if (!(motion(2, 2) != 0 && previous_motion(2, 2) != 0)) return "singular";
  const cv::Matx33d H = motion * (1 / motion(2, 2)), previous = previous_motion * (1 / previous_motion(2, 2));
  const cv::Vec3d corners[4] = {{0, 0, 1}, {double(w), 0, 1}, {double(w), double(h), 1}, {0, double(h), 1}};
  cv::Point2d q[4];
  const double diagonal = std::hypot(w, h);
  for (int i = 0; i < 4; ++i) {
    const cv::Vec3d a = H * corners[i], b = previous * corners[i];
    if (!(a[2] > 0 && b[2] > 0)) return "folds the frame behind the camera";
    if (!(a[2] >= 1 / kMaxScale && a[2] <= kMaxScale)) return "perspective";
    q[i] = {a[0] / a[2], a[1] / a[2]};
    if (!(std::hypot(q[i].x - b[0] / b[2], q[i].y - b[1] / b[2]) <= kMaxJump * diagonal)) return "jump";
  }
  for (int i = 0; i < 4; ++i) {  // the corners' quadrilateral keeps its orientation, convex: no fold
    const cv::Point2d u = q[(i + 1) % 4] - q[i], v = q[(i + 2) % 4] - q[(i + 1) % 4];
    if (!(u.x * v.y - u.y * v.x > 0)) return "folds the frame";
  }
  // The Jacobian at the centre: its singular values are the local scales (zoom, shear, aspect).
  const double cx = w / 2.0, cy = h / 2.0;
  const double z = H(2, 0) * cx + H(2, 1) * cy + H(2, 2);
  const double u = (H(0, 0) * cx + H(0, 1) * cy + H(0, 2)) / z, v = (H(1, 0) * cx + H(1, 1) * cy + H(1, 2)) / z;
  const double a = (H(0, 0) - u * H(2, 0)) / z, b = (H(0, 1) - u * H(2, 1)) / z;
  const double c = (H(1, 0) - v * H(2, 0)) / z, d = (H(1, 1) - v * H(2, 1)) / z;
  // A 2 x 2 matrix's singular values in closed form: q + r and |q - r|.
  const double q_ = std::hypot((a + d) / 2, (c - b) / 2), r_ = std::hypot((a - d) / 2, (c + b) / 2);
  const double s[2] = {q_ + r_, std::fabs(q_ - r_)};
  if (!(s[0] <= kMaxScale && s[1] >= 1 / kMaxScale)) return "scale or shear";
  return nullptr;
}

double Evidence::unexplained() const {
  if (usable < 4 * kMaxParams) return std::numeric_limits<double>::infinity();
  return sigma / std::max(spread, 1e-4);
}

namespace {

// The evidence of gathered samples (exposure not yet fitted).
Evidence score_evidence(Residuals& R) {
  Evidence e;
  e.usable = int(R.warped.size());
  if (R.warped.empty()) return e;
  fit_exposure(R);
  e.sigma = robust_sigma(R);
  std::vector<float> t(R.templ);
  std::nth_element(t.begin(), t.begin() + t.size() / 2, t.end());
  const float median = t[t.size() / 2];
  e.spread = 1.4826 * median_abs_of(R.templ.size(), [&](size_t i) { return R.templ[i] - median; });
  return e;
}

// R's samples at the positions `keep` lists (both in the grid's order), in order.
void keep_only(Residuals& R, const std::vector<cv::Point>& keep) {
  auto before = [](const cv::Point& a, const cv::Point& b) { return a.y < b.y || (a.y == b.y && a.x < b.x); };
  size_t n = 0, k = 0;
  for (size_t i = 0; i < R.at.size() && k < keep.size(); ++i) {
    while (k < keep.size() && before(keep[k], R.at[i])) ++k;
    if (k < keep.size() && keep[k] == R.at[i]) {
      R.warped[n] = R.warped[i], R.templ[n] = R.templ[i], R.at[n] = R.at[i];
      ++n;
    }
  }
  R.warped.resize(n), R.templ.resize(n), R.at.resize(n);
}

}  // namespace

std::vector<Evidence> evidence(const PreparedImages& prepared, const cv::Mat& current_mask,
                               const std::vector<cv::Matx33d>& Hs) {
  std::vector<Evidence> out(Hs.size());
  for (const cv::Matx33d& H : Hs)
    for (double v : H.val)
      if (!std::isfinite(v)) return out;
  Level L = prepared.levels[0];  // (its images shared, not copied)
  L.cur_mask = mask_or_all(current_mask, L.cur.size());
  // The score's grid, thinned to at most about 8192 samples (every k-th, in order): a robust scale needs
  // no more (a full 854 x 480 grid is 25,000, three times the time).
  std::vector<cv::Point> grid = grid_samples(L, prepared.stride);
  if (const size_t k = (grid.size() + 8191) / 8192; k > 1) {
    size_t n = 0;
    for (size_t i = 0; i < grid.size(); i += k) grid[n++] = grid[i];
    grid.resize(n);
  }
  std::vector<Residuals> R;
  for (const cv::Matx33d& H : Hs) R.push_back(gather(L, grid, H));
  if (R.size() > 1) {  // the positions every motion can use, then only those
    auto before = [](const cv::Point& a, const cv::Point& b) { return a.y < b.y || (a.y == b.y && a.x < b.x); };
    std::vector<cv::Point> common = R[0].at;
    for (size_t m = 1; m < R.size(); ++m) {
      std::vector<cv::Point> both;
      std::set_intersection(common.begin(), common.end(), R[m].at.begin(), R[m].at.end(), std::back_inserter(both), before);
      common.swap(both);
    }
    for (Residuals& r : R) keep_only(r, common);
  }
  for (size_t m = 0; m < R.size(); ++m) out[m] = score_evidence(R[m]);
  return out;
}

}  // namespace swg::registration
