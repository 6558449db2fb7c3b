// Colour conversion through OpenColorIO. The OCIO environment variable picks
// a config as in every OCIO application; without it a small built-in config
// (linear, sRGB, rec709, raw) is used.
#pragma once
#include <string>

#include "graph/hash.h"
#include "graph/value.h"

namespace swg::color {

// The colour space a file of this extension is in when the user says "auto".
std::string default_space_for(const std::string& path);

// Identity of the conversion (for cache keys); throws GraphError on an unknown space.
Digest conversion_id(const std::string& from, const std::string& to);

// Convert R, G, B (or a grey image's Y) in place. Alpha and other data channels are left alone: callers
// pass unpremultiplied colour.
void convert(Image& image, const std::string& from, const std::string& to);

constexpr const char* kLinear = "linear";

// Luminance of linear RGB with Rec. 709 (and sRGB) primaries: Y = 0.2126 R + 0.7152 G + 0.0722 B.
inline float luminance(float r, float g, float b) { return 0.2126f * r + 0.7152f * g + 0.0722f * b; }

}  // namespace swg::color
