#include "nodes/common/contour.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "nodes/common/matting.h"

namespace swg::contour {

namespace {

using Polygon = std::vector<cv::Point2d>;

// How far the boundary fit trusts one pixel of the matte: at most 95% (about 3 nats), because pixels are
// not independent and the matte is a model's guess; without it a single confident pixel would outweigh
// the description length of a control point.
constexpr double kTrust = 0.05;

double cross(cv::Point2d a, cv::Point2d b) { return a.x * b.y - a.y * b.x; }

double signed_area(const Polygon& p) {
  double a = 0;
  for (size_t i = 0; i < p.size(); ++i) a += cross(p[i], p[(i + 1) % p.size()]);
  return 0.5 * a;
}

// Do segments ab and cd meet (crossing, touching, or overlapping along a line)? Callers leave out the
// pairs that share an end point by construction.
bool segments_cross(cv::Point2d a, cv::Point2d b, cv::Point2d c, cv::Point2d d) {
  const double d1 = cross(b - a, c - a), d2 = cross(b - a, d - a);
  const double d3 = cross(d - c, a - c), d4 = cross(d - c, b - c);
  if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0))) return true;
  auto on = [](cv::Point2d p, cv::Point2d q, cv::Point2d r) {  // r on segment pq, given collinear
    return std::min(p.x, q.x) <= r.x && r.x <= std::max(p.x, q.x) && std::min(p.y, q.y) <= r.y && r.y <= std::max(p.y, q.y);
  };
  return (d1 == 0 && on(a, b, c)) || (d2 == 0 && on(a, b, d)) || (d3 == 0 && on(c, d, a)) || (d4 == 0 && on(c, d, b));
}

// log(a p_f(d) + (1 - a) (1 - p_f(d))) with p_f(d) = 1 / (1 + exp(d / s)), tabulated over the band's
// integer offsets d and alpha quantised to 1/256: equation 2 per pixel without a log per evaluation.
class ProfileTable {
 public:
  static constexpr int kLevels = 256;
  ProfileTable(int band, double sharpness) : band_(band), table_(size_t(2 * band + 1) * (kLevels + 1)) {
    const double s = std::max(sharpness, 1e-3);  // s -> 0 is a step; never divide by zero
    for (int d = -band; d <= band; ++d) {
      const double pf = matting::sigmoid(-d / s);
      for (int q = 0; q <= kLevels; ++q) {
        const double a = std::clamp(double(q) / kLevels, kTrust, 1 - kTrust);
        table_[size_t(d + band) * (kLevels + 1) + size_t(q)] = float(std::log(a * pf + (1 - a) * (1 - pf)));
      }
    }
  }
  int band() const { return band_; }
  static int level(float alpha) { return std::clamp(int(alpha * kLevels + 0.5f), 0, kLevels); }
  // The row of offset d, indexed by level(alpha).
  const float* row(int d) const { return &table_[size_t(d + band_) * (kLevels + 1)]; }

 private:
  int band_;
  std::vector<float> table_;
};

// The matte sampled between pixels (pixel centres at +0.5), 0 outside the frame: background.
float sample(const cv::Mat& alpha, double x, double y) {
  const double fx = x - 0.5, fy = y - 0.5;
  const int x0 = int(std::floor(fx)), y0 = int(std::floor(fy));
  const float ax = float(fx - x0), ay = float(fy - y0);
  auto at = [&](int xx, int yy) {
    return (xx < 0 || yy < 0 || xx >= alpha.cols || yy >= alpha.rows) ? 0.0f : alpha.at<float>(yy, xx);
  };
  return (1 - ay) * ((1 - ax) * at(x0, y0) + ax * at(x0 + 1, y0)) + ay * ((1 - ax) * at(x0, y0 + 1) + ax * at(x0 + 1, y0 + 1));
}

// fn(row, x) for every pixel row whose centre (row + 0.5) the segment p -> q crosses, half-open in y so
// that a vertex shared by two segments is crossed once: the scanline rule of both the region score and
// the rasterizer.
template <typename Fn>
void for_each_row_crossing(cv::Point2d p, cv::Point2d q, int rows, Fn&& fn) {
  if (p.y == q.y) return;
  const double y0 = std::min(p.y, q.y), y1 = std::max(p.y, q.y);
  for (int k = std::max(0, int(std::ceil(y0 - 0.5))); k < rows && k + 0.5 < y1; ++k)
    fn(k, p.x + (k + 0.5 - p.y) * (q.x - p.x) / (q.y - p.y));
}

// Equation 2 in the sharp limit (s -> 0) over the whole region a boundary encloses: the sum of
// logit(alpha) inside it, up to a constant. By Green's theorem that is a line integral of the row sums of
// logit along the boundary, so an edge's share is computed from the edge alone, and, unlike a sum over
// samples along the curve, it does not favour shorter curves.
class RegionScore {
 public:
  explicit RegionScore(const cv::Mat& alpha) : rows_(alpha.rows), cols_(alpha.cols), sums_(alpha.rows, alpha.cols + 1, CV_64F) {
    constexpr int kSteps = 1024;  // logit tabulated: a log per pixel of the frame would dominate the node
    std::array<double, kSteps + 1> logit;
    for (int q = 0; q <= kSteps; ++q) {
      const double v = std::clamp(double(q) / kSteps, kTrust, 1 - kTrust);
      logit[size_t(q)] = std::log(v / (1 - v));
    }
    for (int y = 0; y < rows_; ++y) {
      double* c = sums_.ptr<double>(y);
      const float* a = alpha.ptr<float>(y);
      c[0] = 0;
      for (int x = 0; x < cols_; ++x)
        c[x + 1] = c[x] + logit[size_t(std::clamp(int(a[x] * kSteps + 0.5f), 0, kSteps))];
    }
  }
  // The edge's share: sum over the pixel rows it crosses of +-(logit summed left of it), + going down.
  double edge(cv::Point2d p, cv::Point2d q) const {
    const double sign = q.y > p.y ? 1 : -1;
    double e = 0;
    for_each_row_crossing(p, q, rows_, [&](int row, double x) { e += sign * left_sum(row, x); });
    return e;
  }
  double polyline(const std::vector<cv::Point2d>& pts) const {
    double e = 0;
    for (size_t i = 0; i + 1 < pts.size(); ++i) e += edge(pts[i], pts[i + 1]);
    return e;
  }

 private:
  double left_sum(int row, double x) const {  // pixels count by the part of them left of x
    const double* c = sums_.ptr<double>(row);
    if (x <= 0) return 0;
    if (x >= cols_) return c[cols_];
    const int j = int(x);
    return c[j] + (x - j) * (c[j + 1] - c[j]);
  }
  int rows_, cols_;
  cv::Mat sums_;
};

// Equation 2's log-likelihood of the boundary passing through point c with outward normal n, the curve
// shifted by each offset in [-search, search]: out[offset + search].
void profile(const cv::Mat& alpha, const ProfileTable& table, cv::Point2d c, cv::Point2d n, int search,
             std::vector<int>& levels, std::vector<float>& out) {
  const int w = table.band(), reach = search + w;
  levels.resize(size_t(2 * reach + 1));
  // Quantised once: each sample serves 2 w + 1 offsets. Where both ends of the line lie inside the frame
  // so does every sample on it, and the bounds checks go (the same values).
  const cv::Point2d lo = c - reach * n, hi = c + reach * n;
  auto inside = [&](cv::Point2d q) { return q.x >= 0.5 && q.y >= 0.5 && q.x < alpha.cols - 0.5 && q.y < alpha.rows - 0.5; };
  if (inside(lo) && inside(hi)) {
    for (int t = -reach; t <= reach; ++t) {
      const double fx = c.x + t * n.x - 0.5, fy = c.y + t * n.y - 0.5;
      const int x0 = int(fx), y0 = int(fy);  // fx, fy >= 0: truncation is the floor
      const float ax = float(fx - x0), ay = float(fy - y0);
      const float* r0 = alpha.ptr<float>(y0) + x0;
      const float* r1 = alpha.ptr<float>(y0 + 1) + x0;
      levels[size_t(t + reach)] =
          ProfileTable::level((1 - ay) * ((1 - ax) * r0[0] + ax * r0[1]) + ay * ((1 - ax) * r1[0] + ax * r1[1]));
    }
  } else {
    for (int t = -reach; t <= reach; ++t)
      levels[size_t(t + reach)] = ProfileTable::level(sample(alpha, c.x + t * n.x, c.y + t * n.y));
  }
  out.assign(size_t(2 * search + 1), 0.0f);
  for (int d = -w; d <= w; ++d) {  // every out[delta] still sums its terms in order of d
    const float* row = table.row(d);
    const int* q = &levels[size_t(d + w)];
    for (int delta = 0; delta <= 2 * search; ++delta) out[size_t(delta)] += row[q[delta]];
  }
}

cv::Point2d outward(cv::Point2d tangent) {
  const double l = std::hypot(tangent.x, tangent.y);
  return l > 1e-12 ? cv::Point2d(tangent.y / l, -tangent.x / l) : cv::Point2d(0, 0);
}

// --- clamped cubic B-splines ------------------------------------------------------------------------

std::vector<double> bezier_knots() { return {0, 0, 0, 0, 1, 1, 1, 1}; }

// The knot span [knots[k], knots[k + 1]) holding u (3 <= k <= n - 1 for n controls).
int span_of(const std::vector<double>& knots, int n, double u) {
  int k = 3;
  while (k < n - 1 && u >= knots[size_t(k + 1)]) ++k;
  return k;
}

// The four non-zero basis functions at u and the index of the first (Cox-de Boor).
int basis(const std::vector<double>& knots, int n, double u, double N[4]) {
  const int k = span_of(knots, n, u);
  double left[4], right[4];
  N[0] = 1;
  for (int j = 1; j <= 3; ++j) {
    left[j] = u - knots[size_t(k + 1 - j)];
    right[j] = knots[size_t(k + j)] - u;
    double saved = 0;
    for (int r = 0; r < j; ++r) {
      const double denom = right[r + 1] + left[j - r];
      const double tmp = denom != 0 ? N[r] / denom : 0;
      N[r] = saved + right[r + 1] * tmp;
      saved = left[j - r] * tmp;
    }
    N[j] = saved;
  }
  return k - 3;
}

struct Sampled {
  std::vector<cv::Point2d> point, normal;
  std::vector<int> first;                // index of the first of the four controls each sample uses
  std::vector<std::array<double, 4>> N;  // their weights
};

// How many intervals sample_spline divides an edge into.
int intervals(const Edge& e, double spacing) { return std::max(2, int(std::ceil(e.length() / spacing))); }
int samples_between_ends(const Edge& e, double spacing) { return intervals(e, spacing) - 1; }

Sampled sample_spline(const Edge& e, double spacing, bool with_ends) {
  Sampled s;
  const int n = e.n();
  const double u_end = e.knots.back();
  const int m = intervals(e, spacing);
  s.point.reserve(size_t(m + 1));
  s.first.reserve(size_t(m + 1));
  s.N.reserve(size_t(m + 1));
  for (int j = with_ends ? 0 : 1; j <= (with_ends ? m : m - 1); ++j) {
    const double u = u_end * j / m;
    std::array<double, 4> N{};
    const int f = basis(e.knots, n, std::min(u, u_end * (1 - 1e-12)), N.data());
    cv::Point2d p(0, 0);
    for (int k = 0; k < 4; ++k) p += N[size_t(k)] * e.controls[size_t(f + k)];
    if (j == m) p = e.controls.back();
    s.point.push_back(p);
    s.first.push_back(f);
    s.N.push_back(N);
  }
  // Normals from neighbouring samples: dense enough (about 1 px) for a central difference.
  const size_t count = s.point.size();
  s.normal.resize(count);
  for (size_t j = 0; j < count; ++j) {
    const cv::Point2d a = j > 0 ? s.point[j - 1] : (with_ends ? s.point[j] : e.controls.front());
    const cv::Point2d b = j + 1 < count ? s.point[j + 1] : (with_ends ? s.point[j] : e.controls.back());
    s.normal[j] = outward(b - a);
  }
  return s;
}

// Boehm's knot insertion: the same curve with one more control point, at parameter u.
Edge insert_knot(const Edge& e, double u) {
  const int n = e.n();
  const int k = span_of(e.knots, n, u);
  Edge out;
  out.knots = e.knots;
  out.knots.insert(out.knots.begin() + k + 1, u);
  out.controls.resize(size_t(n + 1));
  for (int i = 0; i <= n; ++i) {
    if (i <= k - 3) {
      out.controls[size_t(i)] = e.controls[size_t(i)];
    } else if (i > k) {
      out.controls[size_t(i)] = e.controls[size_t(i - 1)];
    } else {
      const double a = (u - e.knots[size_t(i)]) / (e.knots[size_t(i + 3)] - e.knots[size_t(i)]);
      out.controls[size_t(i)] = (1 - a) * e.controls[size_t(i - 1)] + a * e.controls[size_t(i)];
    }
  }
  return out;
}

struct EdgeFit {
  double log_likelihood = 0;  // the edge's share of the region score
  int samples = 0;
  std::vector<double> span_gain;  // per knot span: what searching along the normals would still gain
};

// Equation 2 over the edge's samples at the curve itself (the spans' gains are left to span_gains: only
// the fit that is kept needs them, and they cost a search along every normal).
EdgeFit evaluate(const Edge& e, const RegionScore& region) {
  EdgeFit fit;
  fit.log_likelihood = region.polyline(sample_spline(e, 0.5, true).point);
  fit.samples = samples_between_ends(e, 1.0);
  return fit;
}

// What each knot span could still gain by searching along its normals.
void span_gains(const Edge& e, const cv::Mat& alpha, const ProfileTable& table, int search, EdgeFit& fit) {
  const Sampled s = sample_spline(e, 1.0, false);
  const int spans = e.n() - 3;
  fit.span_gain.assign(size_t(spans), 0.0);
  std::vector<int> levels;
  std::vector<float> out;
  for (size_t j = 0; j < s.point.size(); ++j) {
    profile(alpha, table, s.point[j], s.normal[j], search, levels, out);
    const float here = out[size_t(search)];
    fit.span_gain[size_t(std::clamp(s.first[j], 0, spans - 1))] += *std::max_element(out.begin(), out.end()) - here;
  }
}

// Control points (the end points fixed) fitted by alternating a search along the normals with a
// least-squares solve of the controls to the points found: the active contour step.
void fit_edge(Edge& e, const cv::Mat& alpha, const ProfileTable& table, const RefineOptions& o) {
  const int n = e.n(), free = n - 2;
  if (free <= 0) return;
  std::vector<int> levels;
  std::vector<float> out;
  for (int it = 0; it < o.iterations; ++it) {
    const Sampled s = sample_spline(e, 1.0, false);
    cv::Mat A(free, free, CV_64F, cv::Scalar(0)), bx(free, 1, CV_64F, cv::Scalar(0)), by(free, 1, CV_64F, cv::Scalar(0));
    double moved = 0;
    for (size_t j = 0; j < s.point.size(); ++j) {
      profile(alpha, table, s.point[j], s.normal[j], o.search, levels, out);
      int best = o.search;  // ties stay put
      for (int d = 1; d <= o.search; ++d)
        for (int sign : {-1, 1})
          if (out[size_t(o.search + sign * d)] > out[size_t(best)]) best = o.search + sign * d;
      double offset = best - o.search;
      if (best > 0 && best < 2 * o.search) {  // sub-pixel: the parabola through the peak
        const double l = out[size_t(best - 1)], c = out[size_t(best)], r = out[size_t(best + 1)];
        const double den = l - 2 * c + r;
        if (den < 0) offset += std::clamp(0.5 * (l - r) / den, -0.5, 0.5);
      }
      const float spread = *std::max_element(out.begin(), out.end()) - *std::min_element(out.begin(), out.end());
      const double w = std::min(1.0, double(spread));  // a flat profile (no evidence) pulls nowhere
      const cv::Point2d target = s.point[j] + offset * s.normal[j];
      moved += w * std::abs(offset);
      // Least squares: sum_j w |sum_k N_jk P_k - target_j|^2, the fixed end points moved to the right side.
      cv::Point2d rhs = target;
      const int f = s.first[j];
      for (int k = 0; k < 4; ++k) {
        const int ik = f + k;
        if (ik == 0 || ik == n - 1) rhs -= s.N[j][size_t(k)] * e.controls[size_t(ik)];
      }
      for (int k = 0; k < 4; ++k) {
        const int ik = f + k - 1;
        if (ik < 0 || ik >= free) continue;
        bx.at<double>(ik) += w * s.N[j][size_t(k)] * rhs.x;
        by.at<double>(ik) += w * s.N[j][size_t(k)] * rhs.y;
        for (int l = 0; l < 4; ++l) {
          const int il = f + l - 1;
          if (il >= 0 && il < free) A.at<double>(ik, il) += w * s.N[j][size_t(k)] * s.N[j][size_t(l)];
        }
      }
    }
    // A weak pull towards the current controls keeps spans without evidence where they are.
    const double damping = 0.5;
    for (int k = 0; k < free; ++k) {
      A.at<double>(k, k) += damping;
      bx.at<double>(k) += damping * e.controls[size_t(k + 1)].x;
      by.at<double>(k) += damping * e.controls[size_t(k + 1)].y;
    }
    cv::Mat x, y;
    if (!cv::solve(A, bx, x, cv::DECOMP_CHOLESKY) || !cv::solve(A, by, y, cv::DECOMP_CHOLESKY)) return;
    for (int k = 0; k < free; ++k) {
      const cv::Point2d p(x.at<double>(k), y.at<double>(k));
      if (std::isfinite(p.x) && std::isfinite(p.y)) e.controls[size_t(k + 1)] = p;
    }
    if (moved < 0.05 * double(s.point.size())) break;  // converged: the samples barely move
  }
}

// The straight edge u -> v as a single cubic.
Edge straight_edge(cv::Point2d u, cv::Point2d v) {
  Edge s;
  s.controls = {u, u + (v - u) / 3.0, u + (v - u) * (2.0 / 3.0), v};
  s.knots = bezier_knots();
  return s;
}

cv::Rect2d bounds(const Polygon& p) {
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (const auto& q : p) {
    x0 = std::min(x0, q.x), y0 = std::min(y0, q.y), x1 = std::max(x1, q.x), y1 = std::max(y1, q.y);
  }
  return p.empty() ? cv::Rect2d() : cv::Rect2d(x0, y0, x1 - x0, y1 - y0);
}

// Every edge of every curve as a polyline about `spacing` px apart, with its bounding box (for the
// crossing test, which compares every edge's box with every other's).
struct Polylines {
  std::vector<std::vector<Polygon>> lines;
  std::vector<std::vector<cv::Rect2d>> boxes;
};

Polylines polylines(const std::vector<Curve>& curves, double spacing) {
  Polylines out;
  out.lines.resize(curves.size());
  out.boxes.resize(curves.size());
  for (size_t c = 0; c < curves.size(); ++c)
    for (const Edge& e : curves[c].edges) {
      out.lines[c].push_back(sample_edge(e, spacing));
      out.boxes[c].push_back(bounds(out.lines[c].back()));
    }
  return out;
}

// Does edge (c, k)'s polyline cross any other edge's, or itself?
bool edge_crosses(const Polylines& outline, size_t c, size_t k) {
  const auto& lines = outline.lines;
  const Polygon& me = lines[c][k];
  const cv::Rect2d mine = outline.boxes[c][k];
  for (size_t c2 = 0; c2 < lines.size(); ++c2)
    for (size_t k2 = 0; k2 < lines[c2].size(); ++k2) {
      const Polygon& other = lines[c2][k2];
      const bool self = c2 == c && k2 == k;
      const cv::Rect2d& theirs = outline.boxes[c2][k2];
      if (!self) {
        // (straight edges have boxes of zero width or height: compare the extents directly)
        if (theirs.x > mine.x + mine.width + 1 || mine.x > theirs.x + theirs.width + 1 ||
            theirs.y > mine.y + mine.height + 1 || mine.y > theirs.y + theirs.height + 1)
          continue;
      }
      const size_t edges = lines[c].size();
      const bool next = c2 == c && k2 == (k + 1) % edges, prev = c2 == c && (k2 + 1) % edges == k;
      for (size_t i = 0; i + 1 < me.size(); ++i) {
        // a segment outside the other polyline's box cannot meet it
        if (std::max(me[i].x, me[i + 1].x) < theirs.x || std::min(me[i].x, me[i + 1].x) > theirs.x + theirs.width ||
            std::max(me[i].y, me[i + 1].y) < theirs.y || std::min(me[i].y, me[i + 1].y) > theirs.y + theirs.height)
          continue;
        for (size_t j = self ? i + 2 : 0; j + 1 < other.size(); ++j) {
          // the segments that meet at a shared vertex by construction
          if (next && i + 2 == me.size() && j == 0) continue;
          if (prev && i == 0 && j + 2 == other.size()) continue;
          if (segments_cross(me[i], me[i + 1], other[j], other[j + 1])) return true;
        }
      }
    }
  return false;
}

// Proper crossings only: a digital outline touches itself wherever the region is one pixel wide, and that
// is no reason to keep every pixel of it as a vertex.
bool polygon_self_crosses(const Polygon& p) {
  const size_t n = p.size();
  for (size_t i = 0; i < n; ++i)
    for (size_t j = i + 2; j < n; ++j) {
      if (i == 0 && j == n - 1) continue;
      const cv::Point2d a = p[i], b = p[(i + 1) % n], c = p[j], d = p[(j + 1) % n];
      const double d1 = cross(b - a, c - a), d2 = cross(b - a, d - a), d3 = cross(d - c, a - c), d4 = cross(d - c, b - c);
      if (((d1 > 0 && d2 < 0) || (d1 < 0 && d2 > 0)) && ((d3 > 0 && d4 < 0) || (d3 < 0 && d4 > 0))) return true;
    }
  return false;
}

// The template outline as polygons: outer boundaries counter-clockwise in signed area, holes the other way.
std::vector<std::pair<Polygon, bool>> initial_polygons(const cv::Mat& initial, double scale, const RefineOptions& o) {
  // Specks and pinholes of a noisy matte's outline would each become a curve of their own.
  cv::Mat binary = initial > 0;
  const cv::Mat disc = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(5, 5));
  cv::morphologyEx(binary, binary, cv::MORPH_OPEN, disc);
  cv::morphologyEx(binary, binary, cv::MORPH_CLOSE, disc);
  std::vector<std::vector<cv::Point>> contours;
  std::vector<cv::Vec4i> hierarchy;
  cv::findContours(binary, contours, hierarchy, cv::RETR_CCOMP, cv::CHAIN_APPROX_NONE);
  std::vector<std::pair<Polygon, bool>> out;
  for (size_t i = 0; i < contours.size(); ++i) {
    if (std::abs(cv::contourArea(contours[i])) < o.min_area) continue;
    const bool hole = hierarchy[i][3] >= 0;
    // Simplified (approxPolyDP can cut across a narrow gap, so a polygon that crosses itself is simplified
    // less, down to the outline as it is); a region of a few pixels keeps its outline too.
    Polygon p;
    for (double tol = std::max(0.5, o.tolerance);; tol /= 2) {
      std::vector<cv::Point> simple;
      if (tol >= 0.5) cv::approxPolyDP(contours[i], simple, tol, true);
      if (simple.size() < 4) simple = contours[i];
      p.clear();
      for (const cv::Point& q : simple) p.push_back(cv::Point2d(q.x + 0.5, q.y + 0.5) * scale);
      if (tol < 0.5 || !polygon_self_crosses(p)) break;
    }
    if (p.size() < 3) continue;
    if ((signed_area(p) > 0) == hole) std::reverse(p.begin(), p.end());
    out.push_back({p, hole});
  }
  return out;
}

bool polygon_crosses(const std::vector<std::pair<Polygon, bool>>& polys, size_t c, size_t i) {
  const Polygon& p = polys[c].first;
  const size_t n = p.size();
  const size_t prev = (i + n - 1) % n, next = (i + 1) % n;
  const cv::Point2d a = p[prev], v = p[i], b = p[next];
  // Only segments that come within reach of the two moved edges can cross them.
  const double x0 = std::min({a.x, v.x, b.x}), x1 = std::max({a.x, v.x, b.x});
  const double y0 = std::min({a.y, v.y, b.y}), y1 = std::max({a.y, v.y, b.y});
  for (size_t c2 = 0; c2 < polys.size(); ++c2) {
    const Polygon& q = polys[c2].first;
    for (size_t j = 0; j < q.size(); ++j) {
      const size_t j1 = (j + 1) % q.size();
      if (std::max(q[j].x, q[j1].x) < x0 || std::min(q[j].x, q[j1].x) > x1 || std::max(q[j].y, q[j1].y) < y0 ||
          std::min(q[j].y, q[j1].y) > y1)
        continue;
      if (c2 == c) {
        if (j == prev || j == i) continue;  // the two moved edges themselves
        // a segment that shares an end point with one moved edge is only tested against the other
        const bool touches_av = j1 == prev, touches_vb = j == next;
        if (!touches_av && segments_cross(a, v, q[j], q[j1])) return true;
        if (!touches_vb && segments_cross(v, b, q[j], q[j1])) return true;
        continue;
      }
      if (segments_cross(a, v, q[j], q[j1]) || segments_cross(v, b, q[j], q[j1])) return true;
    }
  }
  return false;
}

// Step 2: each vertex moved (pattern search, 1 px steps, at most `radius` per sweep) to raise the
// likelihood of its two edges; sweeps repeat while vertices still move.
void adjust_vertices(std::vector<std::pair<Polygon, bool>>& polys, const RegionScore& region, int radius) {
  std::vector<double> scores;
  for (int sweep = 0; sweep < 4; ++sweep) {
    bool moved = false;
    for (size_t c = 0; c < polys.size(); ++c) {
      Polygon& p = polys[c].first;
      const size_t n = p.size();
      for (size_t i = 0; i < n; ++i) {
        const cv::Point2d a = p[(i + n - 1) % n], b = p[(i + 1) % n], start = p[i];
        // The vertex moves on the integer grid about its start (its neighbours stay put meanwhile), so
        // each position's score is computed once.
        const int side = 2 * radius + 1;
        scores.assign(size_t(side * side), std::numeric_limits<double>::quiet_NaN());
        auto score = [&](cv::Point2d v) {
          const int gx = int(std::lround(v.x - start.x)) + radius, gy = int(std::lround(v.y - start.y)) + radius;
          double& s = scores[size_t(gy * side + gx)];
          if (std::isnan(s)) s = region.edge(a, v) + region.edge(v, b);
          return s;
        };
        double best = score(p[i]);
        for (int step = 0; step < 2 * radius; ++step) {
          cv::Point2d best_v = p[i];
          double best_step = best;
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
              const cv::Point2d v = p[i] + cv::Point2d(dx, dy);
              if ((dx == 0 && dy == 0) || std::abs(v.x - start.x) > radius || std::abs(v.y - start.y) > radius) continue;
              const double s = score(v);
              if (s > best_step + 1e-6) {
                best_step = s;
                best_v = v;
              }
            }
          if (best_v == p[i]) break;
          // The step is taken only if the polygon still does not cross itself (checked once per step).
          const cv::Point2d keep = p[i];
          p[i] = best_v;
          if (polygon_crosses(polys, c, i)) {
            p[i] = keep;
            break;
          }
          best = best_step;
          moved = true;
        }
      }
    }
    if (!moved) break;
  }
}

}  // namespace

double Edge::length() const {
  double l = 0;
  for (size_t i = 1; i < controls.size(); ++i) l += cv::norm(controls[i] - controls[i - 1]);
  return l;
}

std::vector<cv::Point2d> sample_edge(const Edge& e, double spacing) {
  if (e.n() < 4 || e.knots.size() != size_t(e.n() + 4)) return e.controls;
  return sample_spline(e, spacing, true).point;
}

std::vector<Curve> refine(const cv::Mat& alpha, const cv::Mat& initial, const RefineOptions& o, RefineSummary* summary) {
  CV_Assert(alpha.type() == CV_32F && initial.type() == CV_8U && alpha.size() == initial.size());
  cv::Mat a = alpha.clone();
  cv::patchNaNs(a, 0);
  cv::min(cv::max(a, 0.0), 1.0, a);
  const ProfileTable table(std::max(1, o.band), o.sharpness);

  // Steps 1 and 2, coarse to fine: the polygon, its vertices moved at each pyramid level.
  std::vector<cv::Mat> pyramid{a};
  for (int l = 1; l < std::clamp(o.levels, 1, 5); ++l) {
    cv::Mat down;
    cv::resize(pyramid.back(), down, cv::Size((pyramid.back().cols + 1) / 2, (pyramid.back().rows + 1) / 2), 0, 0,
               cv::INTER_AREA);
    pyramid.push_back(down);
  }
  const int top = int(pyramid.size()) - 1;
  auto polys = initial_polygons(initial, std::ldexp(1.0, -top), o);
  for (int l = top; l >= 0; --l) {
    if (l < top)
      for (auto& p : polys)
        for (auto& v : p.first) v *= 2.0;
    adjust_vertices(polys, RegionScore(pyramid[size_t(l)]), o.vertex_radius);
  }

  // Step 3: each edge a spline, control points inserted while they pay for themselves.
  RefineSummary sum;
  std::vector<Curve> curves(polys.size());
  std::vector<std::pair<size_t, size_t>> jobs;
  for (size_t c = 0; c < polys.size(); ++c) {
    const Polygon& p = polys[c].first;
    curves[c].hole = polys[c].second;
    for (size_t i = 0; i < p.size(); ++i) {
      curves[c].edges.push_back(straight_edge(p[i], p[(i + 1) % p.size()]));
      jobs.push_back({c, i});
    }
  }
  const int max_controls = std::max(4, o.max_controls);
  const RegionScore region(a);
  // Edges are fitted independently (their end points are fixed): in parallel, each writing its own.
  std::vector<int> insertions(jobs.size(), 0);
  cv::parallel_for_(cv::Range(0, int(jobs.size())), [&](const cv::Range& range) {
    for (int job = range.start; job < range.end; ++job) {
      Edge& e = curves[jobs[size_t(job)].first].edges[jobs[size_t(job)].second];
      EdgeFit fit = evaluate(e, region);
      Edge fitted = e;
      fit_edge(fitted, a, table, o);
      const EdgeFit fitted_fit = evaluate(fitted, region);
      if (fitted_fit.log_likelihood >= fit.log_likelihood) {
        e = fitted;
        fit = fitted_fit;
      }
      const double cost = o.mdl * std::log(std::max(2, fit.samples));  // 2 coordinates x (1/2) log N
      while (e.n() < max_controls) {
        if (fit.span_gain.empty()) span_gains(e, a, table, o.search, fit);
        const size_t worst = size_t(std::max_element(fit.span_gain.begin(), fit.span_gain.end()) - fit.span_gain.begin());
        if (fit.span_gain[worst] <= 0) break;  // the normals see nothing better anywhere
        const double u = 0.5 * (e.knots[worst + 3] + e.knots[worst + 4]);
        Edge more = insert_knot(e, u);
        fit_edge(more, a, table, o);
        const EdgeFit more_fit = evaluate(more, region);
        if (more_fit.log_likelihood - fit.log_likelihood <= cost) break;
        e = std::move(more);
        fit = more_fit;
        ++insertions[size_t(job)];
      }
    }
  });
  for (int n : insertions) sum.insertions += n;
  // Undo fits that make the boundary cross itself (checked once all edges are fitted: an edge may cross
  // its neighbour's chord and not its neighbour's fit). The straight polygon never crosses, so this ends.
  for (bool changed = true; changed;) {
    changed = false;
    const auto lines = polylines(curves, 1.0);
    // Every edge tested against this pass's outline (in parallel: the tests only read it), then undone.
    std::vector<std::pair<size_t, size_t>> fitted;
    for (size_t c = 0; c < curves.size(); ++c)
      for (size_t k = 0; k < curves[c].edges.size(); ++k) {
        const Edge& e = curves[c].edges[k];
        if (e.controls != straight_edge(e.controls.front(), e.controls.back()).controls) fitted.push_back({c, k});
      }
    std::vector<uint8_t> crosses(fitted.size(), 0);
    cv::parallel_for_(cv::Range(0, int(fitted.size())), [&](const cv::Range& range) {
      for (int i = range.start; i < range.end; ++i)
        crosses[size_t(i)] = edge_crosses(lines, fitted[size_t(i)].first, fitted[size_t(i)].second);
    });
    for (size_t i = 0; i < fitted.size(); ++i)
      if (crosses[i]) {
        Edge& e = curves[fitted[i].first].edges[fitted[i].second];
        e = straight_edge(e.controls.front(), e.controls.back());
        ++sum.undone;
        changed = true;
      }
  }
  if (summary) {
    for (const Curve& c : curves) {
      sum.curves += 1;
      sum.vertices += int(c.edges.size());
      for (const Edge& e : c.edges) {
        sum.controls += e.n() - 1;  // each edge's last control is the next edge's first
        sum.log_likelihood += region.polyline(sample_spline(e, 0.5, true).point);
      }
    }
    *summary = sum;
  }
  return curves;
}

cv::Mat rasterize(const std::vector<Curve>& curves, cv::Size size) {
  // Scanlines through pixel centres, even-odd over every curve (holes included): a pixel is inside when
  // its centre is. (cv::fillPoly also fills the pixels the outline touches: half a pixel too much all round.)
  std::vector<std::vector<double>> crossings(size_t(size.height));
  for (const Curve& c : curves)
    for (const Edge& e : c.edges) {
      const Polygon pts = sample_edge(e, 0.5);
      for (size_t j = 0; j + 1 < pts.size(); ++j)
        for_each_row_crossing(pts[j], pts[j + 1], size.height,
                              [&](int row, double x) { crossings[size_t(row)].push_back(x); });
    }
  cv::Mat inside(size, CV_8U, cv::Scalar(0));
  for (int k = 0; k < size.height; ++k) {
    auto& xs = crossings[size_t(k)];
    std::sort(xs.begin(), xs.end());
    uint8_t* row = inside.ptr<uint8_t>(k);
    for (size_t i = 0; i + 1 < xs.size(); i += 2) {
      // pixels j with centre j + 0.5 in [xs[i], xs[i + 1])
      const int j0 = std::max(0, int(std::ceil(xs[i] - 0.5))), j1 = std::min(size.width, int(std::ceil(xs[i + 1] - 0.5)));
      for (int j = j0; j < j1; ++j) row[j] = 255;
    }
  }
  return inside;
}

cv::Mat signed_distance(const cv::Mat& inside) {
  CV_Assert(inside.type() == CV_8U);
  const bool none_inside = cv::countNonZero(inside) == 0, all_inside = cv::countNonZero(inside) == int(inside.total());
  if (none_inside || all_inside)  // no boundary: far outside (no figure) or far inside everywhere
    return cv::Mat(inside.size(), CV_32F, cv::Scalar(none_inside ? 1e6f : -1e6f));
  const cv::Mat outside = inside == 0;
  cv::Mat din, dout;
  // The two transforms side by side; DIST_MASK_5: within 2% of exact, several times faster.
  cv::parallel_for_(cv::Range(0, 2), [&](const cv::Range& r) {
    for (int k = r.start; k < r.end; ++k)
      cv::distanceTransform(k == 0 ? inside : outside, k == 0 ? din : dout, cv::DIST_L2, cv::DIST_MASK_5);
  });
  cv::Mat d(inside.size(), CV_32F);
  for (int y = 0; y < inside.rows; ++y) {
    const uint8_t* in = inside.ptr<uint8_t>(y);
    const float *a = din.ptr<float>(y), *b = dout.ptr<float>(y);
    float* o = d.ptr<float>(y);
    for (int x = 0; x < inside.cols; ++x) o[x] = in[x] ? -(a[x] - 0.5f) : b[x] - 0.5f;
  }
  return d;
}

bool self_intersects(const std::vector<Curve>& curves) {
  const auto lines = polylines(curves, 1.0);
  for (size_t c = 0; c < lines.lines.size(); ++c)
    for (size_t k = 0; k < lines.lines[c].size(); ++k)
      if (edge_crosses(lines, c, k)) return true;
  return false;
}

}  // namespace swg::contour
