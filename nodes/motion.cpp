#include "nodes/motion.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/flow.h"
#include "nodes/common/geometry.h"
#include "nodes/common/pixels.h"

namespace swg::nodes {

namespace {

class Motion final : public DeclaredNode {
 public:
  Motion() {
    spec_.type = "Motion";
    spec_.doc = "Per pixel, how far it moved between the previous frame and this one unlike the background: the "
                "length of the dense optical flow (DIS) less the background's motion (RegisterBG.transform). A "
                "figure moves on its own; a bystander, a wall or a crowd moves with the camera.";
    spec_.version = 2;
    spec_.inputs = {
        {"image", ValueType::Image, "this frame (linear RGB)"},
        {"previous_image", ValueType::Image, "the previous frame (the same Read, offset -1)", true},
        {"background_motion", ValueType::Transform,
         "this frame's pixels -> the previous frame's for the background (RegisterBG.transform); identity "
         "without it (a locked-off camera)",
         true},
        {"flow", ValueType::Image,
         "the flow from this frame to the previous one, px (backward.u, backward.v; Propagate.flow): the box is "
         "measured where this flow covers it, with no flow of its own computed; where it covers none of the box "
         "(or is empty), the flow is computed (preset)",
         true},
        {"region", ValueType::Image,
         "where to measure (A or its only channel: e.g. Propagate.matte, the figure carried into this frame): "
         "its box grown by margin; the whole frame without it",
         true}};
    spec_.outputs = {{"residual", ValueType::Image,
                      "px: the flow's difference from the background's motion (M), over the measured box (its data "
                      "window); empty at the first frame"}};
    spec_.params = {
        {"preset", ParamType::Choice, std::string("fast"), "DIS's speed / quality preset",
         {"ultrafast", "fast", "medium"}},
        {"margin", ParamType::Float, 0.5, "the region's box is grown by this much of its larger side each way"},
    };
    spec_.range("margin", 0, 10);
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    const Image& image = ctx.image("image");
    pixels::require_full_frame(image, "image", t);
    const int W = image.width, H = image.height;
    auto empty = [&] { return Outputs{{"residual", std::make_shared<const Value>(Image(W, H, Box{0, 0, 0, 0}, {"M"}))}}; };
    const ValuePtr previous_image = ctx.input("previous_image");
    if (!previous_image) return empty();
    const Image& before = std::get<Image>(*previous_image);
    if (before.width != W || before.height != H)
      throw GraphError("the previous image's format differs from this one's", "", "previous_image", t);
    pixels::require_full_frame(before, "previous_image", t);

    cv::Rect window(0, 0, W, H);
    if (const ValuePtr r = ctx.input("region")) {
      Image blank;
      const Image& region = pixels::matte_in_format(std::get<Image>(*r), W, H, blank, "the region", "the image",
                                                    "region", t);
      window = flow::window_around(pixels::matte_mat(region, window, "region", t), p.number("margin"));
      if (window.empty()) return empty();
    }
    cv::Matx33d m = cv::Matx33d::eye();
    if (const ValuePtr b = ctx.input("background_motion")) m = geometry::matrix_of(std::get<Transform>(*b));
    cv::Mat f;
    if (const ValuePtr given = ctx.input("flow")) {
      const Image& g = std::get<Image>(*given);
      const int u = g.channel("backward.u"), v = g.channel("backward.v");
      if (g.width != 0 && (g.width != W || g.height != H))
        throw GraphError("the flow's format differs from the image's", "", "flow", t);
      if (g.width != 0 && (u < 0 || v < 0))
        throw GraphError("needs backward.u and backward.v channels (Propagate.flow)", "", "flow", t);
      const Box inside = g.data.intersected(Box{window.x, window.y, window.x + window.width, window.y + window.height});
      if (g.width != 0 && inside.x1 > inside.x0 && inside.y1 > inside.y0) {
        // Measured where the flow given covers the box (the figure's surroundings it was computed for).
        window = cv::Rect(inside.x0, inside.y0, inside.x1 - inside.x0, inside.y1 - inside.y0);
        f.create(window.size(), CV_32FC2);
        const int nc = g.nchannels();
        for (int y = 0; y < window.height; ++y) {
          const float* row = g.row(window.y + y) + size_t(window.x - g.data.x0) * nc;
          cv::Vec2f* out = f.ptr<cv::Vec2f>(y);
          for (int x = 0; x < window.width; ++x) out[x] = cv::Vec2f(row[size_t(x) * nc + u], row[size_t(x) * nc + v]);
        }
      }
    }
    if (f.empty())
      f = flow::dis(flow::grey(pixels::rgb_mat(image, window, "image", t)),
                    flow::grey(pixels::rgb_mat(before, window, "previous_image", t)), p.string("preset"));
    cv::Mat residual(f.size(), CV_32F);
    for (int y = 0; y < f.rows; ++y) {
      const cv::Vec2f* v = f.ptr<cv::Vec2f>(y);
      float* out = residual.ptr<float>(y);
      const double Y = y + window.y;
      for (int x = 0; x < f.cols; ++x) {
        const double X = x + window.x;
        const double w = m(2, 0) * X + m(2, 1) * Y + m(2, 2);
        // Where the background's motion is undefined (a point sent to infinity), nothing is measured.
        if (!(std::abs(w) > 1e-12)) {
          out[x] = std::numeric_limits<float>::quiet_NaN();
          continue;
        }
        const double bx = (m(0, 0) * X + m(0, 1) * Y + m(0, 2)) / w - X, by = (m(1, 0) * X + m(1, 1) * Y + m(1, 2)) / w - Y;
        out[x] = float(std::hypot(v[x][0] - bx, v[x][1] - by));
      }
    }
    return {{"residual", std::make_shared<const Value>(pixels::image_of_window(residual, window, W, H, "M"))}};
  }
};

}  // namespace

void register_motion() { Registry::instance().add(std::make_shared<Motion>()); }

}  // namespace swg::nodes
