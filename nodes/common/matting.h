// MattePrior's maths (paper section 2.2, equation 1): the probability that a pixel is the figure, given
// the tracker's template shape and the pixel's difference to the reconstructed background. Everything
// is a log-likelihood ratio added to the prior's logit and squashed by a stable sigmoid, so saturated or
// never-seen pixels (ratio 0) leave the prior alone, and priors of exactly 0 or 1 stay exactly 0 or 1.
#pragma once
#include <cmath>
#include <string>

#include <opencv2/core.hpp>

namespace swg::matting {

struct PriorOptions {
  double blur = 3.0;            // px: the prior's Gaussian blur at full tracker confidence
  double max_blur = 12.0;       // px: its blur at zero confidence
  bool colour = true;           // differences in linear RGB (true) or in luminance
  double noise = 0.0;           // the background noise sigma; 0: estimated, 1.4826 x MAD
  double figure_sure = 0.8;     // the figure's colour model learns where the prior is at least this
  bool encoded = false;         // differences and colours in the sRGB encoding (true) or linear
  bool isotropic_noise = false; // estimated: one sigma from the difference's length (not each channel's MAD)
  double min_noise = 0.002;     // floor on sigma (a noise-free synthetic clip has MAD 0)
  std::string figure_model = "constant";  // "constant" or "colour" (a histogram of the figure's colours)
  double figure_spread = 1.0;   // constant model: differences are uniform over [-spread, spread] per channel
  double saturation = 0.995;    // a channel at or above this (in the frame or the background) is clipped
  double sure = 0.9;            // the colour models learn from pixels whose prior is this sure
  int shift = 0;                // px: the background is matched within this (registration error at edges)
  // The figure's colours at a frame where its matte is known (the user's key): linear RGB CV_32FC3 and its
  // matte CV_32F, mixed into the figure's colour model with this weight (empty: not used).
  cv::Mat reference_image, reference_matte;
  double reference_weight = 1.0;
};

// What the estimate found, for the node's outputs and the benchmark.
struct PriorSummary {
  double sigma = 0;       // background noise sigma used (mean over channels)
  int noise_samples = 0;  // pixels it was estimated from
  double blur = 0;        // the blur applied, px
  int evidence = 0;       // pixels where the frame had a say (not clipped, background seen)
};

// The blur width for a tracker confidence in [0, 1] (NaN or missing: 1).
double blur_for_confidence(const PriorOptions& o, double confidence);
// A tracker's confidence as a weight: clamped to 0..1, and 1 where it is not a number (nothing to go by).
double confidence_weight(double confidence);

// The figure prior p(figure | X): `shape` (CV_32F, the template matte, 0..1) blurred by `blur` px.
cv::Mat shape_prior(const cv::Mat& shape, double blur);
// Two independent sayings that a pixel is the figure, either enough: 1 - (1 - a prior)(1 - b segmentation),
// the segmentation clipped to 0..1 (NaN: 0), each weighed by its confidence: b = the segmentation's, a = 1 -
// b (1 - the shape's), so a confident segmentation lets a doubtful shape count for less and an absent one
// leaves the shape as it is. Both CV_32F of one size.
cv::Mat union_prior(const cv::Mat& prior, double prior_confidence, const cv::Mat& segmentation,
                    double segmentation_confidence);

// The prior a matte carried from the previous frame gives (Propagate.matte, CV_32F 0..1): the carried matte
// spread by a Gaussian of `spread` x the square root of its area (how far the figure may have moved where the
// flow is wrong), never below the carried matte itself, times `weight`.
cv::Mat carried_prior(const cv::Mat& carried, double spread, double weight);
// Either says figure: 1 - (1 - a)(1 - b), in place into `a` (both CV_32F of one size).
void unite(cv::Mat& a, const cv::Mat& b);

// Per-pixel log p(I' | figure) - log p(I' | background) (CV_32F). `image` CV_32FC3 linear RGB;
// `background` CV_32FC4 premultiplied RGBA (A = 1 where ever seen) or empty (then only the colour
// models speak, or nothing). Pixels with no evidence get 0. `prior` picks the pixels the noise level
// and the colour models learn from. With the colour model, "not the figure" is the background or, in the
// proportion the background fails to explain the pixels the prior calls background, the colours of those
// pixels (a bystander, a moving crowd); where the background was never seen it is the colours the prior
// calls background.
cv::Mat log_likelihood_ratio(const cv::Mat& image, const cv::Mat& background, const cv::Mat& prior,
                             const PriorOptions& o, PriorSummary* summary = nullptr);

// Per-pixel evidence against the figure from each pixel's independent motion m (px, CV_32F: Motion.residual;
// NaN where not measured): min(0, log p(m | figure) - log p(m | not)), both distributions learned at this
// frame as histograms of log m where the priors are sure: the figure's where `figure_prior` is at least
// o.figure_sure, 2 px in from that region's edge (where `prior` is, if that is too few pixels), the rest's
// where `prior` is at most 1 - o.sure, near the figure. So the term says only what this frame's motion
// tells apart: nothing where the figure stands still or moves as the background does. Only evidence
// against: dense flow carries a moving edge's motion some pixels out into the still background beside it,
// so "moved unlike the background" is no sign of the figure there, while "moved as the background did" is
// a sign of the background. 0 where not measured, everywhere if either side has too few pixels. Added to
// log_likelihood_ratio's (the two taken as independent evidence).
cv::Mat motion_log_likelihood_ratio(const cv::Mat& motion, const cv::Mat& figure_prior, const cv::Mat& prior,
                                    const PriorOptions& o);

// A region's edge decided by coverage (in place; region CV_8U 0 / 255, rgb CV_32FC3 linear, background CV_32FC4
// premultiplied with A = 1 where seen, or empty; one size): each pixel within `band` px of the region's
// boundary is in the region where its colour is at least half the way from the background's colour B to the
// figure's F, alpha = (I - B).(F - B) / |F - B|^2 >= 1/2. F is the mean colour of the region more than `band`
// px inside, B the registered background where seen, else the mean of the rest more than `band` px outside,
// both means Gaussian-weighted over 1.5 x band px. A threshold on "unlike the background" takes in every
// pixel the figure's edge touches (blur, a JPEG's chroma), so a matte so made sits about a pixel outside the
// figure's edge; coverage puts the edge where the figure covers half the pixel. Where F and B are alike,
// or either has no pixels near, a pixel is left as it was.
void decide_edge_by_coverage(cv::Mat& region, const cv::Mat& rgb, const cv::Mat& background, int band);

// sigmoid(logit(prior) + llr), exact at prior 0 and 1, finite for any finite llr (CV_32F).
cv::Mat posterior(const cv::Mat& prior, const cv::Mat& llr);

// 1 / (1 + e^-x) without overflow for any x.
inline double sigmoid(double x) { return x >= 0 ? 1 / (1 + std::exp(-x)) : std::exp(x) / (1 + std::exp(x)); }

// One pixel of the above: the stable form both MattePrior and SplineRefine use.
inline double posterior(double prior, double llr) {
  if (!(prior > 0)) return 0.0;
  if (!(prior < 1)) return 1.0;
  // prior / (prior + (1 - prior) e^-llr), written so that the exponential never overflows.
  if (llr >= 0) return prior / (prior + (1 - prior) * std::exp(-llr));
  const double e = std::exp(llr);
  return prior * e / (prior * e + (1 - prior));
}

}  // namespace swg::matting
