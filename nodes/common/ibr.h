// Image-based rendering of layers (paper section 3): the pair geometry of a layer's base representation,
// the trilinear (trifocal) tensor of the reference pair and a virtual camera, and point-line-point
// transfer of every pixel into the virtual view with a depth buffer.
//
// Conventions, used by every IBR node:
// - A layer is an Image with channels R G B A Z (and optionally L, a layer id): Z is the depth along the
//   reference camera's optical axis (scene units, > 0 and finite); pixels with A = 0 or a Z that is not
//   positive and finite are not transferred.
// - Pinhole cameras with square pixels; pixel (x, y) has its centre at (x + 0.5, y + 0.5); the principal
//   point is the centre of the format unless given.
// - Reference camera coordinates: x right, y down, z forward. A view's pose maps reference coordinates to
//   the view's: X_view = R X_ref + t.
#pragma once
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "graph/value.h"

namespace swg::ibr {

struct Camera {
  double focal = 0;  // pixels
  double cx = 0, cy = 0;
  cv::Matx33d K() const { return {focal, 0, cx, 0, focal, cy, 0, 0, 1}; }
};

// The centre of a width x height format; focal <= 0 picks a 50-degree horizontal field of view.
Camera camera_for(int width, int height, double focal);

struct Pose {
  cv::Matx33d R = cv::Matx33d::eye();
  cv::Vec3d t{0, 0, 0};
};

// A virtual camera as a compositor gives it: [tx ty tz rx ry rz], the camera's centre in reference
// coordinates (scene units) and its tilt (about x), pan (about y) and roll (about z) in degrees, applied
// roll, then tilt, then pan (the camera's rotation in the reference frame is Ry * Rx * Rz).
Pose pose_of(const std::vector<double>& camera);

// The trilinear tensor T_i^{jk} of the cameras [I | 0], P2 and P3 (all in pixels; P1's K folded into P2 and P3).
struct Tensor {
  double T[3][3][3];
};
Tensor trifocal_tensor(const cv::Matx34d& P2, const cv::Matx34d& P3);
// Point-line-point transfer: x3^k = x1^i l2_j T_i^{jk}, for l2 any line through x1's match in view 2.
cv::Vec3d transfer(const Tensor& T, const cv::Vec3d& x1, const cv::Vec3d& l2);
// The line through x2 perpendicular to the epipolar line (the paper's choice: it is the epipolar line of
// no point of view 3 unless x1 sits on the epipole, where the point is on the baseline and unknowable).
cv::Vec3d perpendicular_line(const cv::Vec3d& epipolar_line, const cv::Vec2d& x2);

// A layer's base representation (paper 3.2): the reference camera and a second reference view related by
// X_2 = R X_1 + t. Measured from correspondences, t has unit length (the pair's baseline is the unit of the
// virtual camera's translation); a layer with depth gets a synthetic second view one unit to the right.
struct PairGeometry {
  std::string model = "depth";       // "depth", "fundamental", "homography" (planar scene or pure rotation)
  std::string focal_source = "given";  // "given", "estimated" (Bougnoux), "default" (no estimate possible)
  Camera camera;
  cv::Matx33d F = cv::Matx33d::zeros(), H = cv::Matx33d::eye();  // pixels, x2' F x1 = 0, x2 ~ H x1
  Pose second;
  cv::Vec3d plane_normal{0, 0, 1};  // homography model: n' X_1 = plane_distance (0: at infinity, rotation)
  double plane_distance = 0;
  double gric_f = 0, gric_h = 0, sigma = 0;
  int samples = 0, inliers = 0;
};

// The pair of a layer with depth: the second view one unit to the right (model "depth").
PairGeometry depth_pair(const Camera& camera);

struct PairOptions {
  double focal = 0;         // > 0: given; else estimated from F (Bougnoux), or camera_for's default
  double threshold = 1.0;   // px: RANSAC inlier distance
  int stride = 8;           // one correspondence per stride x stride block (neighbours are not independent)
  double min_parallax = 1e-3;  // radians: rays closer than this to parallel give no depth
};

// From dense correspondences: `flow` CV_32FC2, the second view's position minus the reference pixel's
// (NaN where unknown). F by RANSAC then Hartley-normalised 8-point on the inliers, H likewise, Torr's GRIC
// to choose, the focal length, and the second view's pose. Throws std::invalid_argument with the reason
// when there are too few correspondences.
PairGeometry estimate_pair(const cv::Mat& flow, int width, int height, const PairOptions& options);

// Per-pixel depth in the reference camera triangulated from the pair (0 where unknown, behind either
// camera or too close to the baseline), CV_32F.
cv::Mat depth_from_pair(const PairGeometry& pair, const cv::Mat& flow, double min_parallax);

// Forward-maps a layer from its reference camera into a view of width x height seen through the same
// intrinsics, by trifocal transfer with a depth buffer (nearest surface wins; ties go to the lower source
// index, so the result does not depend on thread count). Channels of the result: R G B A Z L sx sy, where
// Z is the depth in the view, L the layer id (0 without an L channel) and (sx, sy) the source pixel's
// centre in the layer; pixels nothing landed on (holes) are all zero.
Image render_view(const Image& layer, const Camera& camera, const Pose& view, int width, int height);
// A view and what the layer's hidden pixels (LayerMerge.hidden: R G B A Z [L]) expose in it: `exposed` holds
// hidden pixels only where `image` has a hole, nearest first, over the bounding box of those (the paper's
// exposure pass, depth compared at the holes only); same channels.
struct Views {
  Image image, exposed;
};
Views render_views(const Image& layer, const Image* hidden, const Camera& camera, const Pose& view, int width,
                   int height);
Views render_views(const Image& layer, const Image* hidden, const PairGeometry& pair, const cv::Mat& flow,
                   const Pose& view, int width, int height);

// The same through a measured pair: each pixel's match from `flow` (NaN: not transferred), its depth from
// the layer's Z or, without one, triangulated; the homography model transfers through the plane.
Image render_view(const Image& layer, const PairGeometry& pair, const cv::Mat& flow, const Pose& view, int width,
                  int height);

}  // namespace swg::ibr
