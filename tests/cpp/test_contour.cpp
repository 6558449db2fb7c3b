// SplineRefine's and MattePrior's maths, checked directly (the nodes on frames: tests/python/test_matte.py).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "nodes/common/contour.h"
#include "nodes/common/matting.h"

using namespace swg;

namespace {

// A soft matte of a shape (CV_8U 0/255), as MattePrior would give it: a little blurred.
cv::Mat soft(const cv::Mat& shape, double blur = 1.0) {
  cv::Mat a;
  shape.convertTo(a, CV_32F, 1.0 / 255);
  cv::GaussianBlur(a, a, cv::Size(0, 0), blur);
  return a;
}

double iou(const cv::Mat& a, const cv::Mat& b) {
  return double(cv::countNonZero(a & b)) / std::max(1, cv::countNonZero(a | b));
}

}  // namespace

TEST(Contour, TwoLobesThatNearlyTouchGiveABoundaryThatDoesNotCrossItself) {
  // A U whose arms are 2 px apart: fitting each edge alone would let the arms' boundaries cross.
  cv::Mat shape(120, 160, CV_8U, cv::Scalar(0));
  cv::rectangle(shape, cv::Rect(40, 30, 35, 60), cv::Scalar(255), cv::FILLED);
  cv::rectangle(shape, cv::Rect(77, 30, 35, 60), cv::Scalar(255), cv::FILLED);
  cv::rectangle(shape, cv::Rect(40, 84, 72, 6), cv::Scalar(255), cv::FILLED);
  contour::RefineOptions o;
  o.search = 8;
  o.vertex_radius = 6;
  contour::RefineSummary summary;
  const auto curves = contour::refine(soft(shape, 2.0), shape, o, &summary);
  ASSERT_FALSE(curves.empty());
  EXPECT_FALSE(contour::self_intersects(curves));
  EXPECT_GT(iou(contour::rasterize(curves, shape.size()), shape), 0.9);
}

TEST(Contour, KnotInsertionKeepsTheEndPointsAndTheCurveIsFinite) {
  cv::Mat shape(100, 100, CV_8U, cv::Scalar(0));
  cv::circle(shape, cv::Point(50, 50), 30, cv::Scalar(255), cv::FILLED);
  contour::RefineOptions o;
  o.sharpness = 0.0;  // a step profile: must stay finite
  const auto curves = contour::refine(soft(shape), shape, o);
  ASSERT_EQ(curves.size(), 1u);
  const auto& edges = curves[0].edges;
  for (size_t k = 0; k < edges.size(); ++k) {
    const auto pts = contour::sample_edge(edges[k], 1.0);
    EXPECT_EQ(pts.front(), edges[k].controls.front());
    EXPECT_EQ(pts.back(), edges[k].controls.back());
    EXPECT_EQ(edges[k].controls.back(), edges[(k + 1) % edges.size()].controls.front());  // closed
    for (const auto& p : pts) {
      ASSERT_TRUE(std::isfinite(p.x) && std::isfinite(p.y));
      EXPECT_NEAR(std::hypot(p.x - 50.5, p.y - 50.5), 30.5, 1.5);
    }
  }
}

TEST(Contour, RasterizingCountsAPixelWhenItsCentreIsInside) {
  contour::Curve square;
  const cv::Point2d c[4] = {{10, 10}, {30, 10}, {30, 20}, {10, 20}};
  for (int i = 0; i < 4; ++i) {
    const cv::Point2d u = c[i], v = c[(i + 1) % 4];
    square.edges.push_back({{u, u + (v - u) / 3.0, u + (v - u) * (2.0 / 3.0), v}, {0, 0, 0, 0, 1, 1, 1, 1}});
  }
  const cv::Mat inside = contour::rasterize({square}, cv::Size(40, 30));
  EXPECT_EQ(cv::countNonZero(inside), 20 * 10);  // exactly its area, not its outline as well
  const cv::Mat d = contour::signed_distance(inside);
  EXPECT_NEAR(d.at<float>(15, 20), -4.5, 0.1);  // pixel centre (20.5, 15.5): 4.5 px inside
  EXPECT_NEAR(d.at<float>(15, 35), 5.5, 0.1);  // centre 35.5, the edge at 30
}

TEST(Contour, AnEmptyAndAFullMatte) {
  const cv::Mat none(50, 50, CV_8U, cv::Scalar(0)), all(50, 50, CV_8U, cv::Scalar(255));
  EXPECT_TRUE(contour::refine(soft(none), none, {}).empty());
  const auto curves = contour::refine(soft(all), all, {});
  const cv::Mat inside = contour::rasterize(curves, all.size());
  EXPECT_GT(cv::countNonZero(inside), 50 * 50 * 0.9);
  const cv::Mat d = contour::signed_distance(none);
  EXPECT_TRUE(cv::checkRange(d));
}

TEST(Matting, PosteriorIsExactAtCertainPriorsAndFiniteForHugeEvidence) {
  EXPECT_EQ(matting::posterior(0.0, 50.0), 0.0);
  EXPECT_EQ(matting::posterior(1.0, -50.0), 1.0);
  EXPECT_EQ(matting::posterior(0.5, 0.0), 0.5);
  for (double llr : {-1e6, -50.0, 50.0, 1e6}) {
    const double p = matting::posterior(0.3, llr);
    EXPECT_TRUE(std::isfinite(p) && p >= 0 && p <= 1) << llr;
  }
  EXPECT_NEAR(matting::posterior(0.2, std::log(4.0)), 0.5, 1e-12);  // odds 1/4 x 4
}

TEST(Matting, NoiseIsEstimatedRobustlyAndNeverZero) {
  cv::RNG rng(3);
  cv::Mat bg(80, 80, CV_32FC4, cv::Scalar(0.4, 0.4, 0.4, 1)), image(80, 80, CV_32FC3), prior(80, 80, CV_32F, cv::Scalar(0));
  for (int y = 0; y < 80; ++y)
    for (int x = 0; x < 80; ++x) image.at<cv::Vec3f>(y, x) = cv::Vec3f(0.4f + float(rng.gaussian(0.02)), 0.4f + float(rng.gaussian(0.02)), 0.4f + float(rng.gaussian(0.02)));
  // A tenth of the frame is an unexpected bright object the prior does not know: MAD ignores it.
  image(cv::Rect(0, 0, 80, 8)).setTo(cv::Scalar(0.9, 0.9, 0.9));
  matting::PriorOptions o;
  matting::PriorSummary s;
  matting::log_likelihood_ratio(image, bg, prior, o, &s);
  EXPECT_NEAR(s.sigma, 0.02, 0.005);
  matting::log_likelihood_ratio(cv::Mat(80, 80, CV_32FC3, cv::Scalar(0.4, 0.4, 0.4)), bg, prior, o, &s);
  EXPECT_NEAR(s.sigma, o.min_noise, 1e-12);
}

namespace {

// A 60 x 90 prior: the figure sure over columns 20-39, the rest near it sure over columns 50-89.
cv::Mat two_sided_prior() {
  cv::Mat prior(60, 90, CV_32F, cv::Scalar(0.5f));
  prior.colRange(20, 40).setTo(1.0f);
  prior.colRange(50, 90).setTo(0.01f);
  return prior;
}

}  // namespace

TEST(Matting, MotionLikeTheBackgroundsIsEvidenceAgainstAMovingFigure) {
  const cv::Mat prior = two_sided_prior();
  matting::PriorOptions o;
  cv::Mat motion(prior.size(), CV_32F, cv::Scalar(0.1f));  // the rest still (sub-pixel noise)
  motion.colRange(20, 40).setTo(6.0f);                     // the figure moving 6 px a frame
  motion.at<float>(30, 45) = 0.1f;                         // a still pixel between them
  motion.at<float>(31, 45) = 6.0f;                         // a moving one
  motion.at<float>(32, 45) = std::numeric_limits<float>::quiet_NaN();  // not measured
  const cv::Mat llr = matting::motion_log_likelihood_ratio(motion, prior, prior, o);
  EXPECT_LT(llr.at<float>(30, 45), -3.0f);    // still as the background: strong evidence against
  EXPECT_EQ(llr.at<float>(31, 45), 0.0f);     // moving: no evidence for (a moving edge's flow spills out)
  EXPECT_EQ(llr.at<float>(32, 45), 0.0f);     // unmeasured: none
  for (int y = 0; y < llr.rows; ++y)
    for (int x = 0; x < llr.cols; ++x) ASSERT_LE(llr.at<float>(y, x), 0.0f);
}

TEST(Matting, MotionSaysNothingWhereTheFigureStandsStill) {
  const cv::Mat prior = two_sided_prior();
  matting::PriorOptions o;
  cv::Mat motion(prior.size(), CV_32F, cv::Scalar(0.1f));  // everything still: a figure that does not move
  const cv::Mat llr = matting::motion_log_likelihood_ratio(motion, prior, prior, o);
  double lo, hi;
  cv::minMaxLoc(llr, &lo, &hi);
  EXPECT_GT(lo, -0.05);
  EXPECT_LE(hi, 0.0);
}

TEST(Matting, TheFiguresMotionIsLearnedWhereTheFigurePriorIsSure) {
  // A carried prior sure over a still bystander (columns 0-19) beside the moving figure: the figure's motion is
  // learned from figure_prior (the figure alone), so the bystander's stillness is evidence against him.
  cv::Mat prior = two_sided_prior();
  prior.colRange(0, 20).setTo(0.9f);
  cv::Mat figure_prior = prior.clone();
  figure_prior.colRange(0, 20).setTo(0.0f);
  matting::PriorOptions o;
  cv::Mat motion(prior.size(), CV_32F, cv::Scalar(0.1f));
  motion.colRange(20, 40).setTo(6.0f);
  const float own = matting::motion_log_likelihood_ratio(motion, figure_prior, prior, o).at<float>(30, 10);
  const float mixed = matting::motion_log_likelihood_ratio(motion, prior, prior, o).at<float>(30, 10);
  EXPECT_LT(own, -3.0f);
  EXPECT_LT(own, mixed - 1.0f);  // learned from the carried prior too, the figure "stands still" in part
}

TEST(Matting, AnEdgeDecidedByCoverageIsWhereTheFigureCoversHalfThePixel) {
  // A red disc of radius 20.3 over a blue background, each pixel its exact coverage's mix (16 x 16 samples),
  // then blurred a little as a lens would. "Unlike the background" takes in every pixel the disc touches.
  const int n = 80;
  const double cx = 40.2, cy = 39.7, radius = 20.3;
  cv::Mat coverage(n, n, CV_32F);
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) {
      int in = 0;
      for (int j = 0; j < 16; ++j)
        for (int i = 0; i < 16; ++i) in += std::hypot(x + (i + 0.5) / 16 - cx, y + (j + 0.5) / 16 - cy) <= radius;
      coverage.at<float>(y, x) = float(in) / 256;
    }
  cv::Mat blurred;
  cv::GaussianBlur(coverage, blurred, cv::Size(0, 0), 0.8);
  const cv::Vec3f red(0.8f, 0.1f, 0.1f), blue(0.1f, 0.2f, 0.7f);
  cv::Mat rgb(n, n, CV_32FC3);
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) rgb.at<cv::Vec3f>(y, x) = blue + (red - blue) * blurred.at<float>(y, x);
  const cv::Mat truth = coverage >= 0.5f;
  cv::Mat touched = blurred > 0.02f;
  ASSERT_GT(cv::countNonZero(touched), cv::countNonZero(truth) * 1.1);  // a pixel too wide all round

  for (bool registered : {false, true}) {
    cv::Mat background;
    if (registered) background = cv::Mat(n, n, CV_32FC4, cv::Scalar(blue[0], blue[1], blue[2], 1.0f));
    cv::Mat region = touched.clone();
    matting::decide_edge_by_coverage(region, rgb, background, 2);
    EXPECT_GT(iou(region, truth), 0.98) << registered;
    // Where figure and background are the same colour, nothing is decided: the region stays as it was.
    cv::Mat grey(n, n, CV_32FC3, cv::Scalar(0.3f, 0.3f, 0.3f));
    cv::Mat unchanged = touched.clone();
    matting::decide_edge_by_coverage(unchanged, grey, cv::Mat(), 2);
    EXPECT_EQ(cv::countNonZero(unchanged != touched), 0);
  }
}
