// Colour conversion through OpenColorIO. The OCIO environment variable picks
// a config as in every OCIO application; without it a small built-in config
// (linear, sRGB, rec709, raw) is used.
#pragma once
#include <array>
#include <cstdint>
#include <cstring>
#include <functional>
#include <limits>
#include <memory>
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

// An exact 8-bit encoder of one channel: the code a conversion and the file writer's quantisation make of a
// float (`Scalar8` evaluates that on a batch), found by thresholds, one per code, so a pixel costs a table
// lookup and a comparison instead of the conversion. Null where it would not be exact (the code does not
// rise with the value).
class Code8 {
 public:
  using Scalar8 = std::function<void(const std::vector<float>&, std::vector<uint8_t>&)>;
  static std::shared_ptr<const Code8> make(const Scalar8& q);
  uint8_t encode(float x) const {
    if (!(x >= 0.0f)) return x != x ? nan_ : x == -std::numeric_limits<float>::infinity() ? minus_inf_ : uint8_t(slow(x));
    uint32_t u;
    std::memcpy(&u, &x, 4);
    const size_t b = u >> kShift;
    // Past the last bucket lies only the top code (q rises with x): a matte's 1s and a frame's highlights.
    // (-0, its sign bit set, is past every bucket too, and is no highlight.)
    if (b >= buckets_.size())
      return (u >> 31) ? uint8_t(slow(x)) : x == std::numeric_limits<float>::infinity() ? inf_ : high_;
    const Bucket& B = buckets_[b];
    int code = B.base;
    for (int j = 0; j < B.count; ++j) code += x >= threshold_[size_t(B.first + j)];
    return uint8_t(code);
  }

 private:
  Code8() = default;
  int slow(float x) const;
  static constexpr int kShift = 13;
  struct Bucket { uint8_t base = 0, count = 0; uint16_t first = 0; };
  std::vector<float> threshold_;  // [k]: the least float coded k or more (inf: none)
  std::vector<Bucket> buckets_;
  uint8_t nan_ = 0, inf_ = 0, minus_inf_ = 0, low_ = 0, high_ = 0;
};

// The encoder of channel `channel` (0, 1, 2: R, G, B) of the conversion from -> to followed by `quantize`
// (the writer's float -> 8-bit; memoised by from, to and channel: every caller passes the same); channel -1 or from == to: `quantize` alone (a data channel).
// Null where the conversion mixes channels or the table would not be exact.
using Quantize8 = std::function<void(const float*, uint8_t*, size_t)>;
std::shared_ptr<const Code8> encoder8(const std::string& from, const std::string& to, int channel,
                                      const Quantize8& quantize);

constexpr const char* kLinear = "linear";

// Luminance of linear RGB with Rec. 709 (and sRGB) primaries: Y = 0.2126 R + 0.7152 G + 0.0722 B.
inline float luminance(float r, float g, float b) { return 0.2126f * r + 0.7152f * g + 0.0722f * b; }

}  // namespace swg::color
