// The small Levenberg-Marquardt (nodes/common/least_squares.h) against Ceres on the same problems: it
// follows Ceres' trust-region rules, so it must reach Ceres' minimum, robust loss included.
#include <gtest/gtest.h>

#include <cmath>

#include <ceres/ceres.h>
#include <opencv2/core.hpp>

#include "nodes/common/least_squares.h"

using namespace swg;

namespace {

// y = exp(m x + c) sampled with noise and a few gross outliers.
struct Curve {
  std::vector<double> x, y;
  Curve() {
    cv::RNG rng(11);
    for (int i = 0; i < 200; ++i) {
      const double t = i / 40.0;
      x.push_back(t);
      y.push_back(std::exp(0.3 * t + 0.1) + rng.gaussian(0.05) + (i % 23 == 0 ? 3.0 : 0.0));
    }
  }
};

struct CurveResidual {
  double x, y;
  template <typename T>
  bool operator()(const T* p, T* r) const {
    r[0] = T(y) - exp(p[0] * x + p[1]);
    return true;
  }
};

std::vector<double> ceres_fit(const Curve& c, ceres::LossFunction* loss, std::vector<double> p) {
  ceres::Problem problem;
  for (size_t i = 0; i < c.x.size(); ++i)
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<CurveResidual, 1, 2>(new CurveResidual{c.x[i], c.y[i]}),
                             loss, p.data());
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  so.max_num_iterations = 100;
  so.function_tolerance = 1e-12;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  return p;
}

// The same problem into normal equations, weighted by the loss's first derivative.
lm::Evaluate curve_normal_equations(const Curve& c, const ceres::LossFunction* loss) {
  return [&c, loss](const std::vector<double>& p, lm::NormalEquations& out) {
    for (size_t i = 0; i < c.x.size(); ++i) {
      const double e = std::exp(p[0] * c.x[i] + p[1]), r = c.y[i] - e;
      const double J[2] = {-e * c.x[i], -e};
      double rho[3] = {r * r, 1, 0};
      if (loss) loss->Evaluate(r * r, rho);
      out.cost += 0.5 * rho[0];
      for (int a = 0; a < 2; ++a) {
        out.gradient[a] += rho[1] * J[a] * r;
        for (int b = a; b < 2; ++b) out.hessian(a, b) += rho[1] * J[a] * J[b];
      }
    }
    return std::isfinite(out.cost);
  };
}

}  // namespace

TEST(LeastSquares, ReachesCeresMinimumWithAndWithoutARobustLoss) {
  const Curve c;
  for (const char* name : {"none", "huber", "cauchy"}) {
    auto make = [&]() -> ceres::LossFunction* {
      if (std::string(name) == "huber") return new ceres::HuberLoss(0.1);
      if (std::string(name) == "cauchy") return new ceres::CauchyLoss(0.1);
      return nullptr;
    };
    const std::unique_ptr<ceres::LossFunction> ours(make());
    const std::vector<double> expected = ceres_fit(c, make(), {0.0, 0.0});
    std::vector<double> p = {0.0, 0.0};
    lm::Options o;
    o.max_iterations = 100;
    o.function_tolerance = 1e-12;
    const lm::Summary s = lm::solve(p, curve_normal_equations(c, ours.get()), o);
    EXPECT_TRUE(s.usable && s.converged) << name;
    EXPECT_LT(s.final_cost, s.initial_cost) << name;
    EXPECT_NEAR(p[0], expected[0], 1e-6) << name;
    EXPECT_NEAR(p[1], expected[1], 1e-6) << name;
    if (ours) {  // the outliers pulled the plain fit away; the robust ones stay near the truth
      EXPECT_NEAR(p[0], 0.3, 0.01) << name;
      EXPECT_NEAR(p[1], 0.1, 0.02) << name;
    }
  }
}

TEST(LeastSquares, BadlyScaledValleyConverges) {
  // Rosenbrock as residuals (10 (y - x^2), 1 - x) from far away: a curved valley, scales a decade apart.
  std::vector<double> p = {-1.2, 1.0};
  const lm::Summary s = lm::solve(p, [](const std::vector<double>& q, lm::NormalEquations& out) {
    const double r[2] = {10 * (q[1] - q[0] * q[0]), 1 - q[0]};
    const double J[2][2] = {{-20 * q[0], 10}, {-1, 0}};
    out.cost = 0.5 * (r[0] * r[0] + r[1] * r[1]);
    for (int a = 0; a < 2; ++a) {
      out.gradient[a] = J[0][a] * r[0] + J[1][a] * r[1];
      for (int b = a; b < 2; ++b) out.hessian(a, b) = J[0][a] * J[0][b] + J[1][a] * J[1][b];
    }
    return true;
  }, {});
  EXPECT_TRUE(s.converged);
  EXPECT_NEAR(p[0], 1.0, 1e-5);
  EXPECT_NEAR(p[1], 1.0, 1e-5);
}

TEST(LeastSquares, AStartThatCannotBeEvaluatedIsNotUsableAndANonFiniteStepIsRefused) {
  std::vector<double> p = {1.0};
  const lm::Summary bad = lm::solve(p, [](const std::vector<double>&, lm::NormalEquations& out) {
    out.cost = std::nan("");
    return true;
  });
  EXPECT_FALSE(bad.usable);
  EXPECT_EQ(p[0], 1.0);
  // (x - 3)^2 / 2, undefined beyond x = 2: steps past it are refused and the solver stays finite, below 2.
  p = {0.0};
  const lm::Summary s = lm::solve(p, [](const std::vector<double>& q, lm::NormalEquations& out) {
    if (q[0] > 2) return false;
    out.cost = 0.5 * (q[0] - 3) * (q[0] - 3);
    out.gradient[0] = q[0] - 3;
    out.hessian(0, 0) = 1;
    return true;
  });
  EXPECT_TRUE(s.usable);
  EXPECT_TRUE(std::isfinite(p[0]));
  EXPECT_LE(p[0], 2.0);
  EXPECT_GT(p[0], 1.9);
  EXPECT_LT(s.final_cost, s.initial_cost);
}
