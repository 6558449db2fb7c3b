// The tracker's kinematics and its guards, checked directly (the node's behaviour on whole
// clips is tested from Python, tests/python/test_track.py).
#include <gtest/gtest.h>

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "nodes/common/skeleton.h"
#include "nodes/common/tracker.h"

using namespace swg::figure;

namespace {

Skeleton full19() { return Skeleton::load(std::string(SWGRAPH_SOURCE_DIR) + "/python/swgraph/skeletons/full19.yaml"); }

std::vector<double> random_state(const Skeleton& sk, cv::RNG& rng) {
  std::vector<double> s = sk.rest_state(300, 250);
  for (size_t i = 0; i < sk.links.size(); ++i) s[2 + i] += rng.uniform(-1.0, 1.0);
  for (int k = 0; k < sk.n_scales; ++k) s[2 + sk.links.size() + size_t(k)] = rng.uniform(0.3, 1.5);
  return s;
}

cv::Vec2d point(const Skeleton& sk, const std::vector<double>& s, int link, double f, double b) {
  const Posed p = sk.forward(s);
  const cv::Vec2d d = p.direction[link];
  return p.joint[link] + d * (f * p.length[link]) + cv::Vec2d(-d[1], d[0]) * b;
}

}  // namespace

TEST(Skeleton, PointJacobianMatchesFiniteDifferences) {
  const Skeleton sk = full19();
  cv::RNG rng(7);
  const int d = sk.dof();
  for (int trial = 0; trial < 10; ++trial) {
    const std::vector<double> s = random_state(sk, rng);
    const Posed posed = sk.forward(s);
    for (int link = 0; link < int(sk.links.size()); ++link) {
      const double f = rng.uniform(0.0, 1.0), b = rng.uniform(-8.0, 8.0);
      std::vector<double> J(size_t(2 * d));
      sk.point_jacobian(posed, link, f, b, J.data());
      for (int k = 0; k < d; ++k) {
        std::vector<double> hi = s, lo = s;
        hi[size_t(k)] += 1e-6;
        lo[size_t(k)] -= 1e-6;
        const cv::Vec2d g = (point(sk, hi, link, f, b) - point(sk, lo, link, f, b)) / 2e-6;
        EXPECT_NEAR(J[size_t(k)], g[0], 1e-4) << "link " << link << " dof " << k;
        EXPECT_NEAR(J[size_t(d + k)], g[1], 1e-4) << "link " << link << " dof " << k;
      }
    }
  }
}

TEST(Skeleton, PoseAndStateRoundTripAndAZeroLengthLinkStaysFinite) {
  const Skeleton sk = full19();
  cv::RNG rng(3);
  const std::vector<double> s = random_state(sk, rng);
  const std::vector<double> pose = sk.endpoints(s);
  const std::vector<double> back = sk.endpoints(sk.state_from_endpoints(pose));
  for (size_t k = 0; k < pose.size(); ++k) EXPECT_NEAR(back[k], pose[k], 1e-9);
  std::vector<double> collapsed = pose;
  collapsed[4 * 3 + 2] = collapsed[4 * 3];  // l_forearm's end on its start
  collapsed[4 * 3 + 3] = collapsed[4 * 3 + 1];
  for (double v : sk.state_from_endpoints(collapsed)) EXPECT_TRUE(std::isfinite(v));
  EXPECT_THROW(sk.state_from_endpoints({1, 2, 3}), std::runtime_error);
}

TEST(Tracker, AFrameOfNaNsGivesThePredictionAndSaysSo) {
  const Skeleton sk = full19();
  const TrackOptions opts;
  const TemplateGrid grid = TemplateGrid::make(sk, opts.step);
  cv::Mat image(480, 640, CV_32FC3);
  cv::randu(image, 0.0, 1.0);
  const std::vector<double> s = sk.rest_state(320, 260);
  const Templates t = capture(sk, grid, s, image, opts);
  cv::Mat bad(image.size(), CV_32FC3, cv::Scalar::all(std::nan("")));
  const TrackResult r = track(sk, grid, t, bad, cv::Mat(), s, opts);
  for (double v : r.state) ASSERT_TRUE(std::isfinite(v));
  for (size_t k = 0; k < s.size(); ++k) EXPECT_NEAR(r.state[k], s[k], 1e-9);
  EXPECT_FALSE(r.solved && r.structure > 1e-3);  // Track flags it
  EXPECT_TRUE(std::isfinite(r.residual) && std::isfinite(r.structure));
}

namespace {

// The figure at rest on smooth noise, with templates taken there, and the picture moved.
struct FigureOnNoise {
  Skeleton sk = full19();
  TrackOptions opts;
  TemplateGrid grid = TemplateGrid::make(sk, opts.step);
  cv::Mat image;
  std::vector<double> start = sk.rest_state(320, 260);
  Templates templates;
  FigureOnNoise() {
    cv::Mat noise(480, 640, CV_32FC3);
    cv::randu(noise, 0.0, 1.0);
    cv::GaussianBlur(noise, image, cv::Size(0, 0), 2.0);
    templates = capture(sk, grid, start, image, opts);
  }
  cv::Mat moved(double dx, double dy) const {
    cv::Mat out;
    cv::warpAffine(image, out, cv::Matx23d(1, 0, dx, 0, 1, dy), image.size(), cv::INTER_CUBIC, cv::BORDER_REFLECT);
    return out;
  }
};

}  // namespace

TEST(Tracker, RecoversAShiftedFigureOnNoise) {
  const FigureOnNoise f;
  const cv::Mat moved = f.moved(9, -6);  // the whole picture 9 px right, 6 px up
  const TrackResult r = track(f.sk, f.grid, f.templates, moved, cv::Mat(), f.start, f.opts);
  EXPECT_TRUE(r.solved);
  EXPECT_NEAR(r.state[0], 329, 0.1);
  EXPECT_NEAR(r.state[1], 254, 0.1);
}

// Dead pixels (NaN) in scattered columns across the figure: the samples on or beside them are left out and
// the rest still find the shift (a NaN in one sample's gradient must not spoil the whole solve).
TEST(Tracker, NaNColumnsAcrossTheFigureAreLeftOutOfTheFit) {
  const FigureOnNoise f;
  cv::Mat moved = f.moved(9, -6);
  for (int x = 200; x < 440; x += 37) moved.col(x).setTo(cv::Scalar::all(std::nan("")));
  TrackOptions opts = f.opts;
  opts.search = 0;  // the solver alone
  std::vector<double> start = f.start;  // (325, 257): 4 and 3 px from the answer
  start[0] += 5;
  start[1] -= 3;
  const TrackResult r = track(f.sk, f.grid, f.templates, moved, cv::Mat(), start, opts);
  EXPECT_TRUE(r.solved);
  EXPECT_NEAR(r.state[0], 329, 0.2);
  EXPECT_NEAR(r.state[1], 254, 0.2);
}

// A coupled group's passes over a frame: the frame's planes kept from the first call and used by a second
// against another background give exactly what calls without them give.
TEST(Tracker, KeptFramePlanesGiveTheSameFitAsFreshOnes) {
  const FigureOnNoise f;
  const cv::Mat moved = f.moved(7, -4);
  // Two backgrounds (RGBA, premultiplied, seen everywhere): the unmoved picture, and other noise.
  cv::Mat bg_a, bg_b, other(480, 640, CV_32FC3);
  cv::randu(other, 0.0, 1.0);
  const cv::Mat ones(480, 640, CV_32F, cv::Scalar(1));
  cv::merge(std::vector<cv::Mat>{f.image, ones}, bg_a);
  std::vector<cv::Mat> ch;
  cv::split(other, ch);
  ch.push_back(ones);
  cv::merge(ch, bg_b);
  const auto planes = make_frame_planes();
  const TrackResult kept_a = track(f.sk, f.grid, f.templates, moved, bg_a, f.start, f.opts, planes.get());
  const TrackResult kept_b = track(f.sk, f.grid, f.templates, moved, bg_b, f.start, f.opts, planes.get());
  const TrackResult fresh_a = track(f.sk, f.grid, f.templates, moved, bg_a, f.start, f.opts);
  const TrackResult fresh_b = track(f.sk, f.grid, f.templates, moved, bg_b, f.start, f.opts);
  EXPECT_EQ(kept_a.state, fresh_a.state);
  EXPECT_EQ(kept_b.state, fresh_b.state);
  EXPECT_EQ(kept_b.residual, fresh_b.residual);
  EXPECT_EQ(kept_b.evidence, fresh_b.evidence);
  EXPECT_NE(kept_a.evidence, kept_b.evidence);  // the background is not part of what was kept
}

TEST(Tracker, TheMaskFitCoversARenderedFigure) {
  const Skeleton sk = full19();
  std::vector<double> s = sk.rest_state(320, 240);
  s[2 + 2] -= 1.2;  // an arm raised
  cv::Rect box;
  const cv::Mat matte = render_matte(sk, s, cv::Size(640, 480), &box);
  cv::Mat mask = matte > 0.5f;
  const std::vector<double> fit = fit_to_mask(sk, mask, nullptr, TrackOptions());
  const cv::Mat again = render_matte(sk, fit, cv::Size(640, 480), &box) > 0.5f;
  const double inter = cv::countNonZero(mask & again), uni = cv::countNonZero(mask | again);
  EXPECT_GT(inter / uni, 0.8);
  EXPECT_THROW(fit_to_mask(sk, cv::Mat::zeros(480, 640, CV_8U), nullptr, TrackOptions()), std::runtime_error);
}
