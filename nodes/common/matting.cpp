#include "nodes/common/matting.h"

#include <algorithm>
#include <array>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "nodes/common/color.h"
#include "nodes/common/pixels.h"

namespace swg::matting {

namespace {

constexpr double kLlrLimit = 50.0;  // |llr| beyond this changes no float alpha; keeps everything finite

float luminance(const cv::Vec3f& c) { return color::luminance(c[0], c[1], c[2]); }

bool clipped(const cv::Vec3f& c, double saturation) {
  for (int k = 0; k < 3; ++k)
    if (!std::isfinite(c[k]) || c[k] >= saturation) return true;
  return false;
}

double median_abs_deviation(std::vector<float>& v) {
  if (v.empty()) return 0;
  auto mid = v.begin() + std::ptrdiff_t(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  const float med = *mid;
  for (float& x : v) x = std::abs(x - med);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// A colour histogram with bins even in sqrt(linear) (dark colours are not crowded into one bin), as a
// density over linear RGB (or luminance), so that it compares with the Gaussian background model.
class ColourDensity {
 public:
  explicit ColourDensity(bool colour) : colour_(colour), bins_(colour ? 16 : 64),
      counts_(size_t(colour ? 16 * 16 * 16 : 64), 0.0) {}
  void add(const cv::Vec3f& c) { counts_[index(c)] += 1; total_ += 1; }
  double samples() const { return total_; }
  // After the last add: every bin's log density, so that a lookup costs no log.
  void finish() {
    log_density_.resize(counts_.size());
    for (size_t i = 0; i < counts_.size(); ++i) log_density_[i] = bin_log_density(i);
  }
  double log_density(const cv::Vec3f& c) const { return log_density_[index(c)]; }

 private:
  int bin(float v) const { return std::min(bins_ - 1, int(bins_ * std::sqrt(std::clamp(v, 0.0f, 1.0f)))); }
  double bin_log_density(size_t i) const {
    const double pseudo = 0.1;  // per bin: a colour never seen is unlikely, not impossible
    const double p = (counts_[i] + pseudo) / (total_ + pseudo * double(counts_.size()));
    double log_volume = 0;
    const int dims = colour_ ? 3 : 1;
    for (int d = 0; d < dims; ++d) {
      const int k = int(i % size_t(bins_));
      i /= size_t(bins_);
      log_volume += std::log((2.0 * k + 1) / (double(bins_) * bins_));  // ((k+1)^2 - k^2) / bins^2
    }
    return std::log(p) - log_volume;
  }
  size_t index(const cv::Vec3f& c) const {
    if (!colour_) return size_t(bin(luminance(c)));
    return size_t(bin(c[0])) + size_t(bins_) * (size_t(bin(c[1])) + size_t(bins_) * size_t(bin(c[2])));
  }
  bool colour_;
  int bins_;
  std::vector<double> counts_, log_density_;
  double total_ = 0;
};

}  // namespace

double blur_for_confidence(const PriorOptions& o, double confidence) {
  const double c = std::isfinite(confidence) ? std::clamp(confidence, 0.0, 1.0) : 1.0;
  return std::max(0.0, o.blur + (std::max(o.max_blur, o.blur) - o.blur) * (1 - c));
}

cv::Mat shape_prior(const cv::Mat& shape, double blur) {
  cv::Mat p;
  shape.convertTo(p, CV_32F);
  cv::patchNaNs(p, 0);
  // Replicated at the window's edge: there it is either the frame's edge or far from the shape (0).
  if (blur > 0.05) cv::GaussianBlur(p, p, cv::Size(0, 0), blur, blur, cv::BORDER_REPLICATE);
  cv::min(cv::max(p, 0.0), 1.0, p);
  return p;
}

cv::Mat union_prior(const cv::Mat& prior, double prior_confidence, const cv::Mat& segmentation,
                    double segmentation_confidence) {
  CV_Assert(prior.type() == CV_32F && segmentation.type() == CV_32F && prior.size() == segmentation.size());
  cv::Mat out(prior.size(), CV_32F);
  const float c = float(std::clamp(segmentation_confidence, 0.0, 1.0));
  const float a = 1 - c * (1 - float(std::clamp(prior_confidence, 0.0, 1.0)));
  for (int y = 0; y < prior.rows; ++y) {
    const float* p = prior.ptr<float>(y);
    const float* s = segmentation.ptr<float>(y);
    float* o = out.ptr<float>(y);
    for (int x = 0; x < prior.cols; ++x) {
      const float v = s[x] > 0 ? std::min(s[x], 1.0f) : 0.0f;  // (NaN fails the test: 0)
      o[x] = 1 - (1 - a * p[x]) * (1 - c * v);
    }
  }
  return out;
}

cv::Mat log_likelihood_ratio(const cv::Mat& image, const cv::Mat& background, const cv::Mat& prior,
                             const PriorOptions& o, PriorSummary* summary) {
  CV_Assert(image.type() == CV_32FC3 && prior.type() == CV_32F && prior.size() == image.size());
  CV_Assert(background.empty() || (background.type() == CV_32FC4 && background.size() == image.size()));
  const int rows = image.rows, cols = image.cols, channels = o.colour ? 3 : 1;
  const bool have_background = !background.empty();
  const double figure_sure = o.sure, background_sure = 1 - o.sure;

  // Evidence: the pixel is not clipped and (with a background) that background was seen.
  cv::Mat evidence(image.size(), CV_8U, cv::Scalar(0));
  cv::Mat difference(image.size(), CV_32FC3, cv::Scalar::all(0));
  pixels::parallel_rows(0, rows, [&](int row0, int row1) {
    for (int y = row0; y < row1; ++y) {
      const cv::Vec3f* im = image.ptr<cv::Vec3f>(y);
      uint8_t* e = evidence.ptr<uint8_t>(y);
      cv::Vec3f* d = difference.ptr<cv::Vec3f>(y);
      for (int x = 0; x < cols; ++x) {
        if (clipped(im[x], o.saturation)) continue;
        if (have_background) {
          const cv::Vec4f b = background.ptr<cv::Vec4f>(y)[x];
          if (!(b[3] > 0.999f)) continue;
          cv::Vec3f bg(b[0] / b[3], b[1] / b[3], b[2] / b[3]);
          if (clipped(bg, o.saturation)) continue;
          // Registration is good to a fraction of a pixel, not exact: at the background's own edges the
          // nearest match within `shift` px is the difference (else every edge would look like the figure).
          float best = cv::norm(im[x] - bg, cv::NORM_L2SQR);
          for (int dy = -o.shift; dy <= o.shift; ++dy)
            for (int dx = -o.shift; dx <= o.shift; ++dx) {
              const int yy = y + dy, xx = x + dx;
              if ((dx == 0 && dy == 0) || yy < 0 || xx < 0 || yy >= rows || xx >= cols) continue;
              const cv::Vec4f q = background.ptr<cv::Vec4f>(yy)[xx];
              if (!(q[3] > 0.999f)) continue;
              const cv::Vec3f c(q[0] / q[3], q[1] / q[3], q[2] / q[3]);
              const float e2 = cv::norm(im[x] - c, cv::NORM_L2SQR);
              if (e2 < best) {
                best = e2;
                bg = c;
              }
            }
          d[x] = o.colour ? cv::Vec3f(im[x] - bg) : cv::Vec3f(luminance(im[x]) - luminance(bg), 0, 0);
        }
        e[x] = 1;
      }
    }
  });

  // The background noise, per channel, from pixels the prior calls background (all of them if too few).
  std::array<double, 3> sigma{o.min_noise, o.min_noise, o.min_noise};
  int noise_samples = 0;
  if (have_background) {
    for (int pass = 0; pass < 2 && noise_samples < 32; ++pass) {
      std::array<std::vector<float>, 3> v;
      // Every other pixel each way: a quarter of the work, the same median to well within its own noise.
      const int stride = rows * cols > 40000 ? 2 : 1;
      for (int y = 0; y < rows; y += stride) {
        const float* p = prior.ptr<float>(y);
        const uint8_t* e = evidence.ptr<uint8_t>(y);
        const cv::Vec3f* d = difference.ptr<cv::Vec3f>(y);
        for (int x = 0; x < cols; x += stride)
          if (e[x] && (pass == 1 || p[x] <= background_sure))
            for (int c = 0; c < channels; ++c) v[size_t(c)].push_back(d[x][c]);
      }
      noise_samples = int(v[0].size());
      for (int c = 0; c < channels; ++c) {
        const double mad = 1.4826 * median_abs_deviation(v[size_t(c)]);
        sigma[size_t(c)] = std::max(o.noise > 0 ? o.noise : mad, o.min_noise);
      }
    }
  }

  // Colour models learn from the pixels the prior is sure of.
  const bool colour_figure = o.figure_model == "colour";
  ColourDensity figure(o.colour), rest(o.colour);
  if (colour_figure) {
    for (int y = 0; y < rows; ++y) {
      const float* p = prior.ptr<float>(y);
      const cv::Vec3f* im = image.ptr<cv::Vec3f>(y);
      const uint8_t* e = evidence.ptr<uint8_t>(y);
      for (int x = 0; x < cols; ++x) {
        if (!e[x]) continue;
        if (p[x] >= figure_sure) figure.add(im[x]);
        else if (p[x] <= background_sure) rest.add(im[x]);
      }
    }
  }
  if (colour_figure) {
    figure.finish();
    rest.finish();
  }
  const bool use_figure_colours = colour_figure && figure.samples() >= 16;
  const bool use_background_colours = !have_background && use_figure_colours && rest.samples() >= 16;

  double log_norm = 0;  // log of the background Gaussian's normalising constant
  for (int c = 0; c < channels; ++c) log_norm -= std::log(sigma[size_t(c)] * std::sqrt(2 * CV_PI));
  const double log_uniform = -channels * std::log(2 * std::max(o.figure_spread, 1e-6));

  cv::Mat llr(image.size(), CV_32F, cv::Scalar(0));
  pixels::parallel_rows(0, rows, [&](int row0, int row1) {
    for (int y = row0; y < row1; ++y) {
      const cv::Vec3f* im = image.ptr<cv::Vec3f>(y);
      const cv::Vec3f* d = difference.ptr<cv::Vec3f>(y);
      const uint8_t* e = evidence.ptr<uint8_t>(y);
      float* out = llr.ptr<float>(y);
      for (int x = 0; x < cols; ++x) {
        if (!e[x]) continue;
        double log_background;
        if (have_background) {
          double q = 0;
          for (int c = 0; c < channels; ++c) q += double(d[x][c]) * d[x][c] / (sigma[size_t(c)] * sigma[size_t(c)]);
          log_background = log_norm - 0.5 * q;
        } else if (use_background_colours) {
          log_background = rest.log_density(im[x]);
        } else {
          continue;  // nothing to compare the pixel with: the prior decides
        }
        const double log_figure = use_figure_colours ? figure.log_density(im[x]) : log_uniform;
        out[x] = float(std::clamp(log_figure - log_background, -kLlrLimit, kLlrLimit));
      }
    }
  });
  if (summary) {
    double s = 0;
    for (int c = 0; c < channels; ++c) s += sigma[size_t(c)];
    summary->sigma = s / channels;
    summary->noise_samples = noise_samples;
    summary->evidence = cv::countNonZero(evidence);
  }
  return llr;
}

cv::Mat posterior(const cv::Mat& prior, const cv::Mat& llr) {
  CV_Assert(prior.type() == CV_32F && llr.type() == CV_32F && prior.size() == llr.size());
  cv::Mat out(prior.size(), CV_32F);
  pixels::parallel_rows(0, prior.rows, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y) {
      const float* p = prior.ptr<float>(y);
      const float* l = llr.ptr<float>(y);
      float* o = out.ptr<float>(y);
      for (int x = 0; x < prior.cols; ++x) o[x] = float(posterior(double(p[x]), double(l[x])));
    }
  });
  return out;
}

}  // namespace swg::matting
