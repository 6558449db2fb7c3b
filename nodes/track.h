#pragma once
namespace swg::nodes {
// Track: the scaled-prismatic figure tracker (paper 2.1, steps 1, 5 and 6).
void register_track();
}
