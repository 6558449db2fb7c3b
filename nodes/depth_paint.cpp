#include "nodes/depth_paint.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "graph/error.h"
#include "graph/fileio.h"
#include "graph/node.h"
#include "nodes/common/ibr.h"
#include "nodes/common/paint.h"
#include "nodes/common/pixels.h"

namespace swg::nodes {

namespace {

// A camera at `centre` (reference coordinates) looking at `target`, its x axis kept level (no roll).
ibr::Pose look_at(const cv::Vec3d& centre, const cv::Vec3d& target) {
  const cv::Vec3d z = cv::normalize(target - centre);
  const cv::Vec3d x = cv::normalize(cv::Vec3d(0, 1, 0).cross(z));
  const cv::Vec3d y = z.cross(x);
  ibr::Pose p;
  p.R = cv::Matx33d(x[0], x[1], x[2], y[0], y[1], y[2], z[0], z[1], z[2]);  // rows: the view's axes
  p.t = -(p.R * centre);
  return p;
}

// Premultiplied RGBA (CV_32FC4) over a dark checker where it is not opaque (holes, a transparent image).
void over_checker(cv::Mat& rgba) {
  const int square = std::max(4, rgba.cols / 32);
  for (int y = 0; y < rgba.rows; ++y) {
    cv::Vec4f* p = rgba.ptr<cv::Vec4f>(y);
    for (int x = 0; x < rgba.cols; ++x) {
      const float a = std::clamp(p[x][3], 0.0f, 1.0f);
      const float c = ((x / square + y / square) & 1) ? 0.08f : 0.02f;
      p[x] = cv::Vec4f(p[x][0] + (1 - a) * c, p[x][1] + (1 - a) * c, p[x][2] + (1 - a) * c, 1.0f);
    }
  }
}

// Forward mapping leaves cracks where a surface is magnified; they are not holes in the scene. A hole pixel
// with covered pixels of one surface (depths within 10%) on both sides, up and down or left and right, at
// most `reach` px away, takes their colour interpolated across the gap; a disocclusion, with a near surface
// on one side and a far one on the other, stays a hole.
void close_cracks(cv::Mat& rgba, const cv::Mat& z, int reach) {
  const cv::Mat src = rgba.clone();
  const int w = src.cols, h = src.rows;
  auto covered = [&](int x, int y) { return src.at<cv::Vec4f>(y, x)[3] >= 0.5f; };
  pixels::parallel_rows(0, h, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y)
      for (int x = 0; x < w; ++x) {
        if (covered(x, y)) continue;
        int best = reach * 2 + 1;
        cv::Vec4f fill;
        for (int dir = 0; dir < 2; ++dir) {
          const int dx = dir == 0 ? 0 : 1, dy = dir == 0 ? 1 : 0;
          int d1 = 1, d2 = 1;
          while (d1 <= reach && x - d1 * dx >= 0 && y - d1 * dy >= 0 && !covered(x - d1 * dx, y - d1 * dy)) ++d1;
          while (d2 <= reach && x + d2 * dx < w && y + d2 * dy < h && !covered(x + d2 * dx, y + d2 * dy)) ++d2;
          if (d1 > reach || d2 > reach || x - d1 * dx < 0 || y - d1 * dy < 0 || x + d2 * dx >= w || y + d2 * dy >= h)
            continue;
          const int ax = x - d1 * dx, ay = y - d1 * dy, bx = x + d2 * dx, by = y + d2 * dy;
          const float za = z.at<float>(ay, ax), zb = z.at<float>(by, bx);
          if (!(std::max(za, zb) < 1.1f * std::min(za, zb)) || d1 + d2 >= best) continue;
          best = d1 + d2;
          const float t = float(d1) / float(d1 + d2);
          fill = src.at<cv::Vec4f>(ay, ax) * (1 - t) + src.at<cv::Vec4f>(by, bx) * t;
        }
        if (best <= reach * 2) rgba.at<cv::Vec4f>(y, x) = fill;
      }
  });
}

class DepthPaint final : public DeclaredNode {
 public:
  DepthPaint() {
    spec_.type = "DepthPaint";
    spec_.doc = "Depth for a single image from a paint script of regions, planes, ramps and brush strokes "
                "(paper 3.4): a layer, and its left, right, up and down side views to judge it by.";
    spec_.version = 1;
    spec_.frame_free = true;
    spec_.inputs = {{"image", ValueType::Image, "the image to paint (RGB, optional A)"}};
    spec_.outputs = {
        {"layer", ValueType::Image, "R G B A Z over the image's format: A from the image (or 1), Z the painted depth"},
        {"sides", ValueType::Image,
         "contact sheet RGBA: the image in the centre, the left, right, up and down views around it (holes checkered)"}};
    spec_.params = {
        {"script", ParamType::Path, std::string(), "the paint script (YAML, docs/depth_paint.md), relative to the graph file"},
        {"script_text", ParamType::String, std::string(), "the paint script as YAML text, instead of a file"},
        {"focal", ParamType::Float, 0.0, "px: the image's focal length; 0: a 50-degree horizontal field of view"},
        {"min_depth", ParamType::Float, 1e-3, "painted depth is clamped to at least this"},
        {"max_depth", ParamType::Float, 1e6, "painted depth is clamped to at most this (also past a plane's horizon)"},
        {"side_offset", ParamType::Float, 0.1,
         "the side views' cameras move this fraction of the median depth, turned to the centre at that depth"},
        {"sheet_scale", ParamType::Float, 0.5, "size of each view on the contact sheet, relative to the image"},
    };
    spec_.above("min_depth", 0);
    spec_.above("max_depth", 0);  // and more than min_depth: checked where both are known
    spec_.at_least("focal", 0);
    spec_.range("side_offset", 0, 10, Bound::Open);
    spec_.range("sheet_scale", 0, 4, Bound::Open);
  }

  void fingerprint(int t, const Params& p, const std::string& base, Hasher& h) const override {
    const std::string& script = p.string("script");
    if (script.empty()) return;  // script_text is an ordinary parameter, in the key already
    const std::string path = resolve_path(base, script);
    const Digest d = file_digest(path);
    if (d.null()) throw GraphError("cannot read the paint script " + path, "", "script", t);
    h.digest(d);
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    paint::Bounds bounds;
    bounds.min_depth = p.number("min_depth");
    bounds.max_depth = p.number("max_depth");
    if (!(bounds.max_depth > bounds.min_depth))
      throw GraphError("max_depth must be more than min_depth", "", "max_depth", t);
    const double focal = p.number("focal");
    const double offset = p.number("side_offset");
    const double scale = p.number("sheet_scale");

    // The script: a file or the text, one parser.
    const std::string& file = p.string("script");
    const std::string& text = p.string("script_text");
    if (file.empty() == text.empty())
      throw GraphError(file.empty() ? "no paint script: give script (a file) or script_text"
                                    : "give script or script_text, not both",
                       "", "script", t);
    const std::string port = file.empty() ? "script_text" : "script";
    const Image& in = ctx.image("image");
    const int w = in.width, h = in.height;
    if (w <= 0 || h <= 0) throw GraphError("the image has an empty format", "", "image", t);
    const cv::Mat rgba = pixels::rgba_mat(in, w, h, "image", t);
    cv::Mat rgb;
    cv::cvtColor(rgba, rgb, cv::COLOR_RGBA2RGB);
    cv::Mat depth;
    try {
      const paint::Script s = file.empty() ? paint::parse_script(text, "script_text")
                                           : paint::load_script(resolve_path(ctx.base_dir(), file));
      depth = paint::paint_depth(s, rgb, bounds);
    } catch (const paint::ScriptError& e) {
      throw GraphError(e.what(), "", port, t);
    }

    Image layer(w, h, Box{0, 0, w, h}, {"R", "G", "B", "A", "Z"});
    pixels::parallel_rows(0, h, [&](int y0, int y1) {
      for (int y = y0; y < y1; ++y) {
        const cv::Vec4f* c = rgba.ptr<cv::Vec4f>(y);
        const float* z = depth.ptr<float>(y);
        float* o = layer.row(y);
        for (int x = 0; x < w; ++x, o += 5) {
          o[0] = c[x][0], o[1] = c[x][1], o[2] = c[x][2], o[3] = c[x][3], o[4] = z[x];
        }
      }
    });

    // The side views (paper Figure 8): cameras moved by offset x the median depth (of the pixels seen), each
    // turned to the point at that depth in the image centre, so the views stay framed.
    std::vector<float> seen;
    seen.reserve(size_t(w) * h);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        if (rgba.at<cv::Vec4f>(y, x)[3] > 0) seen.push_back(depth.at<float>(y, x));
    if (seen.empty()) seen.assign(depth.begin<float>(), depth.end<float>());
    std::nth_element(seen.begin(), seen.begin() + seen.size() / 2, seen.end());
    const double median = seen[seen.size() / 2];
    const ibr::Camera cam = ibr::camera_for(w, h, focal);
    const cv::Vec3d target(median * (w / 2.0 - cam.cx) / cam.focal, median * (h / 2.0 - cam.cy) / cam.focal, median);
    const double b = offset * median;
    // Left, right, up, down (y points down), and where each goes on the 3 x 3 sheet.
    const cv::Vec3d centres[4] = {{-b, 0, 0}, {b, 0, 0}, {0, -b, 0}, {0, b, 0}};
    const cv::Point cells[4] = {{0, 1}, {2, 1}, {1, 0}, {1, 2}};

    // The views are rendered at the sheet's resolution: the layer resized to a cell (depth by nearest
    // neighbour, so no depth is invented between regions) seen through the camera scaled alike.
    const cv::Size cell(std::max(1, int(std::lround(w * scale))), std::max(1, int(std::lround(h * scale))));
    const bool down = cell.width <= w;
    cv::Mat small_rgba, small_z;
    cv::resize(rgba, small_rgba, cell, 0, 0, down ? cv::INTER_AREA : cv::INTER_LINEAR);
    cv::resize(depth, small_z, cell, 0, 0, cv::INTER_NEAREST_EXACT);
    Image small(cell.width, cell.height, Box{0, 0, cell.width, cell.height}, {"R", "G", "B", "A", "Z"});
    for (int y = 0; y < cell.height; ++y) {
      const cv::Vec4f* c = small_rgba.ptr<cv::Vec4f>(y);
      const float* z = small_z.ptr<float>(y);
      float* o = small.row(y);
      for (int x = 0; x < cell.width; ++x, o += 5) o[0] = c[x][0], o[1] = c[x][1], o[2] = c[x][2], o[3] = c[x][3], o[4] = z[x];
    }
    ibr::Camera small_cam = cam;
    small_cam.focal = cam.focal * cell.width / w;
    small_cam.cx = cam.cx * cell.width / w;
    small_cam.cy = cam.cy * cell.height / h;

    Image sides(cell.width * 3, cell.height * 3, Box{0, 0, cell.width * 3, cell.height * 3}, {"R", "G", "B", "A"});
    cv::Mat sheet(sides.height, sides.width, CV_32FC4, sides.pixels.data());
    sheet.setTo(cv::Scalar(0, 0, 0, 1));  // the corners: opaque black
    over_checker(small_rgba);
    small_rgba.copyTo(sheet(cv::Rect(cell.width, cell.height, cell.width, cell.height)));
    for (int k = 0; k < 4; ++k) {
      Image view;
      try {
        view = ibr::render_view(small, small_cam, look_at(centres[k], target), cell.width, cell.height);
      } catch (const std::exception& e) {
        throw GraphError(std::string("rendering a side view: ") + e.what(), "", "sides", t);
      }
      cv::Mat v(cell, CV_32FC4, cv::Scalar::all(0)), vz(cell, CV_32F, cv::Scalar(0));
      const int nc = view.nchannels();
      const int cr = view.channel("R"), cg = view.channel("G"), cb = view.channel("B"), ca = view.channel("A"),
                cz = view.channel("Z");
      const Box box = view.data.intersected(Box{0, 0, cell.width, cell.height});
      for (int y = box.y0; y < box.y1; ++y) {
        const float* s = view.row(y) + size_t(box.x0 - view.data.x0) * nc;
        cv::Vec4f* o = v.ptr<cv::Vec4f>(y);
        float* oz = vz.ptr<float>(y);
        for (int x = box.x0; x < box.x1; ++x, s += nc) o[x] = cv::Vec4f(s[cr], s[cg], s[cb], s[ca]), oz[x] = s[cz];
      }
      close_cracks(v, vz, 4);
      over_checker(v);
      v.copyTo(sheet(cv::Rect(cells[k].x * cell.width, cells[k].y * cell.height, cell.width, cell.height)));
    }

    return {{"layer", std::make_shared<const Value>(std::move(layer))},
            {"sides", std::make_shared<const Value>(std::move(sides))}};
  }
};

}  // namespace

void register_depth_paint() { Registry::instance().add(std::make_shared<DepthPaint>()); }

}  // namespace swg::nodes
