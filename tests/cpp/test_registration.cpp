#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "nodes/common/registration.h"

using namespace swg::registration;

namespace {

cv::Mat texture(int w, int h, int seed) {
  cv::RNG rng(seed);
  cv::Mat noise(h, w, CV_32F);
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 1.0);
  cv::Mat smooth;
  cv::GaussianBlur(noise, smooth, cv::Size(0, 0), 2.0);
  return smooth;
}

// current(x) = reference(H x): what a camera with motion H sees.
cv::Mat seen_through(const cv::Mat& reference, const cv::Matx33d& H) {
  cv::Mat out;
  cv::warpPerspective(reference, out, H, reference.size(), cv::INTER_CUBIC | cv::WARP_INVERSE_MAP, cv::BORDER_REFLECT);
  return out;
}

double corner_error(const cv::Matx33d& a, const cv::Matx33d& b, int w, int h) {
  double sum = 0;
  for (cv::Vec3d c : {cv::Vec3d(0, 0, 1), cv::Vec3d(w, 0, 1), cv::Vec3d(0, h, 1), cv::Vec3d(w, h, 1)}) {
    cv::Vec3d p = a * c, q = b * c;
    sum += std::hypot(p[0] / p[2] - q[0] / q[2], p[1] / p[2] - q[1] / q[2]);
  }
  return sum / 4;
}

TEST(Registration, RecoversEachModelsMotion) {
  const int w = 320, h = 240;
  cv::Mat ref = texture(w, h, 1);
  const double a = 0.02, s = 1.01;
  const cv::Matx33d motions[] = {
      {1, 0, 3.4, 0, 1, -2.2, 0, 0, 1},
      {s * std::cos(a), -s * std::sin(a), 4, s * std::sin(a), s * std::cos(a), -3, 0, 0, 1},
      {1.01, 0.02, 2, -0.015, 0.99, 1, 0, 0, 1},
      {1.0, 0.01, 2, -0.01, 1.0, 1, 2e-5, -1e-5, 1}};
  const Model models[] = {Model::Translation, Model::Similarity, Model::Affine, Model::Homography};
  for (int i = 0; i < 4; ++i) {
    cv::Mat cur = seen_through(ref, motions[i]);
    Result r = register_images(ref, cv::Mat(), cur, cv::Mat(), models[i], cv::Matx33d::eye(), Options());
    EXPECT_LT(corner_error(r.H, motions[i], w, h), 0.05) << model_name(models[i]);
    EXPECT_GT(r.inliers, 0.9);
  }
}

TEST(Registration, AutoPicksTheSimplestModelThatFits) {
  const int w = 320, h = 240;
  cv::Mat ref = texture(w, h, 2);
  cv::Mat shifted = seen_through(ref, {1, 0, 2.5, 0, 1, 1.5, 0, 0, 1});
  cv::RNG rng(3);
  cv::Mat noise(h, w, CV_32F);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 0.003);
  Result r = register_auto(ref, cv::Mat(), shifted + noise, cv::Mat(), cv::Matx33d::eye(), Options());
  EXPECT_EQ(r.model, Model::Translation);
  const double a = 0.03;
  cv::Mat rotated = seen_through(ref, {std::cos(a), -std::sin(a), 5, std::sin(a), std::cos(a), -4, 0, 0, 1});
  r = register_auto(ref, cv::Mat(), rotated + noise, cv::Mat(), cv::Matx33d::eye(), Options());
  EXPECT_NE(r.model, Model::Translation);
}

TEST(Registration, ARobustLossIgnoresAnotherMotion) {
  const int w = 320, h = 240;
  cv::Mat ref = texture(w, h, 4);
  cv::Matx33d motion(1, 0, 2.0, 0, 1, -1.0, 0, 0, 1);
  cv::Mat cur = seen_through(ref, motion);
  // A quarter of the frame moves differently (a nearer object).
  cv::Mat other = seen_through(texture(w, h, 5), {1, 0, 9, 0, 1, 0, 0, 0, 1});
  other(cv::Rect(0, 0, w / 2, h / 2)).copyTo(cur(cv::Rect(0, 0, w / 2, h / 2)));
  Result r = register_images(ref, cv::Mat(), cur, cv::Mat(), Model::Translation, cv::Matx33d::eye(), Options());
  EXPECT_LT(corner_error(r.H, motion, w, h), 0.1);
}

TEST(Registration, NothingToGoOnGivesTheStartAndNoNaN) {
  cv::Mat flat(100, 100, CV_32F, cv::Scalar(0.5));
  Result r = register_images(flat, cv::Mat(), flat, cv::Mat(), Model::Homography, cv::Matx33d::eye(), Options());
  for (double v : r.H.val) EXPECT_TRUE(std::isfinite(v));
  cv::Mat none(100, 100, CV_8U, cv::Scalar(0));
  cv::Mat tex = texture(100, 100, 6);
  r = register_images(tex, none, tex, none, Model::Affine, cv::Matx33d::eye(), Options());
  EXPECT_EQ(r.usable, 0);
  EXPECT_TRUE(r.H == cv::Matx33d::eye());
}

// Prepared once, registered on with two different masks and fewer levels (a coupled group's passes): each
// result is exactly that of registering from the images with the same arguments.
TEST(Registration, PreparedImagesGiveTheSameResultsForEachMaskAndLevels) {
  const int w = 320, h = 240;
  cv::Mat ref = texture(w, h, 7);
  const double a = 0.01;
  cv::Mat cur = seen_through(ref, {std::cos(a), -std::sin(a), 3.2, std::sin(a), std::cos(a), -1.7, 0, 0, 1});
  cv::Mat ref_mask(h, w, CV_8U, cv::Scalar(255));
  ref_mask(cv::Rect(200, 40, 60, 80)).setTo(0);
  cv::Mat mask_a(h, w, CV_8U, cv::Scalar(255)), mask_b(h, w, CV_8U, cv::Scalar(255));
  mask_a(cv::Rect(40, 60, 50, 90)).setTo(0);
  mask_b(cv::Rect(50, 50, 70, 100)).setTo(0);
  Options four;
  four.levels = 4;
  const auto prepared = prepare_images(ref, ref_mask, cur, four);
  ASSERT_EQ(prepared_levels(*prepared), 4);
  Options two = four;
  two.levels = 2;
  for (const cv::Mat* mask : {&mask_a, &mask_b})
    for (const Options* o : {&four, &two}) {
      const Result direct = register_images(ref, ref_mask, cur, *mask, Model::Similarity, cv::Matx33d::eye(), *o);
      const Result reused = register_images(*prepared, *mask, Model::Similarity, cv::Matx33d::eye(), *o);
      EXPECT_TRUE(direct.H == reused.H);
      EXPECT_EQ(direct.usable, reused.usable);
      EXPECT_EQ(direct.steps, reused.steps);
      EXPECT_EQ(direct.sigma, reused.sigma);
      const Result direct_auto = register_auto(ref, ref_mask, cur, *mask, cv::Matx33d::eye(), *o);
      const Result reused_auto = register_auto(*prepared, *mask, cv::Matx33d::eye(), *o);
      EXPECT_TRUE(direct_auto.H == reused_auto.H);
      EXPECT_EQ(direct_auto.model, reused_auto.model);
      EXPECT_EQ(direct_auto.gric, reused_auto.gric);
    }
  // The masks differ, so the two results must too: the mask is not part of what was prepared.
  const Result ra = register_images(*prepared, mask_a, Model::Similarity, cv::Matx33d::eye(), four);
  const Result rb = register_images(*prepared, mask_b, Model::Similarity, cv::Matx33d::eye(), four);
  EXPECT_NE(ra.usable, rb.usable);
}

// The evidence a motion is judged by: small where it explains the frame, about 1 where the frame is
// unrelated to the reference, large for a blank frame, infinite without samples to judge on.
TEST(Registration, EvidenceTellsAMotionThatExplainsTheFrameFromOneThatDoesNot) {
  const int w = 320, h = 240;
  cv::Mat ref = texture(w, h, 8);
  const cv::Matx33d motion(1, 0, 3.0, 0, 1, -2.0, 0, 0, 1);
  cv::Mat cur = seen_through(ref, motion);
  cv::Mat unrelated = texture(w, h, 9), blank(h, w, CV_32F, cv::Scalar(0.5));
  const auto prepared = prepare_images(ref, cv::Mat(), cur, Options());
  const std::vector<Evidence> e = evidence(*prepared, cv::Mat(), {motion, cv::Matx33d::eye()});
  ASSERT_EQ(e.size(), 2u);
  EXPECT_EQ(e[0].usable, e[1].usable);  // on the samples both can use
  EXPECT_GT(evidence(*prepared, cv::Mat(), {cv::Matx33d::eye()})[0].usable, e[1].usable);  // (alone: more)
  EXPECT_LT(e[0].unexplained(), 0.1);
  EXPECT_GT(e[1].unexplained(), 3 * e[0].unexplained());  // 3 px off on a texture of 2 px grain
  EXPECT_GT(e[0].usable, 1000);
  const double other = evidence(*prepare_images(ref, cv::Mat(), unrelated, Options()), cv::Mat(), {motion})[0].unexplained();
  EXPECT_GT(other, 0.8);
  EXPECT_LT(other, 1.5);
  EXPECT_GT(evidence(*prepare_images(ref, cv::Mat(), blank, Options()), cv::Mat(), {motion})[0].unexplained(), 10);
  const cv::Mat none(h, w, CV_8U, cv::Scalar(0));
  EXPECT_TRUE(std::isinf(evidence(*prepared, none, {motion})[0].unexplained()));
  const cv::Matx33d nan(1, 0, std::nan(""), 0, 1, 0, 0, 0, 1);
  EXPECT_TRUE(std::isinf(evidence(*prepared, cv::Mat(), {nan})[0].unexplained()));
}

// What consecutive frames do: plausible; what they do not: a reason.
TEST(Registration, ImplausibleMotionsBetweenFramesAreTold) {
  const int w = 854, h = 480;  // diagonal 980 px: a quarter is 245
  const cv::Matx33d I = cv::Matx33d::eye(), pan(1, 0, 11, 0, 1, -1, 0, 0, 1);
  const double a = 0.02, s = 1.02;
  const cv::Matx33d ok[] = {I, pan, {s * std::cos(a), -s * std::sin(a), 4, s * std::sin(a), s * std::cos(a), -3, 0, 0, 1},
                            {1.01, 0.02, 2, -0.015, 0.99, 1, 0, 0, 1}, {1.0, 0.01, 2, -0.01, 1.0, 1, 2e-5, -1e-5, 1},
                            {2.0, 0, 22, 0, 2.0, -2, 0, 0, 2.0}};  // (a multiple of the pan: the same motion)
  for (const cv::Matx33d& H : ok) {
    const char* why = implausible(H, pan, w, h);
    EXPECT_EQ(why, nullptr) << why;
  }
  EXPECT_EQ(implausible({1, 0, 240, 0, 1, 0, 0, 0, 1}, I, w, h), nullptr);  // under a quarter of the diagonal
  const cv::Matx33d bad[] = {
      {1, 0, 250, 0, 1, 0, 0, 0, 1},                          // a jump of 250 px from the previous motion
      {1.3, 0, 0, 0, 1.3, 0, 0, 0, 1},                        // a zoom of 30% in one frame
      {1, 0.5, 0, 0, 1, 0, 0, 0, 1},                          // shear
      {-1, 0, double(w), 0, 1, 0, 0, 0, 1},                   // mirrored: the frame turned over
      {1, 0, 0, 0, 1, 0, -2e-3, 0, 1},                        // z < 0 at the right edge: behind the camera
      {1, 0, 0, 0, 1, 0, 5e-4, 0, 1},                         // z 1.43 at the right edge: perspective
      {1, 0, std::nan(""), 0, 1, 0, 0, 0, 1},
      {1, 0, 0, 1, 0, 0, 0, 0, 1}};                           // singular: the frame onto a line
  for (const cv::Matx33d& H : bad) EXPECT_NE(implausible(H, I, w, h), nullptr) << cv::Mat(H);
  // Measured from the previous motion: the same 250 px is no jump after a pan of 240.
  EXPECT_EQ(implausible({1, 0, 250, 0, 1, 0, 0, 0, 1}, {1, 0, 240, 0, 1, 0, 0, 0, 1}, w, h), nullptr);
}

}  // namespace
