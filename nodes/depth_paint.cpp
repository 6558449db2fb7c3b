#include "nodes/depth_paint.h"

namespace swg::nodes {

void register_depth_paint() {}  // placeholder: the node is being written

}  // namespace swg::nodes
