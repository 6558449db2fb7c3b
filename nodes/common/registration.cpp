#include "nodes/common/registration.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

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
};

double median_abs(std::vector<float>& v) {
  if (v.empty()) return 0;
  auto mid = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

cv::Mat mask_or_all(const cv::Mat& m, const cv::Size& s) {
  return m.empty() ? cv::Mat(s, CV_8U, cv::Scalar(255)) : m;
}

// Residuals r = ref(H x) - cur(x) at the usable pixels of a level, sampled every `stride`.
struct Residuals {
  std::vector<float> r;
  std::vector<cv::Point> at;
};

Residuals residuals(const Level& L, const cv::Matx33d& H, int stride) {
  cv::Mat warped, warped_mask;
  cv::warpPerspective(L.ref, warped, H, L.cur.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT, 0);
  cv::warpPerspective(L.ref_mask, warped_mask, H, L.cur.size(), cv::INTER_NEAREST | cv::WARP_INVERSE_MAP,
                      cv::BORDER_CONSTANT, 0);
  Residuals out;
  for (int y = 1; y < L.cur.rows - 1; y += stride) {
    const float* c = L.cur.ptr<float>(y);
    const float* w = warped.ptr<float>(y);
    const uchar* cm = L.cur_mask.ptr<uchar>(y);
    const uchar* wm = warped_mask.ptr<uchar>(y);
    for (int x = 1; x < L.cur.cols - 1; x += stride) {
      if (!cm[x] || !wm[x]) continue;
      out.r.push_back(w[x] - c[x]);
      out.at.emplace_back(x, y);
    }
  }
  return out;
}

double robust_sigma(const std::vector<float>& r) {
  std::vector<float> a(r.size());
  for (size_t i = 0; i < r.size(); ++i) a[i] = std::fabs(r[i]);
  return std::max(1.4826 * median_abs(a), 1e-4);  // never zero: a perfect match is still noisy data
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

Result register_images(const cv::Mat& reference, const cv::Mat& reference_mask, const cv::Mat& current,
                       const cv::Mat& current_mask, Model model, const cv::Matx33d& initial, const Options& opts) {
  CV_Assert(reference.type() == CV_32F && current.type() == CV_32F && reference.size() == current.size());
  const int levels = std::max(1, opts.levels);
  std::vector<Level> pyr(levels);
  pyr[0].ref = reference;
  pyr[0].cur = current;
  pyr[0].ref_mask = mask_or_all(reference_mask, reference.size());
  pyr[0].cur_mask = mask_or_all(current_mask, current.size());
  for (int l = 1; l < levels; ++l) {
    cv::pyrDown(pyr[l - 1].ref, pyr[l].ref);
    cv::pyrDown(pyr[l - 1].cur, pyr[l].cur);
    // A coarse pixel is usable only if every fine pixel under it is.
    cv::Mat rm, cm;
    cv::erode(pyr[l - 1].ref_mask, rm, cv::Mat(), cv::Point(-1, -1), 1);
    cv::erode(pyr[l - 1].cur_mask, cm, cv::Mat(), cv::Point(-1, -1), 1);
    cv::resize(rm, pyr[l].ref_mask, pyr[l].ref.size(), 0, 0, cv::INTER_NEAREST);
    cv::resize(cm, pyr[l].cur_mask, pyr[l].cur.size(), 0, 0, cv::INTER_NEAREST);
  }
  for (auto& L : pyr) {
    cv::Sobel(L.cur, L.gx, CV_32F, 1, 0, 3, 1.0 / 8);
    cv::Sobel(L.cur, L.gy, CV_32F, 0, 1, 3, 1.0 / 8);
  }
  // Model parameters are in pixels of a level: move H between levels by S H S^-1.
  auto to_level = [](const cv::Matx33d& H, int l) {  // l < 0 goes back up
    double s = std::ldexp(1.0, -l);
    cv::Matx33d S(s, 0, 0, 0, s, 0, 0, 0, 1), Si(1 / s, 0, 0, 0, 1 / s, 0, 0, 0, 1);
    return S * H * Si;
  };
  cv::Matx33d H = initial;
  Result res;
  res.model = model;
  for (int l = levels - 1; l >= 0; --l) {
    const Level& L = pyr[l];
    cv::Matx33d Hl = to_level(H, l);
    const int stride = l == 0 ? std::max(1, opts.finest_stride) : 1;
    bool converged = false;
    for (int it = 0; it < opts.iterations; ++it) {
      Residuals R = residuals(L, Hl, stride);
      if (R.r.size() < size_t(4 * kMaxParams)) break;  // too little to go on at this level
      const double sigma = robust_sigma(R.r);
      const double k = opts.huber * sigma;
      cv::Matx<double, kMaxParams, kMaxParams> A = cv::Matx<double, kMaxParams, kMaxParams>::zeros();
      cv::Vec<double, kMaxParams> b = cv::Vec<double, kMaxParams>::all(0);
      double sd[kMaxParams];
      int n = 0;
      for (size_t i = 0; i < R.r.size(); ++i) {
        const cv::Point p = R.at[i];
        const double r = R.r[i];
        const double w = std::fabs(r) <= k ? 1.0 : k / std::fabs(r);  // Huber IRLS weight
        n = jacobian_row(model, p.x, p.y, L.gx.at<float>(p), L.gy.at<float>(p), sd);
        for (int a = 0; a < n; ++a) {
          b[a] += w * sd[a] * r;
          for (int c = a; c < n; ++c) A(a, c) += w * sd[a] * sd[c];
        }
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
      if (moved < opts.tolerance) {
        converged = true;
        break;
      }
    }
    H = to_level(Hl, -l);
    if (l == 0) res.converged = converged;
  }
  // Score at full resolution, every pixel: robust scale, inliers, correlation-corrected GRIC.
  Residuals R = residuals(pyr[0], H, 1);
  res.H = H;
  res.usable = int(R.r.size());
  if (R.r.empty()) return res;
  res.sigma = robust_sigma(R.r);
  int inliers = 0;
  for (float r : R.r) inliers += std::fabs(r) <= opts.huber * res.sigma;
  res.inliers = double(inliers) / R.r.size();
  return res;
}

namespace {

// Neighbouring residuals are not independent evidence: estimate how many pixels
// one effective sample spans from the residuals' lag-one correlation (an
// exponential correlation exp(-d / l) spans about (1 + 2 l)^2 pixels).
double effective_fraction(const cv::Mat& ref, const cv::Mat& ref_mask, const cv::Mat& cur, const cv::Mat& cur_mask,
                          const cv::Matx33d& H) {
  cv::Mat warped, wm;
  cv::warpPerspective(ref, warped, H, cur.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
  cv::warpPerspective(mask_or_all(ref_mask, ref.size()), wm, H, cur.size(), cv::INTER_NEAREST | cv::WARP_INVERSE_MAP);
  cv::Mat cm = mask_or_all(cur_mask, cur.size());
  cv::Mat r = warped - cur;
  double sxx = 0, sxy = 0, sx = 0, n = 0;
  for (int y = 0; y < r.rows; ++y) {
    const float* p = r.ptr<float>(y);
    const uchar* a = cm.ptr<uchar>(y);
    const uchar* b = wm.ptr<uchar>(y);
    for (int x = 0; x + 1 < r.cols; ++x) {
      if (!a[x] || !b[x] || !a[x + 1] || !b[x + 1]) continue;
      sx += p[x];
      sxx += double(p[x]) * p[x];
      sxy += double(p[x]) * p[x + 1];
      ++n;
    }
  }
  if (n < 16) return 1.0;
  double mean = sx / n, var = sxx / n - mean * mean;
  double rho = var > 0 ? (sxy / n - mean * mean) / var : 0.0;
  rho = std::clamp(rho, 0.0, 0.99);
  double l = rho > 1e-6 ? -1.0 / std::log(rho) : 0.0;
  return 1.0 / ((1 + 2 * l) * (1 + 2 * l));
}

}  // namespace

Result register_auto(const cv::Mat& reference, const cv::Mat& reference_mask, const cv::Mat& current,
                     const cv::Mat& current_mask, const cv::Matx33d& initial, const Options& opts,
                     std::vector<Result>* all) {
  std::vector<Result> fits;
  cv::Matx33d start = initial;
  for (Model m : {Model::Translation, Model::Similarity, Model::Affine, Model::Homography}) {
    fits.push_back(register_images(reference, reference_mask, current, current_mask, m, start, opts));
    start = fits.back().H;
  }
  // One noise scale for every model (the most general one's): GRIC compares like with like.
  const double sigma = std::max(fits.back().sigma, 1e-4);
  // Torr's GRIC for residuals of dimension r = 1 on a manifold of dimension d: the d*n term is the
  // same for every model here, so it drops out; lambda2 = log(n) per parameter, lambda3 caps outliers.
  const double lambda3 = 2.0;
  for (Result& f : fits) {
    double frac = effective_fraction(reference, reference_mask, current, current_mask, f.H);
    Residuals R = [&] {
      Level L;
      L.ref = reference;
      L.cur = current;
      L.ref_mask = mask_or_all(reference_mask, reference.size());
      L.cur_mask = mask_or_all(current_mask, current.size());
      return residuals(L, f.H, 1);
    }();
    double data = 0;
    for (float r : R.r) data += std::min(double(r) * r / (sigma * sigma), lambda3);
    const double n_eff = std::max(1.0, frac * R.r.size());
    f.effective_samples = n_eff;
    f.gric = data * frac + std::log(n_eff) * parameter_count(f.model);
  }
  size_t best = 0;
  for (size_t i = 1; i < fits.size(); ++i)
    if (fits[i].gric < fits[best].gric) best = i;
  if (all) *all = fits;
  return fits[best];
}

}  // namespace swg::registration
