#pragma once
namespace swg::nodes {
// Warp: an image resampled through a planar transform (Nuke's Transform / CornerPin from a matrix).
void register_warp();
}
