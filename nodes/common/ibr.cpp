#include "nodes/common/ibr.h"

#include <algorithm>
#include <atomic>
#include <type_traits>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <stdexcept>

#include <opencv2/calib3d.hpp>

#include "nodes/common/pixels.h"

namespace swg::ibr {

Camera camera_for(int width, int height, double focal) {
  Camera c;
  c.focal = focal > 0 ? focal : 0.5 * width / std::tan(25.0 * CV_PI / 180.0);
  c.cx = 0.5 * width;
  c.cy = 0.5 * height;
  return c;
}

Pose pose_of(const std::vector<double>& camera) {
  if (camera.size() != 6) throw std::invalid_argument("a camera is 6 numbers: tx ty tz rx ry rz");
  const double rx = camera[3] * CV_PI / 180, ry = camera[4] * CV_PI / 180, rz = camera[5] * CV_PI / 180;
  const cv::Matx33d Rx(1, 0, 0, 0, std::cos(rx), -std::sin(rx), 0, std::sin(rx), std::cos(rx));
  const cv::Matx33d Ry(std::cos(ry), 0, std::sin(ry), 0, 1, 0, -std::sin(ry), 0, std::cos(ry));
  const cv::Matx33d Rz(std::cos(rz), -std::sin(rz), 0, std::sin(rz), std::cos(rz), 0, 0, 0, 1);
  const cv::Matx33d camera_to_reference = Ry * Rx * Rz;
  Pose p;
  p.R = camera_to_reference.t();
  p.t = -(p.R * cv::Vec3d(camera[0], camera[1], camera[2]));
  return p;
}

Tensor trifocal_tensor(const cv::Matx34d& P2, const cv::Matx34d& P3) {
  Tensor t;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) t.T[i][j][k] = P2(j, i) * P3(k, 3) - P2(j, 3) * P3(k, i);
  return t;
}

cv::Vec3d transfer(const Tensor& T, const cv::Vec3d& x1, const cv::Vec3d& l2) {
  cv::Vec3d x3(0, 0, 0);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      const double w = x1[i] * l2[j];
      for (int k = 0; k < 3; ++k) x3[k] += w * T.T[i][j][k];
    }
  return x3;
}

cv::Vec3d perpendicular_line(const cv::Vec3d& l, const cv::Vec2d& x2) {
  // The epipolar line's direction (-b, a) is the normal of the perpendicular through x2.
  return {-l[1], l[0], l[1] * x2[0] - l[0] * x2[1]};
}

namespace {

cv::Matx33d cross_matrix(const cv::Vec3d& v) { return {0, -v[2], v[1], v[2], 0, -v[0], -v[1], v[0], 0}; }

// The camera of `pose` with intrinsics K, with the reference camera's K folded in so that view 1 is [I | 0].
cv::Matx34d camera_matrix(const cv::Matx33d& K, const Pose& pose) {
  const cv::Matx33d A = K * pose.R * K.inv();
  const cv::Vec3d a = K * pose.t;
  return {A(0, 0), A(0, 1), A(0, 2), a[0], A(1, 0), A(1, 1), A(1, 2), a[1], A(2, 0), A(2, 1), A(2, 2), a[2]};
}

cv::Matx33d fundamental_of(const cv::Matx34d& P2) {
  const cv::Matx33d A(P2(0, 0), P2(0, 1), P2(0, 2), P2(1, 0), P2(1, 1), P2(1, 2), P2(2, 0), P2(2, 1), P2(2, 2));
  return cross_matrix(cv::Vec3d(P2(0, 3), P2(1, 3), P2(2, 3))) * A;
}

double sampson_error2(const cv::Matx33d& F, const cv::Point2d& a, const cv::Point2d& b) {
  const cv::Vec3d x1(a.x, a.y, 1), x2(b.x, b.y, 1);
  const cv::Vec3d l = F * x1, m = F.t() * x2;
  const double r = x2.dot(l);
  const double d = l[0] * l[0] + l[1] * l[1] + m[0] * m[0] + m[1] * m[1];
  return d > 0 ? r * r / d : std::numeric_limits<double>::infinity();
}

double transfer_error2(const cv::Matx33d& H, const cv::Point2d& a, const cv::Point2d& b) {
  const cv::Vec3d y = H * cv::Vec3d(a.x, a.y, 1);
  if (!(std::abs(y[2]) > 1e-12)) return std::numeric_limits<double>::infinity();
  const double dx = y[0] / y[2] - b.x, dy = y[1] / y[2] - b.y;
  return 0.5 * (dx * dx + dy * dy);  // shared between the two images, as the 4-D orthogonal distance
}

// Torr's GRIC: residuals capped at the outlier cost, plus the manifold's and the model's parameter costs.
double gric(const std::vector<double>& e2, double sigma, int manifold_dim, int model_params) {
  const double r = 4, n = double(e2.size());
  const double cap = 2.0 * (r - manifold_dim);
  double sum = 0;
  for (double e : e2) sum += std::min(e / (sigma * sigma), cap);
  return sum + std::log(r) * manifold_dim * n + std::log(r * n) * model_params;
}

// Bougnoux's closed form for a focal length shared by both views, principal point p: f^2 from F.
double bougnoux_focal2(const cv::Matx33d& F, const cv::Vec3d& p) {
  cv::SVD svd(cv::Mat(F.t()), cv::SVD::FULL_UV);
  const cv::Vec3d e2(svd.vt.at<double>(2, 0), svd.vt.at<double>(2, 1), svd.vt.at<double>(2, 2));  // F' e2 = 0
  const cv::Matx33d I(1, 0, 0, 0, 1, 0, 0, 0, 0);
  const cv::Matx33d E = cross_matrix(e2) * I;
  const cv::Vec3d a = F.t() * (E.t() * p);  // (p' [e2]x I F)'
  const double num = a.dot(p) * p.dot(F.t() * p);
  const double den = a.dot(I * (F.t() * p));
  return den != 0 ? -num / den : std::numeric_limits<double>::quiet_NaN();
}

constexpr uint64_t kEmpty = ~uint64_t(0);
constexpr uint64_t kHidden = uint64_t(1) << 63;  // a depth's float bits never set it (depths are positive)

// Depth ordering and ties in one word: the nearest surface (positive float bits order as the floats do),
// then the lowest source index. Order-independent, so the result does not depend on the thread count.
// True when the key went in.
inline bool keep_nearest(std::atomic<uint64_t>& slot, uint64_t key) {
  uint64_t current = slot.load(std::memory_order_relaxed);
  while (key < current)
    if (slot.compare_exchange_weak(current, key, std::memory_order_relaxed)) return true;
  return false;
}

struct Transfer {
  bool planar = false;       // through H3 (homography model) instead of the tensor
  bool horizontal_baseline = false;  // the synthetic pair of a layer with depth (rows are epipolar lines)
  Tensor T{};
  cv::Matx33d F, H3, Kinv;
  Pose view;
};

// The depth buffer: one key per view pixel. Allocated without initialisation (a vector of atomics would
// zero it first) and then filled with kEmpty once, in parallel.
class Slots {
 public:
  explicit Slots(size_t n) : keys_(new std::atomic<uint64_t>[n]) {}  // (C++17: not initialised)
  std::atomic<uint64_t>& operator[](size_t i) { return keys_[i]; }
  const std::atomic<uint64_t>& operator[](size_t i) const { return keys_[i]; }

 private:
  std::unique_ptr<std::atomic<uint64_t>[]> keys_;
};

Slots empty_slots(size_t n) {
  Slots slots(n);
  pixels::parallel_rows(0, int(n / 4096) + 1, [&](int b0, int b1) {
    for (size_t i = size_t(b0) * 4096; i < std::min(n, size_t(b1) * 4096); ++i) slots[i].store(kEmpty, std::memory_order_relaxed);
  });
  return slots;
}

// Splats every pixel of the layer into the view's depth buffer. match(x, y, px, x2, depth) gives a pixel's
// match in the second reference view and its depth in the reference camera, or false where the pixel is
// not transferred. The exposure pass (hidden pixels) runs after the view's own: its keys carry kHidden, so
// they are larger than any of the view's and land only where the view has a hole (the paper: depth is
// compared at the holes only).
// Returns the bounding box of the slots it wrote (a slot once written keeps a key of this pass: the view's
// own are never replaced by the exposure pass's).
enum TransferKind { kPlanar, kHorizontalBaseline, kGeneral };

template <class Match>
Box splat(const Image& layer, const Transfer& tr, int width, int height, const Match& match, Slots& slots,
          bool exposure) {
  std::mutex box_mutex;
  Box written;
  const int nc = layer.nchannels();
  const int ca = layer.channel("A");
  const Box& win = layer.data;
  if (win.width() > 65535 || win.height() > 65535) throw std::invalid_argument("the layer is wider or taller than 65535 px");
  // Everything linear in the pixel's x is stepped along the row: the epipolar line F x1, the tensor
  // contracted with x1 (M_jk = x1^i T_i^jk) and the view depth per unit reference depth.
  cv::Vec3d Kx0(tr.Kinv(0, 0), tr.Kinv(1, 0), tr.Kinv(2, 0));
  const cv::Vec3d r2(tr.view.R(2, 0), tr.view.R(2, 1), tr.view.R(2, 2));
  const double dz_du = r2.dot(Kx0);
  // One loop for each kind of transfer and pass, each with only its own arithmetic (with the three kinds in
  // one loop their coefficients did not fit in registers), and what the loop reads copied into it first
  // (through the captured references the compiler read them again after every atomic operation on the depth
  // buffer): the two together made the splat 22% faster.
  auto rows = [&, nc, ca, width, height, dz_du](auto kind, auto exposure_pass, int y0, int y1, Box& bounds) {
    constexpr int kKind = decltype(kind)::value;
    constexpr bool kExposure = decltype(exposure_pass)::value;
    const Match match_here = match;
    const int wx0 = win.x0, wx1 = win.x1, wy0 = win.y0;
    std::atomic<uint64_t>* const slot0 = &slots[0];
    Box local = bounds;
    double Mu[3][3], Mrow[3][3];
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) Mu[j][k] = tr.T.T[0][j][k];
    const cv::Matx33d H = tr.H3;
    const double t2 = tr.view.t[2];
    for (int y = y0; y < y1; ++y) {
      const double v = y + 0.5;
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k) Mrow[j][k] = tr.T.T[1][j][k] * v + tr.T.T[2][j][k];
      const cv::Vec3d e_row(tr.F(0, 1) * v + tr.F(0, 2), tr.F(1, 1) * v + tr.F(1, 2), tr.F(2, 1) * v + tr.F(2, 2));
      const double z_row = r2.dot(tr.Kinv * cv::Vec3d(0, v, 1));
      const float* row = layer.row(y);
      for (int x = wx0; x < wx1; ++x) {
        const float* px = row + size_t(x - wx0) * nc;
        if (ca >= 0 && !(px[ca] > 0)) continue;
        cv::Vec2d x2;
        double depth;
        if (!match_here(x, y, px, x2, depth)) continue;
        const double u = x + 0.5;
        double x3[3];
        if constexpr (kKind == kPlanar) {
          for (int k = 0; k < 3; ++k) x3[k] = H(k, 0) * u + H(k, 1) * v + H(k, 2);
        } else if constexpr (kKind == kHorizontalBaseline) {
          // The second view one unit to the right: epipolar lines are rows, the perpendicular through x2 is
          // the column x = x2, l2 ~ (1, 0, -x2): the contraction keeps two of its three terms.
          for (int k = 0; k < 3; ++k) x3[k] = (Mu[0][k] * u + Mrow[0][k]) - x2[0] * (Mu[2][k] * u + Mrow[2][k]);
        } else {
          const double ea = tr.F(0, 0) * u + e_row[0], eb = tr.F(1, 0) * u + e_row[1];
          if (!(ea * ea + eb * eb > 1e-24)) continue;  // at the epipole: on the baseline, no depth
          // The line through x2 perpendicular to the epipolar line (perpendicular_line, inlined).
          const double l0 = -eb, l1 = ea, l2 = eb * x2[0] - ea * x2[1];
          for (int k = 0; k < 3; ++k)
            x3[k] = l0 * (Mu[0][k] * u + Mrow[0][k]) + l1 * (Mu[1][k] * u + Mrow[1][k]) + l2 * (Mu[2][k] * u + Mrow[2][k]);
        }
        const double z = depth * (dz_du * u + z_row) + t2;
        if (!(z > 1e-6 * depth) || !(std::abs(x3[2]) > 1e-300)) continue;  // behind the virtual camera
        const double inv = 1 / x3[2], tu = x3[0] * inv, tv = x3[1] * inv;
        if (!(tu >= 0 && tu < width && tv >= 0 && tv < height)) continue;  // NaN fails too
        const float zf = float(z);
        if (!(zf > 0) || !std::isfinite(zf)) continue;
        const size_t slot = size_t(int(tv)) * width + int(tu);
        if (kExposure && !(slot0[slot].load(std::memory_order_relaxed) & kHidden)) continue;  // the view's own
        uint32_t bits;
        std::memcpy(&bits, &zf, 4);
        // The source as (row << 16 | column): row-major order for ties, and no division to decode it.
        const uint64_t source = (uint64_t(y - wy0) << 16) | uint64_t(x - wx0);
        if (keep_nearest(slot0[slot], (kExposure ? kHidden : 0) | (uint64_t(bits) << 32) | source)) {
          const int ix = int(tu), iy = int(tv);
          local.x0 = std::min(local.x0, ix), local.x1 = std::max(local.x1, ix + 1);
          local.y0 = std::min(local.y0, iy), local.y1 = std::max(local.y1, iy + 1);
        }
      }
    }
    bounds = local;
  };
  const int kind = tr.planar ? kPlanar : tr.horizontal_baseline ? kHorizontalBaseline : kGeneral;
  pixels::parallel_rows(win.y0, win.y1, [&](int y0, int y1) {
    Box local{width, height, 0, 0};
    using Yes = std::true_type;
    using No = std::false_type;
    auto pass = [&](auto k) {
      if (exposure) {
        rows(k, Yes{}, y0, y1, local);
      } else {
        rows(k, No{}, y0, y1, local);
      }
    };
    if (kind == kPlanar) {
      pass(std::integral_constant<int, kPlanar>{});
    } else if (kind == kHorizontalBaseline) {
      pass(std::integral_constant<int, kHorizontalBaseline>{});
    } else {
      pass(std::integral_constant<int, kGeneral>{});
    }
    std::lock_guard<std::mutex> lock(box_mutex);
    written = written.united(local);  // (a band that wrote nothing is an empty box)
  });
  return written;
}

const std::vector<std::string> kViewChannels = {"R", "G", "B", "A", "Z", "L", "sx", "sy"};

// The view from the depth buffer: each pixel its nearest source's colour, depth, id and position, over
// `window` (outside it nothing landed).
Image resolve(const Image& layer, const Slots& slots, int width, int height, Box window, bool exposure) {
  const int nc = layer.nchannels();
  const int cr = layer.channel("R"), cg = layer.channel("G"), cb = layer.channel("B"), ca = layer.channel("A"),
            cl = layer.channel("L");
  const Box& win = layer.data;
  Image out = Image::uninitialised(width, height, window, kViewChannels);  // every pixel written below
  // Locals, not members: the output's stores could alias the layer's fields otherwise.
  const float* const base = layer.pixels.data();
  const size_t stride = size_t(win.width()) * size_t(nc);
  const int wx0 = win.x0, wy0 = win.y0;
  const uint64_t tag = exposure ? kHidden : 0;
  // What the loop reads is captured by value: through references the compiler read each again after every
  // store to the output (which might alias them).
  pixels::parallel_rows(window.y0, window.y1, [&out, &slots, base, stride, wx0, wy0, tag, cr, cg, cb, ca, cl, nc, width,
                                               wx_begin = window.x0, wx_end = window.x1](int y0, int y1) {
    for (int y = y0; y < y1; ++y) {
      float* o = out.row(y);
      const std::atomic<uint64_t>* slot = &slots[size_t(y) * width + wx_begin];
      for (int x = wx_begin; x < wx_end; ++x, o += 8, ++slot) {
        const uint64_t key = slot->load(std::memory_order_relaxed);
        if (key == kEmpty || (key & kHidden) != tag) {
          std::fill(o, o + 8, 0.0f);  // a hole
          continue;
        }
        const uint32_t source = uint32_t(key & 0xffffffffu), bits = uint32_t((key & ~kHidden) >> 32);
        const int col = int(source & 0xffffu), row = int(source >> 16);
        const int sx = wx0 + col, sy = wy0 + row;
        const float* px = base + size_t(row) * stride + size_t(col) * size_t(nc);
        o[0] = px[cr];
        o[1] = px[cg];
        o[2] = px[cb];
        o[3] = ca >= 0 ? px[ca] : 1.0f;
        float z;
        std::memcpy(&z, &bits, 4);
        o[4] = z;  // (a float store: a memcpy into the output could alias anything, and the loop's constants were
                   // reloaded for every pixel)
        o[5] = cl >= 0 ? px[cl] : 0.0f;
        o[6] = sx + 0.5f;
        o[7] = sy + 0.5f;
      }
    }
  });
  return out;
}

template <class Match, class HiddenMatch>
Views forward_map(const Image& layer, const Image* hidden, const Transfer& tr, int width, int height,
                  const Match& match, const HiddenMatch& hidden_match) {
  Slots slots = empty_slots(size_t(width) * height);
  splat(layer, tr, width, height, match, slots, false);
  Views v;
  const Box exposed = hidden ? splat(*hidden, tr, width, height, hidden_match, slots, true) : Box{0, 0, 0, 0};
  v.image = resolve(layer, slots, width, height, Box{0, 0, width, height}, false);
  if (hidden) {
    v.exposed = resolve(*hidden, slots, width, height, exposed, true);
  } else {
    v.exposed = Image(width, height, Box{0, 0, 0, 0}, kViewChannels);
  }
  return v;
}

void require_rgb(const Image& layer) {
  if (layer.channel("R") < 0 || layer.channel("G") < 0 || layer.channel("B") < 0)
    throw std::invalid_argument("the layer has no R, G and B channels");
}

Transfer transfer_for(const PairGeometry& pair, const Pose& view) {
  Transfer tr;
  const cv::Matx33d K = pair.camera.K();
  tr.Kinv = K.inv();
  tr.view = view;
  if (pair.model == "homography") {
    tr.planar = true;
    // X_view = R X + t with n'X = d on the plane; at infinity (d = 0: pure rotation) translation adds nothing.
    cv::Matx33d M = view.R;
    if (pair.plane_distance > 0) M += (1.0 / pair.plane_distance) * cv::Matx31d(view.t) * cv::Matx13d(pair.plane_normal.t());
    tr.H3 = K * M * tr.Kinv;
  } else {
    const cv::Matx34d P2 = camera_matrix(K, pair.second), P3 = camera_matrix(K, view);
    tr.T = trifocal_tensor(P2, P3);
    tr.F = fundamental_of(P2);
  }
  return tr;
}

}  // namespace

PairGeometry depth_pair(const Camera& camera) {
  PairGeometry pair;
  pair.camera = camera;
  pair.second.t = cv::Vec3d(-1, 0, 0);  // one unit to the right: x2 = x1 - K (1, 0, 0) / Z
  return pair;
}

PairGeometry estimate_pair(const cv::Mat& flow, int width, int height, const PairOptions& o) {
  CV_Assert(flow.type() == CV_32FC2);
  const int stride = std::max(1, o.stride);
  std::vector<cv::Point2d> x1, x2;
  for (int y = stride / 2; y < flow.rows; y += stride)
    for (int x = stride / 2; x < flow.cols; x += stride) {
      const cv::Vec2f d = flow.at<cv::Vec2f>(y, x);
      if (!std::isfinite(d[0]) || !std::isfinite(d[1])) continue;
      x1.emplace_back(x + 0.5, y + 0.5);
      x2.emplace_back(x + 0.5 + d[0], y + 0.5 + d[1]);
    }
  if (x1.size() < 16)
    throw std::invalid_argument("only " + std::to_string(x1.size()) + " correspondences on the sampling grid (16 needed)");

  PairGeometry g;
  g.samples = int(x1.size());
  std::vector<uchar> mask_f, mask_h;
  cv::Mat F = cv::findFundamentalMat(x1, x2, cv::FM_RANSAC, o.threshold, 0.999, mask_f);
  cv::Mat H = cv::findHomography(x1, x2, cv::RANSAC, o.threshold, mask_h);
  auto inliers_of = [](const std::vector<cv::Point2d>& p, const std::vector<uchar>& m) {
    std::vector<cv::Point2d> out;
    for (size_t i = 0; i < p.size(); ++i)
      if (m[i]) out.push_back(p[i]);
    return out;
  };
  cv::Matx33d Fm = cv::Matx33d::zeros(), Hm = cv::Matx33d::eye();
  bool have_f = false, have_h = false;
  if (F.rows == 3 && F.cols == 3) {  // refined by the Hartley-normalised 8-point algorithm on the inliers
    const auto a = inliers_of(x1, mask_f), b = inliers_of(x2, mask_f);
    if (a.size() >= 8) {
      cv::Mat F8 = cv::findFundamentalMat(a, b, cv::FM_8POINT);
      if (F8.rows == 3) F = F8;
    }
    Fm = cv::Matx33d(F.ptr<double>());
    have_f = cv::checkRange(F);
  }
  if (!H.empty()) {
    const auto a = inliers_of(x1, mask_h), b = inliers_of(x2, mask_h);
    if (a.size() >= 4) {
      cv::Mat H0 = cv::findHomography(a, b, 0);
      if (!H0.empty()) H = H0;
    }
    Hm = cv::Matx33d(H.ptr<double>());
    have_h = cv::checkRange(H);
  }
  if (!have_f && !have_h) throw std::invalid_argument("neither a fundamental matrix nor a homography fits the correspondences");

  std::vector<double> ef(x1.size()), eh(x1.size());
  for (size_t i = 0; i < x1.size(); ++i) {
    ef[i] = have_f ? sampson_error2(Fm, x1[i], x2[i]) : std::numeric_limits<double>::infinity();
    eh[i] = have_h ? transfer_error2(Hm, x1[i], x2[i]) : std::numeric_limits<double>::infinity();
  }
  // Noise from the better model's residuals (1.4826 x MAD), floored: exact correspondences have none.
  std::vector<double> r;
  for (size_t i = 0; i < x1.size(); ++i) r.push_back(std::sqrt(std::min(ef[i], eh[i])));
  std::nth_element(r.begin(), r.begin() + r.size() / 2, r.end());
  g.sigma = std::max(1.4826 * r[r.size() / 2], 0.05);
  g.gric_f = have_f ? gric(ef, g.sigma, 3, 7) : std::numeric_limits<double>::infinity();
  g.gric_h = have_h ? gric(eh, g.sigma, 2, 8) : std::numeric_limits<double>::infinity();
  g.F = Fm;
  g.H = Hm;
  g.model = g.gric_h <= g.gric_f ? "homography" : "fundamental";
  const std::vector<uchar>& mask = g.model == "fundamental" ? mask_f : mask_h;
  const auto a = inliers_of(x1, mask), b = inliers_of(x2, mask);
  g.inliers = int(a.size());

  g.camera = camera_for(width, height, o.focal);
  g.focal_source = o.focal > 0 ? "given" : "default";
  if (o.focal <= 0 && g.model == "fundamental") {
    const cv::Vec3d pp(g.camera.cx, g.camera.cy, 1);
    const double f2 = bougnoux_focal2(Fm, pp);
    const double scale = std::max(width, height);
    // Bougnoux is degenerate where the principal points correspond (p' F p = 0: parallel optical axes, a
    // rectified pair, pure translation): the focal length is then undetermined, however well F fits. The
    // test: the principal point's distance to its own epipolar line in the other view, in pixels.
    const cv::Vec3d line = Fm * pp;
    const double off_line = std::abs(pp.dot(line)) / std::max(std::hypot(line[0], line[1]), 1e-300);
    if (off_line > 0.02 * scale && std::isfinite(f2) && f2 > 0 && std::sqrt(f2) > 0.1 * scale &&
        std::sqrt(f2) < 20 * scale) {
      g.camera.focal = std::sqrt(f2);
      g.focal_source = "estimated";
    }
  }
  const cv::Matx33d K = g.camera.K();
  if (g.model == "fundamental") {
    const cv::Mat E = cv::Mat(K.t() * Fm * K);
    cv::Mat R, t;
    cv::recoverPose(E, a, b, cv::Mat(K), R, t);
    g.second.R = cv::Matx33d(R.ptr<double>());
    g.second.t = cv::Vec3d(t.ptr<double>());
  } else {
    std::vector<cv::Mat> Rs, ts, ns;
    const int count = cv::decomposeHomographyMat(cv::Mat(Hm), cv::Mat(K), Rs, ts, ns);
    std::vector<int> possible;
    if (count > 0) {
      std::vector<cv::Point2f> fa, fb;  // the filter wants normalised ("rectified") coordinates
      const cv::Matx33d Kinv = K.inv();
      for (size_t i = 0; i < a.size(); ++i) {
        const cv::Vec3d p = Kinv * cv::Vec3d(a[i].x, a[i].y, 1), q = Kinv * cv::Vec3d(b[i].x, b[i].y, 1);
        fa.emplace_back(float(p[0]), float(p[1]));
        fb.emplace_back(float(q[0] / q[2]), float(q[1] / q[2]));
      }
      cv::filterHomographyDecompByVisibleRefpoints(Rs, ns, fa, fb, possible);
    }
    // Of the solutions with every point in front, the plane facing the camera most directly.
    int best = -1;
    for (int i : possible)
      if (best < 0 || ns[size_t(i)].at<double>(2) > ns[size_t(best)].at<double>(2)) best = i;
    if (best >= 0) {
      g.second.R = cv::Matx33d(Rs[size_t(best)].ptr<double>());
      const cv::Vec3d td(ts[size_t(best)].ptr<double>());  // t / d
      const double n = cv::norm(td);
      if (n > 1e-3) {  // a plane at distance 1 / |t/d| baselines; else a pure rotation
        g.second.t = td / n;
        g.plane_normal = cv::Vec3d(ns[size_t(best)].ptr<double>());
        g.plane_distance = 1.0 / n;
      }
    } else {  // no consistent decomposition: the rotation the homography implies, scene at infinity
      cv::SVD svd(cv::Mat(K.inv() * Hm * K));
      cv::Mat Rm = svd.u * svd.vt;
      if (cv::determinant(Rm) < 0) Rm = -Rm;
      g.second.R = cv::Matx33d(Rm.ptr<double>());
    }
  }
  return g;
}

cv::Mat depth_from_pair(const PairGeometry& pair, const cv::Mat& flow, double min_parallax) {
  CV_Assert(flow.type() == CV_32FC2);
  cv::Mat depth(flow.size(), CV_32F, cv::Scalar(0));
  const cv::Matx33d Kinv = pair.camera.K().inv();
  const cv::Matx33d& R = pair.second.R;
  const cv::Vec3d& t = pair.second.t;
  const double sin_min = std::sin(min_parallax);
  pixels::parallel_rows(0, flow.rows, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y)
      for (int x = 0; x < flow.cols; ++x) {
        const cv::Vec2f d = flow.at<cv::Vec2f>(y, x);
        if (!std::isfinite(d[0]) || !std::isfinite(d[1])) continue;
        const cv::Vec3d m1 = cv::normalize(Kinv * cv::Vec3d(x + 0.5, y + 0.5, 1));
        const cv::Vec3d m2 = cv::normalize(Kinv * cv::Vec3d(x + 0.5 + d[0], y + 0.5 + d[1], 1));
        // Z R m1 + t parallel to m2: Z = -(m2 x t).(m2 x R m1) / |m2 x R m1|^2, along the unit ray m1.
        const cv::Vec3d a = m2.cross(R * m1), b = m2.cross(t);
        const double aa = a.dot(a);
        if (!(aa > sin_min * sin_min)) continue;  // rays nearly parallel: the point is near the baseline or far
        const double s = -b.dot(a) / aa;
        const cv::Vec3d X = s * m1;
        if (!(X[2] > 0) || !((R * X + t)[2] > 0)) continue;  // behind one of the cameras
        depth.at<float>(y, x) = float(X[2]);
      }
  });
  return depth;
}

namespace {

auto depth_match(const Image& layer, double focal) {
  const int cz = layer.channel("Z");
  if (cz < 0) throw std::invalid_argument("the layer has no Z channel");
  return [cz, focal](int x, int y, const float* px, cv::Vec2d& x2, double& depth) {
    const double z = px[cz];
    if (!(z > 0) || !std::isfinite(z)) return false;
    depth = z;
    x2 = cv::Vec2d(x + 0.5 - focal / z, y + 0.5);
    return true;
  };
}

void require_hidden(const Image* hidden, int width, int height) {
  if (!hidden) return;
  require_rgb(*hidden);
  if (hidden->width != width || hidden->height != height)
    throw std::invalid_argument("the hidden pixels' format differs from the layer's");
  if (hidden->channel("Z") < 0) throw std::invalid_argument("the hidden pixels have no Z channel");
}

}  // namespace

Views render_views(const Image& layer, const Image* hidden, const Camera& camera, const Pose& view, int width,
                   int height) {
  require_rgb(layer);
  require_hidden(hidden, layer.width, layer.height);
  Transfer tr = transfer_for(depth_pair(camera), view);
  tr.horizontal_baseline = true;
  const auto match = depth_match(layer, camera.focal);
  if (!hidden) return forward_map(layer, nullptr, tr, width, height, match, match);
  return forward_map(layer, hidden, tr, width, height, match, depth_match(*hidden, camera.focal));
}

Image render_view(const Image& layer, const Camera& camera, const Pose& view, int width, int height) {
  return render_views(layer, nullptr, camera, view, width, height).image;
}

Views render_views(const Image& layer, const Image* hidden, const PairGeometry& pair, const cv::Mat& flow,
                   const Pose& view, int width, int height) {
  require_rgb(layer);
  require_hidden(hidden, layer.width, layer.height);
  if (flow.type() != CV_32FC2 || flow.rows != layer.data.height() || flow.cols != layer.data.width())
    throw std::invalid_argument("the correspondences do not cover the layer's data window");
  const int cz = layer.channel("Z");
  cv::Mat triangulated;
  if (cz < 0 && pair.model == "fundamental") triangulated = depth_from_pair(pair, flow, 1e-3);
  const Transfer tr = transfer_for(pair, view);
  const cv::Matx33d Kinv = pair.camera.K().inv();
  const int x0 = layer.data.x0, y0 = layer.data.y0;
  auto match = [&](int x, int y, const float* px, cv::Vec2d& x2, double& depth) {
    const cv::Vec2f d = flow.at<cv::Vec2f>(y - y0, x - x0);
    if (!std::isfinite(d[0]) || !std::isfinite(d[1])) return false;
    x2 = cv::Vec2d(x + 0.5 + d[0], y + 0.5 + d[1]);
    if (cz >= 0) {
      depth = px[cz];
    } else if (pair.model == "fundamental") {
      depth = triangulated.at<float>(y - y0, x - x0);
    } else if (pair.plane_distance > 0) {  // on the plane n'X = d
      depth = pair.plane_distance / pair.plane_normal.dot(Kinv * cv::Vec3d(x + 0.5, y + 0.5, 1));
    } else {
      depth = 1e6;  // pure rotation: the scene at infinity, no parallax and no occlusion to order
    }
    return depth > 0 && std::isfinite(depth);
  };
  // Hidden pixels have no correspondences of their own: they go through the same cameras by their depth
  // (in the pair's units), their match in the second view projected from it.
  const cv::Matx33d K = pair.camera.K();
  const Pose& second = pair.second;
  auto hidden_match = [&, cz_h = hidden ? hidden->channel("Z") : -1](int x, int y, const float* px, cv::Vec2d& x2,
                                                                     double& depth) {
    const double z = px[cz_h];
    if (!(z > 0) || !std::isfinite(z)) return false;
    const cv::Vec3d X = z * (Kinv * cv::Vec3d(x + 0.5, y + 0.5, 1));
    const cv::Vec3d q = K * (second.R * X + second.t);
    if (!(q[2] > 0)) return false;
    x2 = cv::Vec2d(q[0] / q[2], q[1] / q[2]);
    depth = z;
    return true;
  };
  return forward_map(layer, hidden, tr, width, height, match, hidden_match);
}

Image render_view(const Image& layer, const PairGeometry& pair, const cv::Mat& flow, const Pose& view, int width,
                  int height) {
  return render_views(layer, nullptr, pair, flow, view, width, height).image;
}

}  // namespace swg::ibr
