// The figure tracker of paper 2.1: per-link appearance templates taken at an
// initial frame, the pose predicted at constant velocity and then fitted by
// non-linear least squares (Levenberg-Marquardt with Ceres' rules, least_squares.h; Huber loss per
// template sample), coarse to fine over blur levels, helped by differencing
// against the background as the previous frames saw it.
//
// The hard cases of the scaled-prismatic model are kept well posed by a weak
// prior towards the prediction (a textureless link's length, a link shrunk to
// nothing) and bounds on the length scales; a failed fit returns the
// prediction and says so, never NaN.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "nodes/common/keypoints.h"
#include "nodes/common/skeleton.h"

namespace swg::figure {

struct TrackOptions {
  int levels = 2;              // blur levels, coarse (sigma 2^(levels-1) px) to fine (none)
  int iterations = 10;         // Levenberg-Marquardt iterations per level at most
  double step = 3.0;           // px between template samples
  double huber = 1.345;        // robust loss threshold, in robust standard deviations
  std::string loss = "huber";  // huber, cauchy, or tukey (redescending: occluded samples stop counting)
  double background_weight = 2.0;  // cost of a template sample on background-coloured pixels
  double prior_position = 25.0, prior_angle = 0.6, prior_scale = 0.25;  // prior widths (px, rad, 1)
  double min_scale = 0.25, max_scale = 1.6;
  double saturation = 1.0;     // colour at or above this in any channel is clipped: not used
  double margin = 60.0;        // px around the predicted figure the fit may reach
  double search = 32.0;        // px of root translation searched exhaustively before the descent (large motion)
  double angle_search = 0.0;   // radians each link's angle is searched, parents first (fast limbs)
  double keypoint_sigma = 8.0;   // px: one unit of a detected keypoint's error
  double keypoint_weight = 20.0; // each detected keypoint counts as this many template samples
};

// Where a link's template samples sit: f along the link (0..1 of its scaled
// length), b across it (px). Fixed by the skeleton and the step, so a
// template atlas can be laid out as one block of rows per link.
struct Sample {
  int link;
  double f, b;
  int row, col;  // in the atlas
};
struct TemplateGrid {
  std::vector<Sample> samples;
  int width = 0, height = 0;  // atlas size
  static TemplateGrid make(const Skeleton& skeleton, double step);
};

// Colours of every sample at every blur level, and a weight (0: not usable).
struct Templates {
  std::vector<std::vector<cv::Vec3f>> colour;  // [level][sample]
  std::vector<float> weight;
};

// image: CV_32FC3 linear RGB, the whole frame.
Templates capture(const Skeleton& skeleton, const TemplateGrid& grid, const std::vector<double>& state,
                  const cv::Mat& image, const TrackOptions& opts);

struct TrackResult {
  std::vector<double> state;
  double residual = 0;   // median colour error of the usable samples at the result (linear RGB)
  double evidence = -1;  // mean figure evidence under the templates (0..1; -1 without a background)
  double usable = 0;     // fraction of the template samples that landed inside the frame
  double structure = 0;  // mean image gradient under the samples (0: nothing to fit on)
  bool solved = false;   // false: the solver failed and the prediction was kept
  int iterations = 0;
};

// The blurred planes of one frame that track() builds (one per region and blur), kept for another call on
// the same frame: a coupled group's later pass tracks the same frame against a new background. Safe to
// share between threads.
class FramePlanes;
std::shared_ptr<FramePlanes> make_frame_planes();

// background: CV_32FC4 premultiplied RGBA (A = 1 where ever seen), or empty. planes: the frame's, from an
// earlier call on this same image, or a fresh one (or null: none kept).
TrackResult track(const Skeleton& skeleton, const TemplateGrid& grid, const Templates& templates,
                  const cv::Mat& image, const cv::Mat& background, const std::vector<double>& predicted,
                  const TrackOptions& opts, FramePlanes* planes = nullptr,
                  const std::vector<Keypoint>* keypoints = nullptr);

// Initialisation from a mask (the DAVIS protocol: the first frame's mask is
// given): the skeleton fitted so that its capsules lie inside the mask and
// cover it (Ceres, from several starting poses, or from `start` when given),
// without any appearance. mask: CV_8U, nonzero on the figure.
std::vector<double> fit_to_mask(const Skeleton& skeleton, const cv::Mat& mask, const std::vector<double>* start,
                                const TrackOptions& opts, double* cost = nullptr);

// The coarse figure matte: every link's capsule (its width, round ends),
// antialiased, as a CV_32F image of `size` (values 0..1); `box` receives the covered pixels.
cv::Mat render_matte(const Skeleton& skeleton, const std::vector<double>& state, cv::Size size, cv::Rect* box);
// The same matte's pixels inside `box` only (what a data window holds), without the frame around it.
cv::Mat render_matte_window(const Skeleton& skeleton, const std::vector<double>& state, cv::Size size, cv::Rect* box);

}  // namespace swg::figure
