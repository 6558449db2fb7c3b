#pragma once
namespace swg::nodes {
// FrameHold: one frame of its input at every frame (Nuke's FrameHold).
void register_framehold();
}
