// SplineRefine's maths (paper section 2.2, equation 2 and its three steps): a closed boundary of cubic
// B-spline edges fitted to a probabilistic matte under the sigmoid profile p(figure | B) = 1/(1+exp(d/s)).
//
// 1. An initial polygon from the template matte's outline (outer boundaries and holes).
// 2. Each vertex moved, `vertex_radius` per sweep, to maximise equation 2 over the region its two edges
//    enclose (in the sharp limit: logit(alpha) summed inside, by Green's theorem from the edges alone).
// 3. Each edge an open clamped cubic B-spline with its end points fixed: fitted by searching along the
//    curve's normals for the best profile offset and solving the control points by least squares;
//    control points inserted (knot insertion) in the span the normals see most to gain, kept while the
//    region score's gain pays for them by a description-length criterion (log N nats per control point,
//    N samples on the edge); a fit that would make the boundary cross itself is undone.
#pragma once
#include <vector>

#include <opencv2/core.hpp>

namespace swg::contour {

struct RefineOptions {
  double sharpness = 1.0;      // s, px: the profile's width
  double tolerance = 2.5;      // px: how far the initial polygon may stray from the template outline
  int vertex_radius = 4;       // px a polygon vertex is searched
  int band = 6;                // px either side of the curve the likelihood is measured over
  int search = 4;              // px each curve sample looks along its normal per iteration
  int iterations = 3;          // fit iterations per number of control points
  int max_controls = 8;        // control points per edge at most (end points included)
  int levels = 1;              // pyramid levels (coarse to fine); 1: full resolution only
  double min_area = 64;        // px^2: smaller regions of the initial outline are dropped
  double mdl = 1.0;            // weight of the description-length cost of a control point
};

// One edge: a clamped cubic B-spline, its control points (the first and last are the polygon's vertices)
// and its knots (controls + 4 of them; 0 0 0 0 1 1 1 1 for a single cubic).
struct Edge {
  std::vector<cv::Point2d> controls;
  std::vector<double> knots;
  int n() const { return int(controls.size()); }
  double length() const;  // of the control polygon
};

// A closed boundary: edge k ends where edge k+1 starts. Oriented so that (t.y, -t.x) points away from
// the figure (holes run the other way round).
struct Curve {
  std::vector<Edge> edges;
  bool hole = false;
};

struct RefineSummary {
  int curves = 0, vertices = 0, controls = 0, insertions = 0, undone = 0;
  double log_likelihood = 0;  // equation 2 in the sharp limit: logit(alpha) summed inside, up to a constant
};

// Points along an edge, about `spacing` px apart, end points included.
std::vector<cv::Point2d> sample_edge(const Edge& e, double spacing = 1.0);

// The boundary from the template matte (CV_8U, nonzero = figure), fitted to `alpha` (CV_32F 0..1,
// p(figure | X, I')).
std::vector<Curve> refine(const cv::Mat& alpha, const cv::Mat& initial, const RefineOptions& o,
                          RefineSummary* summary = nullptr);

// Inside the boundary (CV_8U 0/255), and the signed distance to it (CV_32F, px, positive outside).
cv::Mat rasterize(const std::vector<Curve>& curves, cv::Size size);
cv::Mat signed_distance(const cv::Mat& inside);

// True if any two non-adjacent segments of the closed boundaries cross.
bool self_intersects(const std::vector<Curve>& curves);

}  // namespace swg::contour
