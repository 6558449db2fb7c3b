#include "nodes/spline_refine.h"

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/contour.h"
#include "nodes/common/matting.h"
#include "nodes/common/pixels.h"

namespace swg::nodes {

namespace {

// The contour as numbers: curves, then per curve: hole (0/1), edges, then per edge: n, its n + 4 knots
// and its n control points x y. (python: swgraph.contour.decode)
Floats encode(const std::vector<contour::Curve>& curves) {
  Floats f{double(curves.size())};
  for (const auto& c : curves) {
    f.push_back(c.hole ? 1 : 0);
    f.push_back(double(c.edges.size()));
    for (const auto& e : c.edges) {
      f.push_back(e.n());
      f.insert(f.end(), e.knots.begin(), e.knots.end());
      for (const auto& p : e.controls) {
        f.push_back(p.x);
        f.push_back(p.y);
      }
    }
  }
  return f;
}

class SplineRefine final : public DeclaredNode {
 public:
  SplineRefine() {
    spec_.type = "SplineRefine";
    spec_.doc = "Fits a closed boundary of cubic B-splines to a probabilistic matte (paper equation 2: polygon from "
                "the template outline, vertices moved, edges fitted with control points added where needed) and "
                "renders the final matte from it.";
    spec_.version = 8;
    spec_.inputs = {
        {"matte", ValueType::Image, "p(figure | X, I'): MattePrior.matte (A or its only channel)"},
        {"coarse", ValueType::Image, "the template matte whose outline starts the boundary (Track.matte); "
                                     "without it, the matte above 0.5", true},
        {"likelihood", ValueType::Image,
         "MattePrior.likelihood: with it the soft matte is p(figure | B, I'), without it p(figure | B)", true},
        {"key", ValueType::Image,
         "the user's matte where they painted one (a Read of key files with missing: black): at a frame that has "
         "one it is the region and the boundary's start and target, so it wins over the computed matte", true},
        {"carried", ValueType::Image,
         "the previous frame's matte carried into this one (Propagate.matte): without a coarse input, a region of "
         "the matte that neither overlaps it nor is large beside it is dropped (a patch of a bystander)", true},
        {"support", ValueType::Image,
         "the figure's own evidence at this frame (A or its only channel: the capsules and a person segmentation, "
         "not the carried matte): with carried, a region that it does not touch is dropped unless it is the one "
         "the carried matte overlaps most (a bystander carried on from an earlier leak)", true},
        {"image", ValueType::Image,
         "the frame (linear RGB): with `edge`, the region's edge pixels are decided by how much of them the figure "
         "covers", true},
        {"background", ValueType::Image,
         "the background without the figure (RGBA, A = 1 where seen: RegisterBG.prior_background): the colour "
         "behind an edge pixel, where seen", true}};
    spec_.outputs = {{"matte", ValueType::Image, "the final soft matte (A)"},
                     {"binary", ValueType::Image, "inside the boundary: 1, else 0 (A)"},
                     {"region", ValueType::Image, "the region the boundary started from: the coarse matte, or the "
                                                  "matte above 0.5 opened, closed and filtered (A)"},
                     {"contour", ValueType::Floats,
                      "the boundary: curves; per curve hole, edges; per edge n, n + 4 knots, n control points x y"},
                     {"controls", ValueType::Number, "control points in the boundary (its complexity)"}};
    spec_.params = {
        {"sharpness", ParamType::Float, 1.0, "s, px: the width of the sigmoid profile across the boundary"},
        {"tolerance", ParamType::Float, 2.5, "px: how far the initial polygon may stray from the template outline"},
        {"vertex_radius", ParamType::Int, int64_t(4), "px each polygon vertex is searched"},
        {"band", ParamType::Int, int64_t(6), "px either side of the boundary the fit looks at"},
        {"search", ParamType::Int, int64_t(4), "px each point of an edge looks along its normal per iteration"},
        {"iterations", ParamType::Int, int64_t(3), "fit iterations per number of control points (3: the sweep in docs/matte.md)"},
        {"max_controls", ParamType::Int, int64_t(8), "control points per edge at most (end points included)"},
        {"levels", ParamType::Int, int64_t(1), "pyramid levels the vertices are moved over (coarse to fine)"},
        {"min_area", ParamType::Float, 64.0, "px^2: smaller regions of the initial outline are dropped"},
        {"open", ParamType::Int, int64_t(0),
         "px: without a coarse input, the matte's region is first opened by a disc this wide (slivers and specks "
         "of a pixel-wise matte removed)"},
        {"close", ParamType::Int, int64_t(0), "px: then closed by a disc this wide (its pinholes and cracks filled)"},
        {"edge", ParamType::Int, int64_t(0),
         "px: without a coarse input and with an image, each pixel this near the region's boundary is in it where "
         "the figure covers at least half of it (its colour half the way from the background's to the figure's "
         "nearby: docs/person.md); 0: the matte above 0.5 decides"},
        {"reference_height", ParamType::Int, int64_t(0),
         "open, close and edge are px of a frame this many lines tall, scaled to the matte's height (the same specks "
         "and cracks at any resolution: docs/person.md); 0: px as given"},
        {"mdl", ParamType::Float, 1.0, "weight of a control point's description length (higher: smoother)"},
    };
    for (const char* name : {"vertex_radius", "search", "open", "close", "edge"}) spec_.range(name, 0, 64);
    spec_.range("band", 1, 64);
    spec_.range("reference_height", 0, 1 << 16);
    spec_.range("iterations", 0, 100);
    spec_.range("max_controls", 4, 64);
    spec_.range("levels", 1, 5);
    spec_.range("sharpness", 0, 100);
    spec_.at_least("tolerance", 0);
    spec_.at_least("mdl", 0);
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    contour::RefineOptions o;
    o.sharpness = p.number("sharpness");
    o.tolerance = p.number("tolerance");
    o.vertex_radius = int(p.integer("vertex_radius"));
    o.band = int(p.integer("band"));
    o.search = int(p.integer("search"));
    o.iterations = int(p.integer("iterations"));
    o.max_controls = int(p.integer("max_controls"));
    o.levels = int(p.integer("levels"));
    o.min_area = p.number("min_area");
    o.mdl = p.number("mdl");

    const Image& matte = ctx.image("matte");
    const int width = matte.width, height = matte.height;
    const int64_t lines = p.integer("reference_height");
    const double scale = lines > 0 ? double(height) / double(lines) : 1.0;
    const int open = int(std::lround(double(p.integer("open")) * scale));
    const int close = int(std::lround(double(p.integer("close")) * scale));
    const int edge = p.integer("edge") > 0 ? std::max(1, int(std::lround(double(p.integer("edge")) * scale))) : 0;
    const cv::Rect frame(0, 0, width, height);
    Image blank_coarse;
    const Image* coarse_image = ctx.input("coarse") ? &pixels::matte_in_format(ctx.image("coarse"), width, height,
                                                                               blank_coarse, "the coarse matte",
                                                                               "the matte", "coarse", t)
                                                    : nullptr;
    // Work inside the inputs' data windows grown by how far the boundary can move: the matte is 0 beyond.
    Box reach = matte.data;
    if (coarse_image) reach = reach.united(coarse_image->data);
    reach = reach.intersected(Box{0, 0, width, height});
    cv::Rect work;  // empty: nothing to fit
    if (reach.width() > 0 && reach.height() > 0) {
      const int grow = (o.vertex_radius << (o.levels - 1)) * 4 + o.search * o.iterations * 2 + o.band + 16;
      work = cv::Rect(reach.x0 - grow, reach.y0 - grow, reach.width() + 2 * grow, reach.height() + 2 * grow) & frame;
    }
    // A key frame: the user's matte stands for the computed one (and is what the next frame carries).
    bool keyed = false;
    if (ValuePtr k = ctx.input("key")) {
      const Image& key = std::get<Image>(*k);
      if (key.width != 0 || key.height != 0) {  // (a missing key file reads as an empty image)
        if (key.width != width || key.height != height)
          throw GraphError("the key's format differs from the matte's", "", "key", t);
        keyed = true;
        work = frame;
      }
    }
    const cv::Mat alpha = keyed ? pixels::matte_mat(ctx.image("key"), work, "key", t)
                                : pixels::matte_mat(matte, work, "matte", t);  // (also checks its channel)
    std::vector<contour::Curve> curves;
    contour::RefineSummary summary;
    cv::Mat region(0, 0, CV_32F);
    if (!work.empty()) {
      cv::Mat initial = ctx.input("coarse") && !keyed
                            ? cv::Mat(pixels::binary_mask(*coarse_image, 0.5, "coarse", t)(work).clone())
                            : cv::Mat(alpha > 0.5f);
      if (!ctx.input("coarse") && !keyed) {
        auto disc = [](int r) { return cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * r + 1, 2 * r + 1)); };
        if (open > 0) cv::morphologyEx(initial, initial, cv::MORPH_OPEN, disc(open));
        if (close > 0) cv::morphologyEx(initial, initial, cv::MORPH_CLOSE, disc(close), cv::Point(-1, -1), 1,
                                        cv::BORDER_CONSTANT, cv::Scalar(0));
        // An optional matte input above one half over the work window (nothing: no figure), in the matte's format.
        auto mask_of = [&](const char* port, const std::string& what) {
          Image blank;
          const Image& m = pixels::matte_in_format(ctx.image(port), width, height, blank, what, "the matte", port, t);
          return cv::Mat(pixels::matte_mat(m, work, port, t) > 0.5f);
        };
        if (ctx.input("carried")) {
          const cv::Mat carried = mask_of("carried", "the carried matte");
          const double area = std::max(100.0, double(cv::countNonZero(carried)));
          cv::Mat labels, stats, centroids;
          const int n = cv::connectedComponentsWithStats(initial, labels, stats, centroids, 8, CV_32S);
          // Per region, its pixels under a mask (CV_8U over the work window).
          auto count_under = [&](const cv::Mat& mask) {
            std::vector<int> count(size_t(n), 0);
            for (int y = 0; y < labels.rows; ++y) {
              const int* l = labels.ptr<int>(y);
              const uint8_t* k = mask.ptr<uint8_t>(y);
              for (int x = 0; x < labels.cols; ++x)
                if (k[x]) ++count[size_t(l[x])];
            }
            return count;
          };
          const std::vector<int> overlap = count_under(carried);
          std::vector<uint8_t> keep(size_t(n), 0);
          for (int k = 1; k < n; ++k)
            keep[size_t(k)] = overlap[size_t(k)] > 0.02 * area || stats.at<int>(k, cv::CC_STAT_AREA) > 0.2 * area;
          if (ctx.input("support")) {
            // The carried matte carries a leak on as well as the figure: of its regions, only the one it
            // overlaps most (the figure continuing) stands on that alone; the others need this frame's evidence.
            const std::vector<int> touched = count_under(mask_of("support", "the support"));
            int main = 0;
            for (int k = 1; k < n; ++k)
              if (keep[size_t(k)] && (main == 0 || overlap[size_t(k)] > overlap[size_t(main)])) main = k;
            // A part of the figure cut off by a gap in the matte lies near the rest of it; a leak carried on from a
            // bystander the figure passed is left behind. Near: a tenth of the carried figure's size.
            if (main != 0) {
              const int r = std::max(1, int(std::lround(0.1 * std::sqrt(area))));
              cv::Mat near;
              cv::dilate(labels == main, near, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * r + 1, 2 * r + 1)));
              const std::vector<int> close_by = count_under(near);
              for (int k = 1; k < n; ++k)
                if (k != main && touched[size_t(k)] == 0 && close_by[size_t(k)] == 0) keep[size_t(k)] = 0;
            }
          }
          for (int y = 0; y < labels.rows; ++y) {
            const int* l = labels.ptr<int>(y);
            uint8_t* m = initial.ptr<uint8_t>(y);
            for (int x = 0; x < labels.cols; ++x) m[x] = keep[size_t(l[x])] ? 255 : 0;
          }
        }
      }
      if (edge > 0 && !keyed && !ctx.input("coarse") && ctx.input("image")) {
        const Image& image = ctx.image("image");
        if (image.width != width || image.height != height)
          throw GraphError("the image's format differs from the matte's", "", "image", t);
        cv::Mat background;
        if (ctx.input("background"))
          background = pixels::rgba_mat(ctx.image("background"), width, height, work, "background", t);
        matting::decide_edge_by_coverage(initial, pixels::rgb_mat(image, work, "image", t), background, edge);
      }
      initial.convertTo(region, CV_32F, 1.0 / 255);
      curves = contour::refine(alpha, initial, o, &summary);
      for (auto& c : curves)
        for (auto& e : c.edges)
          for (auto& q : e.controls) q += cv::Point2d(work.x, work.y);
    }
    const cv::Mat inside = contour::rasterize(curves, frame.size());

    // The soft matte reaches about 12 s past the boundary (beyond that the profile is below 1e-5).
    cv::Rect window;
    if (cv::countNonZero(inside) > 0) {
      const int grow = int(std::ceil(12 * std::max(o.sharpness, 0.1))) + 2;
      const cv::Rect box = cv::boundingRect(inside);
      window = cv::Rect(box.x - grow, box.y - grow, box.width + 2 * grow, box.height + 2 * grow) & frame;
    }
    cv::Mat soft(window.size(), CV_32F), binary;
    if (!window.empty()) {
      inside(window).convertTo(binary, CV_32F, 1.0 / 255);
      const cv::Mat d = contour::signed_distance(inside(window));
      cv::Mat llr;
      if (ctx.input("likelihood")) {
        const Image& l = ctx.image("likelihood");
        if (l.width != width || l.height != height)
          throw GraphError("the likelihood's format differs from the matte's", "", "likelihood", t);
        if (l.nchannels() != 1) throw GraphError("needs one channel (MattePrior.likelihood)", "", "likelihood", t);
        llr = pixels::matte_mat(l, window, "likelihood", t);
      }
      const double s = std::max(o.sharpness, 1e-3);
      pixels::parallel_rows(0, window.height, [&](int y0, int y1) {
        for (int y = y0; y < y1; ++y) {
          float* out = soft.ptr<float>(y);
          const float* dist = d.ptr<float>(y);
          const float* l = llr.empty() ? nullptr : llr.ptr<float>(y);
          for (int x = 0; x < window.width; ++x) {
            const double pb = matting::sigmoid(-dist[x] / s);  // p(figure | B) = 1 / (1 + exp(d / s))
            out[x] = float(l ? matting::posterior(pb, double(l[x])) : pb);
          }
        }
      });
    } else {
      binary = cv::Mat(0, 0, CV_32F);
    }
    return {{"matte", std::make_shared<const Value>(pixels::image_of_window(soft, window, width, height, "A"))},
            {"binary", std::make_shared<const Value>(pixels::image_of_window(binary, window, width, height, "A"))},
            {"region", std::make_shared<const Value>(pixels::image_of_window(region, work, width, height, "A"))},
            {"contour", std::make_shared<const Value>(encode(curves))},
            {"controls", std::make_shared<const Value>(double(summary.controls))}};
  }
};

}  // namespace

void register_spline_refine() { Registry::instance().add(std::make_shared<SplineRefine>()); }

}  // namespace swg::nodes
