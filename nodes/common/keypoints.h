// A detector's 2-D keypoints (PoseDetect: BlazePose's 33 landmarks, x y confidence each) on a skeleton's
// points, for Track: the map file beside the skeleton (full19.blazepose.yaml) names, for each skeleton
// point (a link and a place along it), the landmarks whose mean it is, and which points swap with which
// when the person turns round (a 2-D skeleton's left and right are the image's, a detector's the person's).
#pragma once
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "nodes/common/least_squares.h"
#include "nodes/common/skeleton.h"

namespace swg::figure {

struct KeypointMap {
  struct Point {
    std::string name;
    int link = 0;
    double f = 0;                // along the link, 0..1 of its scaled length
    std::vector<int> landmarks;  // the point is their mean
    int mirror = -1;             // the point it trades places with when the person turns (-1: none)
    std::string group;           // points of one group swap together (arms, legs)
  };
  std::string model;
  int landmarks = 0;  // how many landmarks a detection holds
  std::vector<Point> points;

  // Reads a map file; throws std::runtime_error naming the file and the entry.
  static KeypointMap load(const std::string& path, const Skeleton& skeleton);
};

// The map file for a skeleton file and a model: <skeleton without .yaml>.<model>.yaml beside it ("" if none).
std::string find_keypoint_map(const std::string& skeleton_path, const std::string& model);

// A target for one skeleton point.
struct Keypoint {
  int link;
  double f;
  cv::Vec2d at;   // px
  double weight;  // the detector's confidence, 0..1
};

// The detection (x y confidence per landmark) as targets of the map's points: a point's position is its
// landmarks' mean, its confidence their least; each group is swapped left for right where that puts its
// targets nearer the skeleton at `state`. Points less confident than min_confidence are left out.
std::vector<Keypoint> keypoint_targets(const Skeleton& skeleton, const KeypointMap& map,
                                       const std::vector<double>& detection, const std::vector<double>& state,
                                       double min_confidence);

// How far the detection can be trusted for this skeleton: the median confidence of the map's points (0..1).
double keypoint_confidence(const KeypointMap& map, const std::vector<double>& detection);

// The median distance of the targets to their skeleton points at `state`, in units of sigma (-1: no targets).
double keypoint_error(const Skeleton& skeleton, const std::vector<double>& state, const std::vector<Keypoint>& targets,
                      double sigma);

// The targets' pull in a fit: each one's distance to its skeleton point, in units of sigma px, under a Huber
// loss, weighed by its confidence times `weight`.
struct KeypointTerm {
  const std::vector<Keypoint>* targets = nullptr;
  double sigma = 8;      // px: one unit of a keypoint's error
  double weight = 1;     // each keypoint counts as this many residual blocks
  double threshold = 2;  // the Huber loss's threshold, in sigma
};
// Adds the term at the posed state to the normal equations (gradient and the Hessian's upper triangle) and
// returns its robust cost, sum of weight x rho(|r|^2), not halved.
double add_keypoint_term(const Skeleton& skeleton, const Posed& posed, const KeypointTerm& term,
                         lm::NormalEquations& out);

// How many targets a frame needs for them to place the figure on their own (start the fit there).
constexpr size_t kKeypointsToPlace = 6;

// The state that best puts the skeleton's points on the targets, from `start` (a weak prior towards it holds
// what the targets do not see); scales kept within [min_scale, max_scale]. `cost`: the fit's, if asked.
std::vector<double> fit_to_keypoints(const Skeleton& skeleton, const std::vector<Keypoint>& targets,
                                     const std::vector<double>& start, double sigma, double min_scale,
                                     double max_scale, double* cost = nullptr);
// The figure placed on a detection from nothing but a rough start (where the tracker (re)starts): the best
// fit from the start turned by 0, 90, 180 and 270 degrees (a dancer on his head), each turn deciding the
// left-right swap anew; empty where no turn has kKeypointsToPlace confident targets. `targets`: those of the
// best fit, if asked.
std::vector<double> place_on_keypoints(const Skeleton& skeleton, const KeypointMap& map,
                                       const std::vector<double>& detection, const std::vector<double>& start,
                                       double sigma, double min_scale, double max_scale, double min_confidence,
                                       std::vector<Keypoint>* targets = nullptr);

// The skeleton's size relative to its file from keypoints (the lengths that foreshorten least): 0 where the
// detection cannot tell (too few confident points).
double size_from_keypoints(const Skeleton& unit_skeleton, const KeypointMap& map, const std::vector<double>& detection,
                           double min_confidence);

}  // namespace swg::figure
