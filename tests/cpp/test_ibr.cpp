// Trifocal transfer and the pair geometry against exact projections, and the degenerate cases.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include <opencv2/core.hpp>

#include "nodes/common/ibr.h"

namespace swg::ibr {
namespace {

constexpr int kW = 320, kH = 240;

cv::Vec2d project(const Camera& c, const Pose& p, const cv::Vec3d& X) {
  const cv::Vec3d y = c.K() * (p.R * X + p.t);
  return {y[0] / y[2], y[1] / y[2]};
}

cv::Vec3d back_project(const Camera& c, double x, double y, double z) {
  return z * (c.K().inv() * cv::Vec3d(x, y, 1));
}

// Dense correspondences to the second camera of a surface with depth depth(x, y) (pixel centres).
cv::Mat flow_of(const Camera& c, const Pose& second, const std::function<double(double, double)>& depth) {
  cv::Mat flow(kH, kW, CV_32FC2);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const double u = x + 0.5, v = y + 0.5;
      const cv::Vec2d q = project(c, second, back_project(c, u, v, depth(u, v)));
      flow.at<cv::Vec2f>(y, x) = cv::Vec2f(float(q[0] - u), float(q[1] - v));
    }
  return flow;
}

// A layer whose colour encodes the source pixel, so where each one lands can be checked.
Image layer_of(const std::function<double(double, double)>& depth, bool with_z = true) {
  std::vector<std::string> ch = {"R", "G", "B", "A"};
  if (with_z) ch.push_back("Z");
  Image im(kW, kH, Box{0, 0, kW, kH}, ch);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      float* p = im.row(y) + size_t(x) * ch.size();
      p[0] = float(x);
      p[1] = float(y);
      p[2] = 0.5f;
      p[3] = 1;
      if (with_z) p[4] = float(depth(x + 0.5, y + 0.5));
    }
  return im;
}

const float* at(const Image& im, int x, int y) { return im.row(y) + size_t(x) * im.nchannels(); }

// Every transferred pixel is where the exact projection puts its source (to the pixel), and the depth
// channel is the view's depth.
void expect_exact(const Image& out, const Camera& c, const Pose& view, const std::function<double(double, double)>& depth,
                  int min_pixels) {
  int landed = 0;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const float* o = at(out, x, y);
      if (!(o[3] > 0)) continue;
      ++landed;
      const double sx = o[6], sy = o[7];
      const cv::Vec3d X = back_project(c, sx, sy, depth(sx, sy));
      const cv::Vec2d q = project(c, view, X);
      ASSERT_EQ(int(std::floor(q[0])), x) << "source " << sx << "," << sy;
      ASSERT_EQ(int(std::floor(q[1])), y) << "source " << sx << "," << sy;
      ASSERT_NEAR(o[4], (view.R * X + view.t)[2], 1e-4 * o[4]);
      ASSERT_FLOAT_EQ(o[0] + 0.5f, o[6]);  // the colour came from the source pixel
    }
  EXPECT_GE(landed, min_pixels);
}

// Of the pixels a measured pair transferred, how many lie within `tolerance` px of where the true camera
// `view` sees their source (tolerance 0: in the very pixel). Fills `landed` and returns that count.
int near_truth(const Image& out, const Camera& truth, const Pose& view, const std::function<double(double, double)>& depth,
               double tolerance, int& landed) {
  int near = 0;
  landed = 0;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const float* o3 = at(out, x, y);
      if (!(o3[3] > 0)) continue;
      ++landed;
      const cv::Vec2d q = project(truth, view, back_project(truth, o3[6], o3[7], depth(o3[6], o3[7])));
      near += tolerance > 0 ? std::abs(q[0] - (x + 0.5)) < tolerance && std::abs(q[1] - (y + 0.5)) < tolerance
                            : int(std::floor(q[0])) == x && int(std::floor(q[1])) == y;
    }
  return near;
}

TEST(Trifocal, PointLinePointEqualsProjectionForGeneralAndCollinearCameras) {
  const Camera c = camera_for(kW, kH, 400);
  const Pose second = pose_of({0.8, 0.1, 0.05, 2, -4, 1});
  const std::vector<std::vector<double>> views = {
      {0.3, -0.2, 0.4, 3, 5, -2},  // general
      {2.0, 0.25, 0.0625, 0, 0, 0},  // centres collinear with the pair's (epipolar transfer fails here)
      {0, 0, 1.5, 0, 0, 0}};       // moving forward: the epipole in the middle of the image
  // Collinear: the second view's centre (0.8, 0.1, 0.05) scaled; its translation is -R C.
  const Pose collinear_second = pose_of({0.8, 0.1, 0.05, 0, 0, 0});
  cv::RNG rng(7);
  for (size_t v = 0; v < views.size(); ++v) {
    const Pose s = v == 1 ? collinear_second : second;
    const Pose view = pose_of(views[v]);
    const cv::Matx33d A2 = c.K() * s.R * c.K().inv(), A3 = c.K() * view.R * c.K().inv();
    const cv::Vec3d a2 = c.K() * s.t, a3 = c.K() * view.t;
    const cv::Matx34d Q2(A2(0, 0), A2(0, 1), A2(0, 2), a2[0], A2(1, 0), A2(1, 1), A2(1, 2), a2[1], A2(2, 0), A2(2, 1),
                         A2(2, 2), a2[2]);
    const cv::Matx34d Q3(A3(0, 0), A3(0, 1), A3(0, 2), a3[0], A3(1, 0), A3(1, 1), A3(1, 2), a3[1], A3(2, 0), A3(2, 1),
                         A3(2, 2), a3[2]);
    const Tensor T = trifocal_tensor(Q2, Q3);
    const cv::Matx33d F = [&] {
      const cv::Matx33d ex(0, -a2[2], a2[1], a2[2], 0, -a2[0], -a2[1], a2[0], 0);
      return ex * A2;
    }();
    for (int i = 0; i < 200; ++i) {
      const cv::Vec3d X = back_project(c, rng.uniform(0.0, double(kW)), rng.uniform(0.0, double(kH)),
                                       rng.uniform(3.0, 9.0));
      const cv::Vec2d x1 = project(c, Pose{}, X), x2 = project(c, s, X), x3 = project(c, view, X);
      const cv::Vec3d h1(x1[0], x1[1], 1);
      const cv::Vec3d y = transfer(T, h1, perpendicular_line(F * h1, x2));
      ASSERT_NEAR(y[0] / y[2], x3[0], 1e-6) << "view " << v;
      ASSERT_NEAR(y[1] / y[2], x3[1], 1e-6) << "view " << v;
    }
  }
}

TEST(Trifocal, RenderedDepthLayerLandsWhereProjectionSays) {
  const Camera c = camera_for(kW, kH, 0);
  auto depth = [](double x, double y) { return 4.0 + 1.5 * std::sin(x / 40.0) * std::cos(y / 30.0); };
  const Image layer = layer_of(depth);
  for (const auto& cam : std::vector<std::vector<double>>{{0.4, 0, 0, 0, 0, 0}, {0.2, -0.1, 0.5, 2, -3, 4}}) {
    const Pose view = pose_of(cam);
    const Image out = render_view(layer, c, view, kW, kH);
    expect_exact(out, c, view, depth, kW * kH / 2);
  }
}

TEST(Trifocal, FrontoParallelPlaneShiftsByFocalTimesBaselineOverDepth) {
  const Camera c = camera_for(kW, kH, 300);
  const Image layer = layer_of([](double, double) { return 5.0; });
  const Image out = render_view(layer, c, pose_of({0.5, 0, 0, 0, 0, 0}), kW, kH);  // 300 * 0.5 / 5 = 30 px left
  for (int y = 0; y < kH; y += 17)
    for (int x = 0; x < kW - 30; x += 13) {
      ASSERT_GT(at(out, x, y)[3], 0);
      EXPECT_FLOAT_EQ(at(out, x, y)[6], x + 30.5f);
      EXPECT_FLOAT_EQ(at(out, x, y)[4], 5.0f);
    }
  for (int y = 0; y < kH; ++y) EXPECT_EQ(at(out, kW - 10, y)[3], 0.0f);  // uncovered: a hole, all zero
}

TEST(Trifocal, NearestSurfaceWinsAndTheResultIgnoresThreadCount) {
  const Camera c = camera_for(kW, kH, 300);
  auto depth = [](double x, double) { return x < kW / 2 ? 2.0 : 6.0; };  // a near half and a far half
  const Image layer = layer_of(depth);
  const Pose view = pose_of({-0.3, 0, 0, 0, 0, 0});  // the near half slides right over the far one
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  const Image one = render_view(layer, c, view, kW, kH);
  cv::setNumThreads(threads);
  const Image many = render_view(layer, c, view, kW, kH);
  EXPECT_EQ(one.pixels, many.pixels);
  // Just right of the step the near half (2) covers the far one.
  const int x = kW / 2 + 20;
  EXPECT_FLOAT_EQ(at(many, x, 100)[4], 2.0f);
}

TEST(Trifocal, BehindTheCameraAndBadDepthAreNotTransferred) {
  const Camera c = camera_for(kW, kH, 300);
  Image layer = layer_of([](double, double) { return 3.0; });
  const int nc = layer.nchannels();
  layer.row(10)[size_t(10) * nc + 4] = 0;
  layer.row(10)[size_t(11) * nc + 4] = std::numeric_limits<float>::infinity();
  layer.row(10)[size_t(12) * nc + 4] = std::nanf("");
  layer.row(10)[size_t(13) * nc + 4] = -1;
  const Image same = render_view(layer, c, Pose{}, kW, kH);
  for (int x = 10; x < 14; ++x) EXPECT_EQ(at(same, x, 10)[3], 0.0f) << x;
  EXPECT_GT(at(same, 14, 10)[3], 0.0f);
  // Past the plane: every point is behind the camera, nothing lands, nothing is NaN.
  const Image behind = render_view(layer, c, pose_of({0, 0, 4, 0, 0, 0}), kW, kH);
  for (float v : behind.pixels) ASSERT_EQ(v, 0.0f);
  // Turned away: the same.
  const Image away = render_view(layer, c, pose_of({0, 0, 0, 0, 180, 0}), kW, kH);
  for (float v : away.pixels) ASSERT_EQ(v, 0.0f);
}

TEST(Trifocal, ALayerOfOnePixel) {
  const Camera c = camera_for(kW, kH, 300);
  Image layer(kW, kH, Box{100, 50, 101, 51}, {"R", "G", "B", "A", "Z"});
  layer.pixels = {0.2f, 0.4f, 0.6f, 1.0f, 3.0f};
  const Image out = render_view(layer, c, pose_of({0.1, 0, 0, 0, 0, 0}), kW, kH);  // 10 px left
  int n = 0;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x)
      if (at(out, x, y)[3] > 0) {
        ++n;
        EXPECT_EQ(x, 90);
        EXPECT_EQ(y, 50);
        EXPECT_FLOAT_EQ(at(out, x, y)[1], 0.4f);
      }
  EXPECT_EQ(n, 1);
}

TEST(PairGeometry, GeneralMotionGivesFundamentalFocalAndPose) {
  const Camera truth = camera_for(kW, kH, 380);
  const Pose second = pose_of({1.0, 0.15, 0.2, 4, -6, 2});
  auto depth = [](double x, double y) { return 5.0 + 2.0 * std::sin(x / 35.0) * std::cos(y / 45.0) + x / 200.0; };
  const cv::Mat flow = flow_of(truth, second, depth);
  PairOptions o;
  const PairGeometry g = estimate_pair(flow, kW, kH, o);
  EXPECT_EQ(g.model, "fundamental");
  EXPECT_LT(g.gric_f, g.gric_h);
  ASSERT_EQ(g.focal_source, "estimated");
  EXPECT_NEAR(g.camera.focal, 380, 380 * 0.02);
  const cv::Vec3d t_true = cv::normalize(second.t);
  EXPECT_GT(g.second.t.dot(t_true), 0.995);
  EXPECT_LT(cv::norm(g.second.R - second.R, cv::NORM_INF), 0.01);
  // Transfer through the measured pair with triangulated depth: a virtual camera half way along the
  // baseline lands (nearly) where the true half-way camera sees each point.
  const Image layer = layer_of(depth, false);
  const cv::Vec3d centre = -(second.R.t() * second.t);  // the second camera's centre
  const double baseline = cv::norm(centre);
  const Pose half = pose_of({0.5 * centre[0], 0.5 * centre[1], 0.5 * centre[2], 0, 0, 0});
  const cv::Vec3d c_est = -(g.second.R.t() * g.second.t);
  const Pose half_est = pose_of({0.5 * c_est[0], 0.5 * c_est[1], 0.5 * c_est[2], 0, 0, 0});
  const Image out = render_view(layer, g, flow, half_est, kW, kH);
  int landed = 0;
  const int close = near_truth(out, truth, half, depth, 1.5, landed);
  // The triangulated depth (in baselines) is the view's depth over the baseline.
  for (int y = 0; y < kH; y += 7)
    for (int x = 0; x < kW; x += 7) {
      const float* o3 = at(out, x, y);
      if (!(o3[3] > 0)) continue;
      ASSERT_NEAR(o3[4] * baseline, (half.R * back_project(truth, o3[6], o3[7], depth(o3[6], o3[7])) + half.t)[2],
                  0.05 * o3[4] * baseline);
    }
  EXPECT_GT(landed, kW * kH / 2);
  EXPECT_GT(close, 0.98 * landed);
}

TEST(PairGeometry, RectifiedPairKeepsTheDefaultFocalAndTransfersAlongTheBaseline) {
  const Camera truth = camera_for(kW, kH, 300);
  const Pose second = pose_of({1, 0, 0, 0, 0, 0});
  auto depth = [](double x, double y) { return 6.0 + 2.0 * std::sin(x / 30.0 + y / 50.0); };
  const cv::Mat flow = flow_of(truth, second, depth);
  const PairGeometry g = estimate_pair(flow, kW, kH, PairOptions{});
  EXPECT_EQ(g.model, "fundamental");
  EXPECT_EQ(g.focal_source, "default");  // parallel optical axes: Bougnoux is undetermined
  EXPECT_NEAR(std::abs(g.second.t[0]), 1.0, 1e-3);
  // Along the baseline the focal length does not matter: a quarter of the way lands exactly.
  const Image out = render_view(layer_of(depth, false), g, flow, pose_of({0.25, 0, 0, 0, 0, 0}), kW, kH);
  const Pose quarter = pose_of({0.25, 0, 0, 0, 0, 0});
  int landed = 0;
  const int exact = near_truth(out, truth, quarter, depth, 0, landed);
  EXPECT_GT(landed, kW * kH / 2);
  EXPECT_GT(exact, 0.99 * landed);
}

TEST(PairGeometry, PlanarSceneAndPureRotationChooseTheHomography) {
  const Camera truth = camera_for(kW, kH, 300);
  {  // a slanted plane: n'X = d with n = (0, -0.2, 1) normalised, d = 5
    const cv::Vec3d n = cv::normalize(cv::Vec3d(0.1, -0.2, 1));
    auto depth = [&](double x, double y) { return 5.0 / n.dot(truth.K().inv() * cv::Vec3d(x, y, 1)); };
    const Pose second = pose_of({1, 0.2, 0.1, 1, -2, 0});
    const cv::Mat flow = flow_of(truth, second, depth);
    const PairGeometry g = estimate_pair(flow, kW, kH, PairOptions{300, 1.0, 8, 1e-3});
    EXPECT_EQ(g.model, "homography");
    EXPECT_LT(g.gric_h, g.gric_f);
    ASSERT_GT(g.plane_distance, 0);
    // The plane through the homography: a virtual camera along the baseline sees it where projection says.
    const cv::Vec3d c_true = -(second.R.t() * second.t), c_est = -(g.second.R.t() * g.second.t);
    const Pose half = pose_of({0.5 * c_true[0], 0.5 * c_true[1], 0.5 * c_true[2], 0, 0, 0});
    const Image out = render_view(layer_of(depth, false), g, flow,
                                  pose_of({0.5 * c_est[0], 0.5 * c_est[1], 0.5 * c_est[2], 0, 0, 0}), kW, kH);
    int landed = 0;
    const int close = near_truth(out, truth, half, depth, 1.0, landed);
    EXPECT_GT(landed, kW * kH / 2);
    EXPECT_GT(close, 0.98 * landed);
  }
  {  // pure rotation: any depth, no parallax
    auto depth = [](double x, double y) { return 3.0 + x / 50.0 + y / 70.0; };
    const Pose second = pose_of({0, 0, 0, 2, 5, 1});
    const PairGeometry g = estimate_pair(flow_of(truth, second, depth), kW, kH, PairOptions{300, 1.0, 8, 1e-3});
    EXPECT_EQ(g.model, "homography");
    EXPECT_EQ(g.plane_distance, 0);
    EXPECT_LT(cv::norm(g.second.R - second.R, cv::NORM_INF), 1e-3);
  }
}

TEST(PairGeometry, TooFewCorrespondencesIsAClearError) {
  cv::Mat flow(kH, kW, CV_32FC2, cv::Scalar::all(std::nanf("")));
  try {
    estimate_pair(flow, kW, kH, PairOptions{});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("correspondences"), std::string::npos);
  }
}

}  // namespace
}  // namespace swg::ibr

namespace swg::ibr {
namespace {

TEST(PairGeometry, ForwardMotionPutsTheEpipoleInTheImageAndItsNeighbourhoodHasNoDepth) {
  const Camera truth = camera_for(kW, kH, 300);
  const Pose second = pose_of({0.05, 0.02, 1.0, 0, 0, 0});  // moving forward
  auto depth = [](double x, double y) { return 6.0 + 2.0 * std::sin(x / 30.0) * std::cos(y / 40.0); };
  const cv::Mat flow = flow_of(truth, second, depth);
  PairOptions o;
  o.focal = 300;
  const PairGeometry g = estimate_pair(flow, kW, kH, o);
  EXPECT_EQ(g.model, "fundamental");
  const cv::Mat z = depth_from_pair(g, flow, 1e-3);
  // The epipole (where the motion points) is inside the image; rays there are parallel: no depth.
  const cv::Vec3d e = truth.K() * cv::normalize(-(second.R.t() * second.t));
  const int ex = int(e[0] / e[2]), ey = int(e[1] / e[2]);
  ASSERT_TRUE(ex > 0 && ex < kW && ey > 0 && ey < kH);
  EXPECT_EQ(z.at<float>(ey, ex), 0.0f);
  // Away from it the triangulated depth (in baselines) is the scene's over the baseline.
  const double baseline = cv::norm(second.t);
  int good = 0, total = 0;
  for (int y = 5; y < kH; y += 10)
    for (int x = 5; x < kW; x += 10) {
      if (std::hypot(x - ex, y - ey) < 40) continue;
      ++total;
      if (std::abs(z.at<float>(y, x) * baseline - depth(x + 0.5, y + 0.5)) < 0.02 * depth(x + 0.5, y + 0.5)) ++good;
    }
  EXPECT_GT(good, 0.95 * total);
  for (float v : std::vector<float>(z.begin<float>(), z.end<float>())) ASSERT_TRUE(std::isfinite(v));
}

}  // namespace
}  // namespace swg::ibr
