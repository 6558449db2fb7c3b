#include "nodes/framehold.h"

#include "graph/error.h"
#include "graph/node.h"

namespace swg::nodes {

namespace {

class FrameHold final : public DeclaredNode {
 public:
  FrameHold() {
    spec_.type = "FrameHold";
    spec_.doc = "Holds one frame of its input at every frame (the first frame's mask for Track, a clean plate).";
    spec_.version = 1;
    spec_.disk_cache = false;  // its value is its input's, already cached
    spec_.inputs = {{"image", ValueType::Image, "the input"}};
    spec_.outputs = {{"image", ValueType::Image, "the input at `frame`"}};
    spec_.params = {{"frame", ParamType::Int, std::string("first"),
                     "the frame held: a number, or first or last, the graph's (a clip numbered from 1001 as from 0)",
                     {"first", "last"}}};
  }
  static int held_frame(const Params& p) {
    if (!p.is_word("frame")) return int(p.integer("frame"));
    return p.string("frame") == "first" ? p.range_first() : p.range_last();
  }
  std::vector<FrameNeed> needs(int t, const Params& p, const std::vector<std::string>& connected) const override {
    return {{"image", held_frame(p)}};
  }
  Outputs compute(const ComputeContext& ctx) const override {
    const int held = held_frame(ctx.params());
    ValuePtr v = ctx.input("image", held);
    if (!v) throw GraphError("frame " + std::to_string(held) + " is outside the graph's frames", "", "frame", ctx.frame());
    return {{"image", v}};
  }
};

}  // namespace

void register_framehold() { Registry::instance().add(std::make_shared<FrameHold>()); }

}  // namespace swg::nodes
