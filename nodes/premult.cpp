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
    spec_.version = 1;
    spec_.disk_cache = false;  // cheaper to recompute than to load
    spec_.inputs = {{"image", ValueType::Image, "the colour (unpremultiplied)"},
                    {"matte", ValueType::Image, "optional alpha source: its A channel, or its only channel", true}};
    spec_.outputs = {{"image", ValueType::Image, "premultiplied RGBA"}};
  }
  Outputs compute(const ComputeContext& ctx) const override {
    Image out = ctx.image("image");
    if (ctx.input("matte")) {
      const Image& m = ctx.image("matte");
      const int mc = pixels::matte_channel(m);
      if (mc < 0) throw GraphError("the matte has no A channel (and more than one channel)", "", "matte", ctx.frame());
      if (!(m.data == out.data))
        throw GraphError("the matte's data window differs from the image's", "", "matte", ctx.frame());
      int a = out.channel("A");
      if (a < 0) {  // add an alpha channel
        Image with(out.width, out.height, out.data, out.channels);
        with.channels.push_back("A");
        with.pixels.assign(size_t(out.data.width()) * out.data.height() * with.channels.size(), 0.0f);
        const int nc = out.nchannels();
        for (size_t i = 0, n = size_t(out.data.width()) * out.data.height(); i < n; ++i)
          std::copy(out.pixels.begin() + i * nc, out.pixels.begin() + (i + 1) * nc, with.pixels.begin() + i * (nc + 1));
        out = std::move(with);
        a = out.nchannels() - 1;
      }
      const int nc = out.nchannels(), mn = m.nchannels();
      for (size_t i = 0, n = size_t(out.data.width()) * out.data.height(); i < n; ++i)
        out.pixels[i * nc + a] = m.pixels[i * mn + mc];
    }
    pixels::premultiply(out);
    return {{"image", std::make_shared<const Value>(std::move(out))}};
  }
};

}  // namespace

void register_premult() { Registry::instance().add(std::make_shared<Premult>()); }

}  // namespace swg::nodes
