#include "nodes/common/skeleton.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <stdexcept>

#include <yaml-cpp/yaml.h>

namespace swg::figure {

namespace {
constexpr double kPi = 3.14159265358979323846;
double wrap(double a) { return std::remainder(a, 2 * kPi); }  // to [-pi, pi]
cv::Vec2d unit(double angle) { return {std::cos(angle), std::sin(angle)}; }
cv::Vec2d normal(const cv::Vec2d& d) { return {-d[1], d[0]}; }
std::mutex dir_mutex;
std::string& skeleton_dir() {
  static std::string dir;
  return dir;
}
}  // namespace

void set_skeleton_dir(const std::string& dir) {
  std::lock_guard<std::mutex> lock(dir_mutex);
  skeleton_dir() = dir;
}

std::string find_skeleton(const std::string& base_dir, const std::string& name) {
  namespace fs = std::filesystem;
  if (name.empty()) return "";
  fs::path p(name);
  if (p.is_relative() && !base_dir.empty()) p = fs::path(base_dir) / p;
  if (fs::is_regular_file(p)) return p.string();
  std::lock_guard<std::mutex> lock(dir_mutex);
  if (name.find('/') == std::string::npos && !skeleton_dir().empty()) {
    fs::path q = fs::path(skeleton_dir()) / (name + ".yaml");
    if (fs::is_regular_file(q)) return q.string();
  }
  return "";
}

namespace {

// The file's text as parsed last, per path and size: Track loads its skeleton on every frame and pass, and
// parsing the YAML cost more than a millisecond each time. Keyed by the text itself, so an edited file is
// parsed again.
struct ParsedSkeleton {
  std::string text;
  Skeleton skeleton;
};
std::mutex parsed_mutex;
void require_positive_size(const std::string& path, double size) {  // (before the memo: NaN keys no map)
  if (!(size > 0) || !std::isfinite(size)) throw std::runtime_error(path + ": the figure size must be positive");
}
std::map<std::pair<std::string, double>, ParsedSkeleton>& parsed_skeletons() {
  static std::map<std::pair<std::string, double>, ParsedSkeleton> parsed;
  return parsed;
}

}  // namespace

Skeleton Skeleton::load(const std::string& path, double size) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream read;
  read << in.rdbuf();
  if (!in) throw std::runtime_error(path + ": cannot be read");
  require_positive_size(path, size);
  std::string text = read.str();
  const std::pair<std::string, double> key{path, size};
  {
    std::lock_guard<std::mutex> lock(parsed_mutex);
    const auto it = parsed_skeletons().find(key);
    if (it != parsed_skeletons().end() && it->second.text == text) return it->second.skeleton;
  }
  Skeleton s = parse(path, text, size);
  std::lock_guard<std::mutex> lock(parsed_mutex);
  parsed_skeletons()[key] = {std::move(text), s};
  return s;
}

Skeleton Skeleton::parse(const std::string& path, const std::string& text, double size) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(path + ": " + e.what());
  }
  require_positive_size(path, size);
  Skeleton s;
  s.name = root["name"] ? root["name"].as<std::string>() : path;
  const YAML::Node links = root["links"];
  if (!links || !links.IsSequence() || links.size() == 0) throw std::runtime_error(path + ": no links");
  for (const auto& l : links) {
    Link k;
    try {
      k.name = l["name"].as<std::string>();
      if (l["parent"] && !l["parent"].IsNull()) {
        const std::string parent = l["parent"].as<std::string>();
        for (size_t i = 0; i < s.links.size(); ++i)
          if (s.links[i].name == parent) k.parent = int(i);
        if (k.parent < 0) throw std::runtime_error("its parent '" + parent + "' is not an earlier link");
      } else if (!s.links.empty()) {
        throw std::runtime_error("only the first link may be the root");
      }
      if (l["attach"]) {
        k.along = l["attach"][0].as<double>();
        k.across = l["attach"][1].as<double>() * size;
      }
      k.length = l["length"].as<double>() * size;
      k.width = l["width"].as<double>() * size;
      k.angle = l["angle"] ? l["angle"].as<double>() * kPi / 180 : 0.0;
      if (l["scalable"] && l["scalable"].as<bool>()) k.scale_index = s.n_scales++;
    } catch (const std::exception& e) {
      throw std::runtime_error(path + ": link '" + k.name + "': " + e.what());
    }
    if (!(k.length >= 1) || !(k.width >= 1))
      throw std::runtime_error(path + ": link '" + k.name + "': length and width must be at least 1 px");
    s.links.push_back(k);
  }
  return s;
}

std::vector<double> Skeleton::rest_state(double x, double y) const {
  std::vector<double> s(size_t(dof()), 1.0);
  s[0] = x;
  s[1] = y;
  for (size_t i = 0; i < links.size(); ++i) s[2 + i] = links[i].angle;
  return s;
}

Posed Skeleton::forward(const std::vector<double>& state) const {
  const size_t n = links.size();
  Posed p;
  p.joint.resize(n);
  p.direction.resize(n);
  p.length.resize(n);
  std::vector<double> absolute(n);
  for (size_t i = 0; i < n; ++i) {
    const Link& l = links[i];
    const double scale = l.scale_index >= 0 ? state[2 + n + size_t(l.scale_index)] : 1.0;
    p.length[i] = l.length * scale;
    if (l.parent < 0) {
      p.joint[i] = {state[0], state[1]};
      absolute[i] = state[2 + i];
    } else {
      const int q = l.parent;
      p.joint[i] = p.joint[q] + p.direction[q] * (p.length[q] * l.along) + normal(p.direction[q]) * l.across;
      absolute[i] = absolute[q] + state[2 + i];
    }
    p.direction[i] = unit(absolute[i]);
  }
  return p;
}

std::vector<double> Skeleton::endpoints(const std::vector<double>& state) const {
  const Posed p = forward(state);
  std::vector<double> out;
  out.reserve(links.size() * 4);
  for (size_t i = 0; i < links.size(); ++i) {
    const cv::Vec2d e = p.end(int(i));
    out.insert(out.end(), {p.joint[i][0], p.joint[i][1], e[0], e[1]});
  }
  return out;
}

std::vector<double> Skeleton::state_from_endpoints(const std::vector<double>& pose) const {
  const size_t n = links.size();
  if (pose.size() != 4 * n)
    throw std::runtime_error("a pose of skeleton '" + name + "' has " + std::to_string(4 * n) +
                             " numbers (x0 y0 x1 y1 per link), not " + std::to_string(pose.size()));
  std::vector<double> s = rest_state(pose[0], pose[1]);
  std::vector<double> absolute(n);
  for (size_t i = 0; i < n; ++i) {
    const Link& l = links[i];
    const double dx = pose[4 * i + 2] - pose[4 * i], dy = pose[4 * i + 3] - pose[4 * i + 1];
    const double len = std::hypot(dx, dy);
    const double parent_dir = l.parent < 0 ? 0.0 : absolute[size_t(l.parent)];
    // A zero-length link has no direction: it keeps its rest angle.
    const double dir = len > 1e-6 ? std::atan2(dy, dx) : parent_dir + l.angle;
    // The relative angle nearest the rest angle (so velocities never jump by 2 pi).
    s[2 + i] = l.angle + wrap(dir - parent_dir - l.angle);
    absolute[i] = parent_dir + s[2 + i];
    if (l.scale_index >= 0) s[2 + n + size_t(l.scale_index)] = len / l.length;
  }
  return s;
}

int Skeleton::point_jacobian_columns(const Posed& posed, int link, double f, double b, int* column,
                                     cv::Vec2d* derivative) const {
  const size_t n = links.size();
  const cv::Vec2d x = posed.joint[link] + posed.direction[link] * (f * posed.length[link]) +
                      normal(posed.direction[link]) * b;
  int count = 0;
  auto put = [&](size_t k, const cv::Vec2d& g) {
    column[count] = int(k);
    derivative[count++] = g;
  };
  put(0, {1, 0});
  put(1, {0, 1});
  const Link& own = links[size_t(link)];
  if (own.scale_index >= 0) put(2 + n + size_t(own.scale_index), posed.direction[link] * (f * own.length));
  // Each link on the chain to the root rotates x about its joint; each ancestor's
  // length moves the child on the chain along the ancestor's direction.
  int child = -1;
  for (int j = link; j >= 0; child = j, j = links[size_t(j)].parent) {
    const cv::Vec2d r = x - posed.joint[j];
    put(2 + size_t(j), {-r[1], r[0]});
    const Link& lj = links[size_t(j)];
    if (child >= 0 && lj.scale_index >= 0)
      put(2 + n + size_t(lj.scale_index), posed.direction[j] * (lj.length * links[size_t(child)].along));
  }
  return count;
}

void Skeleton::point_jacobian(const Posed& posed, int link, double f, double b, double* out) const {
  const int d = dof();
  std::fill(out, out + 2 * d, 0.0);
  std::vector<int> column(static_cast<size_t>(d));  // (at most dof() columns: each once)
  std::vector<cv::Vec2d> derivative(column.size());
  const int count = point_jacobian_columns(posed, link, f, b, column.data(), derivative.data());
  for (int k = 0; k < count; ++k) {
    out[column[size_t(k)]] = derivative[size_t(k)][0];
    out[d + column[size_t(k)]] = derivative[size_t(k)][1];
  }
}

void Skeleton::clamp_scales(std::vector<double>& state, double lo, double hi) const {
  const size_t n = links.size();
  for (const Link& l : links)
    if (l.scale_index >= 0) {
      double& s = state[2 + n + size_t(l.scale_index)];
      s = std::clamp(s, lo, hi);
    }
}

}  // namespace swg::figure
