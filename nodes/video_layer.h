#pragma once
namespace swg::nodes {
// VideoLayer: a matted sequence (the figure) as a layer: placed, scaled and given a bump depth (paper 3.1).
void register_video_layer();
}
