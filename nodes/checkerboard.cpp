#include "nodes/checkerboard.h"

#include <cmath>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/pixels.h"

namespace swg::nodes {

namespace {

class CheckerBoard final : public DeclaredNode {
 public:
  CheckerBoard() {
    spec_.type = "CheckerBoard";
    spec_.doc = "A checker pattern of two premultiplied RGBA colours, moving by a velocity per frame, "
                "optionally inside a box (its data window).";
    spec_.version = 1;
    spec_.disk_cache = false;  // cheaper to recompute (or re-read) than to load from the cache
    spec_.outputs = {{"image", ValueType::Image, "the pattern, RGBA"}};
    spec_.params = {
        {"width", ParamType::Int, int64_t(854), "format width in pixels"},
        {"height", ParamType::Int, int64_t(480), "format height in pixels"},
        {"size", ParamType::Float, 32.0, "square size in pixels"},
        {"color0", ParamType::Floats, std::vector<double>{0.05, 0.05, 0.05, 1.0}, "RGBA of the even squares", {}, 4},
        {"color1", ParamType::Floats, std::vector<double>{0.5, 0.5, 0.5, 1.0}, "RGBA of the odd squares", {}, 4},
        {"offset", ParamType::Floats, std::vector<double>{0.0, 0.0}, "pattern offset in pixels", {}, 2},
        {"velocity", ParamType::Floats, std::vector<double>{0.0, 0.0}, "pixels per frame the pattern moves", {}, 2},
        {"box", ParamType::Floats, std::vector<double>{0, 0, 0, 0},
         "x0 y0 x1 y1 of the data window (all zero: the whole format), moving with the pattern", {}, 4},
    };
    spec_.range("width", 1, 1 << 16);
    spec_.range("height", 1, 1 << 16);
    spec_.above("size", 0);
  }
  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int w = int(p.integer("width")), h = int(p.integer("height"));
    const double size = p.number("size");
    const auto& c0 = p.floats("color0");
    const auto& c1 = p.floats("color1");
    const auto& off = p.floats("offset");
    const auto& vel = p.floats("velocity");
    const auto& box = p.floats("box");
    const double dx = off[0] + vel[0] * ctx.frame(), dy = off[1] + vel[1] * ctx.frame();
    Box data{0, 0, w, h};
    if (box[0] != 0 || box[1] != 0 || box[2] != 0 || box[3] != 0) {
      data = Box{int(std::floor(box[0] + dx)), int(std::floor(box[1] + dy)), int(std::floor(box[2] + dx)),
                 int(std::floor(box[3] + dy))};
      if (data.empty()) data = Box{};
    }
    Image im(w, h, data, {"R", "G", "B", "A"});
    pixels::parallel_rows(data.y0, data.y1, [&](int y0, int y1) {
      for (int y = y0; y < y1; ++y) {
        float* o = im.row(y);
        long cy = long(std::floor((y + 0.5 - dy) / size));
        for (int x = data.x0; x < data.x1; ++x, o += 4) {
          long cx = long(std::floor((x + 0.5 - dx) / size));
          const auto& c = ((cx + cy) & 1) ? c1 : c0;
          for (int k = 0; k < 4; ++k) o[k] = float(c[k]);
        }
      }
    });
    return {{"image", std::make_shared<const Value>(std::move(im))}};
  }
};

}  // namespace

void register_checkerboard() { Registry::instance().add(std::make_shared<CheckerBoard>()); }

}  // namespace swg::nodes
