#pragma once
namespace swg::nodes {
// Motion: per pixel, how far it moved unlike the background (dense flow less the background's motion).
void register_motion();
}
