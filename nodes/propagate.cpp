#include "nodes/propagate.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/flow.h"
#include "nodes/common/pixels.h"

namespace swg::nodes {

namespace {

class Propagate final : public DeclaredNode {
 public:
  Propagate() {
    spec_.type = "Propagate";
    spec_.doc = "Carries the previous frame's matte into this frame along the dense optical flow between the two "
                "frames (DIS), the way a roto tool carries a mask forward: a prior for where the figure is now.";
    spec_.version = 2;
    spec_.inputs = {
        {"image", ValueType::Image, "this frame (linear RGB)"},
        {"previous_image", ValueType::Image, "the previous frame (the same Read, offset -1)", true},
        {"matte", ValueType::Image,
         "the previous frame's final matte (A or its only channel; SplineRefine.binary, offset -1)", true},
        {"init", ValueType::Image,
         "the user's matte at frame `init_frame` (the first frame's mask): it is the matte there, and what is "
         "carried into the next frame (the user's mask, not the one computed from it)", true}};
    spec_.outputs = {{"matte", ValueType::Image, "the previous matte carried into this frame (A); init where "
                                                 "there is no previous frame"},
                     {"motion", ValueType::Number, "median flow length over the carried matte, px"},
                     {"flow", ValueType::Image,
                      "the flow it carried the matte along, px: where each pixel of this frame was in the previous "
                      "one (backward.u, backward.v), over the box followed (its data window); empty where nothing was "
                      "carried (Motion takes it instead of computing its own); kept in memory only"}};
    // The flow is 30 ms a frame to make again and 1.6 MB a frame on disk: read only where Motion runs beside it.
    spec_.outputs.back().memory_only = true;
    spec_.params = {
        {"preset", ParamType::Choice, std::string("medium"), "DIS's speed / quality preset",
         {"ultrafast", "fast", "medium"}},
        {"init_frame", ParamType::Int, int64_t(0), "the frame the init matte belongs to"},
        {"margin", ParamType::Float, 0.5,
         "the flow is computed over the matte's box grown by this much of its size each way (the furthest "
         "the figure is expected to move in a frame)"},
    };
    spec_.range("margin", 0, 10);
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    const Image& image = ctx.image("image");
    pixels::require_full_frame(image, "image", t);
    const int W = image.width, H = image.height;
    const double margin = p.number("margin");
    ValuePtr previous = ctx.input("matte"), previous_image = ctx.input("previous_image");
    auto number = [](double v) { return std::make_shared<const Value>(v); };
    auto no_flow = [&] { return std::make_shared<const Value>(Image(W, H, Box{0, 0, 0, 0}, {"backward.u", "backward.v"})); };
    const int64_t init_frame = p.integer("init_frame");
    if (ctx.input("init") && t == init_frame + 1) previous = ctx.input("init");
    if (!previous || !previous_image || (ctx.input("init") && t == init_frame)) {
      // The first frame of the range: nothing to carry; the init matte (or nothing) stands.
      ValuePtr init = ctx.input("init");
      if (init) {
        Image blank;
        const Image& m = pixels::matte_in_format(std::get<Image>(*init), W, H, blank, "the init matte", "the image",
                                                 "init", t);
        return {{"matte", std::make_shared<const Value>(pixels::image_of_window(
                              pixels::matte_mat(m, cv::Rect(0, 0, W, H), "init", t), cv::Rect(0, 0, W, H), W, H, "A"))},
                {"motion", number(0.0)}, {"flow", no_flow()}};
      }
      return {{"matte", std::make_shared<const Value>(Image(W, H, Box{0, 0, 0, 0}, {"A"}))}, {"motion", number(0.0)},
              {"flow", no_flow()}};
    }
    Image blank;
    const Image& prev_matte = pixels::matte_in_format(std::get<Image>(*previous), W, H, blank, "the previous matte",
                                                      "the image", "matte", t);
    const Image& prev_image = std::get<Image>(*previous_image);
    if (prev_image.width != W || prev_image.height != H)
      throw GraphError("the previous image's format differs from this one's", "", "previous_image", t);
    pixels::require_full_frame(prev_image, "previous_image", t);

    const cv::Mat whole = pixels::matte_mat(prev_matte, cv::Rect(0, 0, W, H), "matte", t);
    const cv::Rect window = flow::window_around(whole, margin);
    if (window.empty())
      return {{"matte", std::make_shared<const Value>(Image(W, H, Box{0, 0, 0, 0}, {"A"}))}, {"motion", number(0.0)},
              {"flow", no_flow()}};
    const cv::Mat flow = flow::dis(flow::grey(pixels::rgb_mat(image, window, "image", t)),
                                   flow::grey(pixels::rgb_mat(prev_image, window, "previous_image", t)),
                                   p.string("preset"));  // this frame -> the previous one: where each pixel here was
    cv::Mat map(flow.size(), CV_32FC2);
    std::vector<float> lengths;
    const cv::Mat inside = whole(window);
    for (int y = 0; y < flow.rows; ++y) {
      const cv::Vec2f* f = flow.ptr<cv::Vec2f>(y);
      cv::Vec2f* m = map.ptr<cv::Vec2f>(y);
      const float* a = inside.ptr<float>(y);
      for (int x = 0; x < flow.cols; ++x) {
        m[x] = cv::Vec2f(float(x) + f[x][0], float(y) + f[x][1]);
        if (a[x] > 0.5f) lengths.push_back(std::hypot(f[x][0], f[x][1]));
      }
    }
    cv::Mat carried;
    cv::remap(inside, carried, map, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
    double motion = 0;
    if (!lengths.empty()) {
      std::nth_element(lengths.begin(), lengths.begin() + lengths.size() / 2, lengths.end());
      motion = lengths[lengths.size() / 2];
    }
    Image flow_image(W, H, Box{window.x, window.y, window.x + window.width, window.y + window.height},
                     {"backward.u", "backward.v"});
    for (int y = 0; y < flow.rows; ++y)
      std::copy(flow.ptr<float>(y), flow.ptr<float>(y) + 2 * flow.cols, flow_image.row(window.y + y));
    return {{"matte", std::make_shared<const Value>(pixels::image_of_window(carried, window, W, H, "A"))},
            {"motion", number(motion)},
            {"flow", std::make_shared<const Value>(std::move(flow_image))}};
  }
};

}  // namespace

void register_propagate() { Registry::instance().add(std::make_shared<Propagate>()); }

}  // namespace swg::nodes
