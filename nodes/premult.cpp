#include "nodes/premult.h"

#include <algorithm>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/pixels.h"

namespace swg::nodes {

namespace {

class Premult final : public DeclaredNode {
 public:
  Premult() {
    spec_.type = "Premult";
    spec_.doc = "Multiplies colour by alpha; with a matte connected, its A (or only) channel becomes the alpha.";
    spec_.version = 2;
    spec_.frame_free = true;
    spec_.disk_cache = false;  // cheaper to recompute than to load
    spec_.inputs = {{"image", ValueType::Image, "the colour (unpremultiplied)"},
                    {"matte", ValueType::Image, "optional alpha source: its A channel, or its only channel", true}};
    spec_.outputs = {{"image", ValueType::Image, "premultiplied RGBA"}};
  }
  Outputs compute(const ComputeContext& ctx) const override {
    const Image& in = ctx.image("image");
    if (!ctx.input("matte")) {
      Image out = in;
      pixels::premultiply(out);
      return {{"image", std::make_shared<const Value>(std::move(out))}};
    }
    Image blank;
    const Image& m = pixels::matte_in_format(ctx.image("matte"), in.width, in.height, blank, "the matte", "the image",
                                             "matte", ctx.frame());
    const int mc = pixels::require_matte_channel(m, "matte", "matte", ctx.frame());
    // Outside the matte's data window alpha is 0, so after premultiplying only the overlap holds pixels.
    const Box window = in.data.intersected(m.data);
    std::vector<std::string> channels = in.channels;
    int a = in.channel("A");
    if (a < 0) {
      channels.push_back("A");
      a = int(channels.size()) - 1;
    }
    Image out(in.width, in.height, window, channels);
    const int nc = out.nchannels(), ic = in.nchannels(), mn = m.nchannels();
    for (int y = window.y0; y < window.y1; ++y) {
      const float* src = in.row(y) + size_t(window.x0 - in.data.x0) * ic;
      const float* alpha = m.row(y) + size_t(window.x0 - m.data.x0) * mn;
      float* o = out.row(y);
      for (int x = window.x0; x < window.x1; ++x, src += ic, alpha += mn, o += nc) {
        std::copy(src, src + ic, o);
        o[a] = alpha[mc];
      }
    }
    pixels::premultiply(out);
    return {{"image", std::make_shared<const Value>(std::move(out))}};
  }
};

}  // namespace

void register_premult() { Registry::instance().add(std::make_shared<Premult>()); }

}  // namespace swg::nodes
