// The one pybind11 module: thin wrappers over the engine, generated from the
// node registry. The GIL is released while the engine runs; Python-defined
// node types take it back only for their own calls. The algorithms alone, for the tests and benchmarks, are
// bound in bindings_lab.cpp.
#include <cmath>
#ifdef __GLIBC__
#include <malloc.h>
#endif

#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "graph/cache.h"
#include "graph/engine.h"
#include "graph/error.h"
#include "graph/fileio.h"
#include "nodes/common/filepattern.h"
#include "nodes/common/pixels.h"
#include "nodes/register.h"
#include "python/bindings.h"

namespace py = pybind11;
using namespace swg;
using swg::bindings::image_from_array;

namespace {

// ---- values ---------------------------------------------------------------

// A read-only view of an image value; its pixels are a numpy array that keeps the value alive.
struct ImageView {
  ValuePtr value;
  const Image& im() const { return std::get<Image>(*value); }
};

py::object to_python(const ValuePtr& v) {
  if (!v) return py::none();
  if (std::holds_alternative<Image>(*v)) return py::cast(ImageView{v});
  if (auto* t = std::get_if<Transform>(v.get())) {
    py::array_t<double> m({3, 3});
    std::copy(t->m.begin(), t->m.end(), m.mutable_data());
    py::dict d;
    d["matrix"] = m;
    d["model"] = t->model;
    return std::move(d);
  }
  if (auto* x = std::get_if<double>(v.get())) return py::float_(*x);
  if (auto* l = std::get_if<Floats>(v.get())) {
    py::array_t<double> a(py::ssize_t(l->size()));
    std::copy(l->begin(), l->end(), a.mutable_data());
    return std::move(a);
  }
  const auto& f = std::get<FileRecord>(*v);
  py::dict d;
  d["path"] = f.path;
  d["size"] = f.size;
  return std::move(d);
}


ValuePtr from_python(const py::handle& o, ValueType want) {
  if (py::isinstance<ImageView>(o)) return o.cast<ImageView&>().value;
  switch (want) {
    case ValueType::Image:
      return std::make_shared<const Value>(image_from_array(py::array_t<float>::ensure(o), {}, 0, 0, 0, 0));
    case ValueType::Number:
      return std::make_shared<const Value>(o.cast<double>());
    case ValueType::Transform: {
      Transform t;
      py::dict d = o.cast<py::dict>();
      auto m = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(d["matrix"]);
      if (m.size() != 9) throw std::invalid_argument("a transform is a 3x3 matrix");
      std::copy(m.data(), m.data() + 9, t.m.begin());
      if (d.contains("model")) t.model = d["model"].cast<std::string>();
      return std::make_shared<const Value>(t);
    }
    case ValueType::File: {
      FileRecord f;
      py::dict d = o.cast<py::dict>();
      f.path = d["path"].cast<std::string>();
      if (d.contains("size")) f.size = d["size"].cast<int64_t>();
      return std::make_shared<const Value>(f);
    }
    case ValueType::Floats: {
      auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(o);
      if (!a) throw std::invalid_argument("a Floats value is a list of numbers");
      return std::make_shared<const Value>(Floats(a.data(), a.data() + a.size()));
    }
  }
  return nullptr;
}

// ---- parameters -----------------------------------------------------------

ParamValue param_from_python(const py::handle& o) {
  if (py::isinstance<py::bool_>(o)) return o.cast<bool>();
  if (py::isinstance<py::int_>(o)) return o.cast<int64_t>();
  if (py::isinstance<py::float_>(o)) return o.cast<double>();
  if (py::isinstance<py::str>(o)) return o.cast<std::string>();
  if (py::isinstance<py::list>(o) || py::isinstance<py::tuple>(o)) {
    std::vector<double> v;
    for (auto item : o) {
      if (py::isinstance<py::bool_>(item) || !(py::isinstance<py::int_>(item) || py::isinstance<py::float_>(item)))
        throw GraphError("a list parameter holds numbers only");
      v.push_back(item.cast<double>());
    }
    return v;
  }
  const std::string type = py::str(o.get_type().attr("__name__"));
  const std::string what = type == "bytes" ? "binary data" : type == "dict" ? "a mapping" : type == "NoneType" ? "nothing"
                                                                                                            : "a " + type;
  throw GraphError("a parameter is a number, a string, true or false, or a list of numbers, not " + what);
}

py::object param_to_python(const ParamValue& v) {
  switch (v.index()) {
    case 0: return py::bool_(std::get<bool>(v));
    case 1: return py::int_(std::get<int64_t>(v));
    case 2: return py::float_(std::get<double>(v));
    case 3: return py::str(std::get<std::string>(v));
    default: return py::cast(std::get<std::vector<double>>(v));
  }
}

// ---- node specs ------------------------------------------------------------

const std::map<std::string, ValueType>& value_types() {
  static const std::map<std::string, ValueType> m{{"Image", ValueType::Image},
                                                  {"Transform", ValueType::Transform},
                                                  {"Number", ValueType::Number},
                                                  {"File", ValueType::File},
                                                  {"Floats", ValueType::Floats}};
  return m;
}
const std::map<std::string, ParamType>& param_types() {
  static const std::map<std::string, ParamType> m{
      {"bool", ParamType::Bool},     {"int", ParamType::Int},       {"float", ParamType::Float},
      {"string", ParamType::String}, {"choice", ParamType::Choice}, {"floats", ParamType::Floats},
      {"path", ParamType::Path}};
  return m;
}

py::dict spec_to_python(const NodeSpec& s) {
  py::dict d;
  d["type"] = s.type;
  d["doc"] = s.doc;
  d["version"] = s.version;
  d["sequential"] = s.sequential;
  d["sink"] = s.sink;
  d["disk_cache"] = s.disk_cache;
  d["frame_free"] = s.frame_free;
  d["checkpoint_every"] = s.checkpoint_every;
  auto ports = [](const std::vector<PortSpec>& ps) {
    py::list l;
    for (const auto& p : ps) {
      py::dict pd;
      pd["name"] = p.name;
      pd["type"] = value_type_name(p.type);
      pd["doc"] = p.doc;
      pd["optional"] = p.optional;
      l.append(pd);
    }
    return l;
  };
  d["inputs"] = ports(s.inputs);
  d["outputs"] = ports(s.outputs);
  py::list params;
  for (const auto& p : s.params) {
    py::dict pd;
    pd["name"] = p.name;
    pd["type"] = param_type_name(p.type);
    pd["default"] = param_to_python(p.default_value);
    pd["doc"] = p.doc;
    pd["choices"] = p.choices;
    pd["size"] = p.size;
    pd["min"] = std::isinf(p.min) ? py::object(py::none()) : py::object(py::float_(p.min));
    pd["max"] = std::isinf(p.max) ? py::object(py::none()) : py::object(py::float_(p.max));
    pd["min_open"] = p.min_open;
    pd["max_open"] = p.max_open;
    params.append(pd);
  }
  d["params"] = params;
  return d;
}

NodeSpec spec_from_python(const py::dict& d) {
  NodeSpec s;
  s.type = d["type"].cast<std::string>();
  s.doc = d.contains("doc") ? d["doc"].cast<std::string>() : "";
  s.version = d.contains("version") ? d["version"].cast<int>() : 1;
  s.sequential = d.contains("sequential") && d["sequential"].cast<bool>();
  s.sink = d.contains("sink") && d["sink"].cast<bool>();
  if (d.contains("disk_cache")) s.disk_cache = d["disk_cache"].cast<bool>();
  if (d.contains("frame_free")) s.frame_free = d["frame_free"].cast<bool>();
  if (d.contains("checkpoint_every")) s.checkpoint_every = d["checkpoint_every"].cast<int>();
  auto ports = [](const py::handle& l, std::vector<PortSpec>& out) {
    for (auto item : l) {
      py::dict p = item.cast<py::dict>();
      PortSpec ps;
      ps.name = p["name"].cast<std::string>();
      ps.type = value_types().at(p["type"].cast<std::string>());
      ps.doc = p.contains("doc") ? p["doc"].cast<std::string>() : "";
      ps.optional = p.contains("optional") && p["optional"].cast<bool>();
      out.push_back(ps);
    }
  };
  if (d.contains("inputs")) ports(d["inputs"], s.inputs);
  if (d.contains("outputs")) ports(d["outputs"], s.outputs);
  if (d.contains("params"))
    for (auto item : d["params"]) {
      py::dict p = item.cast<py::dict>();
      ParamSpec ps;
      ps.name = p["name"].cast<std::string>();
      ps.type = param_types().at(p["type"].cast<std::string>());
      ps.default_value = param_from_python(p["default"]);
      ps.doc = p.contains("doc") ? p["doc"].cast<std::string>() : "";
      if (p.contains("choices")) ps.choices = p["choices"].cast<std::vector<std::string>>();
      if (p.contains("size")) ps.size = p["size"].cast<int>();
      std::string why = coerce(ps, ps.default_value);
      if (!why.empty()) throw GraphError("default of parameter '" + ps.name + "' " + why, s.type, ps.name);
      s.params.push_back(ps);
    }
  return s;
}

// ---- Python-defined node types ----------------------------------------------

struct PyComputeContext {
  const ComputeContext* ctx;
  const NodeSpec* spec;
};

class PyNode final : public NodeType {
 public:
  PyNode(NodeSpec spec, py::object impl) : spec_(std::move(spec)), impl_(std::move(impl)) {}
  ~PyNode() override {
    if (Py_IsInitialized()) {
      py::gil_scoped_acquire gil;
      impl_ = py::object();
    } else {
      impl_.release();  // the interpreter is gone: nothing to give the reference back to
    }
  }
  const NodeSpec& spec() const override { return spec_; }
  bool is_python() const override { return true; }

  std::vector<FrameNeed> needs(int t, const Params& p, const std::vector<std::string>& connected) const override {
    py::gil_scoped_acquire gil;
    if (!py::hasattr(impl_, "needs")) return NodeType::needs(t, p, connected);
    std::vector<FrameNeed> out;
    for (auto item : impl_.attr("needs")(t, params_dict(p), connected)) {
      auto pair = item.cast<std::pair<std::string, int>>();
      out.push_back({pair.first, pair.second});
    }
    return out;
  }

  void fingerprint(int t, const Params& p, const std::string& base, Hasher& h) const override {
    py::gil_scoped_acquire gil;
    if (!py::hasattr(impl_, "fingerprint")) return;
    py::object r = impl_.attr("fingerprint")(t, params_dict(p), base);
    if (!r.is_none()) h.str(py::bytes(r.attr("encode")()).cast<std::string>());
  }

  Outputs compute(const ComputeContext& ctx) const override {
    py::gil_scoped_acquire gil;
    try {
      py::object r = impl_.attr("compute")(PyComputeContext{&ctx, &spec_});
      Outputs out;
      for (const auto& port : spec_.outputs) {
        py::dict d = r.cast<py::dict>();
        if (d.contains(port.name.c_str())) out[port.name] = from_python(d[port.name.c_str()], port.type);
      }
      return out;
    } catch (py::error_already_set& e) {
      // A node's own GraphError keeps its port and frame and stays one line (no Python traceback).
      py::object cls = py::module_::import("swgraph.errors").attr("GraphError");
      if (e.matches(cls)) {
        py::object v = e.value();
        auto text = [&](const char* attr) {
          py::object a = v.attr(attr);
          return a.is_none() ? std::string() : std::string(py::str(a));
        };
        py::object frame = v.attr("frame");
        throw GraphError(text("message"), text("node"), text("port"),
                         frame.is_none() ? ctx.frame() : frame.cast<int>());
      }
      throw GraphError(std::string(py::str(e.type().attr("__name__"))) + ": " + std::string(py::str(e.value())));
    }
  }

  py::dict params_dict(const Params& p) const {
    py::dict d;
    for (const auto& ps : spec_.params) d[ps.name.c_str()] = param_to_python(p.get(ps.name));
    return d;
  }

 private:
  NodeSpec spec_;
  py::object impl_;
};

// ---- graphs ----------------------------------------------------------------

Graph graph_from_python(const py::dict& d) {
  Graph g;
  auto range = d["range"].cast<std::pair<int, int>>();
  g.range = FrameRange{range.first, range.second};
  g.base_dir = d["base_dir"].cast<std::string>();
  for (auto item : d["nodes"]) {
    py::dict n = item.cast<py::dict>();
    NodeInstance inst;
    inst.name = n["name"].cast<std::string>();
    inst.type = n["type"].cast<std::string>();
    for (auto [pname, pv] : n["params"].cast<py::dict>()) {
      py::dict pd = pv.cast<py::dict>();
      KeyedParam kp;
      std::string name = pname.cast<std::string>();
      try {
        kp.base = param_from_python(pd["base"]);
        for (auto [frame, v] : pd["keys"].cast<py::dict>()) kp.keys[frame.cast<int>()] = param_from_python(v);
      } catch (const GraphError& e) {
        throw GraphError(e.message(), inst.name, name);
      }
      inst.params[name] = kp;
    }
    for (auto [iname, c] : n["inputs"].cast<py::dict>()) {
      auto t = c.cast<std::tuple<std::string, std::string, int>>();
      inst.inputs[iname.cast<std::string>()] = Connection{std::get<0>(t), std::get<1>(t), std::get<2>(t)};
    }
    g.nodes.push_back(std::move(inst));
  }
  for (auto item : d["groups"]) {
    py::dict gd = item.cast<py::dict>();
    CoupledGroup cg;
    cg.members = gd["members"].cast<std::vector<std::string>>();
    cg.iterations = gd["iterations"].cast<int>();
    cg.tolerance = gd["tolerance"].cast<double>();
    g.groups.push_back(cg);
  }
  return g;
}

RunOptions options(int jobs, bool explain, const std::string& history, py::object progress) {
  RunOptions o;
  o.jobs = jobs;
  o.explain = explain;
  o.history = history;
  if (!progress.is_none()) {
    auto fn = std::make_shared<py::object>(progress);
    o.progress = [fn](const Progress& p) {
      py::gil_scoped_acquire gil;
      (*fn)(p.node, p.frame, p.done, p.total, p.cached);
    };
  }
  return o;
}

py::dict report_to_python(const RunReport& r) {
  py::dict d, nodes;
  d["seconds"] = r.seconds;
  for (const auto& [name, s] : r.nodes) {
    py::dict n;
    n["computed"] = s.computed;
    n["cached"] = s.cached;
    n["seconds"] = s.seconds;
    n["input_seconds"] = s.input_seconds;
    n["cache_bytes"] = s.cache_bytes;
    n["frames_computed"] = std::vector<int>(s.frames_computed.begin(), s.frames_computed.end());
    n["frames_cached"] = std::vector<int>(s.frames_cached.begin(), s.frames_cached.end());
    nodes[name.c_str()] = n;
  }
  d["nodes"] = nodes;
  d["explanations"] = r.explanations;
  d["explained_at"] = r.explained_at;
  d["iterations"] = r.iterations;
  return d;
}

}  // namespace

namespace swg::bindings {

Image image_from_array(py::array_t<float, py::array::c_style | py::array::forcecast> a,
                       std::vector<std::string> channels, int width, int height, int x, int y) {
  if (a.ndim() == 2) a = a.reshape({a.shape(0), a.shape(1), py::ssize_t(1)});
  if (a.ndim() != 3) throw std::invalid_argument("an image array must be H x W or H x W x C");
  int h = int(a.shape(0)), w = int(a.shape(1)), c = int(a.shape(2));
  if (channels.empty()) {
    static const std::vector<std::vector<std::string>> defaults{{"Y"}, {"Y", "A"}, {"R", "G", "B"}, {"R", "G", "B", "A"}};
    if (c < 1 || c > 4) throw std::invalid_argument("name the channels of an image with more than 4");
    channels = defaults[c - 1];
  }
  if (int(channels.size()) != c) throw std::invalid_argument("channel names do not match the array's last axis");
  Image im(width > 0 ? width : w, height > 0 ? height : h, Box{x, y, x + w, y + h}, channels);
  std::copy(a.data(), a.data() + size_t(h) * w * c, im.pixels.begin());
  return im;
}

}  // namespace swg::bindings

PYBIND11_MODULE(_core, m) {
#ifdef __GLIBC__
  // Frames are tens of MB each, allocated and freed every frame: by default glibc hands such blocks back to
  // the kernel and every new frame pays for fresh zeroed pages (measured: a third of a rendered frame's
  // time in page faults). Keep them in the heap instead, as compositors do.
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
#endif
  m.doc() = "swgraph's C++ engine and nodes";
  nodes::register_builtin();
  // Initialise pybind11's numpy table now, under the GIL on this thread: done
  // lazily by an engine worker it can deadlock against the GIL.
  py::module_::import("numpy");
  (void)py::dtype::of<float>();
  (void)py::detail::npy_api::get();

  static py::exception<GraphError> base_error(m, "CoreError");
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const GraphError& e) {
      // swgraph.errors.GraphError carries where: node, port, frame (NotComputed: its subclass).
      py::object cls = py::module_::import("swgraph.errors")
                           .attr(dynamic_cast<const NotComputed*>(&e) ? "NotComputed" : "GraphError");
      auto text_or_none = [](const std::string& s) -> py::object {
        return s.empty() ? py::object(py::none()) : py::object(py::str(s));
      };
      py::object frame = e.has_frame() ? py::object(py::int_(e.frame())) : py::object(py::none());
      py::object err = cls(e.message(), text_or_none(e.node()), text_or_none(e.port()), frame);
      PyErr_SetObject(cls.ptr(), err.ptr());
    }
  });

  py::class_<ImageView>(m, "Image", "A read-only image value: scene-linear float32 with named channels")
      .def(py::init([](py::array_t<float, py::array::c_style | py::array::forcecast> a, std::vector<std::string> channels,
                       int width, int height, int x, int y) {
             return ImageView{std::make_shared<const Value>(image_from_array(a, channels, width, height, x, y))};
           }),
           py::arg("pixels"), py::arg("channels") = std::vector<std::string>{}, py::arg("width") = 0,
           py::arg("height") = 0, py::arg("x") = 0, py::arg("y") = 0,
           "From an H x W x C array placed at (x, y) in a width x height format")
      .def_property_readonly("width", [](const ImageView& v) { return v.im().width; })
      .def_property_readonly("height", [](const ImageView& v) { return v.im().height; })
      .def_property_readonly("channels", [](const ImageView& v) { return v.im().channels; })
      .def_property_readonly("data_window",
                             [](const ImageView& v) {
                               const Box& b = v.im().data;
                               return py::make_tuple(b.x0, b.y0, b.x1, b.y1);
                             },
                             "(x0, y0, x1, y1), half-open")
      .def_property_readonly("pixels",
                             [](const ImageView& v) {
                               const Image& im = v.im();
                               auto* keep = new ValuePtr(v.value);
                               py::capsule owner(keep, [](void* p) { delete static_cast<ValuePtr*>(p); });
                               py::array a(py::dtype::of<float>(),
                                           {py::ssize_t(im.data.height()), py::ssize_t(im.data.width()),
                                            py::ssize_t(im.nchannels())},
                                           im.pixels.data(), owner);
                               py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
                               return a;
                             },
                             "H x W x C float32 over the data window (read-only, no copy)")
      .def("full",
           [](const ImageView& v) {
             const Image& im = v.im();
             py::array_t<float> a({py::ssize_t(im.height), py::ssize_t(im.width), py::ssize_t(im.nchannels())});
             float* out = a.mutable_data();
             std::fill(out, out + a.size(), 0.0f);
             Box inside = im.data.intersected(Box{0, 0, im.width, im.height});
             for (int y = inside.y0; y < inside.y1; ++y)
               std::copy(im.row(y) + size_t(inside.x0 - im.data.x0) * im.nchannels(),
                         im.row(y) + size_t(inside.x1 - im.data.x0) * im.nchannels(),
                         out + (size_t(y) * im.width + inside.x0) * im.nchannels());
             return a;
           },
           "the display window as an H x W x C array, zero outside the data window")
      .def("digest", [](const ImageView& v) { return digest_of(*v.value).hex(); })
      .def("__repr__", [](const ImageView& v) {
        const Image& im = v.im();
        std::string ch;
        for (const auto& c : im.channels) ch += c;
        return "<swgraph.Image " + std::to_string(im.width) + "x" + std::to_string(im.height) + " " + ch + ">";
      });

  py::class_<PyComputeContext>(m, "ComputeContext")
      .def_property_readonly("frame", [](const PyComputeContext& c) { return c.ctx->frame(); })
      .def_property_readonly("base_dir", [](const PyComputeContext& c) { return c.ctx->base_dir(); })
      .def("param", [](const PyComputeContext& c, const std::string& name) { return param_to_python(c.ctx->params().get(name)); })
      .def("input",
           [](const PyComputeContext& c, const std::string& name, py::object frame) {
             const int f = frame.is_none() ? c.ctx->frame() : frame.cast<int>();
             ValuePtr v;
             {
               py::gil_scoped_release nogil;  // upstream may be Python too, or need recomputing
               v = c.ctx->input(name, f);
             }
             return to_python(v);
           },
           py::arg("name"), py::arg("frame") = py::none())
      .def("previous", [](const PyComputeContext& c, const std::string& output) {
        ValuePtr v;
        {
          py::gil_scoped_release nogil;
          v = c.ctx->previous(output);
        }
        return to_python(v);
      }, "this node's own output at the frame before (None at the first)")
      .def("previous_pass", [](const PyComputeContext& c, const std::string& output) {
        return to_python(c.ctx->previous_pass(output));
      }, "in a coupled group, this node's own output from the group's previous pass over this frame (None on "
         "the first pass and outside a group)")
      .def("later_pass_follows", [](const PyComputeContext& c) { return c.ctx->later_pass_follows(); },
           "whether this is a coupled group's pass that cannot be its last (the first of two or more)")
      .def("wanted", [](const PyComputeContext& c, const std::string& output) { return c.ctx->wanted(output); },
           "whether anything can read this output of this compute: False only on a coupled group's first pass "
           "of two or more for an output no member of the group reads, which the node may then leave out");

  m.def("matte_channel", [](const ImageView& v) { return pixels::matte_channel(v.im()); }, py::arg("image"),
        "The channel index that holds a matte: A, the only channel, or R of a grey R G B image; -1 if none");
  m.def("image_format_problem", &image_format_problem, py::arg("path"),
        "Why OpenImageIO writes no image format under this file name (\"\" where it does)");
  m.def("movie_frames", &movie_frames, py::arg("path"), "The frames of a movie file (-1 where it cannot be opened)");
  m.def("is_movie", &filepattern::is_movie, py::arg("path"), "Whether Read takes this path as a movie (by its extension)");
  m.def("remove_stale_temporaries", &remove_stale_temporaries, py::arg("folder"),
        "Removes the temporary files a killed run left in folder (their process is gone); returns how many");
  bindings::bind_lab(m);  // the algorithms alone, for the tests and benchmarks (python/bindings_lab.cpp)

  m.def("node_types", [] {
    py::list l;
    for (const auto& name : Registry::instance().names()) l.append(spec_to_python(Registry::instance().find(name)->spec()));
    return l;
  });
  m.def("register_node", [](py::dict spec, py::object impl) {
    Registry::instance().add(std::make_shared<PyNode>(spec_from_python(spec), impl));
  }, "Register a node type implemented in Python (spec dict, object with compute(ctx))");

  m.attr("DEFAULT_CACHE_COMPRESSION") = kDefaultCacheCompression;
  m.attr("CACHE_COMPRESSIONS") = std::vector<std::string>(std::begin(kCacheCompressions), std::end(kCacheCompressions));
  py::class_<Cache, std::shared_ptr<Cache>>(m, "Cache")
      .def(py::init<std::string, int64_t, std::string>(), py::arg("directory"), py::arg("memory_limit"),
           py::arg("compression") = kDefaultCacheCompression)
      .def_property_readonly("directory", &Cache::directory)
      .def_property_readonly("compression", &Cache::compression)
      .def("stats", [](Cache& c) {
        CacheStats s;
        {
          py::gil_scoped_release nogil;
          s = c.stats();
        }
        py::dict d;
        d["values"] = s.values;
        d["value_bytes"] = s.value_bytes;
        d["actions"] = s.actions;
        d["temporaries"] = s.temporaries;
        d["memory_values"] = s.memory_values;
        d["memory_bytes"] = s.memory_bytes;
        d["memory_limit"] = s.memory_limit;
        py::dict by_node;
        for (const auto& [name, share] : s.by_node) by_node[py::str(name)] = py::make_tuple(share.values, share.bytes);
        d["by_node"] = by_node;
        return d;
      })
      .def("verify", [](Cache& c) {
        VerifyReport r;
        {
          py::gil_scoped_release nogil;
          r = c.verify();
        }
        py::dict d;
        d["checked"] = r.checked;
        d["damaged"] = r.damaged;
        d["temporaries"] = r.temporaries;
        return d;
      })
      .def("clean", &Cache::clean, py::call_guard<py::gil_scoped_release>());

  py::class_<Engine>(m, "Engine")
      .def(py::init([](py::dict graph, std::shared_ptr<Cache> cache) {
        return std::make_unique<Engine>(graph_from_python(graph), std::move(cache));
      }))
      .def("run",
           [](Engine& e, std::vector<std::pair<std::string, std::vector<int>>> targets, int jobs, bool explain,
              std::string history, py::object progress, std::string history_out) {
             RunOptions o = options(jobs, explain, history, progress);
             o.history_out = history_out;
             RunReport r;
             {
               py::gil_scoped_release nogil;
               r = e.run(targets, o);
             }
             return report_to_python(r);
           },
           py::arg("targets"), py::arg("jobs") = 0, py::arg("explain") = false, py::arg("history") = "",
           py::arg("progress") = py::none(), py::arg("history_out") = "",
           "run, each target node at frames of its own: [(node, frames)]; history_out: this run's history entries "
           "alone go there, history only read (a cluster's task)")
      .def("value",
           [](Engine& e, std::string node, std::string output, int frame, int jobs, bool cached_only) {
             RunOptions o = options(jobs, false, "", py::none());
             o.cached_only = cached_only;
             ValuePtr v;
             {
               py::gil_scoped_release nogil;
               v = e.value(node, output, frame, o);
             }
             return to_python(v);
           },
           py::arg("node"), py::arg("output"), py::arg("frame"), py::arg("jobs") = 0, py::arg("cached_only") = false,
           "one output at one frame; cached_only: what the cache lacks raises NotComputed instead of being computed")
      .def("values",
           [](Engine& e, std::string node, std::string output, std::vector<int> frames, int jobs, bool cached_only) {
             RunOptions o = options(jobs, false, "", py::none());
             o.cached_only = cached_only;
             std::vector<ValuePtr> v;
             {
               py::gil_scoped_release nogil;
               v = e.values(node, output, frames, o);
             }
             py::list out;
             for (const ValuePtr& x : v) out.append(to_python(x));
             return out;
           },
           py::arg("node"), py::arg("output"), py::arg("frames"), py::arg("jobs") = 0, py::arg("cached_only") = false);
}
