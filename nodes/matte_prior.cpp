#include "nodes/matte_prior.h"

#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/matting.h"
#include "nodes/common/pixels.h"

namespace swg::nodes {

namespace {

class MattePrior final : public DeclaredNode {
 public:
  MattePrior() {
    spec_.type = "MattePrior";
    spec_.doc = "The probability that each pixel is the figure (paper equation 1): the coarse matte blurred by the "
                "tracker's uncertainty, times how unlike the reconstructed background the pixel looks.";
    spec_.version = 8;
    spec_.inputs = {
        {"image", ValueType::Image, "the frame (linear RGB)"},
        {"coarse", ValueType::Image, "the figure's shape: Track.matte (A or its only channel), or any matte or trimap"},
        {"background", ValueType::Image,
         "the background without the figure, RGBA, A = 1 where seen (RegisterBG.prior_background)", true},
        {"confidence", ValueType::Number, "the tracker's confidence 0..1 (Track.confidence): widens the blur", true},
        {"segmentation", ValueType::Image,
         "a soft segmentation of the figure (PoseDetect.segmentation, A or its only channel): the prior is the "
         "figure where the shape or the segmentation says so, so it covers what the capsules miss (a dress, "
         "hair, a held object)", true},
        {"segmentation_confidence", ValueType::Number,
         "how far to trust the segmentation at this frame, 0..1 (PoseDetect.confidence; 1 without it)", true},
        {"reference", ValueType::Image,
         "a frame where the figure's matte is known (the key frame's image, FrameHold of the Read): its figure "
         "colours are mixed into the figure's colour model, so that model does not drift with the matte", true},
        {"reference_matte", ValueType::Image, "the figure's matte at that frame (the user's mask)", true},
        {"carried", ValueType::Image,
         "the previous frame's matte carried into this one (Propagate.matte): a third prior, spread by how far "
         "the figure may have moved", true},
        {"motion", ValueType::Image,
         "each pixel's motion unlike the background's, px (Motion.residual): more evidence beside the colours, "
         "its distributions on the figure and off it learned at each frame where the prior is sure", true}};
    spec_.outputs = {{"matte", ValueType::Image, "p(figure | X, I'): the probabilistic matte (A)"},
                     {"prior", ValueType::Image,
                      "p(figure | X): the blurred shape (with a carried matte and shape_weight confidence, times the "
                      "tracker's confidence); with a segmentation, either: 1 - (1 - a shape)(1 - b seg), b the "
                      "segmentation's confidence, a = 1 - b (1 - the tracker's); with a carried matte, that too: "
                      "1 - (1 - the above)(1 - carried_weight x the spread carried matte) (A)"},
                     {"likelihood", ValueType::Image,
                      "log p(I' | figure) - log p(I' | background) (L; 0 where the frame has no say)"},
                     {"noise", ValueType::Number, "the background noise sigma used"}};
    spec_.params = {
        {"blur", ParamType::Float, 3.0, "px: the shape's Gaussian blur where the tracker is confident"},
        {"max_blur", ParamType::Float, 12.0, "px: its blur at zero confidence"},
        {"difference", ParamType::Choice, std::string("rgb"), "differences in linear RGB or in luminance",
         {"rgb", "luminance"}},
        {"noise", ParamType::Float, 0.0, "background noise sigma; 0: estimated from the frame (1.4826 x MAD)"},
        {"space", ParamType::Choice, std::string("linear"),
         "where differences and colours are measured: linear light, or the sRGB encoding (a camera's and a "
         "JPEG's noise about even from shadow to highlight)",
         {"linear", "encoded"}},
        {"noise_model", ParamType::Choice, std::string("channel"),
         "the estimated sigma: each channel's MAD, or one from the difference's length (1.4826 x its median: "
         "wider, for a textured or moving background)",
         {"channel", "length"}},
        {"min_noise", ParamType::Float, 0.002, "the least sigma used (a noise-free frame has a MAD of 0)"},
        {"figure_model", ParamType::Choice, std::string("constant"),
         "the figure's likelihood: constant (the paper), or a histogram of the colours the prior is sure of",
         {"constant", "colour"}},
        {"figure_spread", ParamType::Float, 1.0,
         "constant model: figure-background differences are uniform over +-spread per channel"},
        {"saturation", ParamType::Float, 0.995, "a channel at or above this is clipped: no evidence there"},
        {"sure", ParamType::Float, 0.9,
         "the not-figure colour models and the noise estimate learn where the prior is at most 1 - sure"},
        {"figure_sure", ParamType::Float, 0.8,
         "the figure's colour model (beside a reference) learns where the prior is at least this, 2 px in from "
         "that region's edge"},
        {"carried_spread", ParamType::Float, 0.2,
         "the carried matte's Gaussian spread, as a fraction of the square root of its area (how far the figure "
         "may move where the flow is wrong; J flat from 0.2 to 0.3 on the DAVIS person clips, docs/person.md)"},
        {"carried_weight", ParamType::Float, 0.9, "how far the carried matte alone makes a pixel the figure, 0..1"},
        {"shape_weight", ParamType::Choice, std::string("confidence"),
         "with a carried matte, how far the blurred shape counts: one, or the tracker's confidence (a flagged "
         "frame's capsules leave the figure to the carried matte and the segmentation; ahead on the person "
         "variants: docs/person.md)", {"one", "confidence"}},
        {"reference_weight", ParamType::Float, 1.0,
         "the reference's share of the figure's colour model, 0..1 (1: the key frame's colours only, so a leak "
         "into the matte never teaches the model its colours; ahead of 0.5 and 0.8 on both DAVIS person clips, "
         "docs/person.md)"},
        {"shift", ParamType::Int, int64_t(0),
         "px: each pixel is compared with the best-matching background pixel this near (registration error at "
         "the background's edges; 1 measured no better in J and 50% slower: docs/matte.md)"},
    };
    spec_.range("shift", 0, 3);
    spec_.range("blur", 0, 200);
    spec_.range("max_blur", 0, 200);
    spec_.above("min_noise", 0);
    spec_.at_least("noise", 0);
    spec_.above("figure_spread", 0);
    spec_.range("sure", 0.5, 1, Bound::Open, Bound::Open);
    spec_.range("figure_sure", 0.5, 1, Bound::Open);
    spec_.range("reference_weight", 0, 1);
    spec_.range("carried_spread", 0, 2);
    spec_.range("carried_weight", 0, 1);
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    matting::PriorOptions o;
    o.blur = p.number("blur");
    o.max_blur = p.number("max_blur");
    o.colour = p.string("difference") == "rgb";
    o.noise = p.number("noise");
    o.min_noise = p.number("min_noise");
    o.isotropic_noise = p.string("noise_model") == "length";
    o.encoded = p.string("space") == "encoded";
    o.figure_model = p.string("figure_model");
    o.figure_spread = p.number("figure_spread");
    o.saturation = p.number("saturation");
    o.sure = p.number("sure");
    o.figure_sure = p.number("figure_sure");
    o.shift = int(p.integer("shift"));

    const Image& image = ctx.image("image");
    pixels::require_full_frame(image, "image", t);
    Image blank_coarse, blank_seg, blank_carried;
    const Image& coarse = pixels::matte_in_format(ctx.image("coarse"), image.width, image.height, blank_coarse,
                                                  "the coarse matte", "the image", "coarse", t);
    double confidence = 1;
    if (ValuePtr c = ctx.input("confidence")) confidence = std::get<double>(*c);
    const double blur = matting::blur_for_confidence(o, confidence);

    // Work in the shape's data window grown by the blur's reach (and a margin of background to learn from);
    // outside it the prior, and so the matte, is 0.
    const int grow = int(std::ceil(3 * blur)) + 8;
    const Box frame{0, 0, image.width, image.height};
    Box d = coarse.data.intersected(frame);
    const ValuePtr seg_value = ctx.input("segmentation");
    double seg_confidence = 1;
    if (ValuePtr c = ctx.input("segmentation_confidence")) seg_confidence = std::clamp(std::get<double>(*c), 0.0, 1.0);
    if (seg_value) {
      const Image& seg = pixels::matte_in_format(std::get<Image>(*seg_value), image.width, image.height, blank_seg,
                                                 "the segmentation", "the image", "segmentation", t);
      const Box s = seg.data.intersected(frame);
      if (seg_confidence > 0 && s.width() > 0 && s.height() > 0)
        d = d.width() > 0 && d.height() > 0 ? Box{std::min(d.x0, s.x0), std::min(d.y0, s.y0), std::max(d.x1, s.x1),
                                                 std::max(d.y1, s.y1)}
                                           : s;
    }
    if (bool(ctx.input("reference")) != bool(ctx.input("reference_matte")))
      throw GraphError("reference and reference_matte go together", "",
                       ctx.input("reference") ? "reference_matte" : "reference", t);
    if (ctx.input("reference")) {
      const Image& ri = ctx.image("reference");
      const Image& rm = ctx.image("reference_matte");
      if (ri.width != image.width || ri.height != image.height || rm.width != image.width || rm.height != image.height)
        throw GraphError("the reference's format differs from the image's", "", "reference", t);
      // Only where the matte can be non-zero: its data window (a figure is a small part of the frame).
      const Box inside = rm.data.intersected(Box{0, 0, image.width, image.height});
      const cv::Rect where = inside.empty() ? cv::Rect() : cv::Rect(inside.x0, inside.y0, inside.width(), inside.height());
      o.reference_matte = pixels::matte_mat(rm, where, "reference_matte", t);
      o.reference_image = pixels::rgb_mat(ri, where, "reference", t);
      o.reference_weight = p.number("reference_weight");
    }
    const ValuePtr carried_value = ctx.input("carried");
    const double carried_spread = p.number("carried_spread"), carried_weight = p.number("carried_weight");
    if (carried_value) {
      const Image& c = pixels::matte_in_format(std::get<Image>(*carried_value), image.width, image.height,
                                               blank_carried, "the carried matte", "the image", "carried", t);
      Box s = c.data.intersected(frame);
      if (s.width() > 0 && s.height() > 0) {
        // The spread's reach: 3 sigma of a spread over the whole box (the area is at most the box's).
        const int reach = int(std::ceil(3 * carried_spread * std::sqrt(double(s.width()) * s.height())));
        s = Box{s.x0 - reach, s.y0 - reach, s.x1 + reach, s.y1 + reach};
        d = d.width() > 0 && d.height() > 0 ? Box{std::min(d.x0, s.x0), std::min(d.y0, s.y0), std::max(d.x1, s.x1),
                                                 std::max(d.y1, s.y1)}
                                           : s;
      }
    }
    cv::Rect window;
    if (d.width() > 0 && d.height() > 0)
      window = cv::Rect(d.x0 - grow, d.y0 - grow, d.width() + 2 * grow, d.height() + 2 * grow) &
               cv::Rect(0, 0, image.width, image.height);
    const cv::Mat shape = pixels::matte_mat(coarse, window, "coarse", t);
    const cv::Mat rgb = pixels::rgb_mat(image, window, "image", t);
    cv::Mat background;
    if (ctx.input("background"))
      background = pixels::rgba_mat(ctx.image("background"), image.width, image.height, window, "background", t);
    cv::Mat prior, llr, alpha;
    matting::PriorSummary summary;
    if (!window.empty()) {
      prior = matting::shape_prior(shape, blur);
      // Beside a carried matte a doubtful tracker's capsules need not hold the figure: they count as far as it is trusted.
      if (carried_value && p.string("shape_weight") == "confidence")
        prior *= matting::confidence_weight(confidence);
      if (seg_value && seg_confidence > 0)
        prior = matting::union_prior(prior, confidence,
                                     pixels::matte_mat(std::get<Image>(*seg_value), window, "segmentation", t),
                                     seg_confidence);
      // The shape's and the segmentation's say alone: where the figure's motion is learned (a carried matte
      // that has taken in a bystander would teach it his).
      const cv::Mat own = carried_value && ctx.input("motion") ? prior.clone() : prior;
      if (carried_value)
        matting::unite(prior, matting::carried_prior(pixels::matte_mat(std::get<Image>(*carried_value), window,
                                                                        "carried", t),
                                                     carried_spread, carried_weight));
      llr = matting::log_likelihood_ratio(rgb, background, prior, o, &summary);
      if (const ValuePtr mv = ctx.input("motion")) {
        const Image& m = std::get<Image>(*mv);
        if (m.width != image.width || m.height != image.height)
          throw GraphError("the motion's format differs from the image's", "", "motion", t);
        cv::Mat motion = pixels::matte_mat(m, window, "motion", t);
        // Unmeasured outside the motion's data window (not "still").
        const Box in = m.data.intersected(Box{window.x, window.y, window.x + window.width, window.y + window.height});
        cv::Mat known(motion.size(), CV_8U, cv::Scalar(0));
        if (in.width() > 0 && in.height() > 0)
          known(cv::Rect(in.x0 - window.x, in.y0 - window.y, in.width(), in.height())).setTo(255);
        motion.setTo(std::numeric_limits<float>::quiet_NaN(), known == 0);
        llr += matting::motion_log_likelihood_ratio(motion, own, prior, o);
      }
      alpha = matting::posterior(prior, llr);
    } else {
      prior = llr = alpha = cv::Mat(0, 0, CV_32F);
      summary.sigma = o.noise > 0 ? o.noise : o.min_noise;
    }
    auto out = [&](const cv::Mat& m, const char* channel) {
      return std::make_shared<const Value>(pixels::image_of_window(m, window, image.width, image.height, channel));
    };
    return {{"matte", out(alpha, "A")},
            {"prior", out(prior, "A")},
            {"likelihood", out(llr, "L")},
            {"noise", std::make_shared<const Value>(summary.sigma)}};
  }
};

}  // namespace

void register_matte_prior() { Registry::instance().add(std::make_shared<MattePrior>()); }

}  // namespace swg::nodes
