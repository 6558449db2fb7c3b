#include "nodes/mosaic.h"

#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/geometry.h"
#include "nodes/common/pixels.h"

namespace swg::nodes {

namespace {

constexpr float kUnseen = -std::numeric_limits<float>::infinity();

class Mosaic final : public DeclaredNode {
 public:
  Mosaic() {
    spec_.type = "Mosaic";
    spec_.doc = "Accumulates each frame's background into frame 0's coordinates through the motion to "
                "frame 0, an exponentially weighted average favouring frames near frame 0.";
    spec_.version = 3;
    spec_.sequential = true;
    // A frame's mosaic is its background warped in (31 ms a frame on the demo) and 9 MB on disk: at every 10th
    // frame, a frame between costs at most 9 of them again (docs/engine.md).
    spec_.checkpoint_every = 10;
    spec_.inputs = {{"background", ValueType::Image, "premultiplied RGBA: A = where the background was seen"},
                    {"to_frame0", ValueType::Transform, "this frame's pixels -> frame 0's"}};
    spec_.outputs = {{"mosaic", ValueType::Image,
                      "R G B (the weighted mean), A (1 where seen) and log_weight (-inf where never seen), in "
                      "frame 0's pixels; its data window grows to hold every frame seen so far"},
                     {"skipped", ValueType::Number,
                      "1 where this frame was left out, the mosaic the previous frame's unchanged (empty at the first "
                      "frame): its to_frame0 folds it behind the camera, is not finite, or would grow the mosaic past "
                      "max_size (a motion run away); 0 where it was added"}};
    spec_.params = {{"decay", ParamType::Float, 30.0, "frames over which a frame's weight falls by e"},
                    {"max_size", ParamType::Int, int64_t(16384),
                     "largest mosaic side in pixels: a frame that would grow it further is skipped"}};
    spec_.above("decay", 0);
  }
  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    const double decay = p.number("decay");
    const Image& bg = ctx.image("background");
    const int a = bg.channel("A");
    if (bg.channel("R") != 0 || bg.channel("G") != 1 || bg.channel("B") != 2 || a != 3 || bg.nchannels() != 4)
      throw GraphError("needs an RGBA image (RegisterBG's background)", "", "background", t);
    pixels::require_full_frame(bg, "background", t);
    const cv::Matx33d to0 = geometry::matrix_of(std::get<Transform>(*ctx.input("to_frame0")));
    ValuePtr prev_value = ctx.previous("mosaic");
    const Image* prev = prev_value ? &std::get<Image>(*prev_value) : nullptr;
    // A frame that cannot be placed (its motion folds it behind the camera, is not finite, or would grow
    // the mosaic past max_size: a motion run away) is left out, and said so; the run goes on.
    auto skip = [&]() -> Outputs {
      ValuePtr mosaic = prev_value ? prev_value
                                   : std::make_shared<const Value>(Image(bg.width, bg.height, Box{0, 0, 0, 0},
                                                                         {"R", "G", "B", "A", "log_weight"}));
      return {{"mosaic", std::move(mosaic)}, {"skipped", std::make_shared<const Value>(1.0)}};
    };
    // This frame's footprint in frame 0 (its corners in order round the frame), united with what the
    // mosaic already covers; in doubles, as a runaway corner does not fit an int (and NaN fails every test).
    const double max_size = double(p.integer("max_size"));
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300, area = 0;
    cv::Point2d q[4];
    const cv::Vec3d corners[4] = {{0, 0, 1}, {double(bg.width), 0, 1}, {double(bg.width), double(bg.height), 1},
                                  {0, double(bg.height), 1}};
    for (int i = 0; i < 4; ++i) {
      const cv::Vec3d c = to0 * corners[i];
      if (!(c[2] > 0)) return skip();  // folded behind the camera (or not finite)
      q[i] = {c[0] / c[2], c[1] / c[2]};
      x0 = std::min(x0, q[i].x); x1 = std::max(x1, q[i].x);
      y0 = std::min(y0, q[i].y); y1 = std::max(y1, q[i].y);
    }
    for (int i = 0; i < 4; ++i) area += (q[i].x * q[(i + 1) % 4].y - q[(i + 1) % 4].x * q[i].y) / 2;
    if (!(std::fabs(area) > 1e-3 * bg.width * bg.height)) return skip();  // singular: collapsed onto a line
    double wx0 = std::floor(x0), wy0 = std::floor(y0), wx1 = std::ceil(x1), wy1 = std::ceil(y1);
    if (prev && !prev->data.empty()) {
      wx0 = std::min(wx0, double(prev->data.x0)), wy0 = std::min(wy0, double(prev->data.y0));
      wx1 = std::max(wx1, double(prev->data.x1)), wy1 = std::max(wy1, double(prev->data.y1));
    }
    if (!(wx1 - wx0 <= max_size && wy1 - wy0 <= max_size)) return skip();  // run away
    const Box window{int(wx0), int(wy0), int(wx1), int(wy1)};
    // Frame t's background resampled onto the mosaic's pixels (mosaic pixel -> frame 0 -> frame t) over its
    // footprint only, grown by as many pixels as one of its pixels spans there and two more (a bilinear tap's
    // reach): beyond that nothing of the frame lands, and the mosaic before is copied as it is.
    const double spread = std::max((x1 - x0) / bg.width, (y1 - y0) / bg.height);
    const int margin = 2 + int(std::ceil(2 * std::min(spread, max_size)));
    const Box foot = Box{int(std::floor(x0)) - margin, int(std::floor(y0)) - margin, int(std::ceil(x1)) + margin,
                         int(std::ceil(y1)) + margin}
                         .intersected(window);
    cv::Matx33d shift(1, 0, foot.x0, 0, 1, foot.y0, 0, 0, 1);
    cv::Mat src(bg.height, bg.width, CV_32FC4, const_cast<float*>(bg.pixels.data())), warped;
    cv::warpPerspective(src, warped, to0.inv() * shift, cv::Size(foot.width(), foot.height()),
                        cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT, cv::Scalar::all(0));
    Image out(bg.width, bg.height, window, {"R", "G", "B", "A", "log_weight"});
    const float log_w = float(-t / decay);  // weights kept as logarithms: no underflow however long the clip
    const Box had = prev ? prev->data.intersected(window) : Box{0, 0, 0, 0};
    // The mosaic before at (x, y) of this row, or unseen.
    auto before = [&](int x, int y, float* o) {
      if (y >= had.y0 && y < had.y1 && x >= had.x0 && x < had.x1) {
        const float* q = prev->row(y) + size_t(x - prev->data.x0) * 5;
        o[0] = q[0]; o[1] = q[1]; o[2] = q[2]; o[3] = q[4] == kUnseen ? 0.0f : 1.0f; o[4] = q[4];
      } else {
        o[0] = o[1] = o[2] = o[3] = 0.0f; o[4] = kUnseen;
      }
    };
    pixels::parallel_rows(window.y0, window.y1, [&](int ya, int yb) {
      for (int y = ya; y < yb; ++y) {
        float* row = out.row(y) - size_t(window.x0) * 5;
        if (y < foot.y0 || y >= foot.y1) {
          for (int x = window.x0; x < window.x1; ++x) before(x, y, row + size_t(x) * 5);
          continue;
        }
        for (int x = window.x0; x < foot.x0; ++x) before(x, y, row + size_t(x) * 5);
        for (int x = foot.x1; x < window.x1; ++x) before(x, y, row + size_t(x) * 5);
        const float* w = warped.ptr<float>(y - foot.y0);
        for (int x = foot.x0; x < foot.x1; ++x, w += 4) {
          float* o = row + size_t(x) * 5;
          before(x, y, o);
          const float seen = w[3];
          if (seen > 1e-6f && std::isfinite(w[0]) && std::isfinite(w[1]) && std::isfinite(w[2])) {  // NaN: not seen
            // The new sample's weight: exp(-t / decay) times how much of the pixel was seen.
            const float lw = o[4], lnew = log_w + std::log(seen);
            const float lsum = lw == kUnseen ? lnew : std::max(lw, lnew) + std::log1p(std::exp(-std::fabs(lw - lnew)));
            const float k = std::exp(lnew - lsum);  // its share of the total
            o[0] += k * (w[0] / seen - o[0]);
            o[1] += k * (w[1] / seen - o[1]);
            o[2] += k * (w[2] / seen - o[2]);
            o[3] = 1.0f;
            o[4] = lsum;
          }
        }
      }
    });
    return {{"mosaic", std::make_shared<const Value>(std::move(out))}, {"skipped", std::make_shared<const Value>(0.0)}};
  }
};

}  // namespace

void register_mosaic() { Registry::instance().add(std::make_shared<Mosaic>()); }

}  // namespace swg::nodes
