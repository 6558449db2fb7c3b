// HoleFill's two kinds of hole, by construction.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#ifdef __GLIBC__
#include <malloc.h>
#endif

#include <opencv2/imgproc.hpp>

#include "nodes/common/holes.h"
#include "nodes/common/ibr.h"

namespace swg::ibr {
namespace {

constexpr int kW = 200, kH = 150;

// A layer of smooth colour (an exact function of the source position) at constant depth and id.
Image plane_layer(double depth, float id, Box box = Box{0, 0, kW, kH}) {
  Image im(kW, kH, box, {"R", "G", "B", "A", "Z", "L"});
  for (int y = box.y0; y < box.y1; ++y)
    for (int x = box.x0; x < box.x1; ++x) {
      float* p = im.row(y) + size_t(x - box.x0) * 6;
      p[0] = float(0.2 + 0.6 * x / kW), p[1] = float(0.3 + 0.5 * y / kH), p[2] = 0.5f, p[3] = 1;
      p[4] = float(depth), p[5] = id;
    }
  return im;
}

// A far plane (id 0, depth 8) with a near square of flat colour (id 1, depth 2) in front over `square`;
// `hidden`, if given, receives the plane's pixels the square hides (zero elsewhere).
Image plane_with_square(Box square, cv::Vec3f colour, Image* hidden = nullptr) {
  Image composite = plane_layer(8.0, 0);
  if (hidden) *hidden = Image(kW, kH, Box{0, 0, kW, kH}, {"R", "G", "B", "A", "Z", "L"});
  for (int y = square.y0; y < square.y1; ++y)
    for (int x = square.x0; x < square.x1; ++x) {
      float* p = composite.row(y) + size_t(x) * 6;
      if (hidden) std::copy(p, p + 6, hidden->row(y) + size_t(x) * 6);
      p[0] = colour[0], p[1] = colour[1], p[2] = colour[2], p[4] = 2, p[5] = 1;
    }
  return composite;
}

const float* at(const Image& im, int x, int y) { return im.row(y) + size_t(x - im.data.x0) * im.nchannels(); }

TEST(HoleFill, CracksOfAMagnifiedLayerAreFilledByEwaFromTheLayerItself) {
  const Camera c = camera_for(kW, kH, 200);
  const Image layer = plane_layer(4.0, 0);
  const Image view = render_view(layer, c, pose_of({0, 0, 1.2, 0, 0, 0}), kW, kH);  // 1.43x: cracks
  int holes = 0;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) holes += at(view, x, y)[3] > 0 ? 0 : 1;
  ASSERT_GT(holes, kW * kH / 10);
  cv::Mat kinds;
  HoleFillSummary s;
  const Image out = fill_holes(view, layer, nullptr, HoleFillOptions{}, &kinds, &s);
  EXPECT_EQ(s.intralayer, holes);
  EXPECT_EQ(s.interlayer, 0);
  EXPECT_EQ(s.filled_intralayer, holes);
  EXPECT_EQ(s.open, 0);
  // The colour is linear in the source position: the EWA average at the mapped-back footprint is exact
  // up to the footprint's truncation; compare with the true source of each view pixel.
  const double zoom = 4.0 / (4.0 - 1.2);
  double worst = 0;
  for (int y = 2; y < kH - 2; ++y)
    for (int x = 2; x < kW - 2; ++x) {
      if (kinds.at<uchar>(y, x) != kIntralayer) continue;
      const double sx = (x + 0.5 - kW / 2.0) / zoom + kW / 2.0;
      const double sy = (y + 0.5 - kH / 2.0) / zoom + kH / 2.0;
      worst = std::max(worst, std::abs(at(out, x, y)[0] - (0.2 + 0.6 * (sx - 0.5) / kW)));
      worst = std::max(worst, std::abs(at(out, x, y)[1] - (0.3 + 0.5 * (sy - 0.5) / kH)));
      ASSERT_NEAR(at(out, x, y)[4], 4.0 - 1.2, 1e-3);
    }
  EXPECT_LT(worst, 0.004);  // about a third of a source pixel's colour step
}

TEST(HoleFill, DisocclusionIsFilledOnlyFromTheExposedPixelsNeverBlended) {
  const Camera c = camera_for(kW, kH, 200);
  // Reference composite: a far plane with a red near square in front; hidden: the plane behind the square.
  Image hidden;
  const Image composite = plane_with_square(Box{80, 50, 120, 100}, cv::Vec3f(1, 0, 0), &hidden);
  const Pose view = pose_of({0.4, 0, 0, 0, 0, 0});  // the square moves 40 px left, the plane 10
  const Image v = render_view(composite, c, view, kW, kH);
  const Image exposed = render_view(hidden, c, view, kW, kH);
  cv::Mat kinds;
  HoleFillSummary s;
  HoleFillOptions crisp;  // the square's edge is exact: no mixed pixels beside the strip to make holes of
  crisp.edge_margin = 0;
  const Image out = fill_holes(v, composite, &exposed, crisp, &kinds, &s);
  // The 30 px strip the square uncovered (50 rows) is filled from the exposed pixels; the 10 px column
  // beyond the reference's frame at the right has nothing to expose and is inpainted.
  EXPECT_EQ(s.filled_interlayer, 30 * 50);
  EXPECT_EQ(s.inpainted, 10 * kH);
  EXPECT_EQ(s.interlayer, s.filled_interlayer + s.inpainted);
  int checked = 0;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      if (kinds.at<uchar>(y, x) != kInterlayer) continue;
      const float* o = at(out, x, y);
      const float* e = at(exposed, x, y);
      for (int k = 0; k < 4; ++k) ASSERT_EQ(o[k], e[k]);  // exactly the exposed pixel: nothing mixed in
      EXPECT_EQ(o[5], 0.0f);
      EXPECT_NE(o[0], 1.0f);  // not the square's red
      ++checked;
    }
  EXPECT_EQ(checked, s.filled_interlayer);
  // Without exposed pixels the disocclusion is not smeared from either side by EWA: left open, or
  // inpainted and marked so.
  HoleFillOptions leave = crisp;
  leave.inpaint_rest = false;
  HoleFillSummary none;
  fill_holes(v, composite, nullptr, leave, nullptr, &none);
  EXPECT_EQ(none.filled_interlayer, 0);
  EXPECT_EQ(none.filled_intralayer, s.filled_intralayer);
  EXPECT_GE(none.open, s.interlayer);
  cv::Mat painted_kinds;
  HoleFillSummary painted;
  fill_holes(v, composite, nullptr, crisp, &painted_kinds, &painted);
  EXPECT_EQ(painted.inpainted, none.open);
  EXPECT_EQ(painted.open, 0);
  EXPECT_EQ(cv::countNonZero(painted_kinds == kInpainted), none.open);
}

// One layer with a depth step in it: a red square of the same id in front of a far plane whose blue is 0.5
// everywhere, seen from a camera that moves the square 50 px left and the plane 10 px. Any blend of the two
// surfaces shows as a blue strictly between 0 and 0.5.
struct StepInOneLayer {
  Image out;
  cv::Mat kinds;
  HoleFillSummary summary;
  StepInOneLayer() {
    const Camera c = camera_for(kW, kH, 200);
    Image layer = plane_with_square(Box{80, 50, 120, 100}, cv::Vec3f(1, 0, 0));
    for (int y = 50; y < 100; ++y)
      for (int x = 80; x < 120; ++x) layer.row(y)[size_t(x) * 6 + 5] = 0;  // one layer id for both surfaces
    const Image v = render_view(layer, c, pose_of({0.4, 0, 0.5, 0, 0, 0}), kW, kH);
    out = fill_holes(v, layer, nullptr, HoleFillOptions{}, &kinds, &summary);
  }
  // The hole pixels of `kind` that are all far plane, all square, and a blend of the two. (Within 1e-3: pull-push's
  // far bias leaves the square (2 / 8)^8 of the plane's weight, and its coarse cells up to 4e-4 of its colour.)
  std::array<int, 3> far_near_blend(HoleKind kind) const {
    std::array<int, 3> n{0, 0, 0};
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        if (kinds.at<uchar>(y, x) != kind) continue;
        const float b = at(out, x, y)[2];
        n[std::abs(b - 0.5f) < 1e-3f ? 0 : b < 1e-3f ? 1 : 2] += 1;
      }
    return n;
  }
};

// The square's cracks (it is magnified) are EWA-filled from the square alone, and the gap it opens beside
// it is not taken for the plane continued (the square hides the plane there in the reference): each fit's
// texels are bounded by the reference depths of the pixels it was fitted to. Before HoleFill v9 about 400
// hole pixels blended here (cracks by the step averaged both surfaces; the plane's fit, continued under the
// square, counted as covering and was EWA-filled red).
TEST(HoleFill, AcrossADepthStepInOneLayerEwaTakesOnlyTheFittedSurface) {
  const StepInOneLayer step;
  EXPECT_EQ(step.summary.open, 0);
  const auto intra = step.far_near_blend(kIntralayer);
  EXPECT_EQ(intra[2], 0) << "EWA blended the two surfaces";
  EXPECT_GT(intra[1], 500);  // the square's cracks
  // The gap is no surface's continuation: the farther side's pixels extend into it (pull-push deeper in).
  const auto rest = step.far_near_blend(kInpainted);
  EXPECT_EQ(rest[1], 0);
  EXPECT_GT(rest[0], 1500);  // of about 2650 (the gap: about 40 x 50 px less the square's magnification)
}

// Texels without a depth (Z 0: a ground truth's unknown disparities) are not transferred, so they leave a
// hole in the view; the surface around it continues over it, and EWA takes those texels as any depth's.
TEST(HoleFill, TexelsWithoutADepthAreTheSurroundingSurfacesToEwa) {
  const Camera c = camera_for(kW, kH, 200);
  Image layer = plane_layer(4.0, 0);
  for (int y = 60; y < 70; ++y)
    for (int x = 90; x < 100; ++x) {
      float* p = layer.row(y) + size_t(x) * 6;
      p[1] = 1, p[4] = 0;  // green, no depth
    }
  const Image v = render_view(layer, c, pose_of({0.2, 0, 0, 0, 0, 0}), kW, kH);
  cv::Mat kinds;
  const Image out = fill_holes(v, layer, nullptr, HoleFillOptions{}, &kinds);
  int inside = 0;
  for (int y = 62; y < 68; ++y)  // inside the patch, which moved 10 px left
    for (int x = 82; x < 88; ++x) {
      if (at(v, x, y)[3] > 0) continue;
      ++inside;
      ASSERT_EQ(kinds.at<uchar>(y, x), kIntralayer) << x << "," << y;
      ASSERT_NEAR(at(out, x, y)[1], 1.0f, 1e-4) << x << "," << y;
    }
  EXPECT_EQ(inside, 36);
}

// Deeper into that gap than `search` pull-push fills it, and keeps to the farther side of the step: about
// 500 of the gap's 2650 pixels blended the square's red in before (a cell of the pyramid that held only the
// square was as good as any to them).
TEST(HoleFill, AcrossADepthStepInOneLayerOnlyTheFartherSideFillsTheGap) {
  const StepInOneLayer step;
  EXPECT_EQ(step.far_near_blend(kInpainted)[2], 0);
}

// Every kind of hole at once (cracks of a magnified far plane, the strip a moved near square uncovers, the
// frame's edge): the result does not depend on the thread count (HoleFill's row pairs, and the local maps
// their cells share, are the unit of work).
TEST(HoleFill, TheResultIgnoresThreadCount) {
  const Camera c = camera_for(kW, kH, 200);
  const Image composite = plane_with_square(Box{80, 50, 120, 100}, cv::Vec3f(1, 0, 0));
  const Views v = render_views(composite, nullptr, c, pose_of({0.3, 0.1, 1.5, 0, 2, 1}), kW, kH);
  cv::Mat kinds_one, kinds_many;
  HoleFillSummary s;
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  const Image one = fill_holes(v.image, composite, &v.exposed, HoleFillOptions{}, &kinds_one, &s);
  cv::setNumThreads(std::max(2, threads));
  const Image many = fill_holes(v.image, composite, &v.exposed, HoleFillOptions{}, &kinds_many, nullptr);
  cv::setNumThreads(threads);
  ASSERT_GT(s.intralayer, 0);
  ASSERT_GT(s.interlayer, 0);
  EXPECT_EQ(one.pixels, many.pixels);
  EXPECT_EQ(cv::countNonZero(kinds_one != kinds_many), 0);
}

TEST(HoleFill, AFartherSurfaceSeenThroughCracksOfANearerOneIsReplacedByIt) {
  const Camera c = camera_for(kW, kH, 200);
  const Image composite = plane_with_square(Box{70, 45, 130, 105}, cv::Vec3f(0.9f, 0.1f, 0.1f));
  const Image v = render_view(composite, c, pose_of({0, 0, 0.6, 0, 0, 0}), kW, kH);  // the square x1.43
  // The square now spans about x 57..143, y 39..111: inside it, check the middle.
  int through = 0;
  for (int y = 50; y < 100; ++y)
    for (int x = 65; x < 135; ++x) through += at(v, x, y)[3] > 0 && at(v, x, y)[4] > 5 ? 1 : 0;
  ASSERT_GT(through, 50);  // the wall's pixels by the square's edge landed in its cracks
  const Image out = fill_holes(v, composite, nullptr, HoleFillOptions{});
  for (int y = 50; y < 100; ++y)
    for (int x = 65; x < 135; ++x) {
      ASSERT_NEAR(at(out, x, y)[4], 1.4f, 1e-3) << x << "," << y;
      ASSERT_EQ(at(out, x, y)[5], 1.0f);
    }
}

TEST(HoleFill, DegenerateAndHugeEllipsesAreClamped) {
  // A view whose every covered pixel claims the same source (a collapsed map: J = 0) and one whose map is
  // enormous across and collapsed down (J = diag(1000, 0)): both fill with finite values.
  for (double scale : {0.0, 1000.0}) {
    Image v(kW, kH, Box{0, 0, kW, kH}, {"R", "G", "B", "A", "Z", "L", "sx", "sy"});
    for (int y = 0; y < kH; ++y)
      for (int x = 0; x < kW; ++x) {
        if ((x + y) % 3 == 0) continue;  // holes
        float* p = v.row(y) + size_t(x) * 8;
        p[0] = p[1] = p[2] = 0.5f, p[3] = 1, p[4] = 3, p[5] = 0;
        p[6] = float(100 + scale * (x - 100)), p[7] = 75;
      }
    const Image ref = plane_layer(3.0, 0);
    HoleFillOptions o;
    o.max_radius = 4;
    HoleFillSummary s;
    const Image out = fill_holes(v, ref, nullptr, o, nullptr, &s);
    for (float f : out.pixels) ASSERT_TRUE(std::isfinite(f));
    EXPECT_GT(s.filled_intralayer, 0) << scale;
  }
}

#ifdef __GLIBC__
// The view and the filled image are allocated without a zero-fill: every hole must be written as zero by
// the code, not found so in fresh memory. glibc's M_PERTURB makes fresh heap memory non-zero to tell.
TEST(HoleFill, HolesAreWrittenZeroNotFoundSoInMemory) {
  mallopt(M_MMAP_THRESHOLD, 256 << 20);  // frame-sized blocks from the heap, where M_PERTURB applies
  mallopt(M_PERTURB, 0x5a);
  const Camera c = camera_for(kW, kH, 200);
  const Image layer = plane_layer(4.0, 0, Box{20, 10, kW - 30, kH - 20});  // the border strips stay holes
  Image hidden = plane_layer(6.0, 1, Box{60, 40, 120, 90});
  const Views v = render_views(layer, &hidden, c, pose_of({0.2, 0, 1.2, 0, 0, 0}), kW, kH);  // cracks too
  HoleFillOptions leave;
  leave.intralayer = leave.interlayer = leave.inpaint_rest = false;
  const Image open = fill_holes(v.image, layer, &v.exposed, leave);
  mallopt(M_PERTURB, 0);
  int holes = 0;
  for (const Image* im : {&v.image, &v.exposed, &open}) {
    const int a = im->channel("A"), nc = im->nchannels();
    for (int y = im->data.y0; y < im->data.y1; ++y)
      for (int x = im->data.x0; x < im->data.x1; ++x) {
        const float* p = im->row(y) + size_t(x - im->data.x0) * nc;
        if (p[a] > 0) continue;
        ++holes;
        for (int k = 0; k < nc; ++k) ASSERT_EQ(p[k], 0.0f) << "channel " << im->channels[size_t(k)] << " at " << x << "," << y;
      }
  }
  EXPECT_GT(holes, kW * kH / 5);
}
#endif

TEST(HoleFill, AnEmptyViewIsAllOpen) {
  Image v(kW, kH, Box{0, 0, kW, kH}, {"R", "G", "B", "A", "Z", "L", "sx", "sy"});
  HoleFillSummary s;
  const Image out = fill_holes(v, plane_layer(3.0, 0), nullptr, HoleFillOptions{}, nullptr, &s);
  EXPECT_EQ(s.open, kW * kH);
  for (float f : out.pixels) ASSERT_EQ(f, 0.0f);
}

}  // namespace
// The separable distance HoleFill uses to skip pixels deep in a hole is OpenCV's L1 distance transform,
// exactly, on shapes that exercise both passes: thin frames, blocks of columns wider and narrower than
// the column pass's block, sparse and dense covered pixels, and none at all.
TEST(HoleFill, CityBlockDistanceIsOpenCvsL1DistanceTransform) {
  cv::RNG rng(7);
  for (const cv::Size size : {cv::Size(1, 1), cv::Size(1, 40), cv::Size(40, 1), cv::Size(63, 17), cv::Size(130, 90),
                              cv::Size(300, 7)})
    for (const double covered : {0.0, 0.002, 0.05, 0.5, 1.0}) {
      cv::Mat labels(size, CV_8U);
      for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x)
          labels.at<uchar>(y, x) = rng.uniform(0.0, 1.0) < covered ? uchar(rng.uniform(0, 3)) : uchar(255);
      cv::Mat theirs;
      cv::distanceTransform(labels == 255, theirs, cv::DIST_L1, 3, CV_8U);
      for (const int limit : {1, 3, 8, 32, 33, 254}) {  // (both ways along rows: steps up to 32, sweeps above)
        cv::Mat clipped = cv::min(theirs, limit + 1);
        const cv::Mat ours = city_block_distance(labels, 255, limit);
        EXPECT_EQ(cv::countNonZero(ours != clipped), 0) << size << " covered " << covered << " limit " << limit;
      }
    }
}

// The first pixel not empty along a ray, walked one step at a time: what the ray distances must give.
int walked_ray(const cv::Mat& labels, uchar empty, int x, int y, int dx, int dy, int limit) {
  for (int s = 1; s <= limit; ++s) {
    const int xx = x + dx * s, yy = y + dy * s;
    if (xx < 0 || xx >= labels.cols || yy < 0 || yy >= labels.rows) break;
    if (labels.at<uchar>(yy, xx) != empty) return s;
  }
  return limit + 1;
}

// The search's ray distances against the walk, every pixel and direction: along rows (8 labels a word,
// and the few before an edge one at a time) and across them (the planes' row-to-row sweep), on frames
// thinner and wider than a word, with sparse and dense labels, either empty value, limits from 1 to 254.
TEST(HoleFill, RayDistancesAreTheFirstLabelWalkedAlongEachRay) {
  cv::RNG rng(11);
  for (const cv::Size size : {cv::Size(1, 1), cv::Size(1, 30), cv::Size(30, 1), cv::Size(9, 9), cv::Size(70, 23)})
    for (const double covered : {0.0, 0.03, 0.3, 1.0})
      for (const uchar empty : {uchar(255), uchar(0)}) {
        cv::Mat labels(size, CV_8U);
        for (int y = 0; y < size.height; ++y)
          for (int x = 0; x < size.width; ++x)
            labels.at<uchar>(y, x) = rng.uniform(0.0, 1.0) < covered ? uchar(rng.uniform(1, 254)) : empty;
        for (const int limit : {1, 3, 8, 9, 17, 254}) {
          const std::array<cv::Mat, 6> across = ray_distances_across_rows(labels, empty, limit);
          int wrong = 0;
          for (int y = 0; y < size.height; ++y)
            for (int x = 0; x < size.width; ++x)
              for (int k = 0; k < 8; ++k) {
                const int ours = k < 2 ? ray_distance_along_row(labels.ptr<uchar>(y), size.width, empty, x, kRayDx[k], limit)
                                       : across[size_t(k - 2)].at<uchar>(y, x);
                wrong += ours != walked_ray(labels, empty, x, y, kRayDx[k], kRayDy[k], limit);
              }
          EXPECT_EQ(wrong, 0) << size << " covered " << covered << " empty " << int(empty) << " limit " << limit;
        }
      }
}

}  // namespace swg::ibr
