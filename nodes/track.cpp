#include "nodes/track.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <mutex>

#include <opencv2/imgproc.hpp>

#include "graph/error.h"
#include "graph/fileio.h"
#include "graph/node.h"
#include "nodes/common/pixels.h"
#include "nodes/common/skeleton.h"
#include "nodes/common/tracker.h"

namespace swg::nodes {

namespace {

namespace fig = swg::figure;

// The templates as an image a user can look at: one block of rows per link,
// channels L<level>.R/G/B for each blur level and W (0: sample not used).
std::vector<std::string> atlas_channels(int levels) {
  std::vector<std::string> c;
  for (int l = 0; l < levels; ++l)
    for (const char* k : {"R", "G", "B"}) c.push_back("L" + std::to_string(l) + "." + k);
  c.push_back("W");
  return c;
}

Image atlas_of(const fig::TemplateGrid& grid, const fig::Templates& t) {
  const int levels = int(t.colour.size());
  Image im(grid.width, grid.height, Box{0, 0, grid.width, grid.height}, atlas_channels(levels));
  const int nc = im.nchannels();
  for (size_t k = 0; k < grid.samples.size(); ++k) {
    float* o = im.row(grid.samples[k].row) + size_t(grid.samples[k].col) * nc;
    for (int l = 0; l < levels; ++l)
      for (int c = 0; c < 3; ++c) o[3 * l + c] = t.colour[size_t(l)][k][c];
    o[nc - 1] = t.weight[k];
  }
  return im;
}

fig::Templates templates_of(const fig::TemplateGrid& grid, const Image& im, int levels, int frame) {
  if (im.width != grid.width || im.height != grid.height || im.channels != atlas_channels(levels))
    throw GraphError("the templates no longer fit the skeleton, step or levels (changed without a pose key?); "
                     "key the pose at the frame they change", "", "templates", frame);
  fig::Templates t;
  t.colour.assign(size_t(levels), std::vector<cv::Vec3f>(grid.samples.size()));
  t.weight.resize(grid.samples.size());
  const int nc = im.nchannels();
  for (size_t k = 0; k < grid.samples.size(); ++k) {
    const float* p = im.row(grid.samples[k].row) + size_t(grid.samples[k].col) * nc;
    for (int l = 0; l < levels; ++l) t.colour[size_t(l)][k] = cv::Vec3f(p[3 * l], p[3 * l + 1], p[3 * l + 2]);
    t.weight[k] = p[nc - 1];
  }
  return t;
}

// The frame's RGB and the blurred planes tracking it built, for the last image tracked: a coupled group's
// later pass over the frame (a new background) takes them from here. Keyed by the image value itself (held,
// so that no other value can take its address); what is kept is a pure function of it.
class FrameMemo {
 public:
  struct Frame {
    ValuePtr image;  // held: rgb may share its pixels
    cv::Mat rgb;
    std::shared_ptr<fig::FramePlanes> planes;
  };
  Frame get(const ValuePtr& image, int frame) {
    std::lock_guard<std::mutex> lock(mutex_);  // (a miss converts while holding it: one frame at a time)
    if (frame_.image != image)
      frame_ = {image, pixels::rgb_view(std::get<Image>(*image), "image", frame), fig::make_frame_planes()};
    return frame_;
  }

 private:
  std::mutex mutex_;
  Frame frame_;
};

ValuePtr floats(std::vector<double> v) { return std::make_shared<const Value>(Floats(std::move(v))); }
ValuePtr number(double v) { return std::make_shared<const Value>(v); }

class Track final : public DeclaredNode {
 public:
  Track() {
    spec_.type = "Track";
    spec_.doc = "Tracks a 2-D scaled-prismatic figure: templates from the frame where its pose is given, the "
                "pose predicted at constant velocity and fitted to each frame (Levenberg-Marquardt, robust loss), helped by the background.";
    spec_.version = 10;
    spec_.sequential = true;
    spec_.inputs = {{"image", ValueType::Image, "the frame (linear RGB)"},
                    {"background", ValueType::Image,
                     "the background as earlier frames saw it, registered into this frame (RegisterBG.prior_background)",
                     true},
                    {"init_mask", ValueType::Image,
                     "a mask of the figure (A or its only channel) the skeleton is fitted to where the tracker starts "
                     "without a pose (the DAVIS protocol: hold the first frame's with FrameHold)", true},
                    {"keypoints", ValueType::Floats,
                     "detected keypoints, x y confidence per landmark (PoseDetect.keypoints): a robust term of the fit, "
                     "the start of a fit to init_mask, and where a flagged frame restarts by itself; mapped onto the "
                     "skeleton by the map beside its file (full19.blazepose.yaml)", true}};
    spec_.outputs = {
        {"pose", ValueType::Floats, "every link's start and end point, px: x0 y0 x1 y1 per link"},
        {"velocity", ValueType::Floats, "state change since the previous frame (the next prediction)"},
        {"matte", ValueType::Image, "the coarse figure matte: the links' capsules (A)"},
        {"templates", ValueType::Image, "the appearance templates, one block of rows per link"},
        {"residual", ValueType::Number, "median colour error of the templates at the fitted pose"},
        {"reference_residual", ValueType::Number,
         "the residual of the first frame tracked since the last (re)start: what a good fit looks like here"},
        {"flagged", ValueType::Number, "1 where the fit degraded: a frame for the user to check"},
        {"confidence", ValueType::Number,
         "how far to trust the pose, 0..1: reference_residual / residual, 1 where the tracker (re)starts, 0 where "
         "flagged (MattePrior blurs its prior by it)"},
        {"auto_restart", ValueType::Number,
         "1 where the fit degraded and the tracker restarted by itself from the detected keypoints (new templates); "
         "not a correction"},
        {"keypoint_error", ValueType::Number,
         "median distance of the confident keypoints to their skeleton points, in keypoint_sigma (-1: none)"},
        {"figure_size", ValueType::Number, "the figure's size relative to the skeleton file, as used (size: auto's estimate)"}};
    spec_.params = {
        {"skeleton", ParamType::Path, std::string("full19"), "skeleton file, or the name of a built-in one"},
        {"size", ParamType::Float, std::string("auto"),
         "the figure's size relative to the skeleton file; auto: from the pose given, else the keypoints, else the "
         "init mask's area, where the tracker (re)starts", {"auto"}},
        {"pose", ParamType::Floats, std::vector<double>{},
         "the pose at the first frame; a key at frame k is a correction: the tracker restarts there"},
        {"levels", ParamType::Int, int64_t(2), "blur levels, coarse to fine (2 measured best on astaire and occlusion)"},
        {"iterations", ParamType::Int, int64_t(10), "solver iterations per level at most"},
        {"step", ParamType::Float, 3.0, "px between template samples"},
        {"search", ParamType::Float, 32.0, "px of translation searched before the fit (large motion; 0: none)"},
        {"angle_search", ParamType::Float, 0.0, "radians each link's angle is searched before the fit (0: none; off: it measured worse on astaire)"},
        {"momentum", ParamType::Float, 0.5, "fraction of the last frame's motion the prediction carries on (1: constant velocity; 0.5 measured better on astaire and fast)"},
        {"loss", ParamType::Choice, std::string("huber"), "robust loss per template sample",
         {"huber", "cauchy", "tukey"}},
        {"huber", ParamType::Float, 1.345, "robust loss threshold, in robust standard deviations"},
        {"background_weight", ParamType::Float, 2.0, "pull of the background difference"},
        {"min_scale", ParamType::Float, 0.25, "shortest a link may get, as a fraction of its length"},
        {"max_scale", ParamType::Float, 1.6, "longest a link may get"},
        {"flag_ratio", ParamType::Float, 2.5, "flag frames whose residual exceeds this many reference residuals"},
        {"flag_evidence", ParamType::Float, 0.4, "flag frames where the figure looks this much like the background"},
        {"keypoint_sigma", ParamType::Float, 0.05,
         "one unit of a detected keypoint's error, as a fraction of the torso's length"},
        {"keypoint_weight", ParamType::Float, 20.0, "each detected keypoint counts as this many template samples"},
        {"keypoint_confidence", ParamType::Float, 0.5, "keypoints less confident than this are left out"},
        {"flag_keypoints", ParamType::Float, 3.0,
         "flag frames whose keypoint_error exceeds this (the fit left the detected figure)"},
        {"restart_confidence", ParamType::Float, std::string("never"),
         "a flagged frame restarts from the keypoints (new templates) where their median confidence is at least this; "
         "never: it does not (restarts measured worse on the person graph's clip variants: docs/person.md)",
         {"never"}},
    };
    spec_.range("levels", 1, 6);
    spec_.range("iterations", 1, 100);
    spec_.range("search", 0, 512);
    spec_.range("angle_search", 0, 3.2);
    spec_.above("size", 0);
    spec_.at_least("step", 0.5);
    spec_.above("huber", 0);
    spec_.above("keypoint_sigma", 0);
    spec_.at_least("keypoint_weight", 0);
  }

  void fingerprint(int t, const Params& p, const std::string& base, Hasher& h) const override {
    const std::string path = fig::find_skeleton(base, p.string("skeleton"));
    if (path.empty()) throw GraphError("no skeleton file '" + p.string("skeleton") + "'", "", "skeleton", t);
    h.digest(file_digest(path));
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    const std::string path = fig::find_skeleton(ctx.base_dir(), p.string("skeleton"));
    fig::TrackOptions opts;
    opts.levels = int(p.integer("levels"));
    opts.iterations = int(p.integer("iterations"));
    opts.step = p.number("step");
    opts.huber = p.number("huber");
    opts.loss = p.string("loss");
    opts.search = p.number("search");
    opts.angle_search = p.number("angle_search");
    opts.background_weight = p.number("background_weight");
    opts.min_scale = p.number("min_scale");
    opts.max_scale = p.number("max_scale");
    opts.keypoint_weight = p.number("keypoint_weight");
    if (!(opts.min_scale > 0 && opts.min_scale < opts.max_scale))
      throw GraphError("needs 0 < min_scale < max_scale", "", "min_scale", t);
    const Image& image = ctx.image("image");
    const FrameMemo::Frame frame = memo_.get(ctx.input("image"), t);
    const cv::Mat& rgb = frame.rgb;

    ValuePtr prev_pose = ctx.previous("pose");
    const bool restart = !prev_pose || p.keyed_here("pose");
    const ValuePtr keypoints_value = ctx.input("keypoints");
    fig::Skeleton unit;
    try {
      unit = fig::Skeleton::load(path, 1.0);
    } catch (const std::exception& e) {
      throw GraphError(e.what(), "", "skeleton", t);
    }
    std::shared_ptr<fig::KeypointMap> map;
    std::vector<double> detection;
    if (keypoints_value) {
      detection = std::get<Floats>(*keypoints_value);
      const std::string map_path = fig::find_keypoint_map(path, "blazepose");
      if (map_path.empty())
        throw GraphError("no keypoint map beside the skeleton file " + path + " (" +
                         std::filesystem::path(path).stem().string() + ".blazepose.yaml)", "", "keypoints", t);
      try {
        map = std::make_shared<fig::KeypointMap>(fig::KeypointMap::load(map_path, unit));
      } catch (const std::exception& e) {
        throw GraphError(e.what(), "", "keypoints", t);
      }
      if (detection.size() != size_t(3 * map->landmarks))
        throw GraphError("expects " + std::to_string(3 * map->landmarks) + " numbers (x y confidence per landmark), got " +
                         std::to_string(detection.size()), "", "keypoints", t);
    }
    const double min_conf = p.number("keypoint_confidence");
    const double detected = map ? fig::keypoint_confidence(*map, detection) : 0.0;

    // The size: as set, or (auto) carried from the (re)start, where it is estimated.
    double size;
    if (!p.is_word("size")) {
      size = p.number("size");
    } else if (!restart) {
      size = std::get<double>(*ctx.previous("figure_size"));
    } else {
      size = estimate_size(ctx, unit, map.get(), detection, min_conf, t);
    }
    fig::Skeleton sk;
    try {
      sk = fig::Skeleton::load(path, size);
    } catch (const std::exception& e) {
      throw GraphError(e.what(), "", "skeleton", t);
    }
    opts.keypoint_sigma = p.number("keypoint_sigma") * sk.links[0].length;
    const fig::TemplateGrid grid = fig::TemplateGrid::make(sk, opts.step);
    const size_t n = sk.links.size();
    auto targets_at = [&](const std::vector<double>& state) {
      return map ? fig::keypoint_targets(sk, *map, detection, state, min_conf) : std::vector<fig::Keypoint>{};
    };

    std::vector<double> state, velocity(size_t(sk.dof()), 0.0);
    fig::Templates templates;
    double residual = 0, reference = 0;
    bool flagged = false, auto_restart = false;
    double confidence = 1;
    double kp_error = -1;
    if (restart) {
      // (Re)start: the user's pose is taken as given and the templates are cut from this frame.
      const auto& pose = p.floats("pose");
      if (!pose.empty()) {
        try {
          state = sk.state_from_endpoints(pose);
        } catch (const std::exception& e) {
          throw GraphError(e.what(), "", "pose", t);
        }
      } else if (ctx.input("init_mask")) {
        Image blank;
        const Image& m = pixels::matte_in_format(ctx.image("init_mask"), image.width, image.height, blank, "the mask",
                                                 "the image", "init_mask", t);
        const cv::Mat mask = pixels::binary_mask(m, 0.5, "init_mask", t);
        if (cv::countNonZero(mask) == 0) throw empty_mask(m, t);
        try {
          // Confident keypoints give one more start, in the figure's pose (upside down included).
          std::vector<double> start;
          const cv::Rect b = cv::boundingRect(mask);
          if (map && detected >= min_conf && b.area() > 0)
            start = fig::place_on_keypoints(sk, *map, detection, sk.rest_state(b.x + b.width / 2.0, b.y + b.height / 2.0),
                                            opts.keypoint_sigma, opts.min_scale, opts.max_scale, min_conf);
          double cost = 0;
          state = fig::fit_to_mask(sk, mask, nullptr, opts, &cost);
          if (!start.empty()) {
            // The keypoints' start competes with the upright ones: the mask decides.
            double from_keypoints = 0;
            std::vector<double> other = fig::fit_to_mask(sk, mask, &start, opts, &from_keypoints);
            if (from_keypoints < cost) state = std::move(other);
          }
        } catch (const std::exception& e) {
          throw GraphError(e.what(), "", "init_mask", t);
        }
      } else {
        throw GraphError("Track needs the figure's pose where it starts (pose: x0 y0 x1 y1 per link, a key from "
                         "`swgraph correct`, or an init_mask)", "", "pose", t);
      }
      sk.clamp_scales(state, opts.min_scale, opts.max_scale);
      templates = fig::capture(sk, grid, state, rgb, opts);
      kp_error = fig::keypoint_error(sk, state, targets_at(state), opts.keypoint_sigma);
    } else {
      const std::vector<double> previous = sk.state_from_endpoints(std::get<Floats>(*prev_pose));
      const Floats& v = std::get<Floats>(*ctx.previous("velocity"));
      templates = templates_of(grid, std::get<Image>(*ctx.previous("templates")), opts.levels, t);
      std::vector<double> predicted = previous;
      if (v.size() == previous.size())
        for (size_t k = 0; k < v.size(); ++k) predicted[k] += p.number("momentum") * v[k];
      cv::Mat background;
      const ValuePtr bg = ctx.input("background");  // (held: the matrix may share its pixels)
      if (bg) background = pixels::rgba_view(std::get<Image>(*bg), image.width, image.height, "background", t);
      const std::vector<fig::Keypoint> targets = targets_at(predicted);
      const fig::TrackResult res = fig::track(sk, grid, templates, rgb, background, predicted, opts, frame.planes.get(),
                                              targets.empty() ? nullptr : &targets);
      state = res.state;
      residual = res.residual;
      const double previous_reference = std::get<double>(*ctx.previous("reference_residual"));
      // At least 1% of white: below that, differences are sensor noise, not a slipping fit.
      reference = previous_reference > 0 ? previous_reference : std::max(residual, 0.01);
      kp_error = fig::keypoint_error(sk, state, targets, opts.keypoint_sigma);
      flagged = !res.solved || res.usable < 0.5 || res.structure < 1e-3 || residual > p.number("flag_ratio") * reference ||
                (res.evidence >= 0 && res.evidence < p.number("flag_evidence")) || kp_error > p.number("flag_keypoints");
      confidence = flagged ? 0.0 : std::min(1.0, reference / std::max(residual, 1e-9));
      if (flagged && map && !p.is_word("restart_confidence") && detected >= p.number("restart_confidence")) {
        // The fit degraded where the detector is sure: restart from the detected pose with new templates.
        std::vector<fig::Keypoint> kp;
        const std::vector<double> placed = fig::place_on_keypoints(sk, *map, detection, predicted, opts.keypoint_sigma,
                                                                   opts.min_scale, opts.max_scale, min_conf, &kp);
        if (!placed.empty()) {
          state = placed;
          templates = fig::capture(sk, grid, state, rgb, opts);
          residual = reference = 0;  // the next frame's residual is the new reference
          flagged = false;
          auto_restart = true;
          confidence = detected;
          kp_error = fig::keypoint_error(sk, state, kp, opts.keypoint_sigma);
        }
      }
      for (size_t k = 0; k < state.size(); ++k) velocity[k] = state[k] - previous[k];
      for (size_t k = 2; k < 2 + n; ++k) velocity[k] = std::remainder(velocity[k], 2 * 3.14159265358979323846);
      if (auto_restart) std::fill(velocity.begin(), velocity.end(), 0.0);  // (a jump, not a motion to carry on)
    }

    cv::Rect box;
    const cv::Mat inside = fig::render_matte_window(sk, state, rgb.size(), &box);
    Image matte = pixels::image_of_window(inside, box, rgb.cols, rgb.rows, "A");
    return {{"pose", floats(sk.endpoints(state))},
            {"velocity", floats(velocity)},
            {"matte", std::make_shared<const Value>(std::move(matte))},
            {"templates", std::make_shared<const Value>(atlas_of(grid, templates))},
            {"residual", number(residual)},
            {"reference_residual", number(reference)},
            {"flagged", number(flagged ? 1.0 : 0.0)},
            {"confidence", number(confidence)},
            {"auto_restart", number(auto_restart ? 1.0 : 0.0)},
            {"keypoint_error", number(kp_error)},
            {"figure_size", number(size)}};
  }

 private:
  // size: auto where the tracker (re)starts: a given pose's lengths of the links that do not foreshorten
  // in the model, else the keypoints' (the link lengths that foreshorten least), else the init mask's area
  // against the skeleton's capsules at rest. Kept to 3 significant digits: a key that does not move with rounding.
  static double estimate_size(const ComputeContext& ctx, const fig::Skeleton& unit, const fig::KeypointMap* map,
                              const std::vector<double>& detection, double min_conf, int t) {
    const Params& p = ctx.params();
    double size = 0;
    const auto& pose = p.floats("pose");
    if (!pose.empty()) {
      if (pose.size() != 4 * unit.links.size())
        throw GraphError("a pose of skeleton '" + unit.name + "' has " + std::to_string(4 * unit.links.size()) +
                         " numbers, got " + std::to_string(pose.size()), "", "pose", t);
      std::vector<double> r;
      for (size_t i = 0; i < unit.links.size(); ++i)
        if (unit.links[i].scale_index < 0 && unit.links[i].length > 0)
          r.push_back(std::hypot(pose[4 * i + 2] - pose[4 * i], pose[4 * i + 3] - pose[4 * i + 1]) / unit.links[i].length);
      if (r.empty()) return 1.0;  // every link scales: the pose says nothing of the size
      std::sort(r.begin(), r.end());
      size = r[r.size() / 2];
    }
    if (!(size > 0) && map) size = fig::size_from_keypoints(unit, *map, detection, min_conf);
    if (!(size > 0) && ctx.input("init_mask")) {
      const double area = cv::countNonZero(pixels::binary_mask(ctx.image("init_mask"), 0.5, "init_mask", t));
      if (area == 0) throw empty_mask(ctx.image("init_mask"), t);
      // The capsules at rest, rendered only over their own window (the frame is large enough to hold them).
      cv::Rect box;
      const double rest_area =
          cv::sum(fig::render_matte_window(unit, unit.rest_state(4096, 4096), cv::Size(8192, 8192), &box))[0];
      if (rest_area > 0) size = std::sqrt(area / rest_area);
    }
    if (!(size > 0))
      throw GraphError("size: auto needs a pose, keypoints or an init_mask where the tracker starts", "", "size", t);
    const double e = std::pow(10.0, std::floor(std::log10(size)) - 2);
    return std::round(size / e) * e;
  }

  // An init mask with no value above one half; one whose values are all small is likely a label image.
  static GraphError empty_mask(const Image& m, int t) {
    const int c = pixels::matte_channel(m);
    float largest = 0;
    if (c >= 0)
      for (size_t i = size_t(c); i < m.pixels.size(); i += size_t(m.nchannels()))
        if (std::isfinite(m.pixels[i])) largest = std::max(largest, m.pixels[i]);
    std::string why = "the mask is empty: nothing to fit the figure to";
    if (largest > 0)
      why += " (no value reaches one half; its largest is " + std::to_string(largest) + ", " +
             std::to_string(int(std::lround(largest * 255))) + " of 255: a label image? a mask is 0 and 255 in 8 bits)";
    return GraphError(why, "", "init_mask", t);
  }

  mutable FrameMemo memo_;
};

}  // namespace

void register_track() { Registry::instance().add(std::make_shared<Track>()); }

}  // namespace swg::nodes
