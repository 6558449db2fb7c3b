// The 2-D scaled-prismatic figure (paper 2.1) for the tracker: links rotate
// about their joints in the image plane and change length along their axis.
// The same model as python/swgraph/skeleton.py (the synthetic scenes draw
// with that one; tests/python/test_track.py checks the two agree).
//
// State vector: [root x, root y, one angle per link (radians, relative to its
// parent; the root's absolute), one length scale per scalable link].
// A pose as it travels between nodes and files: every link's start and end
// point in pixels, x0 y0 x1 y1 per link (Floats of 4 x links).
#pragma once
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace swg::figure {

struct Link {
  std::string name;
  int parent = -1;           // index, -1 for the root
  double along = 0, across = 0;  // joint position in the parent's frame: along in parent lengths, across in px
  double length = 0, width = 0;  // rest length and template width, px
  double angle = 0;              // rest angle, radians, relative to the parent
  int scale_index = -1;          // index of its scale in the state, -1 if not scalable
};

// Forward kinematics of one state: per link its joint, unit direction and scaled length.
struct Posed {
  std::vector<cv::Vec2d> joint, direction;
  std::vector<double> length;
  cv::Vec2d end(int i) const { return joint[i] + direction[i] * length[i]; }
};

// Where skeletons named without a path are found (the Python package sets its
// skeletons folder on import). find_skeleton resolves a name or a path
// relative to base_dir; it returns "" when there is no such file.
void set_skeleton_dir(const std::string& dir);
std::string find_skeleton(const std::string& base_dir, const std::string& name_or_path);

class Skeleton {
 public:
  // Reads a skeleton file (YAML, as python/swgraph/skeletons/full19.yaml), scaling every
  // length and width by `size`. Throws std::runtime_error naming the file and link.
  static Skeleton load(const std::string& path, double size = 1.0);
  // The same from the file's text (`path` names it in errors).
  static Skeleton parse(const std::string& path, const std::string& text, double size = 1.0);

  std::string name;
  std::vector<Link> links;
  int n_scales = 0;

  int dof() const { return 2 + int(links.size()) + n_scales; }
  int angle_index(int link) const { return 2 + link; }
  std::vector<double> rest_state(double x, double y) const;
  Posed forward(const std::vector<double>& state) const;
  // Pose <-> state. A pose's lengths and directions define the state directly (links
  // that do not scale keep scale 1); the children's start points follow from their parents.
  std::vector<double> endpoints(const std::vector<double>& state) const;
  std::vector<double> state_from_endpoints(const std::vector<double>& pose) const;
  // d(point)/d(state) for a point rigidly attached to link i (x = joint + dir*(f*len) + normal*b),
  // written into the 2 x dof row-major block `out`.
  void point_jacobian(const Posed& posed, int link, double f, double b, double* out) const;
  // The same derivative by its nonzero columns (the root's translation and the angles and scales on the
  // link's chain, each column once): writes at most dof() of them and returns how many.
  int point_jacobian_columns(const Posed& posed, int link, double f, double b, int* column,
                             cv::Vec2d* derivative) const;
  // Every length scale of `state` clamped into [lo, hi].
  void clamp_scales(std::vector<double>& state, double lo, double hi) const;
};

}  // namespace swg::figure
