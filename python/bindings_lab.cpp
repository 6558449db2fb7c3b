// The algorithms alone, outside any graph: entry points of the module that the tests and the benchmarks call
// (the tracker's kinematics and pose fit, RegisterBG's registration, the image-based rendering kernels and
// their timings, the matting baseline). The product's bindings are in bindings.cpp.
#include <chrono>
#include <cmath>
#include <optional>

#include <opencv2/imgproc.hpp>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#ifdef SWGRAPH_HAVE_ALPHAMAT
#include <opencv2/core.hpp>  // alphamat.hpp does not include what it uses
#include <opencv2/alphamat.hpp>
#endif

#include "nodes/common/holes.h"
#include "nodes/common/ibr.h"
#include "nodes/common/pixels.h"
#include "nodes/common/registration.h"
#include "nodes/common/skeleton.h"
#include "nodes/common/tracker.h"
#include "python/bindings.h"

namespace py = pybind11;
using namespace swg;

namespace swg::bindings {

void bind_lab(py::module_& m) {
  m.def("set_skeleton_dir", &figure::set_skeleton_dir, "Where skeletons named without a path are found");
  m.def("skeleton_endpoints", [](const std::string& path, std::vector<double> state, double size) {
    return figure::Skeleton::load(path, size).endpoints(state);
  }, py::arg("path"), py::arg("state"), py::arg("size") = 1.0,
     "The pose (x0 y0 x1 y1 per link) of a state vector, by the tracker's kinematics");
  m.def("skeleton_state", [](const std::string& path, std::vector<double> pose, double size) {
    return figure::Skeleton::load(path, size).state_from_endpoints(pose);
  }, py::arg("path"), py::arg("pose"), py::arg("size") = 1.0, "The state vector of a pose");

  m.def("fit_pose_to_mask", [](const std::string& path, double size,
                               py::array_t<uint8_t, py::array::c_style | py::array::forcecast> mask,
                               std::optional<std::vector<double>> start_pose) {
    if (mask.ndim() != 2) throw std::invalid_argument("the mask is H x W");
    const figure::Skeleton sk = figure::Skeleton::load(path, size);
    cv::Mat m(int(mask.shape(0)), int(mask.shape(1)), CV_8U, const_cast<uint8_t*>(mask.data()));
    std::vector<double> start;
    if (start_pose) start = sk.state_from_endpoints(*start_pose);
    std::vector<double> state;
    {
      py::gil_scoped_release nogil;
      state = figure::fit_to_mask(sk, m, start_pose ? &start : nullptr, figure::TrackOptions());
    }
    return sk.endpoints(state);
  }, py::arg("path"), py::arg("size"), py::arg("mask"), py::arg("start_pose") = py::none(),
     "The pose of the skeleton fitted to a mask (nonzero: figure), from start_pose or from several upright starts");

  // Image-based rendering on arrays (benchmarks and tests call the C++ directly, as the nodes do).
  auto to_array = [](const Image& im) {
    py::array_t<float> a({py::ssize_t(im.data.height()), py::ssize_t(im.data.width()), py::ssize_t(im.nchannels())});
    std::copy(im.pixels.begin(), im.pixels.end(), a.mutable_data());
    return a;
  };
  auto pair_dict = [](const ibr::PairGeometry& g) {
    py::dict d;
    d["model"] = g.model;
    d["focal"] = g.camera.focal;
    d["focal_source"] = g.focal_source;
    d["gric_f"] = g.gric_f;
    d["gric_h"] = g.gric_h;
    d["sigma"] = g.sigma;
    d["samples"] = g.samples;
    d["inliers"] = g.inliers;
    d["F"] = std::vector<double>(g.F.val, g.F.val + 9);
    d["R"] = std::vector<double>(g.second.R.val, g.second.R.val + 9);
    d["t"] = std::vector<double>{g.second.t[0], g.second.t[1], g.second.t[2]};
    const cv::Vec3d c = -(g.second.R.t() * g.second.t);
    d["centre"] = std::vector<double>{c[0], c[1], c[2]};
    return d;
  };
  // RegisterBG's registration step alone (no background reconstruction): for benchmarks beside ECC and for
  // scripts. Grey CV_32F images, masks CV_8U (nonzero: usable) or None.
  m.def("register_images", [](py::array_t<float, py::array::c_style | py::array::forcecast> reference,
                              py::array_t<float, py::array::c_style | py::array::forcecast> current,
                              std::optional<py::array_t<uint8_t, py::array::c_style | py::array::forcecast>> reference_mask,
                              std::optional<py::array_t<uint8_t, py::array::c_style | py::array::forcecast>> current_mask,
                              const std::string& model, std::vector<double> initial, int levels, int iterations,
                              int stride) {
    namespace reg = swg::registration;
    if (reference.ndim() != 2 || current.ndim() != 2 || reference.shape(0) != current.shape(0) ||
        reference.shape(1) != current.shape(1))
      throw std::invalid_argument("reference and current must be 2-D grey images of one size");
    const int h = int(reference.shape(0)), w = int(reference.shape(1));
    auto mask = [&](const auto& m, const char* name) {
      if (!m) return cv::Mat();
      if (m->ndim() != 2 || m->shape(0) != h || m->shape(1) != w)
        throw std::invalid_argument(std::string(name) + " must be 2-D and the images' size");
      return cv::Mat(h, w, CV_8U, const_cast<uint8_t*>(m->data()));
    };
    const cv::Mat ref(h, w, CV_32F, const_cast<float*>(reference.data())), cur(h, w, CV_32F, const_cast<float*>(current.data()));
    const cv::Mat rm = mask(reference_mask, "reference_mask"), cm = mask(current_mask, "current_mask");
    if (initial.size() != 9) throw std::invalid_argument("initial must be 9 numbers (a 3x3 matrix, row-major)");
    cv::Matx33d H0;
    std::copy(initial.begin(), initial.end(), H0.val);
    reg::Options o;
    o.levels = levels;
    o.iterations = iterations;
    o.finest_stride = stride;
    reg::Model m{};
    if (model != "auto" && !reg::parse_model(model, m)) throw std::invalid_argument("unknown model '" + model + "'");
    reg::Result r;
    {
      py::gil_scoped_release nogil;
      r = model == "auto" ? reg::register_auto(ref, rm, cur, cm, H0, o) : reg::register_images(ref, rm, cur, cm, m, H0, o);
    }
    py::dict d;
    d["H"] = std::vector<double>(r.H.val, r.H.val + 9);
    d["model"] = reg::model_name(r.model);
    d["sigma"] = r.sigma;
    d["inliers"] = r.inliers;
    d["usable"] = r.usable;
    d["usable_fraction"] = r.usable_fraction;
    d["steps"] = r.steps;
    d["converged"] = r.converged;
    return d;
  }, py::arg("reference"), py::arg("current"), py::arg("reference_mask") = py::none(),
     py::arg("current_mask") = py::none(), py::arg("model") = "translation",
     py::arg("initial") = std::vector<double>{1, 0, 0, 0, 1, 0, 0, 0, 1}, py::arg("levels") = 4,
     py::arg("iterations") = 12, py::arg("stride") = 4,
     "RegisterBG's registration alone: H maps current-frame pixels to reference pixels (GIL released)");
  m.def("ibr_render", [to_array](py::array_t<float, py::array::c_style | py::array::forcecast> layer,
                                 std::vector<std::string> channels, double focal, std::vector<double> camera) {
    const Image im = image_from_array(layer, channels, 0, 0, 0, 0);
    Image out;
    {
      py::gil_scoped_release nogil;
      out = ibr::render_view(im, ibr::camera_for(im.width, im.height, focal), ibr::pose_of(camera), im.width, im.height);
    }
    return to_array(out);
  }, py::arg("layer"), py::arg("channels"), py::arg("focal"), py::arg("camera"),
     "TrifocalTransfer of a layer with depth: H x W x 8 (R G B A Z L sx sy), holes all 0");
  m.def("ibr_pair", [pair_dict](py::array_t<float, py::array::c_style | py::array::forcecast> flow, double focal,
                                double threshold, int stride) {
    if (flow.ndim() != 3 || flow.shape(2) != 2) throw std::invalid_argument("the correspondences are H x W x 2 (u, v)");
    const cv::Mat f(int(flow.shape(0)), int(flow.shape(1)), CV_32FC2, const_cast<float*>(flow.data()));
    ibr::PairOptions o;
    o.focal = focal;
    o.threshold = threshold;
    o.stride = stride;
    ibr::PairGeometry g;
    {
      py::gil_scoped_release nogil;
      g = ibr::estimate_pair(f, f.cols, f.rows, o);
    }
    return pair_dict(g);
  }, py::arg("flow"), py::arg("focal") = 0.0, py::arg("threshold") = 1.0, py::arg("stride") = 8,
     "The pair geometry TrifocalTransfer estimates from dense correspondences");
  m.def("ibr_render_pair", [to_array](py::array_t<float, py::array::c_style | py::array::forcecast> layer,
                                      std::vector<std::string> channels,
                                      py::array_t<float, py::array::c_style | py::array::forcecast> flow, double focal,
                                      std::vector<double> camera, double threshold, int stride) {
    const Image im = image_from_array(layer, channels, 0, 0, 0, 0);
    if (flow.ndim() != 3 || flow.shape(2) != 2 || flow.shape(0) != im.height || flow.shape(1) != im.width)
      throw std::invalid_argument("the correspondences are H x W x 2 (u, v), the layer's size");
    const cv::Mat f(im.height, im.width, CV_32FC2, const_cast<float*>(flow.data()));
    ibr::PairOptions o;
    o.focal = focal;
    o.threshold = threshold;
    o.stride = stride;
    Image out;
    {
      py::gil_scoped_release nogil;
      const ibr::PairGeometry g = ibr::estimate_pair(f, im.width, im.height, o);
      out = ibr::render_view(im, g, f, ibr::pose_of(camera), im.width, im.height);
    }
    return to_array(out);
  }, py::arg("layer"), py::arg("channels"), py::arg("flow"), py::arg("focal"), py::arg("camera"),
     py::arg("threshold") = 1.0, py::arg("stride") = 8,
     "TrifocalTransfer through the pair measured from correspondences: H x W x 8");
  m.def("ibr_fill_holes", [to_array](py::array_t<float, py::array::c_style | py::array::forcecast> view,
                                     py::array_t<float, py::array::c_style | py::array::forcecast> reference,
                                     std::vector<std::string> reference_channels, py::object exposed,
                                     double max_radius, int search, bool intralayer, bool interlayer,
                                     bool inpaint_rest) {
    const std::vector<std::string> vch = {"R", "G", "B", "A", "Z", "L", "sx", "sy"};
    const Image v = image_from_array(view, vch, 0, 0, 0, 0);
    const Image r = image_from_array(reference, reference_channels, 0, 0, 0, 0);
    Image e;
    const bool have_exposed = !exposed.is_none();
    if (have_exposed) e = image_from_array(py::array_t<float>::ensure(exposed), vch, 0, 0, 0, 0);
    ibr::HoleFillOptions o;
    o.max_radius = max_radius;
    o.search = search;
    o.intralayer = intralayer;
    o.interlayer = interlayer;
    o.inpaint_rest = inpaint_rest;
    cv::Mat kinds;
    ibr::HoleFillSummary s;
    Image out;
    {
      py::gil_scoped_release nogil;
      out = ibr::fill_holes(v, r, have_exposed ? &e : nullptr, o, &kinds, &s);
    }
    py::array_t<uint8_t> k({kinds.rows, kinds.cols});
    for (int y = 0; y < kinds.rows; ++y) std::copy(kinds.ptr<uint8_t>(y), kinds.ptr<uint8_t>(y) + kinds.cols, k.mutable_data(y, 0));
    py::dict d;
    d["intralayer"] = s.intralayer;
    d["interlayer"] = s.interlayer;
    d["filled_intralayer"] = s.filled_intralayer;
    d["filled_interlayer"] = s.filled_interlayer;
    d["inpainted"] = s.inpainted;
    d["open"] = s.open;
    return py::make_tuple(to_array(out), k, d);
  }, py::arg("view"), py::arg("reference"), py::arg("reference_channels"), py::arg("exposed") = py::none(),
     py::arg("max_radius") = 8.0, py::arg("search") = 8, py::arg("intralayer") = true, py::arg("interlayer") = true,
     py::arg("inpaint_rest") = true,
     "HoleFill on arrays: (R G B A Z L image, HoleKind map, summary)");

  m.def("ibr_timings", [](py::array_t<float, py::array::c_style | py::array::forcecast> layer,
                          py::array_t<float, py::array::c_style | py::array::forcecast> hidden, double focal,
                          std::vector<double> camera, int repeats, int search, double max_radius,
                          bool intralayer, int threads, int edge_margin) {
    // Timed in C++ so that array copies across the binding do not count; cv::warpPerspective of the same
    // float RGBA frame, with the OpenCV the nodes use, in the same loop.
    const std::vector<std::string> ch = {"R", "G", "B", "A", "Z", "L"};
    const Image im = image_from_array(layer, ch, 0, 0, 0, 0);
    // The hidden pixels over their bounding box, as LayerMerge hands them on.
    const Image hid = pixels::cropped_to_alpha(image_from_array(hidden, ch, 0, 0, 0, 0));
    const ibr::Camera cam = ibr::camera_for(im.width, im.height, focal);
    const ibr::Pose view = ibr::pose_of(camera);
    cv::Mat rgba(im.height, im.width, CV_32FC4);
    for (int y = 0; y < im.height; ++y)
      for (int x = 0; x < im.width; ++x) {
        const float* p = im.row(y) + size_t(x) * 6;
        rgba.at<cv::Vec4f>(y, x) = cv::Vec4f(p[0], p[1], p[2], p[3]);
      }
    // The homography of the plane at the layer's median depth: the warp a user would otherwise apply.
    const cv::Matx33d K = cam.K();
    const cv::Matx33d H = K * view.R * K.inv();
    std::vector<double> t_transfer, t_hidden, t_fill, t_warp;
    auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
    auto transfer = [&] { return ibr::render_view(im, cam, view, im.width, im.height); };
    auto warp = [&] {
      cv::Mat warped;
      cv::warpPerspective(rgba, warped, H, rgba.size(), cv::INTER_LINEAR);
      return warped;
    };
    py::gil_scoped_release nogil;
    // The OpenCV thread count for the run (0: as it is), restored after it whatever happens.
    struct RestoreThreads {
      int before = cv::getNumThreads();
      ~RestoreThreads() { cv::setNumThreads(before); }
    } restore_threads;
    if (threads > 0) cv::setNumThreads(threads);
    const int threads_used = cv::getNumThreads();
    for (int i = 0; i < repeats; ++i) {
      auto a = std::chrono::steady_clock::now();
      const Image v = transfer();
      auto b = std::chrono::steady_clock::now();
      const ibr::Views both = ibr::render_views(im, &hid, cam, view, im.width, im.height);
      auto c = std::chrono::steady_clock::now();
      ibr::HoleFillOptions fill;
      fill.search = search;
      fill.max_radius = max_radius;
      fill.intralayer = intralayer;
      fill.edge_margin = edge_margin;
      const Image f = ibr::fill_holes(both.image, im, &both.exposed, fill);
      auto d = std::chrono::steady_clock::now();
      const cv::Mat warped = warp();
      auto g = std::chrono::steady_clock::now();
      t_transfer.push_back(ms(a, b));
      t_hidden.push_back(ms(b, c));
      t_fill.push_back(ms(c, d));
      t_warp.push_back(ms(d, g));
    }
    // The transfer and the warp alone, alternating, nothing else between them: like for like.
    std::vector<double> t_transfer_paired, t_warp_paired;
    for (int i = 0; i < repeats; ++i) {
      auto a = std::chrono::steady_clock::now();
      const Image v = transfer();
      auto b = std::chrono::steady_clock::now();
      const cv::Mat warped = warp();
      auto c = std::chrono::steady_clock::now();
      t_transfer_paired.push_back(ms(a, b));
      t_warp_paired.push_back(ms(b, c));
    }
    py::gil_scoped_acquire gil;
    py::dict out;
    out["transfer"] = t_transfer;
    out["transfer_with_hidden"] = t_hidden;
    out["hole_fill"] = t_fill;
    out["warp_perspective"] = t_warp;
    out["transfer_paired"] = t_transfer_paired;
    out["warp_perspective_paired"] = t_warp_paired;
    out["threads"] = threads_used;
    return out;
  }, py::arg("layer"), py::arg("hidden"), py::arg("focal"), py::arg("camera"), py::arg("repeats") = 20,
     py::arg("search") = 8, py::arg("max_radius") = 8.0, py::arg("intralayer") = true, py::arg("threads") = 0,
     py::arg("edge_margin") = ibr::HoleFillOptions{}.edge_margin,
     "ms per run of each stage of rendering a view (R G B A Z L layer and hidden), and cv::warpPerspective; "
     "then the transfer and the warp alone, alternating (_paired)");

#ifdef SWGRAPH_HAVE_ALPHAMAT
  m.def("info_flow", [](py::array_t<uint8_t, py::array::c_style | py::array::forcecast> bgr,
                        py::array_t<uint8_t, py::array::c_style | py::array::forcecast> trimap) {
    if (bgr.ndim() != 3 || bgr.shape(2) != 3) throw std::invalid_argument("the image is H x W x 3 uint8 BGR");
    if (trimap.ndim() != 2 || trimap.shape(0) != bgr.shape(0) || trimap.shape(1) != bgr.shape(1))
      throw std::invalid_argument("the trimap is H x W uint8, the image's size");
    const cv::Mat im(int(bgr.shape(0)), int(bgr.shape(1)), CV_8UC3, const_cast<uint8_t*>(bgr.data()));
    const cv::Mat tm(int(trimap.shape(0)), int(trimap.shape(1)), CV_8U, const_cast<uint8_t*>(trimap.data()));
    cv::Mat alpha;
    {
      py::gil_scoped_release nogil;
      cv::alphamat::infoFlow(im, tm, alpha);
    }
    py::array_t<uint8_t> out({alpha.rows, alpha.cols});
    for (int y = 0; y < alpha.rows; ++y) std::copy(alpha.ptr<uint8_t>(y), alpha.ptr<uint8_t>(y) + alpha.cols, out.mutable_data(y, 0));
    return out;
  }, py::arg("bgr"), py::arg("trimap"),
     "cv::alphamat::infoFlow (the matting benchmark's baseline; the PyPI cv2 lacks alphamat): uint8 alpha");
#endif
}

}  // namespace swg::bindings
