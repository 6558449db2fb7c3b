#pragma once
namespace swg::nodes {
// HoleFill: a forward-mapped view's holes filled by kind (paper 3.3): EWA within a layer, exposed pixels between.
void register_hole_fill();
}
