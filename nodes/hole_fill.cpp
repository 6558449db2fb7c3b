#include "nodes/hole_fill.h"

#include <stdexcept>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/holes.h"

namespace swg::nodes {

namespace {

class HoleFill final : public DeclaredNode {
 public:
  HoleFill() {
    spec_.type = "HoleFill";
    spec_.doc = "Fills a TrifocalTransfer view's holes by kind, never blending the two: holes inside one layer by "
                "Elliptical Weighted Average of that layer's texels in the reference view; holes between layers "
                "(disocclusions) from the hidden pixels forward-mapped into the view, nearest first; what neither "
                "reaches interpolated by pull-push and marked.";
    spec_.version = 13;
    spec_.frame_free = true;
    // Cheaper to compute again than to read back, as the layers and the view it fills are (docs/engine.md).
    spec_.disk_cache = false;
    spec_.inputs = {{"image", ValueType::Image, "the view: TrifocalTransfer.image"},
                    {"reference", ValueType::Image, "the layer the view was rendered from (TrifocalTransfer.layer)"},
                    {"exposed", ValueType::Image, "TrifocalTransfer.exposed: the hidden pixels in the view", true}};
    spec_.outputs = {{"image", ValueType::Image, "the filled view: R G B A Z L"},
                     {"holes", ValueType::Image,
                      "channel `kind`: 0 covered, 1 a hole within a layer, 2 between layers (filled so), 3 left "
                      "open, 4 inpainted"},
                     {"summary", ValueType::Floats,
                      "hole pixels within layers, between layers, filled within, filled between, inpainted, open"}};
    spec_.params = {
        {"intralayer", ParamType::Choice, std::string("ewa"), "holes inside one layer", {"ewa", "none"}},
        {"interlayer", ParamType::Choice, std::string("exposed"), "holes between layers", {"exposed", "none"}},
        {"max_radius", ParamType::Float, 8.0, "px: the largest EWA footprint axis in the reference view"},
        {"search", ParamType::Int, int64_t(8),
         "px: how far a hole pixel looks for the layers around it and their local map (a wider hole is a gap)"},
        {"depth_jump", ParamType::Float, 0.1,
         "relative depth step that marks a disocclusion inside one layer: filled from the farther side only"},
        {"edge_margin", ParamType::Int, int64_t(1),
         "px: view pixels beside a hole whose texel lies this close to a nearer surface in the reference are filled "
         "as the hole is (a silhouette's mixed pixels, carried with the farther surface: ghost contours); 0 keeps them"},
        {"rest", ParamType::Choice, std::string("inpaint"), "what neither pass fills", {"inpaint", "leave"}}};
    spec_.range("max_radius", 0.5, 256);  // the kernel's own bounds: one contract (nodes/common/holes.cpp)
    spec_.range("search", 1, 254);
    spec_.range("depth_jump", 0, 100);    // and positive: 0 is the kernel's one-line error
    spec_.range("edge_margin", 0, 16);
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    ibr::HoleFillOptions o;
    o.intralayer = p.string("intralayer") == "ewa";
    o.interlayer = p.string("interlayer") == "exposed";
    o.max_radius = p.number("max_radius");
    o.search = int(p.integer("search"));
    o.depth_jump = p.number("depth_jump");
    o.edge_margin = int(p.integer("edge_margin"));
    o.inpaint_rest = p.string("rest") == "inpaint";
    const Image& view = ctx.image("image");
    const Image& reference = ctx.image("reference");
    const Image* exposed = ctx.input("exposed") ? &ctx.image("exposed") : nullptr;
    if (exposed && exposed->data.empty()) exposed = nullptr;  // TrifocalTransfer had nothing hidden
    cv::Mat kinds;
    ibr::HoleFillSummary s;
    Image filled;
    try {
      filled = ibr::fill_holes(view, reference, exposed, o, &kinds, &s);
    } catch (const ibr::BadHoleInput& e) {
      throw GraphError(e.what(), "", e.port, t);
    }
    Image holes(view.width, view.height, Box{0, 0, view.width, view.height}, {"kind"});
    for (int y = 0; y < view.height; ++y)
      for (int x = 0; x < view.width; ++x) holes.row(y)[x] = float(kinds.at<uchar>(y, x));
    Outputs out;
    out["image"] = std::make_shared<const Value>(std::move(filled));
    out["holes"] = std::make_shared<const Value>(std::move(holes));
    out["summary"] = std::make_shared<const Value>(Floats{double(s.intralayer), double(s.interlayer),
                                                          double(s.filled_intralayer), double(s.filled_interlayer),
                                                          double(s.inpainted), double(s.open)});
    return out;
  }
};

}  // namespace

void register_hole_fill() { Registry::instance().add(std::make_shared<HoleFill>()); }

}  // namespace swg::nodes
