#pragma once
namespace swg::nodes {
// Premult: colour multiplied by alpha, the alpha optionally taken from another image (Nuke's Copy + Premult).
void register_premult();
}
