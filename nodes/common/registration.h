// Direct (intensity-based) planar registration: coarse to fine over a
// pyramid, inverse-compositional Gauss-Newton with a robust (Huber) loss by
// iteratively reweighted least squares, for four motion models, and Torr's
// GRIC to pick the simplest model the evidence supports.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace swg::registration {

enum class Model { Translation = 0, Similarity = 1, Affine = 2, Homography = 3 };
const char* model_name(Model m);
bool parse_model(const std::string& name, Model& out);
int parameter_count(Model m);

struct Options {
  int levels = 4;            // pyramid levels (1 = full resolution only)
  int iterations = 12;       // Gauss-Newton steps per level at most
  double huber = 1.345;      // Huber threshold in robust standard deviations
  double tolerance = 1e-3;   // stop when the update moves the image corners by less (px at that level)
  int finest_stride = 4;     // one sample per n x n block at full resolution (strongest gradient), n/2 a
                             // level coarser, and so on down to every pixel; the final score on an n-grid
  double blur = 1.0;         // Gaussian sigma (px) applied at full resolution before anything else
  int finest_level = 0;      // the finest level fitted (1: stop at half resolution, where a later fit refines);
                             // the result is still scored at full resolution
  bool score = true;         // false: not scored (sigma, inliers, gric stay 0; usable counts the last step's
                             // samples): for a fit whose score nothing reads (register_auto always scores)
};

struct Result {
  cv::Matx33d H = cv::Matx33d::eye();  // current-frame pixel -> reference pixel
  Model model = Model::Translation;
  double sigma = 0;        // robust residual scale (intensity units)
  double inliers = 0;      // fraction of usable pixels with full weight
  double gric = 0;         // Torr's GRIC at full resolution (lower is better)
  double effective_samples = 0;  // pixels corrected for their correlation
  int usable = 0;          // pixels that took part (of the final score's grid)
  double usable_fraction = 0;  // of that grid's pixels in the frame: what the masks and the motion left
  int steps = 0;           // Gauss-Newton steps taken, all levels
  bool converged = false;
};

// Register `current` onto `reference` (both CV_32F single channel, same size).
// Masks are CV_8U, non-zero where a pixel may be used (null: every pixel).
Result register_images(const cv::Mat& reference, const cv::Mat& reference_mask, const cv::Mat& current,
                       const cv::Mat& current_mask, Model model, const cv::Matx33d& initial, const Options& opts);

// Every model from the simplest, each starting from the one before; the lowest GRIC wins.
Result register_auto(const cv::Mat& reference, const cv::Mat& reference_mask, const cv::Mat& current,
                     const cv::Mat& current_mask, const cv::Matx33d& initial, const Options& opts,
                     std::vector<Result>* all = nullptr);

// The part of the registration's pyramid that does not depend on the current frame's mask: both images
// blurred and reduced over opts.levels levels, the reference mask's levels, the current frame's gradients.
// A coupled group's passes over one frame (a new figure mask each) prepare it once and register on it with
// each mask; the results are those of the calls above with the same arguments.
struct PreparedImages;
std::shared_ptr<const PreparedImages> prepare_images(const cv::Mat& reference, const cv::Mat& reference_mask,
                                                     const cv::Mat& current, const Options& opts);
int prepared_levels(const PreparedImages& prepared);
// On the first min(opts.levels, prepared_levels) levels of the prepared images.
Result register_images(const PreparedImages& prepared, const cv::Mat& current_mask, Model model,
                       const cv::Matx33d& initial, const Options& opts);
Result register_auto(const PreparedImages& prepared, const cv::Mat& current_mask, const cv::Matx33d& initial,
                     const Options& opts, std::vector<Result>* all = nullptr);

// Why a motion between consecutive video frames (this frame's pixels -> the previous frame's, w x h) cannot
// be a camera's, whatever the clip, or null: not finite; folding the frame (behind the camera, or its
// corners' quadrilateral turned over); a corner more than a quarter of the diagonal from where
// `previous_motion` (the previous frame's) puts it; a local scale at the centre, or the perspective
// divisor at a corner, outside [0.8, 1.25].
const char* implausible(const cv::Matx33d& motion, const cv::Matx33d& previous_motion, int w, int h);

// How well a motion explains the frame, measured as the final score measures it (on the full-resolution
// grid, thinned to about 8192 samples; the exposure fitted): what a fit's answer is judged by before use.
struct Evidence {
  int usable = 0;     // grid samples that land on seen reference pixels
  double sigma = 0;   // the residuals' robust standard deviation
  double spread = 0;  // the frame's own intensities' robust standard deviation at those samples
  // sigma / spread: about 1 where the motion explains nothing of the frame (an unrelated image, or a
  // blank one), small where it explains most of it; infinite with too few samples to say.
  double unexplained() const;
};
// The evidence for each motion in Hs on the prepared images with the current frame's mask, on the grid
// samples that every one of them can use (so that they are compared on the same pixels: a motion that
// reaches a few more, worse, pixels at the edge of what was seen is not judged worse for it).
std::vector<Evidence> evidence(const PreparedImages& prepared, const cv::Mat& current_mask,
                               const std::vector<cv::Matx33d>& Hs);

}  // namespace swg::registration
