#pragma once
namespace swg::nodes {
// CheckerBoard: a procedural source (as in Nuke), optionally moving and boxed.
void register_checkerboard();
}
