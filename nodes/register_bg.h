#pragma once
namespace swg::nodes {
// RegisterBG: direct registration of a frame's background onto the previous
// frame's reconstructed background, and that background's holes filled (paper 2.1, steps 3-4).
void register_register_bg();
}
