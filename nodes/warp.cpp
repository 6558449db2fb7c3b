#include "nodes/warp.h"

#include <opencv2/imgproc.hpp>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/geometry.h"

namespace swg::nodes {

namespace {

class Warp final : public DeclaredNode {
 public:
  Warp() {
    spec_.type = "Warp";
    spec_.doc = "Resamples an image through a planar transform into a format (its own, or the format input's): "
                "e.g. the mosaic brought back into each frame through RegisterBG.to_frame0, inverted.";
    spec_.version = 1;
    spec_.frame_free = true;
    spec_.disk_cache = false;  // cheaper to recompute than to load: a resample: 9 ms a frame, against 16 to read an RGBA frame back (docs/engine.md)
    spec_.inputs = {{"image", ValueType::Image, "the image (any data window; 0 outside it)"},
                    {"transform", ValueType::Transform, "maps the image's pixels to the output's (see invert)"},
                    {"format", ValueType::Image, "the output takes this image's width and height", true}};
    spec_.outputs = {{"image", ValueType::Image, "the warped image over its whole format, every channel"}};
    spec_.params = {
        {"invert", ParamType::Bool, false,
         "the transform maps the output's pixels to the image's (as to_frame0 maps a frame to the mosaic's)"},
        {"filter", ParamType::Choice, std::string("linear"), "resampling filter", {"nearest", "linear", "cubic"}}};
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    const Image& in = ctx.image("image");
    int width = in.width, height = in.height;
    if (ctx.input("format")) {
      const Image& f = ctx.image("format");
      width = f.width;
      height = f.height;
    }
    const cv::Matx33d m = geometry::matrix_of(std::get<Transform>(*ctx.input("transform")));
    if (!(std::abs(cv::determinant(m)) > 1e-12) || !cv::checkRange(cv::Mat(m)))
      throw GraphError("the transform is singular or not finite", "", "transform", t);
    // OpenCV's inverse map: output pixel -> the data window's pixel.
    const cv::Matx33d to_window = cv::Matx33d(1, 0, -in.data.x0, 0, 1, -in.data.y0, 0, 0, 1) *
                                  (p.boolean("invert") ? m : m.inv());
    const int nc = in.nchannels();
    Image out(width, height, Box{0, 0, width, height}, in.channels);
    if (in.data.width() > 0 && in.data.height() > 0 && nc > 0) {
      const cv::Mat src(in.data.height(), in.data.width(), CV_32FC(nc), const_cast<float*>(in.pixels.data()));
      cv::Mat dst(height, width, CV_32FC(nc), out.pixels.data());
      const std::string f = p.string("filter");
      const int interp = f == "nearest" ? cv::INTER_NEAREST : f == "cubic" ? cv::INTER_CUBIC : cv::INTER_LINEAR;
      if (nc <= 4) {
        cv::warpPerspective(src, dst, to_window, dst.size(), interp | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT,
                            cv::Scalar::all(0));
      } else {  // warpPerspective takes at most 4 channels: one plane at a time
        std::vector<cv::Mat> planes;
        std::vector<cv::Mat> warped(static_cast<size_t>(nc));
        cv::split(src, planes);
        for (int c = 0; c < nc; ++c)
          cv::warpPerspective(planes[size_t(c)], warped[size_t(c)], to_window, dst.size(), interp | cv::WARP_INVERSE_MAP,
                              cv::BORDER_CONSTANT, cv::Scalar::all(0));
        cv::merge(warped, dst);
      }
    }
    return {{"image", std::make_shared<const Value>(std::move(out))}};
  }
};

}  // namespace

void register_warp() { Registry::instance().add(std::make_shared<Warp>()); }

}  // namespace swg::nodes
