#include "nodes/over.h"

#include <algorithm>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/pixels.h"

namespace swg::nodes {

namespace {

// Value of channel c of im at (x, y); zero outside the data window or where the channel is missing.
inline float sample(const Image& im, int c, int x, int y) {
  if (c < 0 || x < im.data.x0 || x >= im.data.x1 || y < im.data.y0 || y >= im.data.y1) return 0.0f;
  return im.row(y)[size_t(x - im.data.x0) * im.nchannels() + c];
}

class Over final : public DeclaredNode {
 public:
  Over() {
    spec_.type = "Over";
    spec_.doc = "Composites A over B with premultiplied alpha: A + B * (1 - A.alpha); B's format is kept.";
    spec_.version = 1;
    spec_.frame_free = true;
    spec_.disk_cache = false;  // cheaper to recompute (or re-read) than to load from the cache
    spec_.inputs = {{"A", ValueType::Image, "foreground, premultiplied", true},
                    {"B", ValueType::Image, "background"}};
    spec_.outputs = {{"image", ValueType::Image, "A over B"}};
    spec_.params = {{"mix", ParamType::Float, 1.0, "0 gives B, 1 gives A over B, between blends the two"}};
  }
  Outputs compute(const ComputeContext& ctx) const override {
    const Image& b = ctx.image("B");
    ValuePtr a_value = ctx.input("A");
    const double mix = ctx.params().number("mix");
    if (!a_value || mix == 0.0) return {{"image", std::make_shared<const Value>(b)}};
    const Image* a = std::get_if<Image>(a_value.get());
    if (!a) throw GraphError("input is not an image", "", "A", ctx.frame());
    // Channels: B's, then any that only A has. A missing alpha counts as zero (as in Nuke).
    std::vector<std::string> channels = b.channels;
    for (const auto& c : a->channels)
      if (std::find(channels.begin(), channels.end(), c) == channels.end()) channels.push_back(c);
    Box data = a->data.united(b.data);
    Image out(b.width, b.height, data, channels);
    const int nc = out.nchannels();
    std::vector<int> in_a(nc), in_b(nc);
    for (int c = 0; c < nc; ++c) {
      in_a[c] = a->channel(channels[c]);
      in_b[c] = b.channel(channels[c]);
    }
    const int a_alpha = a->channel("A");
    const float m = float(mix);
    pixels::parallel_rows(data.y0, data.y1, [&](int y0, int y1) {
      for (int y = y0; y < y1; ++y) {
        float* o = out.row(y);
        for (int x = data.x0; x < data.x1; ++x, o += nc) {
          float alpha = sample(*a, a_alpha, x, y);
          for (int c = 0; c < nc; ++c) {
            float bv = sample(b, in_b[c], x, y);
            float over = sample(*a, in_a[c], x, y) + bv * (1.0f - alpha);
            o[c] = m == 1.0f ? over : bv + m * (over - bv);
          }
        }
      }
    });
    return {{"image", std::make_shared<const Value>(std::move(out))}};
  }
};

}  // namespace

void register_over() { Registry::instance().add(std::make_shared<Over>()); }

}  // namespace swg::nodes
