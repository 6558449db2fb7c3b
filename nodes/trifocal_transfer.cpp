#include "nodes/trifocal_transfer.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "graph/error.h"
#include "graph/node.h"
#include "nodes/common/ibr.h"

namespace swg::nodes {

namespace {

// The geometry output's layout, in one place (python/swgraph/ibr.py decodes it).
enum GeometryField {
  kModel = 0,        // 0 depth (synthetic pair), 1 fundamental, 2 homography
  kFocal = 1,        // px
  kFocalSource = 2,  // 0 given, 1 estimated (Bougnoux), 2 default
  kGricF = 3,
  kGricH = 4,
  kSigma = 5,
  kSamples = 6,
  kInliers = 7,
  kF = 8,              // 9, row-major
  kR = 17,             // 9: the second reference view's rotation
  kT = 26,             // 3: its translation (unit length for a measured pair)
  kPlaneNormal = 29,   // 3
  kPlaneDistance = 32,
  kGeometrySize = 33
};

Floats geometry_of(const ibr::PairGeometry& g) {
  Floats out(kGeometrySize, 0.0);
  out[kModel] = g.model == "depth" ? 0 : g.model == "fundamental" ? 1 : 2;
  out[kFocal] = g.camera.focal;
  out[kFocalSource] = g.focal_source == "given" ? 0 : g.focal_source == "estimated" ? 1 : 2;
  out[kGricF] = std::isfinite(g.gric_f) ? g.gric_f : -1;
  out[kGricH] = std::isfinite(g.gric_h) ? g.gric_h : -1;
  out[kSigma] = g.sigma;
  out[kSamples] = g.samples;
  out[kInliers] = g.inliers;
  for (int i = 0; i < 9; ++i) out[size_t(kF + i)] = g.F.val[i];
  for (int i = 0; i < 9; ++i) out[size_t(kR + i)] = g.second.R.val[i];
  for (int i = 0; i < 3; ++i) out[size_t(kT + i)] = g.second.t[i];
  for (int i = 0; i < 3; ++i) out[size_t(kPlaneNormal + i)] = g.plane_normal[i];
  out[kPlaneDistance] = g.plane_distance;
  return out;
}

// The correspondence image over the layer's data window as u v (NaN where unknown): its channels u v, or
// a rectified pair's disparity (its one channel x `disparity_scale` px, the second view to the right: u =
// -disparity, v = 0; a disparity of 0 is unknown, as stereo ground truth writes it).
cv::Mat flow_over(const Image& corr, const Box& win, bool disparity, double scale, int t) {
  const int cu = disparity ? (corr.nchannels() == 1 ? 0 : corr.channel("Y")) : corr.channel("u");
  const int cv_ = disparity ? cu : corr.channel("v");
  if (cu < 0 || cv_ < 0)
    throw GraphError(disparity ? "a disparity map has one channel (or Y)" : "the correspondences need channels u and v",
                     "", "correspondence", t);
  cv::Mat flow(win.height(), win.width(), CV_32FC2, cv::Scalar::all(std::nanf("")));
  const Box both = win.intersected(corr.data);
  const int nc = corr.nchannels();
  for (int y = both.y0; y < both.y1; ++y) {
    const float* row = corr.row(y);
    for (int x = both.x0; x < both.x1; ++x) {
      const float* px = row + size_t(x - corr.data.x0) * nc;
      cv::Vec2f& f = flow.at<cv::Vec2f>(y - win.y0, x - win.x0);
      if (!disparity) f = cv::Vec2f(px[cu], px[cv_]);
      else if (px[cu] > 0 && std::isfinite(px[cu])) f = cv::Vec2f(float(-scale * px[cu]), 0.0f);
    }
  }
  return flow;
}

class TrifocalTransfer final : public DeclaredNode {
 public:
  TrifocalTransfer() {
    spec_.type = "TrifocalTransfer";
    spec_.doc = "Renders a layer from a virtual camera by point-line-point transfer through the trilinear tensor "
                "of its reference pair and the virtual camera, nearest surface first (paper 3.2). The pair is a "
                "layer with depth (Z), or the layer and dense correspondences to a second view, from which F, the "
                "focal length and the second camera are estimated (a homography where the scene is planar or the "
                "camera only turned).";
    spec_.version = 3;
    // Cheaper to compute again than to read back: two 8-channel float frames (docs/engine.md).
    spec_.disk_cache = false;
    spec_.inputs = {
        {"layer", ValueType::Image, "the reference view: R G B, optional A, Z (depth) and L (layer id)"},
        {"correspondence", ValueType::Image,
         "channels u v: each pixel's position in a second view of the scene minus its own (NaN unknown); or a "
         "disparity map (correspondence_kind)", true},
        {"hidden", ValueType::Image,
         "the layers' pixels the reference view hides (LayerMerge.hidden), transferred alike into `exposed`", true}};
    spec_.outputs = {
        {"image", ValueType::Image, "the virtual view: R G B A, Z (depth in the view), L, sx sy (source pixel); "
                                    "all 0 where nothing landed (holes)"},
        {"exposed", ValueType::Image, "the hidden pixels in the virtual view, same channels (HoleFill's input)"},
        {"geometry", ValueType::Floats,
         "the pair: model, focal, focal source, GRIC of F and H, noise, samples, inliers, F, R, t, plane "
         "(swgraph.ibr.decode_geometry)"}};
    spec_.params = {
        {"camera", ParamType::Floats, std::vector<double>{0, 0, 0, 0, 0, 0},
         "the virtual camera: centre tx ty tz in the reference camera's frame (scene units; baselines of the "
         "pair with correspondences) and tilt, pan, roll in degrees",
         {}, 6},
        {"camera_path", ParamType::Floats, std::vector<double>{},
         "keyframes of the virtual camera, 7 numbers each: frame tx ty tz rx ry rz, interpolated linearly "
         "(held before the first and after the last); when given, `camera` is added to it (a per-frame nudge)"},
        {"focal", ParamType::Float, 0.0,
         "focal length, px; 0: estimated from the pair (Bougnoux) where it can be, else a 50-degree field of view"},
        {"correspondence_kind", ParamType::Choice, std::string("uv"),
         "what `correspondence` holds: channels u v, or a rectified pair's disparity to a view on the right",
         {"uv", "disparity"}},
        {"disparity_scale", ParamType::Float, 1.0, "px of disparity per unit of the disparity map's value"},
        {"threshold", ParamType::Float, 1.0, "px: inlier distance when fitting F and H to the correspondences"},
        {"stride", ParamType::Int, int64_t(8),
         "one correspondence per stride x stride block for the fit (neighbours are not independent evidence)"}};
    spec_.at_least("focal", 0);
    spec_.above("disparity_scale", 0);
    spec_.above("threshold", 0);
    spec_.range("stride", 1, 1 << 12);
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    const Image& layer = ctx.image("layer");
    std::vector<double> cam = p.floats("camera");
    for (double v : cam)
      if (!std::isfinite(v)) throw GraphError("the camera has a value that is not finite", "", "camera", t);
    const std::vector<double>& path = p.floats("camera_path");
    if (!path.empty()) {
      if (path.size() % 7 != 0)
        throw GraphError("camera_path is keyframes of 7 numbers (frame tx ty tz rx ry rz), got " +
                             std::to_string(path.size()) + " numbers", "", "camera_path", t);
      for (size_t i = 0; i < path.size(); ++i) {
        if (!std::isfinite(path[i])) throw GraphError("camera_path has a value that is not finite", "", "camera_path", t);
        if (i % 7 == 0 && i >= 7 && !(path[i] > path[i - 7]))
          throw GraphError("camera_path's frames must increase", "", "camera_path", t);
      }
      const size_t n = path.size() / 7;
      size_t k = 0;
      while (k + 1 < n && path[(k + 1) * 7] <= t) ++k;
      const double* a = &path[k * 7];
      const double* b = k + 1 < n ? &path[(k + 1) * 7] : a;
      const double u = b[0] > a[0] ? std::clamp((t - a[0]) / (b[0] - a[0]), 0.0, 1.0) : 0.0;
      for (int i = 0; i < 6; ++i) cam[size_t(i)] += (1 - u) * a[i + 1] + u * b[i + 1];
    }
    const ibr::Pose view = ibr::pose_of(cam);
    const int w = layer.width, h = layer.height;

    ibr::PairGeometry pair;
    cv::Mat flow;
    if (ctx.input("correspondence")) {
      // estimate_pair sees the flow's own pixel grid: exact only for a data window at the origin.
      if (layer.data.x0 != 0 || layer.data.y0 != 0)
        throw GraphError("with correspondences the layer's data window must start at 0, 0", "", "layer", t);
      flow = flow_over(ctx.image("correspondence"), layer.data, p.string("correspondence_kind") == "disparity",
                       p.number("disparity_scale"), t);
      ibr::PairOptions o;
      o.focal = p.number("focal");
      o.threshold = p.number("threshold");
      o.stride = int(p.integer("stride"));
      try {
        pair = ibr::estimate_pair(flow, w, h, o);
      } catch (const std::invalid_argument& e) {
        throw GraphError(e.what(), "", "correspondence", t);
      }
    } else {
      if (layer.channel("Z") < 0)
        throw GraphError("the layer has no Z channel and no correspondences are connected", "", "layer", t);
      pair = ibr::depth_pair(ibr::camera_for(w, h, p.number("focal")));
      pair.focal_source = p.number("focal") > 0 ? "given" : "default";
    }

    const Image* hidden = nullptr;
    if (ctx.input("hidden")) {
      hidden = &ctx.image("hidden");
      if (hidden->width != w || hidden->height != h)
        throw GraphError("the hidden pixels' format differs from the layer's", "", "hidden", t);
      if (hidden->channel("Z") < 0) throw GraphError("hidden pixels need their depth (Z)", "", "hidden", t);
    }
    ibr::Views views;
    try {
      views = flow.empty() ? ibr::render_views(layer, hidden, pair.camera, view, w, h)
                           : ibr::render_views(layer, hidden, pair, flow, view, w, h);
    } catch (const std::invalid_argument& e) {
      const std::string what = e.what();
      throw GraphError(what, "", what.find("hidden") != std::string::npos ? "hidden" : "layer", t);
    }
    Outputs out;
    out["image"] = std::make_shared<const Value>(std::move(views.image));
    out["exposed"] = std::make_shared<const Value>(std::move(views.exposed));
    out["geometry"] = std::make_shared<const Value>(geometry_of(pair));
    return out;
  }
};

}  // namespace

void register_trifocal_transfer() { Registry::instance().add(std::make_shared<TrifocalTransfer>()); }

}  // namespace swg::nodes
