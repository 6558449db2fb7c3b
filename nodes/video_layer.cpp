#include "nodes/video_layer.h"

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/pixels.h"

namespace swg::nodes {

namespace {

class VideoLayer final : public DeclaredNode {
 public:
  VideoLayer() {
    spec_.type = "VideoLayer";
    spec_.doc = "Makes a layer of a matted sequence (the figure): moved and scaled in the reference view, placed at "
                "a depth, with the paper's bump depth, nearer towards the middle as a smooth monotonic function of "
                "the distance to the matte's boundary (paper 3.1).";
    spec_.version = 2;
    spec_.frame_free = true;
    spec_.disk_cache = false;  // cheaper to recompute than to load: 14.9 ms a frame, against 16 ms to read an RGBA frame back (its six channels more) (docs/engine.md)
    spec_.inputs = {{"image", ValueType::Image, "the figure, premultiplied R G B A (e.g. Premult of the plate by a matte)"}};
    spec_.outputs = {{"layer", ValueType::Image, "R G B A Z L over the image's format; Z 0 where A is 0"}};
    spec_.params = {
        {"depth", ParamType::Float, 5.0, "depth of the layer at the matte's boundary, scene units"},
        {"bump", ParamType::Float, 0.3, "how much nearer the layer's middle is than its boundary, scene units"},
        {"bump_width", ParamType::Float, 20.0, "px: distance from the boundary over which the bump rises (1 - 1/e)"},
        {"translate", ParamType::Floats, std::vector<double>{0, 0}, "px: where the layer moves in the view", {}, 2},
        {"scale", ParamType::Float, 1.0, "size in the view, about the pivot"},
        {"pivot", ParamType::Floats, std::vector<double>{}, "px: centre of scaling (default: the format's centre)"},
        {"id", ParamType::Int, int64_t(1), "layer id (L), for hole filling between layers"},
        {"clip_alpha", ParamType::Float, 0.05,
         "alpha below this is no surface (a soft matte's faint tail would otherwise move with the layer's "
         "parallax, dragging a ghost of its surroundings)"}};
    spec_.above("depth", 0);
    spec_.at_least("bump", 0);  // and less than depth: checked where both are known
    spec_.above("bump_width", 0);
    spec_.above("scale", 0);
    spec_.range("clip_alpha", 0, 1, Bound::Closed, Bound::Open);
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    const double depth = p.number("depth"), bump = p.number("bump"), width = p.number("bump_width"),
                 scale = p.number("scale");
    if (!(bump < depth)) throw GraphError("bump must be less than depth", "", "bump", t);
    const std::vector<double>& pivot = p.floats("pivot");
    if (!pivot.empty() && pivot.size() != 2) throw GraphError("pivot is x y (or empty)", "", "pivot", t);
    const Image& in = ctx.image("image");
    const std::array<int, 3> rgb = pixels::rgb_channels(in, "image", t);
    const int ca = in.channel("A");
    if (ca < 0) throw GraphError("the figure has no A channel (Premult it by its matte)", "", "image", t);
    const int w = in.width, h = in.height;

    // R G B A over the format, then moved: scale about the pivot, then translate.
    cv::Mat rgba(h, w, CV_32FC4, cv::Scalar::all(0));
    const Box b = in.data.intersected(Box{0, 0, w, h});
    for (int y = b.y0; y < b.y1; ++y) {
      const float* row = in.row(y);
      for (int x = b.x0; x < b.x1; ++x) {
        const float* px = row + size_t(x - in.data.x0) * in.nchannels();
        rgba.at<cv::Vec4f>(y, x) = cv::Vec4f(px[rgb[0]], px[rgb[1]], px[rgb[2]], px[ca]);
      }
    }
    const double px0 = pivot.empty() ? 0.5 * w : pivot[0], py0 = pivot.empty() ? 0.5 * h : pivot[1];
    const std::vector<double>& tr = p.floats("translate");
    if (scale != 1 || tr[0] != 0 || tr[1] != 0) {
      // Pixel centres: x + 0.5 maps to s (x + 0.5 - pivot) + pivot + translate.
      const double ox = (1 - scale) * px0 + tr[0] + 0.5 * (scale - 1), oy = (1 - scale) * py0 + tr[1] + 0.5 * (scale - 1);
      const cv::Matx23d m(scale, 0, ox, 0, scale, oy);
      cv::Mat moved;
      cv::warpAffine(rgba, moved, m, rgba.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar::all(0));
      rgba = moved;
    }
    // Bump: distance to the boundary of the matte's inside (A > 0.5).
    cv::Mat inside(h, w, CV_8U);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) inside.at<uchar>(y, x) = rgba.at<cv::Vec4f>(y, x)[3] > 0.5f ? 255 : 0;
    cv::Mat dist;
    cv::distanceTransform(inside, dist, cv::DIST_L2, cv::DIST_MASK_5);
    Image out(w, h, Box{0, 0, w, h}, {"R", "G", "B", "A", "Z", "L"});
    const float id = float(p.integer("id"));
    const double clip = p.number("clip_alpha");
    pixels::parallel_rows(0, h, [&](int y0, int y1) {
      for (int y = y0; y < y1; ++y) {
        float* o = out.row(y);
        for (int x = 0; x < w; ++x, o += 6) {
          const cv::Vec4f c = rgba.at<cv::Vec4f>(y, x);
          if (!(c[3] > clip) || !(c[3] > 0)) continue;
          for (int k = 0; k < 4; ++k) o[k] = c[k];
          o[4] = float(depth - bump * (1 - std::exp(-dist.at<float>(y, x) / width)));
          o[5] = id;
        }
      }
    });
    return {{"layer", std::make_shared<const Value>(std::move(out))}};
  }
};

}  // namespace

void register_video_layer() { Registry::instance().add(std::make_shared<VideoLayer>()); }

}  // namespace swg::nodes
