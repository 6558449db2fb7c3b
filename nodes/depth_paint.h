#pragma once
namespace swg::nodes {
// DepthPaint: depth for a single image from a declarative paint script (paper section 3.4).
void register_depth_paint();
}
