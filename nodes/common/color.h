// Colour conversion through OpenColorIO. The OCIO environment variable picks
// a config as in every OCIO application; without it a small built-in config
// (linear, sRGB, rec709, raw) is used.
#pragma once
#include <array>
#include <string>
#include <vector>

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

// The channels convert() converts: R, G, B, or a grey image's Y; none for a matte or other data.
std::vector<int> colour_channels(const Image& image);

// A conversion as one table per channel (R, G, B) over `levels` (the values a file's integer codes read
// as): where the conversion treats each channel alone, tables[c][i] is what convert() makes of levels[i]
// in channel c, so an 8- or 16-bit file converts by lookup. Empty tables where channels mix (a matrix).
using CodeTables = std::array<std::vector<float>, 3>;
CodeTables code_tables(const std::vector<float>& levels, const std::string& from, const std::string& to);

constexpr const char* kLinear = "linear";

// Luminance of linear RGB with Rec. 709 (and sRGB) primaries: Y = 0.2126 R + 0.7152 G + 0.0722 B.
inline float luminance(float r, float g, float b) { return 0.2126f * r + 0.7152f * g + 0.0722f * b; }

}  // namespace swg::color
