#include "nodes/common/keypoints.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <stdexcept>

#include <yaml-cpp/yaml.h>

namespace swg::figure {

namespace {

double huber_rho(double sq, double t, double* derivative) {
  if (sq <= t * t) {
    *derivative = 1;
    return sq;
  }
  const double r = std::sqrt(sq);
  *derivative = t / r;
  return 2 * t * r - t * t;
}

cv::Vec2d point_at(const Posed& p, int link, double f) { return p.joint[size_t(link)] + p.direction[size_t(link)] * (f * p.length[size_t(link)]); }

// A map point in a detection: its landmarks' mean, and their least confidence (0 where not finite).
cv::Vec2d detected_point(const KeypointMap::Point& p, const std::vector<double>& det, double* confidence) {
  cv::Vec2d sum(0, 0);
  double c = 1;
  for (int k : p.landmarks) {
    sum += cv::Vec2d(det[size_t(3 * k)], det[size_t(3 * k + 1)]);
    c = std::min(c, det[size_t(3 * k + 2)]);
  }
  const cv::Vec2d at = sum / double(p.landmarks.size());
  *confidence = std::isfinite(c) && std::isfinite(at[0]) && std::isfinite(at[1]) ? std::clamp(c, 0.0, 1.0) : 0.0;
  return at;
}

}  // namespace

KeypointMap KeypointMap::load(const std::string& path, const Skeleton& sk) {
  auto fail = [&](const std::string& what) { throw std::runtime_error(path + ": " + what); };
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const std::exception& e) {
    fail(std::string("cannot read the keypoint map: ") + e.what());
  }
  KeypointMap m;
  if (!root["model"] || !root["landmarks"] || !root["points"] || !root["points"].IsSequence())
    fail("a keypoint map needs model, landmarks and a list of points");
  m.model = root["model"].as<std::string>();
  m.landmarks = root["landmarks"].as<int>();
  if (m.landmarks <= 0 || m.landmarks > 1000) fail("landmarks must be 1 to 1000");
  std::map<std::string, int> link_index, point_index;
  for (size_t i = 0; i < sk.links.size(); ++i) link_index[sk.links[i].name] = int(i);
  std::vector<std::string> mirrors;
  for (const YAML::Node& e : root["points"]) {
    Point p;
    p.name = e["name"] ? e["name"].as<std::string>() : "";
    if (p.name.empty()) fail("a point without a name");
    const std::string link = e["link"] ? e["link"].as<std::string>() : "";
    if (!link_index.count(link)) fail("point '" + p.name + "': no link '" + link + "' in skeleton '" + sk.name + "'");
    p.link = link_index[link];
    p.f = e["at"] ? e["at"].as<double>() : 0.0;
    if (!(p.f >= 0 && p.f <= 1)) fail("point '" + p.name + "': at must be 0 to 1 (along its link)");
    if (!e["landmarks"] || !e["landmarks"].IsSequence() || e["landmarks"].size() == 0)
      fail("point '" + p.name + "': needs a list of landmarks");
    for (const YAML::Node& l : e["landmarks"]) {
      const int k = l.as<int>();
      if (k < 0 || k >= m.landmarks) fail("point '" + p.name + "': landmark " + std::to_string(k) + " out of range");
      p.landmarks.push_back(k);
    }
    p.group = e["group"] ? e["group"].as<std::string>() : "";
    mirrors.push_back(e["mirror"] ? e["mirror"].as<std::string>() : "");
    if (point_index.count(p.name)) fail("point '" + p.name + "' named twice");
    point_index[p.name] = int(m.points.size());
    m.points.push_back(p);
  }
  for (size_t i = 0; i < m.points.size(); ++i) {
    if (mirrors[i].empty()) continue;
    if (!point_index.count(mirrors[i])) fail("point '" + m.points[i].name + "': no point '" + mirrors[i] + "' to mirror");
    m.points[i].mirror = point_index[mirrors[i]];
  }
  for (size_t i = 0; i < m.points.size(); ++i) {
    const int j = m.points[i].mirror;
    if (j >= 0 && (m.points[size_t(j)].mirror != int(i) || m.points[size_t(j)].group != m.points[i].group))
      fail("points '" + m.points[i].name + "' and '" + m.points[size_t(j)].name + "' must mirror each other, in one group");
  }
  return m;
}

std::string find_keypoint_map(const std::string& skeleton_path, const std::string& model) {
  namespace fs = std::filesystem;
  fs::path p(skeleton_path);
  fs::path q = p.parent_path() / (p.stem().string() + "." + model + ".yaml");
  return fs::is_regular_file(q) ? q.string() : "";
}

std::vector<Keypoint> keypoint_targets(const Skeleton& sk, const KeypointMap& map, const std::vector<double>& det,
                                       const std::vector<double>& state, double min_confidence) {
  std::vector<Keypoint> out;
  if (det.size() != size_t(3 * map.landmarks)) return out;
  const size_t n = map.points.size();
  std::vector<cv::Vec2d> at(n);
  std::vector<double> conf(n, 0.0);
  for (size_t i = 0; i < n; ++i) at[i] = detected_point(map.points[i], det, &conf[i]);
  // Swap each group's left and right where that fits the skeleton better.
  const Posed posed = sk.forward(state);
  std::map<std::string, std::pair<double, double>> cost;  // group -> (as is, swapped)
  for (size_t i = 0; i < n; ++i) {
    const int j = map.points[i].mirror;
    if (j < 0 || conf[i] < min_confidence || conf[size_t(j)] < min_confidence) continue;
    const cv::Vec2d x = point_at(posed, map.points[i].link, map.points[i].f);
    auto& c = cost[map.points[i].group];
    c.first += cv::norm(x - at[i]);
    c.second += cv::norm(x - at[size_t(j)]);
  }
  for (size_t i = 0; i < n; ++i) {
    const KeypointMap::Point& p = map.points[i];
    size_t src = i;
    if (p.mirror >= 0) {
      auto it = cost.find(p.group);
      if (it != cost.end() && it->second.second < it->second.first) src = size_t(p.mirror);
    }
    if (conf[src] < min_confidence) continue;
    out.push_back({p.link, p.f, at[src], conf[src]});
  }
  return out;
}

double keypoint_confidence(const KeypointMap& map, const std::vector<double>& det) {
  if (det.size() != size_t(3 * map.landmarks) || map.points.empty()) return 0.0;
  std::vector<double> c(map.points.size());
  for (size_t i = 0; i < c.size(); ++i) detected_point(map.points[i], det, &c[i]);
  std::nth_element(c.begin(), c.begin() + long(c.size() / 2), c.end());
  return c[c.size() / 2];
}

double keypoint_error(const Skeleton& sk, const std::vector<double>& state, const std::vector<Keypoint>& targets,
                      double sigma) {
  if (targets.empty()) return -1;
  const Posed posed = sk.forward(state);
  std::vector<double> d;
  for (const Keypoint& k : targets) d.push_back(cv::norm(point_at(posed, k.link, k.f) - k.at) / sigma);
  std::nth_element(d.begin(), d.begin() + long(d.size() / 2), d.end());
  return d[d.size() / 2];
}

double add_keypoint_term(const Skeleton& sk, const Posed& posed, const KeypointTerm& term, lm::NormalEquations& out) {
  if (!term.targets || term.targets->empty()) return 0.0;
  const int d = sk.dof();
  std::vector<int> column(static_cast<size_t>(d));
  std::vector<cv::Vec2d> derivative(static_cast<size_t>(d));
  double* H = out.hessian.data();
  double cost = 0;
  for (const Keypoint& k : *term.targets) {
    const double s = 1.0 / term.sigma;
    const cv::Vec2d r = (point_at(posed, k.link, k.f) - k.at) * s;
    double w;
    const double rho = huber_rho(r.dot(r), term.threshold, &w);
    const double scale = term.weight * k.weight;
    cost += scale * rho;
    w *= scale;
    const int count = sk.point_jacobian_columns(posed, k.link, k.f, 0.0, column.data(), derivative.data());
    for (int i = 0; i < count; ++i) {
      const cv::Vec2d Pi = derivative[size_t(i)] * s;
      out.gradient[column[size_t(i)]] += w * Pi.dot(r);
      for (int j = 0; j < count; ++j) {
        const int ci = column[size_t(i)], cj = column[size_t(j)];
        if (ci <= cj) H[ci + size_t(cj) * d] += w * Pi.dot(derivative[size_t(j)] * s);
      }
    }
  }
  return cost;
}

std::vector<double> fit_to_keypoints(const Skeleton& sk, const std::vector<Keypoint>& targets,
                                     const std::vector<double>& start, double sigma, double min_scale,
                                     double max_scale, double* cost_out) {
  const int d = sk.dof();
  const size_t n = sk.links.size();
  KeypointTerm term;
  term.targets = &targets;
  term.sigma = sigma;
  // A weak prior towards the start: the angles of links no target sees, the lengths near the start's.
  std::vector<double> inv(size_t(d), 1.0 / 3.0);
  inv[0] = inv[1] = 1.0 / 1000.0;
  for (size_t k = 2 + n; k < size_t(d); ++k) inv[k] = 1.0 / 0.5;
  auto evaluate = [&](const std::vector<double>& x, lm::NormalEquations& out) {
    double cost = add_keypoint_term(sk, sk.forward(x), term, out);
    double* H = out.hessian.data();
    for (int k = 0; k < d; ++k) {
      const double s = inv[size_t(k)], r = (x[size_t(k)] - start[size_t(k)]) * s;
      cost += r * r;
      out.gradient[k] += s * r;
      H[k + size_t(k) * d] += s * s;
    }
    out.cost = 0.5 * cost;
    return true;
  };
  lm::Options so;
  so.max_iterations = 50;
  std::vector<double> x = start;
  const lm::Summary summary = lm::solve(x, evaluate, so);
  bool finite = summary.usable;
  for (double v : x) finite = finite && std::isfinite(v);
  if (!finite) {
    if (cost_out) *cost_out = 1e300;
    return start;
  }
  sk.clamp_scales(x, min_scale, max_scale);
  if (cost_out) *cost_out = summary.final_cost;
  return x;
}

namespace {

// The skeleton posed straight from the targets, parents first: the root on a target at the torso's joint, and
// each link pointed from its joint (where its parent puts it) at its farthest target, scaled to reach it where
// it scales. Links no target lies along keep start's relative angle and scale. A start for fit_to_keypoints
// that is near the answer whatever the pose (a local fit from far away stops in the wrong minimum).
std::vector<double> pose_from_targets(const Skeleton& sk, const std::vector<Keypoint>& targets,
                                      const std::vector<double>& start, double min_scale, double max_scale) {
  const size_t n = sk.links.size();
  std::vector<double> x = start;
  for (const Keypoint& k : targets)
    if (k.link == 0 && k.f == 0) {
      x[0] = k.at[0];
      x[1] = k.at[1];
    }
  std::vector<double> absolute(n);
  for (size_t i = 0; i < n; ++i) {
    const Link& l = sk.links[i];
    const double parent = l.parent < 0 ? 0.0 : absolute[size_t(l.parent)];
    absolute[i] = parent + x[2 + i];
    const Keypoint* far = nullptr;
    for (const Keypoint& k : targets)
      if (k.link == int(i) && k.f > 0 && (!far || k.f > far->f)) far = &k;
    if (!far) continue;
    const cv::Vec2d joint = sk.forward(x).joint[i], d = far->at - joint;
    const double reach = cv::norm(d);
    if (reach < 1e-9) continue;
    absolute[i] = std::atan2(d[1], d[0]);
    x[2 + i] = std::remainder(absolute[i] - parent, 2 * 3.14159265358979323846);
    if (l.scale_index >= 0) x[2 + n + size_t(l.scale_index)] = std::clamp(reach / (far->f * l.length), min_scale, max_scale);
  }
  return x;
}

// The targets' robust cost at a state: the keypoint term's.
double targets_cost(const Skeleton& sk, const std::vector<double>& state, const std::vector<Keypoint>& targets,
                    double sigma) {
  KeypointTerm term;
  term.targets = &targets;
  term.sigma = sigma;
  lm::NormalEquations unused;
  unused.reset(sk.dof());
  return add_keypoint_term(sk, sk.forward(state), term, unused);
}

}  // namespace

std::vector<double> place_on_keypoints(const Skeleton& sk, const KeypointMap& map, const std::vector<double>& det,
                                       const std::vector<double>& start, double sigma, double min_scale,
                                       double max_scale, double min_confidence, std::vector<Keypoint>* targets_out) {
  const double kPi = 3.14159265358979323846;
  std::vector<double> best;
  double best_cost = 1e300;
  for (double turn : {0.0, kPi / 2, kPi, -kPi / 2}) {
    std::vector<double> s = start;
    s[2] += turn;
    std::vector<Keypoint> targets = keypoint_targets(sk, map, det, s, min_confidence);
    if (targets.size() < kKeypointsToPlace) continue;
    // Posed on the targets, which then decide their left-right swap against that pose, and posed again.
    s = pose_from_targets(sk, targets, s, min_scale, max_scale);
    targets = keypoint_targets(sk, map, det, s, min_confidence);
    s = pose_from_targets(sk, targets, s, min_scale, max_scale);
    std::vector<double> fitted = fit_to_keypoints(sk, targets, s, sigma, min_scale, max_scale);
    targets = keypoint_targets(sk, map, det, fitted, min_confidence);
    const double cost = targets_cost(sk, fitted, targets, sigma);
    if (cost < best_cost) {
      best_cost = cost;
      best = std::move(fitted);
      if (targets_out) *targets_out = targets;
    }
  }
  return best;
}

double size_from_keypoints(const Skeleton& sk, const KeypointMap& map, const std::vector<double>& det,
                           double min_confidence) {
  if (det.size() != size_t(3 * map.landmarks)) return 0.0;
  // Pairs whose rest distance does not depend on any angle: a link's joint and a point on that link.
  std::vector<double> ratios;
  for (const auto& a : map.points)
    for (const auto& b : map.points) {
      if (b.f <= 0) continue;
      const Link& l = sk.links[size_t(b.link)];
      const bool at_joint = (a.link == b.link && a.f == 0) ||
                            (a.link == l.parent && std::abs(a.f - l.along) < 1e-9 && l.across == 0);
      if (!at_joint) continue;
      double ca, cb;
      const cv::Vec2d pa = detected_point(a, det, &ca), pb = detected_point(b, det, &cb);
      if (!(ca >= min_confidence && cb >= min_confidence)) continue;
      const double rest = b.f * l.length;
      if (rest > 0) ratios.push_back(cv::norm(pb - pa) / rest);
    }
  if (ratios.size() < 4) return 0.0;
  // Foreshortening only shortens a link: the upper quartile of the ratios, not the largest (one bad point).
  std::sort(ratios.begin(), ratios.end());
  return ratios[size_t(0.75 * double(ratios.size() - 1) + 0.5)];
}

}  // namespace swg::figure
