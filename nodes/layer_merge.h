#pragma once
namespace swg::nodes {
// LayerMerge: two layers in one reference view composited by depth, keeping what the nearer one hides.
void register_layer_merge();
}
