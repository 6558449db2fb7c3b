#include "nodes/read.h"

#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>
#include <sys/stat.h>

#include <OpenImageIO/imageio.h>

#include "graph/error.h"
#include "graph/fileio.h"
#include "graph/node.h"
#include "nodes/common/color.h"
#include "nodes/common/filepattern.h"
#include "nodes/common/pixels.h"

namespace fs = std::filesystem;

namespace swg::nodes {

namespace {


class Read final : public DeclaredNode {
 public:
  Read() {
    spec_.type = "Read";
    spec_.doc = "Reads an image sequence (name.%04d.png or name.####.exr), a single image or a movie, "
                "converting to scene-linear.";
    spec_.version = 2;
    spec_.disk_cache = false;  // cheaper to recompute (or re-read) than to load from the cache
    spec_.outputs = {{"image", ValueType::Image, "the frame, scene-linear RGB(A), premultiplied"}};
    spec_.params = {
        {"path", ParamType::Path, std::string(), "file, sequence pattern or movie, relative to the graph file"},
        {"colorspace", ParamType::String, std::string("auto"),
         "OCIO colour space of the file; auto: linear for EXR/HDR, sRGB otherwise"},
        {"frame_offset", ParamType::Int, int64_t(0),
         "file frame = graph frame + offset (for movies, the 0-based frame index)"},
        {"missing", ParamType::Choice, std::string("error"), "a missing frame is an error, or black",
         {"error", "black"}},
        {"max_pixels", ParamType::Int, int64_t(16384) * 8192,
         "a file with more pixels is an error before anything is allocated (a damaged or foreign header)"},
        {"nonfinite", ParamType::Choice, std::string("error"),
         "a NaN or infinite value in a file: an error naming the file and the count, read as 0, or kept (a node "
         "that accumulates over frames would carry it on)",
         {"error", "zero", "keep"}},
    };
  }
  struct Source { std::string path; int subimage = 0; };

  // A file type's codes as floats (as OpenImageIO reads them) and their conversion, per channel.
  struct Tables {
    std::vector<float> levels;
    color::CodeTables colour;
  };

  static std::shared_ptr<const Tables> code_tables(OIIO::TypeDesc format, const std::string& from) {
    static std::mutex mutex;
    static std::map<std::pair<std::string, int>, std::shared_ptr<const Tables>> memo;
    const int bits = format == OIIO::TypeDesc::UINT8 ? 8 : 16;
    std::lock_guard<std::mutex> lock(mutex);
    auto& slot = memo[{from, bits}];
    if (!slot) {
      auto t = std::make_shared<Tables>();
      const size_t n = size_t(1) << bits;
      std::vector<unsigned char> codes(n * size_t(bits / 8));
      for (size_t i = 0; i < n; ++i) {
        if (bits == 8) codes[i] = static_cast<unsigned char>(i);
        else reinterpret_cast<uint16_t*>(codes.data())[i] = static_cast<uint16_t>(i);
      }
      t->levels.resize(n);
      OIIO::convert_pixel_values(format, codes.data(), OIIO::TypeDesc::FLOAT, t->levels.data(), int(n));
      t->colour = color::code_tables(t->levels, from, color::kLinear);
      slot = t;
    }
    return slot->colour[0].empty() ? nullptr : slot;
  }

  template <class Code>
  static void lookup(const std::vector<Code>& codes, const Tables& t, Image& im) {
    const int nc = im.nchannels();
    const std::vector<int> colour = color::colour_channels(im);
    std::vector<const float*> table(size_t(nc), t.levels.data());
    for (size_t k = 0; k < colour.size(); ++k) table[size_t(colour[k])] = t.colour[k].data();
    const size_t n = im.pixels.size() / size_t(nc);
    float* out = im.pixels.data();
    for (size_t i = 0; i < n; ++i)
      for (int c = 0; c < nc; ++c) out[i * nc + c] = table[size_t(c)][codes[i * nc + c]];
  }

  [[noreturn]] static void read_failed(OIIO::ImageInput& in, const Source& s, int frame) {
    std::string why = "cannot read " + s.path + ": " + in.geterror();
    if (filepattern::is_movie(s.path))
      why += " (movie frame " + std::to_string(s.subimage) +
             "; OpenImageIO 2.4 cannot decode the last frames of movies encoded with B-frames:"
             " re-encode with ffmpeg -bf 0, or convert to an image sequence)";
    throw GraphError(why, "", "path", frame);
  }

  static void read_coded(OIIO::ImageInput& in, const Source& s, int frame, OIIO::TypeDesc format, const Tables& t,
                         Image& im) {
    auto fail = [&] { read_failed(in, s, frame); };
    if (format == OIIO::TypeDesc::UINT8) {
      std::vector<uint8_t> codes(im.pixels.size());
      if (!in.read_image(format, codes.data())) fail();
      lookup(codes, t, im);
    } else {
      std::vector<uint16_t> codes(im.pixels.size());
      if (!in.read_image(format, codes.data())) fail();
      lookup(codes, t, im);
    }
  }

  static Source source(int t, const Params& p, const std::string& base) {
    const std::string& pattern = p.string("path");
    if (pattern.empty()) throw GraphError("no path given", "", "path", t);
    int file_frame = t + int(p.integer("frame_offset"));
    Source s;
    if (filepattern::is_movie(pattern)) {
      s.path = resolve_path(base, pattern);
      s.subimage = file_frame;
    } else {
      s.path = resolve_path(base, filepattern::for_frame(pattern, file_frame));
    }
    return s;
  }

  static std::string space(const Params& p) {
    const std::string& cs = p.string("colorspace");
    return cs == "auto" ? color::default_space_for(p.string("path")) : cs;
  }

  void fingerprint(int t, const Params& p, const std::string& base, Hasher& h) const override {
    Source s = source(t, p, base);
    Digest d = file_digest(s.path);
    if (d.null()) {
      if (p.string("missing") == "error") throw GraphError("missing input file " + s.path, "", "path", t);
      h.str("missing");
    } else {
      h.digest(d).i64(s.subimage);
    }
    h.digest(color::conversion_id(space(p), color::kLinear));
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    Source s = source(ctx.frame(), p, ctx.base_dir());
    if (!fs::exists(s.path)) {
      if (p.string("missing") == "error") throw GraphError("missing input file " + s.path, "", "path", ctx.frame());
      return {{"image", std::make_shared<const Value>(Image(0, 0, Box{}, {"R", "G", "B", "A"}))}};
    }
    OIIO::ImageSpec config;
    config.attribute("oiio:UnassociatedAlpha", 1);  // convert colour before premultiplying
    auto in = OIIO::ImageInput::open(s.path, &config);
    if (!in) throw GraphError("cannot read " + s.path + ": " + OIIO::geterror(), "", "path", ctx.frame());
    if (s.subimage != 0 && !in->seek_subimage(s.subimage, 0))
      throw GraphError("movie " + s.path + " has no frame " + std::to_string(s.subimage), "", "path", ctx.frame());
    const OIIO::ImageSpec& spec = in->spec();
    const double pixels = double(spec.width) * spec.height;
    if (pixels > double(p.integer("max_pixels")))
      throw GraphError(s.path + " is " + std::to_string(spec.width) + "x" + std::to_string(spec.height) +
                           " pixels, more than max_pixels (" + std::to_string(p.integer("max_pixels")) + ")",
                       "", "path", ctx.frame());
    Image im(spec.full_width, spec.full_height, Box{spec.x, spec.y, spec.x + spec.width, spec.y + spec.height},
             spec.channelnames);
    bool associated = !spec.get_int_attribute("oiio:UnassociatedAlpha", 0);
    std::string from = space(p);
    const bool converts = from != color::kLinear && from != "raw";
    // An 8- or 16-bit file whose colour converts channel by channel: by a table of its codes, what the
    // conversion makes of each pixel's float (a per-pixel OCIO pass costs more than decoding the JPEG).
    const bool coded = spec.format == OIIO::TypeDesc::UINT8 || spec.format == OIIO::TypeDesc::UINT16;
    if (converts && coded && spec.channelformats.empty() && (!associated || spec.alpha_channel < 0)) {
      if (auto tables = code_tables(spec.format, from)) {
        read_coded(*in, s, ctx.frame(), spec.format, *tables, im);
        pixels::premultiply(im);
        return {{"image", std::make_shared<const Value>(std::move(im))}};
      }
    }
    // The subimage is already current: naming it again makes the movie reader seek twice,
    // which fails on a movie's last frame.
    if (!in->read_image(OIIO::TypeDesc::FLOAT, im.pixels.data())) read_failed(*in, s, ctx.frame());
    const std::string& nonfinite = p.string("nonfinite");
    if (nonfinite != "keep") {
      size_t bad = 0;
      for (float& v : im.pixels)
        if (!std::isfinite(v)) {
          ++bad;
          v = 0.0f;
        }
      if (bad > 0 && nonfinite == "error")
        throw GraphError(s.path + " holds " + std::to_string(bad) +
                             " values that are NaN or infinite (nonfinite: zero reads them as 0)",
                         "", "path", ctx.frame());
    }
    if (converts) {
      if (associated) pixels::unpremultiply(im);
      color::convert(im, from, color::kLinear);
      pixels::premultiply(im);
    } else if (!associated) {
      pixels::premultiply(im);
    }
    return {{"image", std::make_shared<const Value>(std::move(im))}};
  }
};

}  // namespace

void register_read() { Registry::instance().add(std::make_shared<Read>()); }

}  // namespace swg::nodes
