#pragma once
namespace swg::nodes {
// Read: image sequences (%04d or ####), single images and movies through
// OpenImageIO, converted to scene-linear with OpenColorIO.
void register_read();
}
