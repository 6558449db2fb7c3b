#include "nodes/common/paint.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include <opencv2/imgproc.hpp>
#include <yaml-cpp/yaml.h>

#include "graph/node.h"
#include "nodes/common/pixels.h"

namespace swg::paint {

namespace {

std::string fmt(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

int line_of(const YAML::Node& n) {
  if (!n.IsDefined()) return 0;
  const YAML::Mark m = n.Mark();
  return m.is_null() ? 0 : m.line + 1;
}

// Where a message is about: the script, a line, an op.
struct Where {
  const std::string& script;
  int index = -1;  // -1: the script itself
  std::string op;
  int line = 0;

  [[noreturn]] void fail(const std::string& what, const YAML::Node& at = YAML::Node()) const {
    const int l = line_of(at) ? line_of(at) : line;
    std::string m = script;
    if (l > 0) m += ":" + std::to_string(l);
    m += ": ";
    if (index >= 0) m += "ops[" + std::to_string(index) + "]" + (op.empty() ? "" : " (" + op + ")") + ": ";
    throw ScriptError(m + what);
  }

  double number(const YAML::Node& n, const std::string& what) const {
    if (!n.IsScalar()) fail(what + " must be a number", n);
    double v = 0;
    try {
      v = n.as<double>();
    } catch (const YAML::Exception&) {
      fail(what + " must be a number, not '" + n.Scalar() + "'", n);
    }
    if (!std::isfinite(v)) fail(what + " must be finite, not " + n.Scalar(), n);
    return v;
  }

  double depth(const YAML::Node& n, const std::string& what) const {
    const double d = number(n, what);
    if (!(d > 0)) fail(what + " must be positive and finite, not " + n.Scalar(), n);
    return d;
  }

  std::vector<double> tuple(const YAML::Node& n, size_t size, const std::string& what, const std::string& form) const {
    if (!n.IsSequence() || n.size() != size) fail(what + " must be " + form, n);
    std::vector<double> v;
    for (size_t i = 0; i < size; ++i) v.push_back(number(n[i], what + "[" + std::to_string(i) + "]"));
    return v;
  }

  cv::Point2d point(const YAML::Node& n, const std::string& what) const {
    const auto v = tuple(n, 2, what, "[x, y]");
    return {v[0], v[1]};
  }

  // [x, y, depth] with a positive depth.
  cv::Vec3d point_depth(const YAML::Node& n, const std::string& what) const {
    const auto v = tuple(n, 3, what, "[x, y, depth]");
    if (!(v[2] > 0)) fail(what + "'s depth must be positive and finite, not " + fmt(v[2]), n[2]);
    return {v[0], v[1], v[2]};
  }

  std::vector<cv::Point2d> points(const YAML::Node& n, size_t at_least, const std::string& what) const {
    if (!n.IsSequence()) fail(what + " must be a list of [x, y] points", n);
    if (n.size() < at_least)
      fail(what + " needs at least " + std::to_string(at_least) + " point" + (at_least > 1 ? "s" : "") + ", not " +
               std::to_string(n.size()),
           n);
    std::vector<cv::Point2d> out;
    for (size_t i = 0; i < n.size(); ++i) out.push_back(point(n[i], what + "[" + std::to_string(i) + "]"));
    return out;
  }
};

const std::map<std::string, OpKind>& kinds() {
  static const std::map<std::string, OpKind> k{{"region", OpKind::Region}, {"set", OpKind::Set},
                                               {"plane", OpKind::Plane},   {"ramp", OpKind::Ramp},
                                               {"offset", OpKind::Offset}, {"brush", OpKind::Brush}};
  return k;
}

// The keys each op accepts (besides op).
const std::set<std::string>& keys_of(OpKind k) {
  static const std::set<std::string> region{"name", "polygon", "seed", "tolerance", "floating"};
  static const std::set<std::string> set{"region", "polygon", "seed", "tolerance", "floating", "depth"};
  static const std::set<std::string> plane{"region", "polygon", "seed", "tolerance", "floating",
                                           "points", "point",  "gradient"};
  static const std::set<std::string> ramp{"region", "polygon", "seed", "tolerance", "floating", "from", "to"};
  static const std::set<std::string> offset{"region", "polygon", "seed", "tolerance", "floating", "add", "scale"};
  static const std::set<std::string> brush{"region", "polygon", "seed", "tolerance", "floating",
                                           "points", "radius",  "amount", "falloff"};
  switch (k) {
    case OpKind::Region: return region;
    case OpKind::Set: return set;
    case OpKind::Plane: return plane;
    case OpKind::Ramp: return ramp;
    case OpKind::Offset: return offset;
    case OpKind::Brush: return brush;
  }
  return set;
}

// polygon / seed / region keys of an op into where it applies.
RegionSpec parse_region(const YAML::Node& n, const Where& w, const std::set<std::string>& defined, bool required) {
  RegionSpec r;
  const YAML::Node poly = n["polygon"], seed = n["seed"], name = n["region"];
  const int given = int(bool(poly)) + int(bool(seed)) + int(bool(name));
  if (given > 1) w.fail("give one of region, polygon or seed");
  if (required && !poly && !seed) w.fail("a region needs a polygon or a seed");
  if ((n["tolerance"] || n["floating"]) && !seed) w.fail("tolerance and floating go with a seed");
  if (poly) r.polygon = w.points(poly, 3, "polygon");
  if (seed) {
    r.seeded = true;
    r.seed = w.point(seed, "seed");
    r.tolerance = 0.05;
    if (const YAML::Node t = n["tolerance"]) {
      r.tolerance = w.number(t, "tolerance");
      if (r.tolerance < 0) w.fail("tolerance must be 0 or more, not " + t.Scalar(), t);
    }
    if (const YAML::Node f = n["floating"]) {
      try {
        r.floating = f.as<bool>();
      } catch (const YAML::Exception&) {
        w.fail("floating must be true or false", f);
      }
    }
  }
  if (name) {
    if (!name.IsScalar()) w.fail("region must be the name of a region", name);
    r.name = name.Scalar();
    if (!defined.count(r.name))
      w.fail("region '" + r.name + "' is not defined by an earlier op" +
                 suggest(r.name, std::vector<std::string>(defined.begin(), defined.end())),
             name);
  }
  return r;
}

Op parse_op(const YAML::Node& n, int index, const std::string& script, std::set<std::string>& defined) {
  Where w{script, index, "", line_of(n)};
  if (!n.IsMap()) w.fail("an op must be a mapping with an 'op' key", n);
  const YAML::Node kind = n["op"];
  if (!kind) w.fail("no 'op' key (one of region, set, plane, ramp, offset, brush)");
  if (!kind.IsScalar()) w.fail("op must be a name", kind);
  const std::string op_name = kind.Scalar();
  std::vector<std::string> names;
  for (const auto& [k, v] : kinds()) names.push_back(k);
  const auto it = kinds().find(op_name);
  if (it == kinds().end()) w.fail("unknown op '" + op_name + "'" + suggest(op_name, names), kind);
  w.op = op_name;

  Op op;
  op.kind = it->second;
  op.op = op_name;
  op.index = index;
  op.line = w.line;
  const std::set<std::string>& allowed = keys_of(op.kind);
  for (const auto& kv : n) {
    const std::string key = kv.first.Scalar();
    if (key == "op" || allowed.count(key)) continue;
    std::vector<std::string> cand(allowed.begin(), allowed.end());
    w.fail("unknown key '" + key + "'" + suggest(key, cand), kv.first);
  }
  auto need = [&](const char* key) {
    const YAML::Node v = n[key];
    if (!v) w.fail(std::string("needs '") + key + "'");
    return v;
  };

  switch (op.kind) {
    case OpKind::Region: {
      const YAML::Node name = need("name");
      if (!name.IsScalar() || name.Scalar().empty()) w.fail("name must be a name", name);
      op.defines = name.Scalar();
      if (defined.count(op.defines)) w.fail("region '" + op.defines + "' is already defined", name);
      op.where = parse_region(n, w, defined, true);
      defined.insert(op.defines);
      return op;
    }
    case OpKind::Set:
      op.where = parse_region(n, w, defined, false);
      op.depth = w.depth(need("depth"), "depth");
      return op;
    case OpKind::Plane: {
      op.where = parse_region(n, w, defined, false);
      const YAML::Node pts = n["points"], pt = n["point"], grad = n["gradient"];
      if (bool(pts) == bool(pt)) w.fail("a plane needs either points (three [x, y, depth]) or point and gradient");
      if (pts) {
        if (!pts.IsSequence() || pts.size() != 3) w.fail("points must be three [x, y, depth]", pts);
        if (grad) w.fail("gradient goes with point, not with points", grad);
        cv::Matx33d A;
        cv::Vec3d b;
        for (int i = 0; i < 3; ++i) {
          const cv::Vec3d p = w.point_depth(pts[i], "points[" + std::to_string(i) + "]");
          A(i, 0) = p[0];
          A(i, 1) = p[1];
          A(i, 2) = 1;
          b[i] = 1 / p[2];
        }
        // Collinear points leave the plane undetermined: twice the triangle's area, in px^2.
        const double area2 = std::abs((A(1, 0) - A(0, 0)) * (A(2, 1) - A(0, 1)) - (A(2, 0) - A(0, 0)) * (A(1, 1) - A(0, 1)));
        if (!(area2 > 1e-6)) w.fail("the plane's three points are collinear", pts);
        op.inverse = A.solve(b, cv::DECOMP_LU);
      } else {
        if (!grad) w.fail("point needs a gradient ([d depth / dx, d depth / dy] at the point)");
        const cv::Vec3d p = w.point_depth(pt, "point");
        const auto g = w.tuple(grad, 2, "gradient", "[d depth / dx, d depth / dy]");
        // 1/d is linear; its gradient at the point is -grad(d) / d^2.
        const double a = -g[0] / (p[2] * p[2]), b = -g[1] / (p[2] * p[2]);
        op.inverse = {a, b, 1 / p[2] - a * p[0] - b * p[1]};
      }
      return op;
    }
    case OpKind::Ramp:
      op.where = parse_region(n, w, defined, false);
      op.from = w.point_depth(need("from"), "from");
      op.to = w.point_depth(need("to"), "to");
      if (std::hypot(op.to[0] - op.from[0], op.to[1] - op.from[1]) < 1e-6)
        w.fail("from and to are the same point", n["to"]);
      return op;
    case OpKind::Offset:
      op.where = parse_region(n, w, defined, false);
      if (!n["add"] && !n["scale"]) w.fail("needs 'add' or 'scale' (or both: depth * scale + add)");
      if (n["add"]) op.add = w.number(n["add"], "add");
      if (n["scale"]) {
        op.scale = w.number(n["scale"], "scale");
        if (!(op.scale > 0)) w.fail("scale must be positive, not " + n["scale"].Scalar(), n["scale"]);
      }
      return op;
    case OpKind::Brush: {
      op.where = parse_region(n, w, defined, false);
      op.points = w.points(need("points"), 1, "points");
      op.radius = w.number(need("radius"), "radius");
      if (!(op.radius > 0)) w.fail("radius must be positive, not " + n["radius"].Scalar(), n["radius"]);
      op.amount = w.number(need("amount"), "amount");
      if (const YAML::Node f = n["falloff"]) {
        const std::string s = f.IsScalar() ? f.Scalar() : "";
        if (s == "smooth") op.falloff = Falloff::Smooth;
        else if (s == "gaussian") op.falloff = Falloff::Gaussian;
        else w.fail("falloff must be smooth or gaussian", f);
      }
      return op;
    }
  }
  return op;
}

Script parse_root(const YAML::Node& root, const std::string& name) {
  Script s;
  s.name = name;
  Where w{s.name, -1, "", line_of(root)};
  YAML::Node ops;
  if (root.IsSequence()) {
    ops = root;
  } else if (root.IsMap()) {
    for (const auto& kv : root) {
      const std::string key = kv.first.Scalar();
      if (key != "ops" && key != "base")
        w.fail("unknown key '" + key + "' (a script has base and ops)" + suggest(key, {"base", "ops"}), kv.first);
    }
    if (const YAML::Node b = root["base"]) s.base = w.depth(b, "base");
    ops = root["ops"];
    if (!ops) w.fail("no ops");
    if (!ops.IsSequence()) w.fail("ops must be a list", ops);
  } else {
    w.fail(root.IsNull() ? "the script is empty" : "a script is a list of ops, or a mapping with base and ops");
  }
  std::set<std::string> defined;
  for (size_t i = 0; i < ops.size(); ++i) s.ops.push_back(parse_op(ops[i], int(i), s.name, defined));
  return s;
}

// ---- painting ----

struct Mask {
  cv::Mat m;     // CV_8U over the image, non-zero inside
  cv::Rect box;  // holds every non-zero pixel (may be empty)
};

// Even-odd rule at pixel centres: pixel (i, j) is inside when (i + 0.5, j + 0.5) is.
Mask rasterize(const std::vector<cv::Point2d>& poly, int width, int height) {
  Mask k;
  k.m = cv::Mat::zeros(height, width, CV_8U);
  double x0 = poly[0].x, x1 = x0, y0 = poly[0].y, y1 = y0;
  for (const auto& p : poly) {
    x0 = std::min(x0, p.x), x1 = std::max(x1, p.x);
    y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
  }
  auto clampi = [](double v, int lo, int hi) { return int(std::clamp(v, double(lo), double(hi))); };
  const int r0 = clampi(std::ceil(y0 - 0.5), 0, height), r1 = clampi(std::floor(y1 - 0.5) + 1, 0, height);
  const int c0 = clampi(std::ceil(x0 - 0.5), 0, width), c1 = clampi(std::floor(x1 - 0.5) + 1, 0, width);
  if (r1 <= r0 || c1 <= c0) return k;
  k.box = cv::Rect(c0, r0, c1 - c0, r1 - r0);
  const size_t n = poly.size();
  pixels::parallel_rows(r0, r1, [&](int ya, int yb) {
    std::vector<double> xs;
    for (int y = ya; y < yb; ++y) {
      const double yc = y + 0.5;
      xs.clear();
      for (size_t e = 0; e < n; ++e) {
        const cv::Point2d& p = poly[e];
        const cv::Point2d& q = poly[(e + 1) % n];
        if ((p.y <= yc) != (q.y <= yc)) xs.push_back(p.x + (yc - p.y) * (q.x - p.x) / (q.y - p.y));
      }
      std::sort(xs.begin(), xs.end());
      uchar* row = k.m.ptr<uchar>(y);
      for (size_t i = 0; i + 1 < xs.size(); i += 2) {
        // centres i + 0.5 in [xs[i], xs[i+1])
        const int a = clampi(std::ceil(xs[i] - 0.5), 0, width), b = clampi(std::ceil(xs[i + 1] - 0.5), 0, width);
        for (int x = a; x < b; ++x) row[x] = 1;
      }
    }
  });
  return k;
}

Mask seed_fill(const RegionSpec& r, const cv::Mat& rgb, const Where& w) {
  const int width = rgb.cols, height = rgb.rows;
  const int sx = int(std::floor(r.seed.x)), sy = int(std::floor(r.seed.y));
  if (!(r.seed.x >= 0 && r.seed.y >= 0) || sx >= width || sy >= height)
    w.fail("seed [" + fmt(r.seed.x) + ", " + fmt(r.seed.y) + "] is outside the " + std::to_string(width) + "x" +
           std::to_string(height) + " image");
  cv::Mat big = cv::Mat::zeros(height + 2, width + 2, CV_8U);
  cv::Mat image = rgb;  // MASK_ONLY: floodFill reads it only
  cv::Rect box;
  const int flags = 4 | cv::FLOODFILL_MASK_ONLY | (1 << 8) | (r.floating ? 0 : cv::FLOODFILL_FIXED_RANGE);
  const cv::Scalar tol = cv::Scalar::all(r.tolerance);
  cv::floodFill(image, big, cv::Point(sx, sy), cv::Scalar(), &box, tol, tol, flags);
  Mask k;
  k.m = big(cv::Rect(1, 1, width, height)).clone();
  k.box = box & cv::Rect(0, 0, width, height);
  return k;
}

struct Painter {
  cv::Mat depth;  // CV_32F
  Bounds bounds;

  float clamp(double d) const {
    if (!(d >= bounds.min_depth)) return float(bounds.min_depth);  // and NaN
    if (d > bounds.max_depth) return float(bounds.max_depth);
    return float(d);
  }
  double from_inverse(double inv) const { return inv > 1 / bounds.max_depth ? 1 / inv : bounds.max_depth; }

  // depth = f(x centre, y centre, depth) over box, where the mask (if any) is set.
  template <class F>
  void apply(const Mask* mask, cv::Rect box, const F& f) {
    box &= cv::Rect(0, 0, depth.cols, depth.rows);
    if (mask) box &= mask->box;
    if (box.empty()) return;
    pixels::parallel_rows(box.y, box.y + box.height, [&](int y0, int y1) {
      for (int y = y0; y < y1; ++y) {
        float* d = depth.ptr<float>(y);
        const uchar* m = mask ? mask->m.ptr<uchar>(y) : nullptr;
        const double yc = y + 0.5;
        for (int x = box.x; x < box.x + box.width; ++x)
          if (!m || m[x]) d[x] = clamp(f(x + 0.5, yc, double(d[x])));
      }
    });
  }

  void brush(const Op& op, const Mask* mask) {
    const double r = op.radius;
    double x0 = op.points[0].x, x1 = x0, y0 = op.points[0].y, y1 = y0;
    for (const auto& p : op.points) {
      x0 = std::min(x0, p.x), x1 = std::max(x1, p.x);
      y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
    }
    // Pixels whose centre may lie within r of the stroke.
    auto px_box = [&](double ax, double ay, double bx, double by) {
      const double lo_x = std::max(std::floor(ax - r - 0.5), -1.0), hi_x = std::min(std::ceil(bx + r + 0.5), double(depth.cols) + 1);
      const double lo_y = std::max(std::floor(ay - r - 0.5), -1.0), hi_y = std::min(std::ceil(by + r + 0.5), double(depth.rows) + 1);
      if (hi_x <= lo_x || hi_y <= lo_y) return cv::Rect();
      return cv::Rect(int(lo_x), int(lo_y), int(hi_x - lo_x), int(hi_y - lo_y)) & cv::Rect(0, 0, depth.cols, depth.rows);
    };
    cv::Rect box = px_box(x0, y0, x1, y1);
    if (mask) box &= mask->box;
    if (box.empty()) return;
    // The squared distance from each pixel centre to the polyline (the stroke's footprint does not pile up
    // where segments meet or a stroke crosses itself).
    cv::Mat dist2(box.size(), CV_64F, cv::Scalar(std::numeric_limits<double>::infinity()));
    const size_t nseg = op.points.size() > 1 ? op.points.size() - 1 : 1;
    for (size_t s = 0; s < nseg; ++s) {
      const cv::Point2d a = op.points[s], b = op.points.size() > 1 ? op.points[s + 1] : op.points[s];
      const cv::Rect sb = px_box(std::min(a.x, b.x), std::min(a.y, b.y), std::max(a.x, b.x), std::max(a.y, b.y)) & box;
      if (sb.empty()) continue;
      const cv::Point2d ab = b - a;
      const double len2 = ab.dot(ab);
      pixels::parallel_rows(sb.y, sb.y + sb.height, [&](int ya, int yb) {
        for (int y = ya; y < yb; ++y) {
          double* row = dist2.ptr<double>(y - box.y);
          for (int x = sb.x; x < sb.x + sb.width; ++x) {
            const cv::Point2d p(x + 0.5 - a.x, y + 0.5 - a.y);
            const double t = len2 > 0 ? std::clamp(p.dot(ab) / len2, 0.0, 1.0) : 0.0;
            const cv::Point2d q = p - t * ab;
            row[x - box.x] = std::min(row[x - box.x], q.dot(q));
          }
        }
      });
    }
    const double r2 = r * r, tail = std::exp(-4.5);
    const bool gaussian = op.falloff == Falloff::Gaussian;
    apply(mask, box, [&](double xc, double yc, double d) {
      const double q = dist2.at<double>(int(yc - 0.5) - box.y, int(xc - 0.5) - box.x);
      if (!(q < r2)) return d;
      const double s = std::sqrt(q / r2);
      const double f = gaussian ? (std::exp(-4.5 * s * s) - tail) / (1 - tail) : 1 - s * s * (3 - 2 * s);
      return d + op.amount * f;
    });
  }
};

}  // namespace

Script parse_script(const std::string& text, const std::string& name) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw ScriptError(name + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  } catch (const YAML::Exception& e) {
    throw ScriptError(name + ": " + e.what());
  }
  try {
    return parse_root(root, name);
  } catch (const YAML::Exception& e) {  // anything the checks above did not foresee, still one line
    throw ScriptError(name + ":" + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
}

Script load_script(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ScriptError("cannot read the paint script " + path);
  std::ostringstream text;
  text << in.rdbuf();
  return parse_script(text.str(), path);
}

cv::Mat paint_depth(const Script& script, const cv::Mat& rgb, const Bounds& bounds) {
  CV_Assert(rgb.type() == CV_32FC3);
  Painter p;
  p.bounds = bounds;
  p.depth = cv::Mat(rgb.size(), CV_32F, cv::Scalar(p.clamp(script.base)));
  const cv::Rect all(0, 0, rgb.cols, rgb.rows);
  std::map<std::string, Mask> regions;
  for (const Op& op : script.ops) {
    const Where w{script.name, op.index, op.op, op.line};
    Mask inline_mask;
    const Mask* mask = nullptr;
    if (!op.where.name.empty()) {
      mask = &regions.at(op.where.name);  // parse_script checked it is defined earlier
    } else if (op.where.inline_region()) {
      inline_mask = op.where.seeded ? seed_fill(op.where, rgb, w) : rasterize(op.where.polygon, rgb.cols, rgb.rows);
      mask = &inline_mask;
    }
    switch (op.kind) {
      case OpKind::Region:
        regions[op.defines] = std::move(inline_mask);
        break;
      case OpKind::Set: {
        const double d = op.depth;
        p.apply(mask, all, [d](double, double, double) { return d; });
        break;
      }
      case OpKind::Plane: {
        const cv::Vec3d k = op.inverse;
        p.apply(mask, all, [&](double x, double y, double) { return p.from_inverse(k[0] * x + k[1] * y + k[2]); });
        break;
      }
      case OpKind::Ramp: {
        const cv::Point2d a(op.from[0], op.from[1]), ab = cv::Point2d(op.to[0], op.to[1]) - a;
        const double len2 = ab.dot(ab), w0 = 1 / op.from[2], w1 = 1 / op.to[2];
        p.apply(mask, all, [&](double x, double y, double) {
          const double t = std::clamp(((x - a.x) * ab.x + (y - a.y) * ab.y) / len2, 0.0, 1.0);
          return p.from_inverse(w0 + (w1 - w0) * t);
        });
        break;
      }
      case OpKind::Offset: {
        const double s = op.scale, a = op.add;
        p.apply(mask, all, [s, a](double, double, double d) { return d * s + a; });
        break;
      }
      case OpKind::Brush:
        p.brush(op, mask);
        break;
    }
  }
  return p.depth;
}

}  // namespace swg::paint
