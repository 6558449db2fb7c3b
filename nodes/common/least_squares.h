// Levenberg-Marquardt for small dense problems with many cheap residuals and few parameters (Track: about
// 850 template samples of 4 residuals each, 19 parameters). The caller accumulates the normal equations
// itself, using whatever structure its Jacobian has (a template sample moves with the few links of its
// chain), so nothing per residual is stored, copied or checked: inside Ceres that per-block work cost as
// much as Track's cost functions. The trust-region rules are Ceres' defaults for its Levenberg-Marquardt
// (Jacobi scaling, its radius updates, its three tolerances), so a problem reaches the same minimum.
#pragma once
#include <functional>
#include <vector>

#include <Eigen/Core>

namespace swg::lm {

// One point's half sum of robust squared residuals, ½ Σ ρ(|r|²), and the Gauss-Newton model there:
// gradient Jᵀ W r and Hessian Jᵀ W J, W the loss's weights ρ' (what Ceres uses for a loss whose second
// derivative is not positive: Huber, Cauchy, Tukey). Only the Hessian's upper triangle need be filled.
struct NormalEquations {
  double cost = 0;
  Eigen::VectorXd gradient;
  Eigen::MatrixXd hessian;
  void reset(int n) {
    cost = 0;
    gradient.setZero(n);
    hessian.setZero(n, n);
  }
};

// Fills `out` (already reset) at x; returns false where x cannot be evaluated.
using Evaluate = std::function<bool(const std::vector<double>& x, NormalEquations& out)>;

struct Options {
  int max_iterations = 50;  // steps tried, accepted or not
  double function_tolerance = 1e-6;   // stop (not taking the step) when it changes the cost by less than this fraction
  double gradient_tolerance = 1e-10;  // stop when the gradient's largest entry is below this
  double parameter_tolerance = 1e-8;  // stop when a step is shorter than this fraction of |x|
  double initial_radius = 1e4, max_radius = 1e16, min_radius = 1e-32;
  double min_relative_decrease = 1e-3;  // a step is accepted when the cost fell by this fraction of the model's fall
  double min_diagonal = 1e-6, max_diagonal = 1e32;  // the damping's diagonal, clamped
};

struct Summary {
  int iterations = 0;  // steps tried
  int accepted = 0;
  double initial_cost = 0, final_cost = 0;
  bool usable = false;     // the start could be evaluated, so x holds the best point found
  bool converged = false;  // a tolerance was met (otherwise the iterations ran out or the radius collapsed)
};

// Minimises from x, in place.
Summary solve(std::vector<double>& x, const Evaluate& evaluate, const Options& options = {});

}  // namespace swg::lm
