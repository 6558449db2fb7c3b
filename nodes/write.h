#pragma once
namespace swg::nodes {
// Write: EXR, PNG, JPEG (any format OpenImageIO writes) sequences, converted
// back from scene-linear. Files appear atomically (temporary name, then rename).
void register_write();
}
