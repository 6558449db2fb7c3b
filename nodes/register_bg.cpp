#include "nodes/register_bg.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <mutex>

#include <opencv2/imgproc.hpp>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/color.h"
#include "nodes/common/geometry.h"
#include "nodes/common/pixels.h"
#include "nodes/common/registration.h"

namespace swg::nodes {

namespace {

namespace reg = swg::registration;
using geometry::matrix_of;
using geometry::transform_value;

// Luminance of linear RGB as a CV_32F image (the image must cover its whole format); with `seen`, also
// 255 there where A is 1 (the same pass over the pixels).
cv::Mat luminance(const Image& im, const std::string& port, int frame, cv::Mat* seen = nullptr) {
  pixels::require_full_frame(im, port, frame);
  const auto [r, g, b] = pixels::rgb_channels(im, port, frame);
  const int a = im.channel("A");
  if (seen && a < 0) throw GraphError("has no A channel", "", port, frame);
  cv::Mat out(im.height, im.width, CV_32F);
  const int nc = im.nchannels();
  pixels::parallel_rows(0, im.height, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y) {
      const float* p = im.row(y);
      float* o = out.ptr<float>(y);
      uchar* m = seen ? seen->ptr<uchar>(y) : nullptr;
      for (int x = 0; x < im.width; ++x, p += nc) {
        o[x] = color::luminance(p[r], p[g], p[b]);
        if (!std::isfinite(o[x])) o[x] = 0;  // a NaN would spread through the pyramid's filters
        if (m) m[x] = p[a] > 0.999f ? 255 : 0;
      }
    }
  });
  return out;
}

// 255 on the background: where the matte is at most `threshold`, less `grow` px around the figure.
cv::Mat background_mask(const Image& mask, int width, int height, double threshold, int grow, int frame) {
  Image blank;
  const Image& matte = pixels::matte_in_format(mask, width, height, blank, "the mask", "the image", "mask", frame);
  const cv::Mat figure = pixels::binary_mask(matte, threshold, "mask", frame);  // 0 outside the data window
  cv::Mat bg(height, width, CV_8U, cv::Scalar(255));
  const Box box = matte.data.intersected(Box{0, 0, width, height});
  if (box.empty()) return bg;
  // Only the matte's window, grown, can change (the figure's mask is empty beyond it): the dilation there.
  const int g = std::max(grow, 0);
  const cv::Rect roi =
      cv::Rect(box.x0 - g, box.y0 - g, box.width() + 2 * g, box.height() + 2 * g) & cv::Rect(0, 0, width, height);
  cv::Mat grown;
  if (grow > 0)  // (a view into the whole mask: the dilation reads the zeros around the window as its own)
    cv::dilate(figure(roi), grown, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * grow + 1, 2 * grow + 1)));
  else
    grown = figure(roi);
  cv::Mat inside = bg(roi);
  cv::bitwise_not(grown, inside);
  return bg;
}

constexpr int kRefineLevels = 2;  // pyramid levels of a coupled group's later pass (docs/register.md)

// The registration's prepared images (both greys blurred and reduced, the reference mask's levels, the
// frame's gradients) for the last (frame, previous background) pair registered: a coupled group's later
// passes over a frame change only the figure mask, and take them from here. Keyed by the input values
// themselves, held so that no other value can take their address, and by the options that shape the
// images; a pure function of those, so a hit gives exactly what a rebuild would. (One entry: about 9 MB at
// 854 x 480; two kept measured no faster.)
class PreparedMemo {
 public:
  template <class Make>
  std::shared_ptr<const reg::PreparedImages> get(const ValuePtr& image, const ValuePtr& previous, int levels,
                                                 double blur, int stride, Make&& make) {
    const Key key{image, previous, levels, blur, stride};
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (prepared_ && key_ == key) return prepared_;
    }
    std::shared_ptr<const reg::PreparedImages> prepared = make();  // outside the lock: nodes run in parallel
    std::lock_guard<std::mutex> lock(mutex_);
    key_ = key, prepared_ = prepared;
    return prepared;
  }

 private:
  struct Key {
    ValuePtr image, previous;
    int levels = 0;
    double blur = 0;
    int stride = 0;
    bool operator==(const Key& o) const {
      return image == o.image && previous == o.previous && levels == o.levels && blur == o.blur && stride == o.stride;
    }
  };
  std::mutex mutex_;
  Key key_;
  std::shared_ptr<const reg::PreparedImages> prepared_;
};

// The grey and seen-mask (luminance(..., &seen)) of the background this node made last, which the next
// frame reads as its previous one: made by the merge that writes its pixels, while they are at hand,
// rather than read back from 6.6 MB of RGBA next frame. Keyed by the value itself, held so that no other
// value can take its address; a miss (another graph's node, a frame computed out of order, a value read
// from the disk cache) makes them from the image as before.
class GreyMemo {
 public:
  void put(ValuePtr background, cv::Mat grey, cv::Mat seen) {
    std::lock_guard<std::mutex> lock(mutex_);
    background_ = std::move(background), grey_ = std::move(grey), seen_ = std::move(seen);
  }
  bool get(const ValuePtr& background, cv::Mat& grey, cv::Mat& seen) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!background_ || background_ != background) return false;
    grey = grey_, seen = seen_;
    return true;
  }

 private:
  std::mutex mutex_;
  ValuePtr background_;
  cv::Mat grey_, seen_;
};

// src (CV_32FC4) moved by a translation: dst(x, y) = src(x + tx, y + ty), bilinear, zero outside: what
// warpAffine computes (its constant border; its position rounded to 1/32 px in its fixed point, with its
// table's weights, summed in its order), without the per-pixel tables a translation does not need: a third
// of its time (both carries of a coupled astaire frame 6.4 -> 2.1 ms).
void translate(const cv::Mat& src, cv::Mat& dst, double tx, double ty) {
  CV_Assert(src.type() == CV_32FC4 && dst.type() == CV_32FC4 && dst.size() == src.size());
  const int width = src.cols, height = src.rows;
  if (!(std::abs(tx) <= width + 1 && std::abs(ty) <= height + 1)) {  // nothing of src lands in dst (also NaN)
    dst.setTo(cv::Scalar::all(0));
    return;
  }
  // OpenCV's warpAffine: a position in 1/1024 px, rounded to its table's 1/32 (INTER_BITS 5, AB_BITS 10).
  auto to_32ths = [](double t) { return (cvRound(t * 1024) + 16) >> 5; };
  const int qx = to_32ths(tx), qy = to_32ths(ty);
  const int ix = qx >> 5, iy = qy >> 5;  // (arithmetic shifts: floor)
  const float ax = float(qx & 31) / 32, ay = float(qy & 31) / 32;
  const float w[4] = {(1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay};
  // Columns whose two taps x + ix and x + ix + 1 both lie inside src.
  const int x_lo = std::clamp(-ix, 0, width), x_hi = std::clamp(width - 1 - ix, x_lo, width);
  pixels::parallel_rows(0, height, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y) {
      const int sy = y + iy;
      const float* r0 = sy >= 0 && sy < height ? src.ptr<float>(sy) : nullptr;
      const float* r1 = sy + 1 >= 0 && sy + 1 < height ? src.ptr<float>(sy + 1) : nullptr;
      float* o = dst.ptr<float>(y);
      auto tap = [&](const float* row, int sx, int c) { return row && sx >= 0 && sx < width ? row[4 * sx + c] : 0.0f; };
      auto edge = [&](int x) {
        const int sx = x + ix;
        for (int c = 0; c < 4; ++c)
          o[4 * x + c] = w[0] * tap(r0, sx, c) + w[1] * tap(r0, sx + 1, c) + w[2] * tap(r1, sx, c) + w[3] * tap(r1, sx + 1, c);
      };
      for (int x = 0; x < x_lo; ++x) edge(x);
      if (r0 && r1) {
        const float* a = r0 + 4 * (x_lo + ix);
        const float* b = r1 + 4 * (x_lo + ix);
        for (int k = 4 * x_lo; k < 4 * x_hi; ++k, ++a, ++b) o[k] = w[0] * a[0] + w[1] * a[4] + w[2] * b[0] + w[3] * b[4];
      } else {
        for (int x = x_lo; x < x_hi; ++x) edge(x);
      }
      for (int x = x_hi; x < width; ++x) edge(x);
    }
  });
}

// src (the previous frame's) carried into this frame through H (this frame's pixels -> the previous
// frame's), bilinear, zero outside; into dst, which already has src's type and size. A translation (every
// frame of the translation model) moves it by translate(), bit-identical to warpAffine (the digests of every
// coupled astaire output over 12 frames); otherwise warpAffine where H is affine (about two thirds of
// warpPerspective's time), warpPerspective.
void carry(const cv::Mat& src, cv::Mat& dst, const cv::Matx33d& H) {
  const int flags = cv::INTER_LINEAR | cv::WARP_INVERSE_MAP;
  const bool affine = H(2, 0) == 0 && H(2, 1) == 0 && H(2, 2) == 1;
  if (affine && H(0, 0) == 1 && H(1, 1) == 1 && H(0, 1) == 0 && H(1, 0) == 0)
    translate(src, dst, H(0, 2), H(1, 2));
  else if (affine)
    cv::warpAffine(src, dst, cv::Matx23d(H.val), src.size(), flags, cv::BORDER_CONSTANT, cv::Scalar::all(0));
  else
    cv::warpPerspective(src, dst, H, src.size(), flags, cv::BORDER_CONSTANT, cv::Scalar::all(0));
}

// The previous frame's unsettled count nearest to where H carries this frame's pixel (x, y) (counts are
// not interpolated); 0 outside its data window, and without counts.
inline float carried_count(const Image* counts, const cv::Matx33d& H, int x, int y) {
  if (!counts) return 0.0f;
  const double z = H(2, 0) * x + H(2, 1) * y + H(2, 2);
  if (!(z > 0)) return 0.0f;
  const double u = std::floor((H(0, 0) * x + H(0, 1) * y + H(0, 2)) / z + 0.5);
  const double v = std::floor((H(1, 0) * x + H(1, 1) * y + H(1, 2)) / z + 0.5);
  const Box& d = counts->data;
  if (!(u >= d.x0 && u < d.x1 && v >= d.y0 && v < d.y1)) return 0.0f;  // (also NaN)
  return counts->row(int(v))[int(u) - d.x0];
}

// This frame's counts as an image whose data window is their nonzero box (zero outside, as every image):
// they sit where the figure's mask missed it and where the scene changed, seldom the whole frame.
Image counts_image(const cv::Mat& counts, const std::vector<int>& first, const std::vector<int>& last) {
  Box box{counts.cols, counts.rows, 0, 0};
  for (int y = 0; y < counts.rows; ++y)
    if (last[size_t(y)] >= 0)
      box = Box{std::min(box.x0, first[size_t(y)]), std::min(box.y0, y), std::max(box.x1, last[size_t(y)] + 1), y + 1};
  if (box.empty()) return Image(counts.cols, counts.rows, Box{0, 0, 0, 0}, {"n"});
  Image out = Image::uninitialised(counts.cols, counts.rows, box, {"n"});
  for (int y = box.y0; y < box.y1; ++y)
    std::copy(counts.ptr<float>(y) + box.x0, counts.ptr<float>(y) + box.x1, out.row(y));
  return out;
}

// The fallback output's codes: what the frame's motion is (docs/register.md#fallback).
enum Fallback { kFitAsChosen = 0, kLowerModel = 1, kPreviousMotion = 2, kIdentity = 3 };

// A motion explains the frame when it leaves unexplained at most this much of the frame's own spread
// (robust standard deviations: the residuals' against the frame's), and not clearly more than the motion
// the fit started from (10% more, the robust scale's own wobble, and 0.05 of the spread more: a start of
// 0.001 on clean pixels and a fit of 0.02 are both right): a fit that ends worse than it began has diverged.
constexpr double kMaxUnexplained = 0.7;
constexpr double kWorseThanStart = 1.1, kWorseSlack = 0.05;

// The motion's outputs; the images and the confidence are added where they are made.
Outputs motion_outputs(const cv::Matx33d& H, const cv::Matx33d& to0_prev, const std::string& model) {
  return {{"transform", transform_value(H, model)}, {"to_frame0", transform_value(to0_prev * H, model)}};
}

class RegisterBG final : public DeclaredNode {
 public:
  RegisterBG() {
    spec_.type = "RegisterBG";
    spec_.doc = "Registers the frame's background pixels (figure masked out) onto the previous frame's "
                "reconstructed background and fills the holes under the figure from it.";
    spec_.version = 13;
    spec_.sequential = true;
    spec_.inputs = {{"image", ValueType::Image, "the frame (linear RGB)"},
                    {"mask", ValueType::Image, "the figure's matte (A or its only channel): excluded", true}};
    spec_.outputs = {
        {"transform", ValueType::Transform, "this frame's pixels -> the previous frame's (model = the one chosen)"},
        {"to_frame0", ValueType::Transform, "this frame's pixels -> frame 0's (composed)"},
        {"background", ValueType::Image, "reconstructed background, RGBA: A = 1 where ever seen"},
        {"confidence", ValueType::Number, "fraction of the frame that fits the motion (0..1; 0 where it fell back "
                                          "to the previous frame's motion or identity)"},
        {"fallback", ValueType::Number,
         "what the motion is: 0 the fit as chosen, 1 a lower model's fit (the fit's was implausible or did not "
         "explain the frame; transform's model says which), 2 the previous frame's motion (no fit could be "
         "trusted, or nothing explains the frame: a blank or unrelated one), 3 identity (the previous frame's "
         "motion did not explain the frame, identity did)"},
        {"prior_background", ValueType::Image,
         "the previous frame's reconstructed background registered into this frame, RGBA (A = 0 where "
         "never seen): what the background looked like before this frame, for Track to difference against; "
         "kept in memory only"},
        {"unsettled", ValueType::Image,
         "per pixel, the frames in a row it has differed from the background (n; its data window the box of the "
         "nonzero counts): a change is taken into the background only once it persists"},
        {"model_age", ValueType::Number,
         "auto: frames since GRIC chose the model in use (0: on this frame); -1 on the first frame and with a "
         "fixed model"}};
    // The prior is the frame before's background (on disk) carried by this frame's motion: made again with the
    // frame where a later run asks for it, not 5.8 MB a frame on disk (docs/engine.md).
    spec_.outputs[size_t(spec_.output_index("prior_background"))].memory_only = true;
    spec_.params = {
        {"model", ParamType::Choice, std::string("auto"),
         "motion model; auto picks the simplest the frame supports by Torr's GRIC",
         {"auto", "translation", "similarity", "affine", "homography"}},
        {"rechoose", ParamType::Int, int64_t(10),
         "auto: frames a chosen model is kept (refitted alone) before all four are fitted and compared again; "
         "a kept model that fails is chosen again at once (1: choose every frame; docs/register.md)"},
        {"levels", ParamType::Int, int64_t(4), "pyramid levels, coarse to fine"},
        {"iterations", ParamType::Int, int64_t(12), "Gauss-Newton steps per level at most"},
        {"huber", ParamType::Float, 1.345, "robust loss threshold, in robust standard deviations"},
        {"mask_threshold", ParamType::Float, 0.5, "matte values above this are figure"},
        {"mask_grow", ParamType::Int, int64_t(3), "px the figure mask is grown by (its edge is neither layer)"},
        {"stride", ParamType::Int, int64_t(4),
         "one sample per stride x stride block at full resolution (the pixel of strongest gradient), half that "
         "each way per coarser level down to every pixel"},
        {"persistence", ParamType::Int, int64_t(8),
         "frames a pixel outside the mask must differ from the background before the background takes it (parts "
         "of the figure the mask misses move on sooner; 1: take every frame as it is)"},
        {"change_threshold", ParamType::Float, 0.05, "a difference (any of R, G, B, linear) that counts as a change"},
    };
    spec_.range("levels", 1, 8);
    spec_.range("iterations", 1, 200);
    spec_.range("stride", 1, 16);
    spec_.at_least("persistence", 1);
    spec_.at_least("rechoose", 1);
    spec_.above("huber", 0);
  }
  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    const Image& image = ctx.image("image");
    // The frame's checks, on every pass (its grey is made only where the memo below has none).
    pixels::require_full_frame(image, "image", t);
    pixels::rgb_channels(image, "image", t);
    cv::Mat cur_mask(image.height, image.width, CV_8U, cv::Scalar(255));
    if (ctx.input("mask"))
      cur_mask = background_mask(ctx.image("mask"), image.width, image.height, p.number("mask_threshold"),
                                 int(p.integer("mask_grow")), t);
    // A pixel that is NaN or infinite (a Read with nonfinite: keep) is no evidence: neither fitted nor learned,
    // so the background, and the mosaic made of it, never carry it on.
    {
      const auto [r, g, b] = pixels::rgb_channels(image, "image", t);
      const int nc = image.nchannels();
      pixels::parallel_rows(0, image.height, [&](int y0, int y1) {
        for (int y = y0; y < y1; ++y) {
          const float* src = image.row(y);
          uchar* use = cur_mask.ptr<uchar>(y);
          for (int x = 0; x < image.width; ++x, src += nc)
            if (!(std::isfinite(src[r]) && std::isfinite(src[g]) && std::isfinite(src[b]))) use[x] = 0;
        }
      });
    }
    reg::Options opts;
    opts.levels = int(p.integer("levels"));
    opts.iterations = int(p.integer("iterations"));
    opts.huber = p.number("huber");
    opts.finest_stride = int(p.integer("stride"));

    ValuePtr prev_bg = ctx.previous("background");
    cv::Matx33d H = cv::Matx33d::eye(), to0_prev = cv::Matx33d::eye();
    const bool is_auto = p.string("model") == "auto";
    std::string model = is_auto ? "translation" : p.string("model");
    double age = -1;  // model_age: none chosen yet, or a fixed model
    double confidence = 1.0;
    int fallback = kFitAsChosen;
    // With a previous background every pixel of the three outputs is written below; the first frame's
    // start from zero (unseen, nothing carried, no counts).
    const Box full{0, 0, image.width, image.height};
    auto make = [&](std::vector<std::string> names) {
      return prev_bg ? Image::uninitialised(image.width, image.height, full, std::move(names))
                     : Image(image.width, image.height, full, std::move(names));
    };
    Image prior = make({"R", "G", "B", "A"});
    const float persistence = float(p.integer("persistence"));
    const float threshold = float(p.number("change_threshold"));
    const int r = image.channel("R"), g = image.channel("G"), b = image.channel("B");
    const int nc = image.nchannels();
    Image unsettled;
    ValuePtr background;
    if (prev_bg) {
      const Image& prev = std::get<Image>(*prev_bg);
      to0_prev = matrix_of(std::get<Transform>(*ctx.previous("to_frame0")));
      cv::Matx33d predicted = matrix_of(std::get<Transform>(*ctx.previous("transform")));  // constant velocity
      if (prev.width != image.width || prev.height != image.height)
        throw GraphError("the previous background's format differs from the image's", "", "image", t);
      const auto prepared = memo_.get(ctx.input("image"), prev_bg, opts.levels, opts.blur, opts.finest_stride, [&] {
        cv::Mat ref, ref_mask;  // the grey, and where the background was seen (A = 1)
        if (!grey_memo_.get(prev_bg, ref, ref_mask)) {
          ref_mask.create(prev.height, prev.width, CV_8U);
          ref = luminance(prev, "background", t, &ref_mask);
        }
        return reg::prepare_images(ref, ref_mask, luminance(image, "image", t), opts);
      });
      if (ValuePtr last = ctx.previous_pass("transform")) {
        // A coupled group's later pass (a better mask) refines the pass before's motion: the large motion
        // is crossed already, so the two finest levels do (the one finest level measured worse downstream).
        predicted = matrix_of(std::get<Transform>(*last));
        opts.levels = std::min(opts.levels, kRefineLevels);
      } else if (ctx.later_pass_follows()) {
        // A pass that the next refines on the two finest levels stops above full resolution: its motion
        // only carries the prior that Track fits against next (docs/register.md).
        opts.finest_level = std::min(opts.levels, kRefineLevels) - 1;
        opts.score = ctx.wanted("confidence");  // (its only reader, but for the model auto chooses by)
      }
      // The fit, then what it falls back to where its answer cannot be trusted (docs/register.md#fallback): a lower model,
      // the previous frame's motion, identity. A motion is used only where it is one a camera makes
      // between frames (reg::implausible) and it explains the frame (reg::Evidence); where nothing
      // explains the frame (a blank or unrelated one) the previous frame's motion carries on.
      const cv::Matx33d previous_motion = matrix_of(std::get<Transform>(*ctx.previous("transform")));
      const std::string previous_model = std::get<Transform>(*ctx.previous("transform")).model;
      std::vector<reg::Result> fits;  // the candidates, the fit as chosen first, then lower models
      reg::Model m = reg::Model::Translation;
      // auto between two choices: the model in use is refitted alone (the same frame's pass before chose it,
      // or a frame less than `rechoose` ago did); a camera's kind of motion changes over many frames, and
      // one fit instead of four is most of auto's cost (docs/register.md#choosing-the-model).
      const int64_t rechoose = p.integer("rechoose");
      std::string kept;
      if (is_auto) {
        if (ValuePtr last = ctx.previous_pass("transform")) {
          age = std::get<double>(*ctx.previous_pass("model_age"));
          if (age >= 0) kept = std::get<Transform>(*last).model;
        } else {
          const double previous_age = std::get<double>(*ctx.previous("model_age"));
          if (previous_age >= 0 && previous_age + 1 < double(rechoose)) {
            kept = previous_model;
            age = previous_age + 1;
          }
        }
      }
      auto choose = [&] {  // all four fitted, the lowest GRIC first, then the models below it
        std::vector<reg::Result> all;
        fits.push_back(reg::register_auto(*prepared, cur_mask, predicted, opts, &all));
        for (auto it = all.rbegin(); it != all.rend(); ++it)
          if (int(it->model) < int(fits.back().model)) fits.push_back(*it);
        age = 0;
      };
      if (is_auto && kept.empty()) {
        choose();
      } else if (reg::parse_model(is_auto ? kept : p.string("model"), m)) {
        fits.push_back(reg::register_images(*prepared, cur_mask, m, predicted, opts));
      }
      // Judged on the full-resolution grid, as the fit is scored, against the start on the samples both
      // can use (alone where they share too few); a lower model only once the one above it has failed (a
      // frame that fails is rare: this is about 1 ms a frame).
      auto explains = [&](const cv::Matx33d& motion) {
        const std::vector<reg::Evidence> e = reg::evidence(*prepared, cur_mask, {predicted, motion});
        const double u = e[1].unexplained();
        if (!std::isfinite(u)) return reg::evidence(*prepared, cur_mask, {motion})[0].unexplained() <= kMaxUnexplained;
        return u <= kMaxUnexplained && u <= kWorseThanStart * e[0].unexplained() + kWorseSlack;
      };
      int chosen = -1;
      for (size_t i = 0; i < fits.size() && chosen < 0; ++i) {
        if (!(fits[i].usable > 0 && !reg::implausible(fits[i].H, previous_motion, image.width, image.height) &&
              explains(fits[i].H))) {
          if (i == 0 && !kept.empty()) {
            choose();  // a kept model that fails: the choice is made again, on this frame
          } else if (i + 1 == fits.size() && !is_auto && int(fits[i].model) > 0) {
            // A fixed model's lower models are fitted only once it has failed.
            fits.push_back(reg::register_images(*prepared, cur_mask, reg::Model(int(fits[i].model) - 1), predicted, opts));
          }
          continue;
        }
        chosen = i == 0 || (!kept.empty() && i == 1) ? kFitAsChosen : kLowerModel;
        H = fits[i].H;
        model = reg::model_name(fits[i].model);
        confidence = std::clamp(fits[i].inliers * std::min(1.0, fits[i].usable_fraction), 0.0, 1.0);
      }
      if (chosen < 0) {
        if (!explains(previous_motion) && explains(cv::Matx33d::eye())) {
          chosen = kIdentity;
          H = cv::Matx33d::eye();
          model = "translation";
        } else {
          // The camera keeps moving as it moved (a static camera stays put): one frame that cannot be
          // registered does not stop a pan, and stopping it would shift every later frame by a frame's
          // motion in the mosaic.
          chosen = kPreviousMotion;
          H = previous_motion;
          model = previous_model;
        }
        confidence = 0.0;
      }
      fallback = chosen;
      // The previous background carried forward through the motion: it fills the holes under
      // the figure, and Track differences the frame against it.
      cv::Mat prev_mat(prev.height, prev.width, CV_32FC4, const_cast<float*>(prev.pixels.data()));
      cv::Mat carried(prior.height, prior.width, CV_32FC4, prior.pixels.data());
      carry(prev_mat, carried, H);
      if (!ctx.wanted("background") && !ctx.wanted("unsettled")) {  // a coupled group's first pass: Track
        Outputs out = motion_outputs(H, to0_prev, model);                // reads only the prior
        out["prior_background"] = std::make_shared<const Value>(std::move(prior));
        if (ctx.wanted("confidence")) out["confidence"] = std::make_shared<const Value>(confidence);
        if (ctx.wanted("fallback")) out["fallback"] = std::make_shared<const Value>(double(fallback));
        out["model_age"] = std::make_shared<const Value>(age);
        return out;
      }
      const Image* counts = nullptr;  // the previous frame's, read where a pixel is contradicted again
      if (ValuePtr u = ctx.previous("unsettled")) counts = &std::get<Image>(*u);
      Image bg = make({"R", "G", "B", "A"});
      cv::Mat fresh(image.height, image.width, CV_32F);  // this frame's counts, every pixel written
      cv::Mat grey(image.height, image.width, CV_32F), seen(image.height, image.width, CV_8U);  // for the next frame
      std::vector<int> first(size_t(image.height)), last(size_t(image.height));  // each row's nonzero span
      pixels::parallel_rows(0, image.height, [&](int y0, int y1) {  // per pixel: any split gives the same
        for (int y = y0; y < y1; ++y) {
          const float* src = image.row(y);
          const uchar* use = cur_mask.ptr<uchar>(y);
          const float* old = carried.ptr<float>(y);
          float* o = bg.row(y);
          float* n = fresh.ptr<float>(y);
          float* lum = grey.ptr<float>(y);
          uchar* lit = seen.ptr<uchar>(y);
          int& x_first = first[size_t(y)];
          int& x_last = last[size_t(y)];
          x_first = image.width, x_last = -1;
          for (int x = 0; x < image.width; ++x, src += nc, o += 4, old += 4) {
            bool take = use[x] != 0;
            float frames_contradicted = 0;
            if (take && old[3] > 0.999f) {
              // A seen background that the frame contradicts: more likely a part of the figure the mask
              // missed than a change of the scene, until it has lasted `persistence` frames.
              const float inv = 1.0f / old[3];
              const float d = std::max({std::fabs(src[r] - old[0] * inv), std::fabs(src[g] - old[1] * inv),
                                        std::fabs(src[b] - old[2] * inv)});
              if (d > threshold) {
                frames_contradicted = carried_count(counts, H, x, y) + 1;
                take = frames_contradicted >= persistence;
                if (take) frames_contradicted = 0;
              }
            }
            n[x] = frames_contradicted;
            if (frames_contradicted != 0) x_first = std::min(x_first, x), x_last = x;
            if (take) {
              o[0] = src[r]; o[1] = src[g]; o[2] = src[b]; o[3] = 1.0f;
            } else {
              o[0] = old[0]; o[1] = old[1]; o[2] = old[2]; o[3] = old[3];  // premultiplied: unseen stays 0
            }
            lum[x] = color::luminance(o[0], o[1], o[2]);  // as luminance(bg, ..., &seen) would make them
            lit[x] = o[3] > 0.999f ? 255 : 0;
          }
        }
      });
      unsettled = counts_image(fresh, first, last);
      background = std::make_shared<const Value>(std::move(bg));
      grey_memo_.put(background, std::move(grey), std::move(seen));
    } else {
      Image bg = make({"R", "G", "B", "A"});
      unsettled = Image(image.width, image.height, Box{0, 0, 0, 0}, {"n"});  // nothing counted yet
      for (int y = 0; y < image.height; ++y) {
        const float* src = image.row(y);
        const uchar* use = cur_mask.ptr<uchar>(y);
        float* o = bg.row(y);
        for (int x = 0; x < image.width; ++x, src += nc, o += 4)
          if (use[x]) {
            o[0] = src[r]; o[1] = src[g]; o[2] = src[b]; o[3] = 1.0f;
          }
      }
      background = std::make_shared<const Value>(std::move(bg));
    }
    Outputs out = motion_outputs(H, to0_prev, model);
    out["confidence"] = std::make_shared<const Value>(confidence);
    out["fallback"] = std::make_shared<const Value>(double(fallback));
    out["background"] = std::move(background);
    out["prior_background"] = std::make_shared<const Value>(std::move(prior));
    out["unsettled"] = std::make_shared<const Value>(std::move(unsettled));
    out["model_age"] = std::make_shared<const Value>(age);
    return out;
  }

 private:
  mutable PreparedMemo memo_;
  mutable GreyMemo grey_memo_;
};

}  // namespace

void register_register_bg() { Registry::instance().add(std::make_shared<RegisterBG>()); }

}  // namespace swg::nodes
