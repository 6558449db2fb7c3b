// The depth-paint script interpreter (nodes/common/paint.h): exact planar maths, sharp region edges, the
// brush's footprint, clamping, and one-line errors naming the script, the op and its line.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "nodes/common/paint.h"

using namespace swg::paint;

namespace {

const int W = 80, H = 60;

cv::Mat grey(int w = W, int h = H) { return cv::Mat(h, w, CV_32FC3, cv::Scalar::all(0.5)); }

cv::Mat paint(const std::string& yaml, const cv::Mat& rgb = grey(), Bounds b = {}) {
  return paint_depth(parse_script(yaml, "test.yaml"), rgb, b);
}

// The message a script fails with ("" if it does not).
std::string error_of(const std::string& yaml, const cv::Mat& rgb = grey()) {
  try {
    paint(yaml, rgb);
  } catch (const ScriptError& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, const std::string& piece) { return s.find(piece) != std::string::npos; }

TEST(DepthPaint, PlaneFromThreePointsIsExactlyLinearInInverseDepth) {
  // Points at pixel centres, so those pixels hold exactly their depth.
  const cv::Mat d = paint("ops:\n  - {op: plane, points: [[10.5, 10.5, 4], [70.5, 10.5, 8], [10.5, 50.5, 2]]}\n");
  EXPECT_NEAR(d.at<float>(10, 10), 4.0, 1e-5);
  EXPECT_NEAR(d.at<float>(10, 70), 8.0, 1e-5);
  EXPECT_NEAR(d.at<float>(50, 10), 2.0, 1e-5);
  // 1/d = a x + b y + c at every pixel centre.
  const double a = (1.0 / 8 - 1.0 / 4) / 60, b = (1.0 / 2 - 1.0 / 4) / 40, c = 1.0 / 4 - a * 10.5 - b * 10.5;
  double worst = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const double expect = a * (x + 0.5) + b * (y + 0.5) + c;
      worst = std::max(worst, std::abs(1.0 / d.at<float>(y, x) - expect) / expect);
    }
  EXPECT_LT(worst, 1e-6);
  // Depth itself is not linear (a plane seen in perspective): its second difference along x is not 0.
  const double second = d.at<float>(30, 40) - 2 * d.at<float>(30, 41) + d.at<float>(30, 42);
  EXPECT_GT(std::abs(second), 1e-6);
}

TEST(DepthPaint, PlaneFromPointAndGradient) {
  const cv::Mat d = paint("ops:\n  - {op: plane, point: [40.5, 30.5, 5], gradient: [0.02, -0.05]}\n");
  EXPECT_NEAR(d.at<float>(30, 40), 5.0, 1e-5);
  // The depth's slope at the point is the gradient (central differences, second order).
  EXPECT_NEAR((d.at<float>(30, 41) - d.at<float>(30, 39)) / 2, 0.02, 1e-4);
  EXPECT_NEAR((d.at<float>(31, 40) - d.at<float>(29, 40)) / 2, -0.05, 1e-4);
  // And 1/d is linear: equal steps along a row.
  const double s1 = 1 / d.at<float>(10, 20) - 1 / d.at<float>(10, 10), s2 = 1 / d.at<float>(10, 30) - 1 / d.at<float>(10, 20);
  EXPECT_NEAR(s1, s2, 1e-6);
}

TEST(DepthPaint, RampIsLinearInInverseDepthBetweenItsEndsAndConstantBeyond) {
  const cv::Mat d = paint("base: 9\nops:\n  - {op: ramp, from: [0, 10.5, 2], to: [0, 50.5, 10]}\n");
  EXPECT_NEAR(d.at<float>(10, 5), 2.0, 1e-5);
  EXPECT_NEAR(d.at<float>(50, 70), 10.0, 1e-5);
  EXPECT_FLOAT_EQ(d.at<float>(0, 3), d.at<float>(10, 3));   // before `from`: its depth
  EXPECT_FLOAT_EQ(d.at<float>(59, 3), d.at<float>(50, 3));  // after `to`: its depth
  for (int y = 10; y <= 50; ++y) {
    const double t = (y - 10) / 40.0;
    EXPECT_NEAR(1 / d.at<float>(y, 33), 0.5 + (0.1 - 0.5) * t, 1e-6) << y;
  }
  // Constant across the ramp's direction.
  for (int x = 0; x < W; ++x) EXPECT_FLOAT_EQ(d.at<float>(25, x), d.at<float>(25, 0));
}

TEST(DepthPaint, RegionEdgesStaySharp) {
  // A square polygon: pixels 10..29 have their centres inside.
  const cv::Mat d = paint(
      "base: 10\n"
      "ops:\n"
      "  - {op: region, name: box, polygon: [[10, 10], [30, 10], [30, 30], [10, 30]]}\n"
      "  - {op: set, region: box, depth: 2}\n"
      "  - {op: plane, region: box, points: [[10, 10, 2], [30, 10, 3], [10, 30, 2]]}\n"
      "  - {op: brush, region: box, points: [[30, 20]], radius: 8, amount: -0.5}\n");
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const bool inside = x >= 10 && x < 30 && y >= 10 && y < 30;
      if (!inside) EXPECT_EQ(d.at<float>(y, x), 10.0f) << x << "," << y;
      else EXPECT_LT(d.at<float>(y, x), 3.01f) << x << "," << y;
    }
  // Either side of the edge each pixel keeps its own value: no mixing.
  EXPECT_EQ(d.at<float>(20, 30), 10.0f);
  EXPECT_LT(d.at<float>(20, 29), 2.6f);
}

TEST(DepthPaint, SeedFillFollowsTheImageColour) {
  cv::Mat rgb = grey();
  rgb(cv::Rect(20, 15, 30, 20)).setTo(cv::Scalar(0.9, 0.1, 0.1));  // a red block
  rgb(cv::Rect(60, 40, 10, 10)).setTo(cv::Scalar(0.9, 0.1, 0.1));  // not connected
  const cv::Mat d = paint("base: 10\nops:\n  - {op: set, seed: [30, 20], tolerance: 0.05, depth: 3}\n", rgb);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const bool block = x >= 20 && x < 50 && y >= 15 && y < 35;
      EXPECT_EQ(d.at<float>(y, x), block ? 3.0f : 10.0f) << x << "," << y;
    }
}

TEST(DepthPaint, BrushAddsItsAmountAtTheCentreAndNothingOutsideItsRadius) {
  for (const char* falloff : {"smooth", "gaussian"}) {
    const cv::Mat d = paint(std::string("base: 5\nops:\n  - {op: brush, points: [[40.5, 30.5]], radius: 10, "
                                        "amount: 3, falloff: ") + falloff + "}\n");
    EXPECT_FLOAT_EQ(d.at<float>(30, 40), 8.0f) << falloff;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const double r = std::hypot(x - 40, y - 30);
        if (r >= 10) EXPECT_EQ(d.at<float>(y, x), 5.0f) << falloff << " " << x << "," << y;
        else EXPECT_GT(d.at<float>(y, x), 5.0f) << falloff << " " << x << "," << y;
      }
    // Falls off smoothly: monotone along a radius.
    for (int x = 41; x < 50; ++x) EXPECT_LT(d.at<float>(30, x), d.at<float>(30, x - 1)) << falloff;
  }
}

TEST(DepthPaint, BrushStrokeIsUniformAlongItsPolylineAndSubtracts) {
  const cv::Mat d = paint("base: 5\nops:\n  - {op: brush, points: [[10.5, 30.5], [40.5, 30.5], [40.5, 10.5]], "
                          "radius: 4, amount: -2}\n");
  for (int x = 10; x <= 40; ++x) EXPECT_FLOAT_EQ(d.at<float>(30, x), 3.0f) << x;  // no pile-up at the corner
  for (int y = 10; y <= 30; ++y) EXPECT_FLOAT_EQ(d.at<float>(y, 40), 3.0f) << y;
  EXPECT_EQ(d.at<float>(30, 5), 5.0f);
  EXPECT_EQ(d.at<float>(36, 25), 5.0f);
}

TEST(DepthPaint, OffsetAddsAndScales) {
  const cv::Mat d = paint("base: 4\nops:\n  - {op: offset, polygon: [[0, 0], [40, 0], [40, 60], [0, 60]], "
                          "scale: 0.5, add: 1}\n");
  EXPECT_FLOAT_EQ(d.at<float>(5, 5), 3.0f);
  EXPECT_FLOAT_EQ(d.at<float>(5, 45), 4.0f);
}

TEST(DepthPaint, DepthIsClampedPositiveAndFinite) {
  Bounds b;
  b.min_depth = 0.01;
  b.max_depth = 1000;
  const cv::Mat d = paint(
      "base: 5\n"
      "ops:\n"
      "  - {op: brush, points: [[20, 20]], radius: 15, amount: -100}\n"     // through zero
      "  - {op: plane, polygon: [[40, 0], [80, 0], [80, 60], [40, 60]],\n"  // past its horizon at the top
      "     point: [60, 50, 5], gradient: [0, -2]}\n"
      "  - {op: offset, polygon: [[0, 50], [10, 50], [10, 60], [0, 60]], add: 1e300}\n",
      grey(), b);
  double lo = 0, hi = 0;
  cv::minMaxLoc(d, &lo, &hi);
  EXPECT_TRUE(cv::checkRange(d));
  EXPECT_GE(lo, 0.01f);
  EXPECT_LE(hi, 1000.0f);
  EXPECT_FLOAT_EQ(d.at<float>(20, 20), 0.01f);
  EXPECT_FLOAT_EQ(d.at<float>(0, 60), 1000.0f);
  EXPECT_FLOAT_EQ(d.at<float>(55, 5), 1000.0f);
}

TEST(DepthPaint, AListOfOpsAtTheRootAndAFileParseTheSame) {
  const std::string ops = "- {op: set, depth: 3}\n- {op: brush, points: [[10, 10]], radius: 5, amount: 1}\n";
  const auto path = std::filesystem::temp_directory_path() / ("swgraph-paint-" + std::to_string(::getpid()) + ".yaml");
  std::ofstream(path) << ops;
  const cv::Mat a = paint_depth(load_script(path.string()), grey(), {});
  const cv::Mat b = paint(ops);
  std::filesystem::remove(path);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
  EXPECT_FLOAT_EQ(b.at<float>(40, 40), 3.0f);
}

TEST(DepthPaint, BadScriptsSayWhatAndWhere) {
  struct Case {
    std::string yaml;
    std::vector<std::string> pieces;
  };
  const std::vector<Case> cases = {
      {"ops:\n  - {op: set, depth: 2}\n  - {op: plain, depth: 3}\n", {"test.yaml:3:", "ops[1]", "unknown op 'plain'", "plane"}},
      {"ops:\n  - op: region\n    name: r\n    polygon: [[0, 0], [5, 5]]\n", {"test.yaml:4:", "ops[0] (region)", "at least 3 points"}},
      {"ops:\n  - {op: set, depth: 0}\n", {"test.yaml:2:", "ops[0] (set)", "depth must be positive"}},
      {"ops:\n  - {op: set, depth: -1}\n", {"ops[0] (set)", "positive", "-1"}},
      {"ops:\n  - {op: set, depth: .inf}\n", {"ops[0] (set)", "finite"}},
      {"ops:\n  - {op: ramp, from: [0, 0, 1], to: [0, 9, -2]}\n", {"ops[0] (ramp)", "to's depth must be positive"}},
      {"ops:\n  - {op: set, seed: [80, 10], depth: 2}\n", {"test.yaml:2:", "ops[0] (set)", "seed [80, 10] is outside the 80x60 image"}},
      {"ops:\n  - {op: set, depth: 2}\n  - {op: set, region: sky, depth: 9}\n", {"test.yaml:3:", "ops[1] (set)", "region 'sky' is not defined"}},
      {"ops:\n  - {op: region, name: sky, polygon: [[0,0],[9,0],[9,9]]}\n  - {op: set, region: skye, depth: 9}\n",
       {"ops[1]", "'skye'", "did you mean 'sky'"}},
      {"ops:\n  - {op: plane, points: [[0, 0, 1], [5, 5, 2], [10, 10, 3]]}\n", {"ops[0] (plane)", "collinear"}},
      {"ops:\n  - {op: brush, points: [[1, 1]], radius: 0, amount: 1}\n", {"ops[0] (brush)", "radius must be positive"}},
      {"ops:\n  - {op: brush, points: [[1, 1]], radius: 3, amont: 1}\n", {"ops[0] (brush)", "unknown key 'amont'"}},
      {"ops:\n  - {op: set, depth: two}\n", {"ops[0] (set)", "depth must be a number"}},
      {"ops:\n  - {op: set, depth: 2\n", {"test.yaml:"}},  // YAML syntax
      {"", {"test.yaml", "empty"}},
      {"bse: 3\nops: []\n", {"test.yaml:1:", "unknown key 'bse'"}},
  };
  for (const Case& c : cases) {
    const std::string e = error_of(c.yaml);
    EXPECT_FALSE(e.empty()) << c.yaml;
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
    for (const auto& piece : c.pieces) EXPECT_TRUE(contains(e, piece)) << "'" << piece << "' not in: " << e;
  }
  EXPECT_EQ(error_of("ops:\n  - {op: set, depth: 2}\n"), "");
}

TEST(DepthPaint, AMissingFileIsNamed) {
  try {
    load_script("/nonexistent/depth.yaml");
    FAIL();
  } catch (const ScriptError& e) {
    EXPECT_TRUE(contains(e.what(), "/nonexistent/depth.yaml"));
  }
}

TEST(DepthPaint, TheDocumentedExampleRuns) {
  std::ifstream in(std::string(SWGRAPH_SOURCE_DIR) + "/docs/depth_paint.md");
  ASSERT_TRUE(in.good());
  std::stringstream all;
  all << in.rdbuf();
  const std::string doc = all.str();
  const size_t a = doc.find("```yaml\n"), b = doc.find("```", a + 8);
  ASSERT_NE(a, std::string::npos);
  const Script s = parse_script(doc.substr(a + 8, b - a - 8), "docs/depth_paint.md");
  EXPECT_EQ(s.ops.size(), 6u);
  cv::Mat plate = grey(854, 480);
  plate(cv::Rect(0, 80, 300, 220)).setTo(cv::Scalar(0.7, 0.6, 0.5));  // the wall the seed finds
  const cv::Mat d = paint_depth(s, plate, {});
  EXPECT_NEAR(d.at<float>(100, 0), 6.0f, 0.05);  // on the wall's plane
  EXPECT_TRUE(cv::checkRange(d));
  EXPECT_FLOAT_EQ(d.at<float>(250, 530), 10.0f);  // the post
  EXPECT_FLOAT_EQ(d.at<float>(20, 800), 60.0f);   // untouched: the base
}

}  // namespace
