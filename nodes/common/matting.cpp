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
  // `even`: the values are already in a perceptual encoding, so the bins are even in the value itself.
  ColourDensity(bool colour, bool even) : colour_(colour), even_(even), bins_(colour ? 16 : 64),
      counts_(size_t(colour ? 16 * 16 * 16 : 64), 0.0) {}
  void add(const cv::Vec3f& c) { counts_[index(c)] += 1; total_ += 1; }
  double samples() const { return total_; }
  // Before finish: this density becomes (1 - w) itself + w `other`, in this one's number of samples.
  void mix(const ColourDensity& other, double w) {
    if (other.total_ <= 0) return;
    if (total_ <= 0) total_ = other.total_;
    for (size_t i = 0; i < counts_.size(); ++i)
      counts_[i] = (1 - w) * counts_[i] + w * other.counts_[i] * (total_ / other.total_);
  }
  // After the last add: every bin's log density, so that a lookup costs no log.
  void finish() {
    log_density_.resize(counts_.size());
    for (size_t i = 0; i < counts_.size(); ++i) log_density_[i] = bin_log_density(i);
  }
  double log_density(const cv::Vec3f& c) const { return log_density_[index(c)]; }

 private:
  int bin(float v) const {
    const float u = std::clamp(v, 0.0f, 1.0f);
    return std::min(bins_ - 1, int(bins_ * (even_ ? u : std::sqrt(u))));
  }
  double bin_log_density(size_t i) const {
    const double pseudo = 0.1;  // per bin: a colour never seen is unlikely, not impossible
    const double p = (counts_[i] + pseudo) / (total_ + pseudo * double(counts_.size()));
    double log_volume = 0;
    const int dims = colour_ ? 3 : 1;
    for (int d = 0; d < dims; ++d) {
      const int k = int(i % size_t(bins_));
      i /= size_t(bins_);
      // even: 1 / bins; else ((k+1)^2 - k^2) / bins^2
      log_volume += even_ ? -std::log(double(bins_)) : std::log((2.0 * k + 1) / (double(bins_) * bins_));
    }
    return std::log(p) - log_volume;
  }
  size_t index(const cv::Vec3f& c) const {
    if (!colour_) return size_t(bin(luminance(c)));
    return size_t(bin(c[0])) + size_t(bins_) * (size_t(bin(c[1])) + size_t(bins_) * size_t(bin(c[2])));
  }
  bool colour_, even_;
  int bins_;
  std::vector<double> counts_, log_density_;
  double total_ = 0;
};

// The sRGB curve, used as an encoding in which a camera's (and a JPEG's) noise is about even from shadow to
// highlight, so that one noise level and one histogram bin width fit every brightness.
float encode(float v) {
  if (!(v > 0)) return 0;
  return v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1 / 2.4f) - 0.055f;
}

// encode() of every channel of a CV_32FC3 image, or of the colour of a premultiplied CV_32FC4 one (alpha kept),
// through a table with linear interpolation (within 3e-4 of the curve; the noise it measures is 1e-2).
cv::Mat encoded(const cv::Mat& linear) {
  static const std::vector<float> table = [] {
    std::vector<float> t(4097);
    for (size_t i = 0; i < t.size(); ++i) t[i] = encode(float(i) / 4096);
    return t;
  }();
  auto lookup = [](float v) {
    if (!(v > 0)) return 0.0f;
    if (v >= 1) return encode(v);
    const float f = v * 4096;
    const int i = int(f);
    return table[size_t(i)] + (f - float(i)) * (table[size_t(i) + 1] - table[size_t(i)]);
  };
  cv::Mat out(linear.size(), linear.type());
  const int n = linear.channels();
  pixels::parallel_rows(0, linear.rows, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y) {
      const float* in = linear.ptr<float>(y);
      float* o = out.ptr<float>(y);
      for (int x = 0; x < linear.cols; ++x, in += n, o += n) {
        if (n == 4) {
          const float a = in[3];
          for (int k = 0; k < 3; ++k) o[k] = a > 0 ? a * lookup(in[k] / a) : 0.0f;
          o[3] = a;
        } else {
          for (int k = 0; k < n; ++k) o[k] = lookup(in[k]);
        }
      }
    }
  });
  return out;
}

}  // namespace

double confidence_weight(double confidence) {
  return std::isfinite(confidence) ? std::clamp(confidence, 0.0, 1.0) : 1.0;
}

double blur_for_confidence(const PriorOptions& o, double confidence) {
  const double c = confidence_weight(confidence);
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

cv::Mat carried_prior(const cv::Mat& carried, double spread, double weight) {
  cv::Mat c;
  carried.convertTo(c, CV_32F);
  cv::patchNaNs(c, 0);
  cv::min(cv::max(c, 0.0), 1.0, c);
  const double sigma = spread * std::sqrt(cv::sum(c)[0]);
  cv::Mat p = c.clone();
  if (sigma > 0.05) {
    // A wide blur is as good at a fraction of the size (it keeps nothing finer than sigma), and far faster.
    const int f = std::clamp(int(sigma / 3), 1, 8);
    if (f > 1) {
      cv::Mat small;
      cv::resize(c, small, cv::Size((c.cols + f - 1) / f, (c.rows + f - 1) / f), 0, 0, cv::INTER_AREA);
      cv::GaussianBlur(small, small, cv::Size(0, 0), sigma / f, sigma / f, cv::BORDER_CONSTANT);
      cv::resize(small, p, c.size(), 0, 0, cv::INTER_LINEAR);
    } else {
      cv::GaussianBlur(c, p, cv::Size(0, 0), sigma, sigma, cv::BORDER_CONSTANT);
    }
    p = cv::max(p, c);
  }
  return p * std::clamp(weight, 0.0, 1.0);
}

void unite(cv::Mat& a, const cv::Mat& b) {
  CV_Assert(a.type() == CV_32F && b.type() == CV_32F && a.size() == b.size());
  for (int y = 0; y < a.rows; ++y) {
    float* p = a.ptr<float>(y);
    const float* q = b.ptr<float>(y);
    for (int x = 0; x < a.cols; ++x) p[x] = 1 - (1 - p[x]) * (1 - q[x]);
  }
}

cv::Mat log_likelihood_ratio(const cv::Mat& linear_image, const cv::Mat& linear_background, const cv::Mat& prior,
                             const PriorOptions& o, PriorSummary* summary) {
  CV_Assert(linear_image.type() == CV_32FC3 && prior.type() == CV_32F && prior.size() == linear_image.size());
  CV_Assert(linear_background.empty() ||
            (linear_background.type() == CV_32FC4 && linear_background.size() == linear_image.size()));
  // Clipping is judged in linear light; differences and colours are measured in `image` and `background`.
  cv::Mat image = linear_image, background = linear_background;
  if (o.encoded) {
    image = encoded(linear_image);
    if (!background.empty()) background = encoded(linear_background);
  }
  const int rows = image.rows, cols = image.cols, channels = o.colour ? 3 : 1;
  const bool have_background = !background.empty();
  const double background_sure = 1 - o.sure;

  // Evidence: the pixel is not clipped and (with a background) that background was seen.
  cv::Mat evidence(image.size(), CV_8U, cv::Scalar(0));
  cv::Mat difference(image.size(), CV_32FC3, cv::Scalar::all(0));
  // The background unpremultiplied once, and where it was seen: each pixel's shift search reads it 9 times.
  cv::Mat straight, seen;
  if (have_background) {
    straight.create(image.size(), CV_32FC3);
    seen.create(image.size(), CV_8U);
    pixels::parallel_rows(0, rows, [&](int row0, int row1) {
      for (int y = row0; y < row1; ++y) {
        const cv::Vec4f* b = background.ptr<cv::Vec4f>(y);
        cv::Vec3f* o = straight.ptr<cv::Vec3f>(y);
        uint8_t* v = seen.ptr<uint8_t>(y);
        for (int x = 0; x < cols; ++x) {
          v[x] = b[x][3] > 0.999f;
          o[x] = v[x] ? cv::Vec3f(b[x][0] / b[x][3], b[x][1] / b[x][3], b[x][2] / b[x][3]) : cv::Vec3f(0, 0, 0);
        }
      }
    });
  }
  pixels::parallel_rows(0, rows, [&](int row0, int row1) {
    for (int y = row0; y < row1; ++y) {
      const cv::Vec3f* im = image.ptr<cv::Vec3f>(y);
      uint8_t* e = evidence.ptr<uint8_t>(y);
      cv::Vec3f* d = difference.ptr<cv::Vec3f>(y);
      for (int x = 0; x < cols; ++x) {
        if (clipped(linear_image.ptr<cv::Vec3f>(y)[x], o.saturation)) continue;
        if (have_background) {
          cv::Vec3f bg = straight.ptr<cv::Vec3f>(y)[x];
          if (!seen.ptr<uint8_t>(y)[x]) {
            e[x] = 2;  // the colours alone may speak here
            continue;
          }
          {
            const cv::Vec4f l = linear_background.ptr<cv::Vec4f>(y)[x];
            if (clipped(cv::Vec3f(l[0] / l[3], l[1] / l[3], l[2] / l[3]), o.saturation)) continue;
          }
          // Registration is good to a fraction of a pixel, not exact: at the background's own edges the
          // nearest match within `shift` px is the difference (else every edge would look like the figure).
          float best = cv::norm(im[x] - bg, cv::NORM_L2SQR);
          for (int dy = -o.shift; dy <= o.shift; ++dy)
            for (int dx = -o.shift; dx <= o.shift; ++dx) {
              const int yy = y + dy, xx = x + dx;
              if ((dx == 0 && dy == 0) || yy < 0 || xx < 0 || yy >= rows || xx >= cols) continue;
              if (!seen.ptr<uint8_t>(yy)[xx]) continue;
              const cv::Vec3f c = straight.ptr<cv::Vec3f>(yy)[xx];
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
          if (e[x] == 1 && (pass == 1 || p[x] <= background_sure))
            for (int c = 0; c < channels; ++c) v[size_t(c)].push_back(d[x][c]);
      }
      noise_samples = int(v[0].size());
      if (o.isotropic_noise && channels > 1) {
        // One sigma for every channel from the difference's length: heavier than each channel's own, it
        // leaves a textured background's edges (sub-pixel misregistration, a swaying crowd) background.
        std::vector<float> length(v[0].size());
        for (size_t i = 0; i < length.size(); ++i)
          length[i] = std::sqrt(v[0][i] * v[0][i] + v[1][i] * v[1][i] + v[2][i] * v[2][i]);
        std::nth_element(length.begin(), length.begin() + length.size() / 2, length.end());
        const double scale = length.empty() ? 0.0 : 1.4826 * length[length.size() / 2];
        for (int c = 0; c < channels; ++c) sigma[size_t(c)] = std::max(o.noise > 0 ? o.noise : scale, o.min_noise);
      } else {
        for (int c = 0; c < channels; ++c) {
          const double mad = 1.4826 * median_abs_deviation(v[size_t(c)]);
          sigma[size_t(c)] = std::max(o.noise > 0 ? o.noise : mad, o.min_noise);
        }
      }
    }
  }

  double log_norm = 0;  // log of the background Gaussian's normalising constant
  for (int c = 0; c < channels; ++c) log_norm -= std::log(sigma[size_t(c)] * std::sqrt(2 * CV_PI));
  auto squared = [&](const cv::Vec3f& d) {  // the difference in noise sigmas, squared
    double q = 0;
    for (int c = 0; c < channels; ++c) q += double(d[c]) * d[c] / (sigma[size_t(c)] * sigma[size_t(c)]);
    return q;
  };
  // 3 sigma per channel: a difference the background's noise explains one time in a few hundred.
  const double unexplained = 9.0 * channels;

  // The rest's colours are learned near the figure only, where the prior's spread still reaches (its tail at
  // 3.5 sigma): what is next to the figure, not the far side of the frame.
  constexpr float kNear = 1e-3f;
  // Colour models learn from the pixels the prior is sure of: the figure's, the rest's, and of the rest the
  // pixels the background does not explain (others), with the share of the rest they are.
  const bool colour_figure = o.figure_model == "colour";
  ColourDensity figure(o.colour, o.encoded), rest(o.colour, o.encoded), others(o.colour, o.encoded);
  double rest_seen = 0;
  if (colour_figure) {
    // The figure's colours from where the prior is sure, 2 px in from that region's edge (an edge pixel is
    // part background).
    cv::Mat core = prior >= float(o.figure_sure);
    cv::erode(core, core, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(5, 5)));
    for (int y = 0; y < rows; ++y) {
      const float* p = prior.ptr<float>(y);
      const uint8_t* inside = core.ptr<uint8_t>(y);
      const cv::Vec3f* im = image.ptr<cv::Vec3f>(y);
      const uint8_t* e = evidence.ptr<uint8_t>(y);
      const cv::Vec3f* d = difference.ptr<cv::Vec3f>(y);
      for (int x = 0; x < cols; ++x) {
        if (!e[x]) continue;
        if (inside[x]) {
          figure.add(im[x]);
        } else if (p[x] <= background_sure && p[x] >= kNear) {
          rest.add(im[x]);
          if (e[x] == 1) {
            rest_seen += 1;
            if (squared(d[x]) > unexplained) others.add(im[x]);
          }
        }
      }
    }
    if (!o.reference_image.empty() && o.reference_weight > 0) {
      CV_Assert(o.reference_image.type() == CV_32FC3 && o.reference_matte.type() == CV_32F &&
                o.reference_image.size() == o.reference_matte.size());
      ColourDensity reference(o.colour, o.encoded);
      const cv::Mat measured = o.encoded ? encoded(o.reference_image) : o.reference_image;
      for (int y = 0; y < o.reference_image.rows; ++y) {
        const cv::Vec3f* linear = o.reference_image.ptr<cv::Vec3f>(y);
        const cv::Vec3f* im = measured.ptr<cv::Vec3f>(y);
        const float* m = o.reference_matte.ptr<float>(y);
        for (int x = 0; x < o.reference_image.cols; ++x)
          if (m[x] > 0.5f && !clipped(linear[x], o.saturation)) reference.add(im[x]);
      }
      figure.mix(reference, std::clamp(o.reference_weight, 0.0, 1.0));
    }
    figure.finish();
    rest.finish();
    others.finish();
  }
  const bool use_figure_colours = colour_figure && figure.samples() >= 16;
  const bool use_background_colours = use_figure_colours && rest.samples() >= 16;
  const double others_share = use_figure_colours && others.samples() >= 16 ? others.samples() / rest_seen : 0.0;
  const double log_plate_share = std::log1p(-std::min(others_share, 0.999)), log_others_share = std::log(others_share);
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
        if (e[x] == 1 && have_background) {
          log_background = log_norm - 0.5 * squared(d[x]);
          if (others_share > 0) {  // log((1 - s) N + s others), stable
            const double a = log_plate_share + log_background, b = log_others_share + others.log_density(im[x]);
            log_background = std::max(a, b) + std::log1p(std::exp(-std::abs(a - b)));
          }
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
    summary->evidence = cv::countNonZero(evidence == 1);
  }
  return llr;
}

cv::Mat motion_log_likelihood_ratio(const cv::Mat& motion, const cv::Mat& figure_prior, const cv::Mat& prior,
                                    const PriorOptions& o) {
  CV_Assert(motion.type() == CV_32F && prior.type() == CV_32F && motion.size() == prior.size());
  CV_Assert(figure_prior.type() == CV_32F && figure_prior.size() == prior.size());
  // Bins of log2(m + 1/4 px), a quarter octave wide from 0 to 64 px: sub-pixel registration noise and a
  // limb's tens of pixels a frame both resolved.
  constexpr int kBins = 32;
  constexpr double kLow = -2.0, kHigh = 6.0;
  auto bin = [](float m) {
    const double u = (std::log2(double(m) + 0.25) - kLow) / (kHigh - kLow) * kBins;
    return std::clamp(int(u), 0, kBins - 1);
  };
  constexpr double kMinSamples = 64;  // fewer and a histogram of 32 bins is mostly its own noise
  auto core_of = [&](const cv::Mat& p) {
    cv::Mat core = p >= float(o.figure_sure);
    cv::erode(core, core, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(5, 5)));
    return core;
  };
  auto known = [](float m) { return m >= 0 && std::isfinite(m); };
  cv::Mat core = core_of(figure_prior);
  if (cv::countNonZero(core) < kMinSamples) core = core_of(prior);
  constexpr float kNear = 1e-3f;  // as the colour models: the rest near the figure
  const float rest_most = float(1 - o.sure);
  std::array<double, kBins> figure{}, rest{};
  double nf = 0, nr = 0;
  for (int y = 0; y < motion.rows; ++y) {
    const float* m = motion.ptr<float>(y);
    const float* p = prior.ptr<float>(y);
    const uint8_t* c = core.ptr<uint8_t>(y);
    for (int x = 0; x < motion.cols; ++x) {
      if (!known(m[x])) continue;
      if (c[x]) {
        figure[size_t(bin(m[x]))] += 1;
        nf += 1;
      } else if (p[x] <= rest_most && p[x] >= kNear) {
        rest[size_t(bin(m[x]))] += 1;
        nr += 1;
      }
    }
  }
  cv::Mat llr(motion.size(), CV_32F, cv::Scalar(0));
  if (nf < kMinSamples || nr < kMinSamples) return llr;
  // Each histogram smoothed over neighbouring bins and given half a pixel per bin, so that an empty bin is
  // rare, not impossible.
  auto density = [](const std::array<double, kBins>& h, double n) {
    std::array<double, kBins> d{};
    for (int i = 0; i < kBins; ++i) {
      const double l = h[size_t(std::max(i - 1, 0))], r = h[size_t(std::min(i + 1, kBins - 1))];
      d[size_t(i)] = std::log((0.25 * l + 0.5 * h[size_t(i)] + 0.25 * r + 0.5) / (n + 0.5 * kBins));
    }
    return d;
  };
  const auto lf = density(figure, nf), lr = density(rest, nr);
  std::array<float, kBins> ratio{};
  for (int i = 0; i < kBins; ++i) ratio[size_t(i)] = float(std::clamp(lf[size_t(i)] - lr[size_t(i)], -kLlrLimit, 0.0));
  for (int y = 0; y < motion.rows; ++y) {
    const float* m = motion.ptr<float>(y);
    float* out = llr.ptr<float>(y);
    for (int x = 0; x < motion.cols; ++x)
      if (known(m[x])) out[x] = ratio[size_t(bin(m[x]))];
  }
  return llr;
}

void decide_edge_by_coverage(cv::Mat& region, const cv::Mat& rgb, const cv::Mat& background, int band) {
  CV_Assert(region.type() == CV_8U && rgb.type() == CV_32FC3 && region.size() == rgb.size());
  CV_Assert(background.empty() || (background.type() == CV_32FC4 && background.size() == rgb.size()));
  if (band <= 0 || region.empty()) return;
  const cv::Mat square = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * band + 1, 2 * band + 1));
  cv::Mat inner, grown;
  cv::erode(region, inner, square, cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
  cv::dilate(region, grown, square, cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
  const double sigma = 1.5 * band;
  // Gaussian-weighted means of the colours under a mask: blur(I m) / blur(m).
  auto mean_under = [&](const cv::Mat& mask, cv::Mat& mean, cv::Mat& weight) {
    cv::Mat m;
    mask.convertTo(m, CV_32F, 1.0 / 255);
    cv::Mat m3;
    cv::merge(std::vector<cv::Mat>{m, m, m}, m3);
    cv::GaussianBlur(rgb.mul(m3), mean, cv::Size(0, 0), sigma, sigma, cv::BORDER_CONSTANT);
    cv::GaussianBlur(m, weight, cv::Size(0, 0), sigma, sigma, cv::BORDER_CONSTANT);
  };
  cv::Mat f_sum, f_w, b_sum, b_w;
  mean_under(inner, f_sum, f_w);
  mean_under(255 - grown, b_sum, b_w);
  constexpr float kLeast = 0.01f;   // Gaussian weight below which a side has no pixels near
  constexpr float kApart = 1e-4f;   // |F - B|^2 (linear) below which the two colours cannot be told apart
  for (int y = 0; y < region.rows; ++y) {
    uint8_t* r = region.ptr<uint8_t>(y);
    const uint8_t* in = inner.ptr<uint8_t>(y);
    const uint8_t* g = grown.ptr<uint8_t>(y);
    const cv::Vec3f* im = rgb.ptr<cv::Vec3f>(y);
    const cv::Vec3f* fs = f_sum.ptr<cv::Vec3f>(y);
    const cv::Vec3f* bs = b_sum.ptr<cv::Vec3f>(y);
    const float* fw = f_w.ptr<float>(y);
    const float* bw = b_w.ptr<float>(y);
    const cv::Vec4f* bg = background.empty() ? nullptr : background.ptr<cv::Vec4f>(y);
    for (int x = 0; x < region.cols; ++x) {
      if (in[x] || !g[x] || fw[x] < kLeast) continue;  // not in the band, or no figure near
      cv::Vec3f b;
      if (bg && bg[x][3] > 0.999f) {
        b = cv::Vec3f(bg[x][0] / bg[x][3], bg[x][1] / bg[x][3], bg[x][2] / bg[x][3]);
      } else if (bw[x] >= kLeast) {
        b = bs[x] / bw[x];
      } else {
        continue;
      }
      const cv::Vec3f f = fs[x] / fw[x], d = f - b;
      const float dd = d.dot(d);
      if (!(dd > kApart)) continue;
      const float a = (im[x] - b).dot(d) / dd;
      if (std::isfinite(a)) r[x] = a >= 0.5f ? 255 : 0;
    }
  }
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
