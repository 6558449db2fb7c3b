#pragma once
namespace swg::nodes {
// Mosaic: every frame's background carried into frame 0 through the composed
// motion and averaged, favouring frames near frame 0 (paper Figure 5).
void register_mosaic();
}
