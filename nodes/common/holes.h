// Hole filling for views made by forward mapping (paper 3.3). Two kinds of hole, never blended:
// - intralayer: surrounded by one layer's pixels (a surface stretched by the new view). Filled by Greene
//   and Heckbert's Elliptical Weighted Average of the layer's own texels: the hole pixel's footprint is
//   mapped back into the reference view through the local affine fit of the inverse map (sx, sy) of the
//   pixels around it, widened by a unit reconstruction filter, its axes clamped to [0.5, max_radius] px.
//   With a reference Z, only texels within the reference depths of the pixels the map was fitted to
//   (widened by depth_jump) count, for EWA and for whether the surface covers the hole at all: a surface
//   of the same layer at another depth is not smeared in. Texels without a depth (Z <= 0, not finite)
//   count as any depth's.
// - interlayer: bordered by different layers (a disocclusion). Filled only from the layers' hidden pixels
//   forward-mapped into the same view (TrifocalTransfer.exposed), nearest first.
// Before either: covered pixels beside a gap whose texel lies within `edge_margin` of a nearer surface in the
// reference (a silhouette's mixed pixels, carried with the farther surface) are made holes.
// A hole pixel's kind: whether a layer around it (the first covered pixel in each of 8 directions, within
// `search`) continues over it. What neither
// pass fills (nothing of any layer maps there: beyond the reference's frame, behind every layer) is
// interpolated from what was filled by pull-push, and marked so; or left open (all zero).
#pragma once
#include <array>
#include <stdexcept>
#include <string>
#include <opencv2/core.hpp>

#include "graph/value.h"

namespace swg::ibr {

enum HoleKind : uint8_t { kCovered = 0, kIntralayer = 1, kInterlayer = 2, kOpen = 3, kInpainted = 4 };

struct HoleFillOptions {
  bool intralayer = true;   // EWA (else intralayer holes stay open)
  bool interlayer = true;   // from the exposed pixels (else interlayer holes stay open)
  double max_radius = 8;    // px: the largest EWA ellipse axis in the reference view
  int search = 8;           // px (0 to 254): how far a hole pixel looks for the layers around it and their local map
  double depth_jump = 0.1;  // relative depth step between neighbours that marks a disocclusion in one layer
  int edge_margin = 1;      // px: a silhouette's mixed texels beside a gap, made holes (drop_ghost_contours)
  bool inpaint_rest = true; // inpaint what neither pass fills (else leave it open)
  int far_bias = 8;         // that inpainting weighs filled pixels by (Z / Z_max)^far_bias: the background
  // ... and keeps to the farther side where its pyramid's neighbouring cells differ in depth by a step: the
  // ratio (1 + depth_jump)^spacing a surface cannot make between cells that far apart, and at most this (a
  // coarse cell's slanted surface; as one ratio at every level, 1.25 cost the room's disocclusions 0.016
  // SSIM and cones' views 6-8 0.3 dB in the holes, docs/render-bench.md).
  double inpaint_step = 2;
};

struct HoleFillSummary {
  int intralayer = 0, interlayer = 0;  // hole pixels of each kind
  int filled_intralayer = 0, filled_interlayer = 0;
  int inpainted = 0;  // filled by neither pass, inpainted
  int open = 0;       // left unfilled (inpaint_rest off, or nothing at all to inpaint from)
};

// view: channels R G B A Z L sx sy over its whole format (render_view's); reference: the layer it was
// rendered from (R G B, optional A, L and Z: with Z, depth jumps are respected); exposed: the hidden pixels
// in the view (render_views), or null. Returns R G B A Z L; `kinds` (optional) receives a CV_8U map of
// HoleKind per pixel (kIntralayer, kInterlayer: filled so; kInpainted; kOpen: left all zero).
// An input or option fill_holes cannot use; `port` names it (image, reference, exposed, or the option).
struct BadHoleInput : std::invalid_argument {
  BadHoleInput(std::string port_name, const std::string& what)
      : std::invalid_argument(what), port(std::move(port_name)) {}
  std::string port;
};

Image fill_holes(const Image& view, const Image& reference, const Image* exposed, const HoleFillOptions& options,
                 cv::Mat* kinds = nullptr, HoleFillSummary* summary = nullptr);

// City-block (L1) distance from each pixel of a CV_8U label map to the nearest pixel whose label is not
// `empty`, saturated at limit + 1 (1 <= limit <= 254; all limit + 1 when every pixel is empty); what
// cv::distanceTransform(labels == empty, DIST_L1, 3, CV_8U) gives, clipped so (tested), computed separably
// (rows, then columns) in parallel.
cv::Mat city_block_distance(const cv::Mat& labels, uchar empty, int limit = 254);

// The 8 directions a hole pixel looks along for the layers around it, as (dx, dy): left, right, up, down,
// then the diagonals up-left, up-right, down-left, down-right.
constexpr int kRayDx[8] = {-1, 1, 0, 0, -1, 1, -1, 1}, kRayDy[8] = {0, 0, -1, 1, -1, -1, 1, 1};

// How many steps along a direction a pixel's first pixel not `empty` lies, limit + 1 where there is none
// within limit steps or before the frame's edge (1 <= limit <= 254). Walking each ray of each hole pixel
// cost more in its unpredictable exits than in its reads; instead:
// - along the row (directions 0 and 1) at one pixel, 8 labels per word read;
// - for the six directions with a vertical step (2 to 7), for every pixel at once: element k - 2, a CV_8U
//   map, each row from the one before it, in parallel by direction.
int ray_distance_along_row(const uchar* row, int width, uchar empty, int x, int dx, int limit);
std::array<cv::Mat, 6> ray_distances_across_rows(const cv::Mat& labels, uchar empty, int limit);

}  // namespace swg::ibr
