#pragma once
namespace swg::nodes {
// Propagate: the previous frame's matte carried into this frame by dense optical flow (DIS).
void register_propagate();
}
