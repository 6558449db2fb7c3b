#include "nodes/common/least_squares.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Cholesky>

namespace swg::lm {

Summary solve(std::vector<double>& x, const Evaluate& evaluate, const Options& options) {
  const int n = int(x.size());
  Summary summary;
  NormalEquations current, trial;
  current.reset(n);
  if (!evaluate(x, current) || !std::isfinite(current.cost) || !current.gradient.allFinite() ||
      !current.hessian.allFinite())
    return summary;
  summary.usable = true;
  summary.initial_cost = summary.final_cost = current.cost;
  double radius = options.initial_radius, decrease_factor = 2;
  std::vector<double> candidate(x.size());
  // Jacobi scaling, from the start's curvature and kept (as Ceres does): each parameter measured in units
  // that make the diagonal comparable.
  const Eigen::VectorXd scale = (1.0 + current.hessian.diagonal().array().max(0.0).sqrt()).inverse();
  while (summary.iterations < options.max_iterations) {
    const Eigen::VectorXd& g = current.gradient;
    if (g.lpNorm<Eigen::Infinity>() <= options.gradient_tolerance) {
      summary.converged = true;
      break;
    }
    const Eigen::MatrixXd H = current.hessian.selfadjointView<Eigen::Upper>();
    Eigen::MatrixXd damped = scale.asDiagonal() * H * scale.asDiagonal();
    const Eigen::VectorXd diagonal = damped.diagonal().cwiseMax(options.min_diagonal).cwiseMin(options.max_diagonal);
    damped.diagonal() += diagonal / radius;
    const Eigen::LDLT<Eigen::MatrixXd> factor(damped);
    const Eigen::VectorXd step = scale.asDiagonal() * factor.solve(-(scale.asDiagonal() * g));
    ++summary.iterations;
    const double model_decrease = -(g.dot(step) + 0.5 * step.dot(H * step));
    if (factor.info() == Eigen::Success && step.allFinite()) {
      const double x_norm = Eigen::Map<const Eigen::VectorXd>(x.data(), n).norm();
      if (step.norm() <= (x_norm + options.parameter_tolerance) * options.parameter_tolerance) {
        summary.converged = true;
        break;
      }
      for (int k = 0; k < n; ++k) candidate[size_t(k)] = x[size_t(k)] + step[k];
      trial.reset(n);
      const bool evaluated = evaluate(candidate, trial) && std::isfinite(trial.cost) && trial.gradient.allFinite() &&
                             trial.hessian.allFinite();
      const double decrease = current.cost - trial.cost;
      // A change this small ends the solve where it is (the step is not taken, as in Ceres).
      if (evaluated && std::abs(decrease) < options.function_tolerance * current.cost) {
        summary.converged = true;
        break;
      }
      const double ratio = model_decrease > 0 ? decrease / model_decrease : -1.0;
      if (evaluated && ratio > options.min_relative_decrease) {
        x.swap(candidate);
        std::swap(current, trial);
        ++summary.accepted;
        radius = std::min(options.max_radius, radius / std::max(1.0 / 3.0, 1.0 - std::pow(2 * ratio - 1, 3)));
        decrease_factor = 2;
        continue;
      }
    }
    radius /= decrease_factor;  // rejected: a shorter, more gradient-like step next
    decrease_factor *= 2;
    if (radius < options.min_radius) break;
  }
  summary.final_cost = current.cost;
  return summary;
}

}  // namespace swg::lm
