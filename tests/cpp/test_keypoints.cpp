// Track's keypoint term: its gradient and Gauss-Newton Hessian against finite differences of its cost, the
// map file's reading, the left-right swap and the size from keypoints.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "nodes/common/keypoints.h"
#include "nodes/common/skeleton.h"

using namespace swg::figure;

namespace {

const std::string kSkeletons = std::string(SWGRAPH_SOURCE_DIR) + "/python/swgraph/skeletons/";

Skeleton full19(double size = 1.0) { return Skeleton::load(kSkeletons + "full19.yaml", size); }

cv::Vec2d point(const Skeleton& sk, const std::vector<double>& s, int link, double f) {
  const Posed p = sk.forward(s);
  return p.joint[size_t(link)] + p.direction[size_t(link)] * (f * p.length[size_t(link)]);
}

// A detection (x y confidence per landmark) placing every mapped point where the skeleton has it at `state`.
std::vector<double> detection_at(const Skeleton& sk, const KeypointMap& map, const std::vector<double>& state) {
  std::vector<double> det(size_t(3 * map.landmarks), 0.0);
  for (const auto& p : map.points) {
    const cv::Vec2d x = point(sk, state, p.link, p.f);
    for (int k : p.landmarks) {
      det[size_t(3 * k)] = x[0];  // (a point of two landmarks: both at it, so their mean is too)
      det[size_t(3 * k + 1)] = x[1];
      det[size_t(3 * k + 2)] = 0.9;
    }
  }
  return det;
}

// The term's cost at x, and its normal equations there (in `out`, if given).
double term_cost(const Skeleton& sk, const KeypointTerm& term, const std::vector<double>& x,
                 swg::lm::NormalEquations* out = nullptr) {
  swg::lm::NormalEquations ne;
  ne.reset(sk.dof());
  const double c = add_keypoint_term(sk, sk.forward(x), term, ne);
  if (out) *out = ne;
  return c;
}

std::vector<double> posed_state(const Skeleton& sk, cv::RNG& rng) {
  std::vector<double> s = sk.rest_state(400, 300);
  for (size_t i = 0; i < sk.links.size(); ++i) s[2 + i] += rng.uniform(-0.6, 0.6);
  for (int k = 0; k < sk.n_scales; ++k) s[2 + sk.links.size() + size_t(k)] = rng.uniform(0.6, 1.3);
  return s;
}

}  // namespace

TEST(Keypoints, TermGradientAndHessianMatchFiniteDifferences) {
  const Skeleton sk = full19();
  const int d = sk.dof();
  cv::RNG rng(3);
  for (int trial = 0; trial < 6; ++trial) {
    const std::vector<double> s = posed_state(sk, rng);
    std::vector<Keypoint> targets;
    for (int link = 0; link < int(sk.links.size()); ++link) {
      // Some targets near (inside the loss's quadratic part), some far (its linear part).
      const double off = link % 3 == 0 ? 40.0 : 3.0;
      targets.push_back({link, rng.uniform(0.0, 1.0), point(sk, s, link, 0.5) + cv::Vec2d(rng.uniform(-off, off), rng.uniform(-off, off)),
                         rng.uniform(0.2, 1.0)});
    }
    KeypointTerm term;
    term.targets = &targets;
    term.sigma = 7;
    term.weight = 3;
    auto cost = [&](const std::vector<double>& x) { return term_cost(sk, term, x); };
    swg::lm::NormalEquations ne;
    const double c0 = term_cost(sk, term, s, &ne);
    EXPECT_GT(c0, 0);
    for (int k = 0; k < d; ++k) {
      const double h = 1e-6 * std::max(1.0, std::abs(s[size_t(k)]));
      std::vector<double> a = s, b = s;
      a[size_t(k)] += h;
      b[size_t(k)] -= h;
      // The term's cost is sum w rho(|r|^2); its gradient field holds J^T W r, half the cost's derivative.
      const double numeric = (cost(a) - cost(b)) / (2 * h) / 2;
      EXPECT_NEAR(ne.gradient[k], numeric, 1e-5 * std::max(1.0, std::abs(numeric))) << "state " << k;
    }
  }
}

TEST(Keypoints, HessianIsJacobianTransposeJacobianAtTargetsOnThePoints) {
  // With every target exactly on its point the residuals are 0, so the Gauss-Newton Hessian equals the cost's
  // Hessian: compared with second differences of the cost.
  const Skeleton sk = full19();
  const int d = sk.dof();
  cv::RNG rng(11);
  const std::vector<double> s = posed_state(sk, rng);
  std::vector<Keypoint> targets;
  for (int link = 0; link < int(sk.links.size()); ++link)
    for (double f : {0.0, 1.0}) targets.push_back({link, f, point(sk, s, link, f), 0.8});
  KeypointTerm term;
  term.targets = &targets;
  term.sigma = 5;
  auto cost = [&](const std::vector<double>& x) { return term_cost(sk, term, x); };
  swg::lm::NormalEquations ne;
  EXPECT_NEAR(term_cost(sk, term, s, &ne), 0.0, 1e-18);
  for (int k = 0; k < d; ++k)
    for (int j = k; j < d; ++j) {
      const double h = 1e-4;
      auto at = [&](double dk, double dj) {
        std::vector<double> x = s;
        x[size_t(k)] += dk;
        x[size_t(j)] += dj;
        return cost(x);
      };
      const double numeric = (at(h, h) - at(h, -h) - at(-h, h) + at(-h, -h)) / (4 * h * h) / 2;
      EXPECT_NEAR(ne.hessian(k, j), numeric, 1e-3 * std::max(1.0, std::abs(numeric))) << k << ", " << j;
    }
}

TEST(Keypoints, MapFileReadsAndNamesItsErrors) {
  const Skeleton sk = full19();
  const KeypointMap map = KeypointMap::load(kSkeletons + "full19.blazepose.yaml", sk);
  EXPECT_EQ(map.model, "blazepose");
  EXPECT_EQ(map.landmarks, 33);
  EXPECT_EQ(map.points.size(), 15u);
  EXPECT_EQ(find_keypoint_map(kSkeletons + "full19.yaml", "blazepose"), kSkeletons + "full19.blazepose.yaml");
  EXPECT_EQ(find_keypoint_map(kSkeletons + "full19.yaml", "nosuchmodel"), "");
  const std::string bad = testing::TempDir() + "bad.blazepose.yaml";
  std::ofstream(bad) << "model: blazepose\nlandmarks: 33\npoints:\n  - {name: p, link: no_such_link, landmarks: [0]}\n";
  try {
    KeypointMap::load(bad, sk);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no link 'no_such_link'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
  }
}

TEST(Keypoints, LeftAndRightSwapWhereThePersonTurns) {
  const Skeleton sk = full19();
  const KeypointMap map = KeypointMap::load(kSkeletons + "full19.blazepose.yaml", sk);
  cv::RNG rng(5);
  const std::vector<double> s = posed_state(sk, rng);
  std::vector<double> det = detection_at(sk, map, s);
  // The person turned round: the detector's left and right arms trade places (legs stay).
  for (int a : {11, 13, 15}) std::swap_ranges(det.begin() + 3 * a, det.begin() + 3 * a + 3, det.begin() + 3 * (a + 1));
  const std::vector<Keypoint> targets = keypoint_targets(sk, map, det, s, 0.5);
  ASSERT_EQ(targets.size(), map.points.size());
  for (const Keypoint& k : targets) EXPECT_LT(cv::norm(point(sk, s, k.link, k.f) - k.at), 1e-9);
  // Unconfident points are left out.
  det[size_t(3 * 27 + 2)] = 0.1;
  EXPECT_EQ(keypoint_targets(sk, map, det, s, 0.5).size(), map.points.size() - 1);
}

TEST(Keypoints, FitPlacesTheSkeletonOnItsTargetsEvenUpsideDown) {
  const Skeleton sk = full19(1.2);
  const KeypointMap map = KeypointMap::load(kSkeletons + "full19.blazepose.yaml", sk);
  std::vector<double> truth = sk.rest_state(400, 200);
  truth[2] += 3.14159265358979323846;  // on its head
  truth[2 + 3] += 0.7;
  const std::vector<double> det = detection_at(sk, map, truth);
  const std::vector<double> start = sk.rest_state(380, 230);
  std::vector<Keypoint> targets;
  const std::vector<double> fitted = place_on_keypoints(sk, map, det, start, 6.0, 0.25, 1.6, 0.5, &targets);
  ASSERT_EQ(targets.size(), map.points.size());
  for (const Keypoint& k : targets) EXPECT_LT(cv::norm(point(sk, fitted, k.link, k.f) - k.at), 3.0);
}

TEST(Keypoints, PlacedOnAnyPoseFromAStartFarFromIt) {
  // A tracker that restarts does so from its prediction, which is where it lost the figure: any turn of the
  // root and of each limb, any foreshortening, the start at rest somewhere else.
  const Skeleton sk = full19(0.72);
  const KeypointMap map = KeypointMap::load(kSkeletons + "full19.blazepose.yaml", sk);
  cv::RNG rng(11);
  const double kPi = 3.14159265358979323846;
  for (int trial = 0; trial < 40; ++trial) {
    std::vector<double> truth = sk.rest_state(rng.uniform(200.0, 600.0), rng.uniform(150.0, 350.0));
    for (size_t i = 0; i < sk.links.size(); ++i) truth[2 + i] += rng.uniform(-kPi, kPi);
    for (int k = 0; k < sk.n_scales; ++k) truth[2 + sk.links.size() + size_t(k)] = rng.uniform(0.5, 1.3);
    const std::vector<double> det = detection_at(sk, map, truth);
    const std::vector<double> start = sk.rest_state(truth[0] + rng.uniform(-60.0, 60.0), truth[1] + rng.uniform(-60.0, 60.0));
    std::vector<Keypoint> targets;
    const std::vector<double> fitted = place_on_keypoints(sk, map, det, start, 4.0, 0.25, 1.6, 0.5, &targets);
    ASSERT_EQ(targets.size(), map.points.size()) << "trial " << trial;
    // Every point on its target to within a sigma (the shoulders' and hips' sides may trade with the swap).
    EXPECT_LT(keypoint_error(sk, fitted, targets, 4.0), 1.0) << "trial " << trial;
  }
}

TEST(Keypoints, SizeFromKeypoints) {
  const Skeleton unit = full19();
  const KeypointMap map = KeypointMap::load(kSkeletons + "full19.blazepose.yaml", unit);
  for (double size : {0.7, 1.0, 1.45}) {
    const Skeleton sk = full19(size);
    cv::RNG rng(int(size * 100));
    std::vector<double> s = posed_state(sk, rng);
    for (int k = 0; k < sk.n_scales; ++k) s[2 + sk.links.size() + size_t(k)] = 1.0;  // nothing foreshortened
    EXPECT_NEAR(size_from_keypoints(unit, map, detection_at(sk, map, s), 0.5), size, 1e-6 * size);
  }
  EXPECT_EQ(size_from_keypoints(unit, map, std::vector<double>(99, 0.0), 0.5), 0.0);  // nothing confident
}
