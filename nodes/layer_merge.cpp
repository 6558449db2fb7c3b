#include "nodes/layer_merge.h"

#include <algorithm>
#include <cmath>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/pixels.h"

namespace swg::nodes {

namespace {

// One layer pixel read by channel name, zero outside the data window.
struct LayerReader {
  const Image& im;
  int r, g, b, a, z, l;
  float default_id;
  LayerReader(const Image& image, float id, const std::string& port, int t)
      : im(image), r(image.channel("R")), g(image.channel("G")), b(image.channel("B")), a(image.channel("A")),
        z(image.channel("Z")), l(image.channel("L")), default_id(id) {
    if (r < 0 || g < 0 || b < 0 || z < 0) throw GraphError("a layer needs channels R G B and Z", "", port, t);
  }
  // R G B A Z L into px; false where the layer has no surface (alpha 0, or depth not positive and finite).
  bool get(int x, int y, float* px) const {
    if (x < im.data.x0 || x >= im.data.x1 || y < im.data.y0 || y >= im.data.y1) return false;
    const float* p = im.row(y) + size_t(x - im.data.x0) * im.nchannels();
    px[3] = a >= 0 ? p[a] : 1.0f;
    px[4] = p[z];
    if (!(px[3] > 0) || !(px[4] > 0) || !std::isfinite(px[4])) return false;
    px[0] = p[r], px[1] = p[g], px[2] = p[b], px[5] = l >= 0 ? p[l] : default_id;
    return true;
  }
};

class LayerMerge final : public DeclaredNode {
 public:
  LayerMerge() {
    spec_.type = "LayerMerge";
    spec_.doc = "Composites two layers seen from the same reference camera by depth, pixel by pixel (the nearer "
                "over the farther, premultiplied), once, as the reference view novel views are transferred from "
                "(paper 3.2); keeps the nearest surface each pixel hides for filling disocclusions.";
    spec_.version = 2;
    spec_.frame_free = true;
    spec_.disk_cache = false;  // cheaper to recompute than to load: 14 ms a frame for both outputs, against 16 ms to read one RGBA frame back (docs/engine.md)
    spec_.inputs = {{"back", ValueType::Image, "a layer: R G B, optional A and L, Z"},
                    {"front", ValueType::Image, "another layer in the same view (any depth: order is per pixel)"},
                    {"hidden", ValueType::Image, "what an earlier merge hid (its `hidden`), to chain merges", true}};
    spec_.outputs = {{"layer", ValueType::Image, "the composite: R G B A, Z and L of the nearest surface"},
                     {"hidden", ValueType::Image,
                      "the nearest surface behind the composite's: R G B A Z L, over the box that holds any"}};
    spec_.params = {{"back_id", ParamType::Int, int64_t(0), "layer id of back's pixels where it has no L channel"},
                    {"front_id", ParamType::Int, int64_t(1), "layer id of front's pixels where it has no L channel"}};
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    const Image& back = ctx.image("back");
    const Image& front = ctx.image("front");
    if (front.width != back.width || front.height != back.height)
      throw GraphError("front's format differs from back's", "", "front", t);
    const LayerReader rb(back, float(p.integer("back_id")), "back", t);
    const LayerReader rf(front, float(p.integer("front_id")), "front", t);
    const Image* hidden_in = ctx.input("hidden") ? &ctx.image("hidden") : nullptr;
    if (hidden_in && (hidden_in->width != back.width || hidden_in->height != back.height))
      throw GraphError("the hidden pixels' format differs from back's", "", "hidden", t);
    const LayerReader* rh = nullptr;
    std::unique_ptr<LayerReader> rh_holder;
    if (hidden_in) rh = (rh_holder = std::make_unique<LayerReader>(*hidden_in, 0.0f, "hidden", t)).get();

    const int w = back.width, h = back.height;
    const std::vector<std::string> ch = {"R", "G", "B", "A", "Z", "L"};
    Image out(w, h, Box{0, 0, w, h}, ch), hidden(w, h, Box{0, 0, w, h}, ch);
    pixels::parallel_rows(0, h, [&](int y0, int y1) {
      float b[6], f[6], old[6];
      for (int y = y0; y < y1; ++y) {
        float* o = out.row(y);
        float* hd = hidden.row(y);
        for (int x = 0; x < w; ++x, o += 6, hd += 6) {
          const bool hb = rb.get(x, y, b), hf = rf.get(x, y, f), hh = rh && rh->get(x, y, old);
          const float* near = nullptr;
          const float* far = nullptr;
          if (hb && hf) {
            near = f[4] <= b[4] ? f : b;  // a tie goes to the front
            far = near == f ? b : f;
          } else if (hb || hf) {
            near = hb ? b : f;
          }
          if (near) {
            const float k = far ? 1 - near[3] : 0;  // the farther one shows through a soft edge
            for (int c = 0; c < 4; ++c) o[c] = near[c] + (far ? k * far[c] : 0);
            o[4] = near[4];
            o[5] = near[5];
          }
          // The nearest of what this merge covers and what earlier merges hid.
          const float* behind = far;
          if (hh && (!behind || old[4] < behind[4])) behind = old;
          if (behind)
            for (int c = 0; c < 6; ++c) hd[c] = behind[c];
        }
      }
    });
    return {{"layer", std::make_shared<const Value>(std::move(out))},
            {"hidden", std::make_shared<const Value>(pixels::cropped_to_alpha(hidden))}};
  }
};

}  // namespace

void register_layer_merge() { Registry::instance().add(std::make_shared<LayerMerge>()); }

}  // namespace swg::nodes
