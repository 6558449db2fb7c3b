// The depth-paint script (paper section 3.4): a declarative list of operations that build a depth map for
// one image. The format is in docs/depth_paint.md. Parsing checks everything that does not need the image;
// painting checks the rest (a seed outside the image). Both throw ScriptError with one line naming the
// script, the line and the operation.
//
// Coordinates are continuous pixel coordinates as in nodes/common/ibr.h: pixel (i, j) covers
// [i, i+1) x [j, j+1) and is evaluated at its centre (i + 0.5, j + 0.5).
#pragma once
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace swg::paint {

class ScriptError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

enum class OpKind { Region, Set, Plane, Ramp, Offset, Brush };
enum class Falloff { Smooth, Gaussian };

// Where an operation applies: a named region, an inline one (polygon or seed), or the whole image.
struct RegionSpec {
  std::string name;                  // a region defined by an earlier op (empty: none)
  std::vector<cv::Point2d> polygon;  // inline polygon (>= 3 points), even-odd rule
  bool seeded = false;               // inline seed fill
  cv::Point2d seed;
  double tolerance = 0;              // per channel of linear RGB
  bool floating = false;             // compare with the neighbour (true) or with the seed's colour (false)
  bool inline_region() const { return polygon.size() >= 3 || seeded; }
  bool whole_image() const { return name.empty() && !inline_region(); }
};

struct Op {
  OpKind kind = OpKind::Set;
  std::string op;  // as written: "region", "set", ...
  int index = 0;   // in the script's ops list (0-based)
  int line = 0;    // 1-based line of the op in the script (0: unknown)
  std::string defines;  // Region: the name it defines
  RegionSpec where;     // Region: the geometry; others: where they apply
  double depth = 0;                 // Set
  cv::Vec3d inverse{0, 0, 0};       // Plane: 1/depth = a x + b y + c
  cv::Vec3d from{0, 0, 0}, to{0, 0, 0};  // Ramp: [x, y, depth] at each end
  double add = 0, scale = 1;        // Offset: depth * scale + add
  std::vector<cv::Point2d> points;  // Brush: the stroke's polyline (1 point: a dab)
  double radius = 0, amount = 0;
  Falloff falloff = Falloff::Smooth;
};

struct Script {
  std::string name;  // the file (or "inline script"), for messages
  double base = 1;   // depth where no op writes
  std::vector<Op> ops;
};

// YAML text of a script; `name` is how errors name it.
Script parse_script(const std::string& text, const std::string& name);
// Reads and parses a script file.
Script load_script(const std::string& path);

struct Bounds {
  double min_depth = 1e-3, max_depth = 1e6;
};

// The depth map (CV_32F, rgb's size) the script paints on an image (CV_32FC3, linear RGB; seed fills read
// it). Every depth an op writes is clamped to [min_depth, max_depth]: a result below min_depth (or NaN) to
// min_depth, one above max_depth to max_depth; a plane or ramp whose inverse depth reaches 0 or below (past
// its horizon) gives max_depth.
cv::Mat paint_depth(const Script& script, const cv::Mat& rgb, const Bounds& bounds);

}  // namespace swg::paint
