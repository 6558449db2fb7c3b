#include "nodes/read.h"

#include <cmath>
#include <limits>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <mutex>
#include <unordered_map>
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
    spec_.version = 6;
    spec_.disk_cache = false;  // cheaper to recompute (or re-read) than to load from the cache
    spec_.outputs = {{"image", ValueType::Image,
                      "the frame, scene-linear RGB(A), premultiplied; a grey file R = G = B (with colorspace raw, "
                      "its one channel Y as it is)"},
                     {"flagged", ValueType::Number,
                      "0: the frame's own file; 1: its file is missing and another frame's was read (missing: "
                      "nearest); 2: its file cannot be read and a neighbour's was (unreadable: nearest)"},
                     {"read_frame", ValueType::Number, "the frame whose file was read: this one unless flagged"}};
    spec_.params = {
        {"path", ParamType::Path, std::string(), "file, sequence pattern or movie, relative to the graph file"},
        {"colorspace", ParamType::String, std::string("auto"),
         "OCIO colour space of the file; auto: linear for EXR/HDR, sRGB otherwise"},
        {"frame_offset", ParamType::Int, int64_t(0),
         "file frame = graph frame + offset (for movies, the 0-based frame index)"},
        {"missing", ParamType::Choice, std::string("error"),
         "a frame whose file is missing: an error, nothing (black), or the nearest frame's file on disk (the earlier "
         "of two as near), flagged",
         {"error", "black", "nearest"}},
        {"unreadable", ParamType::Choice, std::string("nearest"),
         "a file that is there but cannot be read (truncated, damaged, not an image, more than max_pixels, of "
         "another size than the sequence's first frame; a movie's frame it cannot give): an error, or the nearest "
         "frame's that reads, up to 4 away (the earlier of two as near), flagged: bad frames of footage do not stop "
         "the run",
         {"error", "nearest"}},
        {"max_pixels", ParamType::Int, int64_t(16384) * 8192,
         "a file with more pixels is an error before anything is allocated (a damaged or foreign header)"},
        {"nonfinite", ParamType::Choice, std::string("error"),
         "a NaN or infinite value in a file: an error naming the file and the count, read as 0, or kept (a node "
         "that accumulates over frames would carry it on)",
         {"error", "zero", "keep"}},
    };
  }
  struct Source { std::string path; int subimage = 0; };
  // A file that is there and cannot be decoded (unreadable: nearest replaces it by a neighbour's).
  struct Unreadable : GraphError {
    using GraphError::GraphError;
  };
  static GraphError missing_file(const Source& s, int t) {
    return GraphError("missing input file " + s.path + " (missing: nearest reads the nearest frame's file instead)", "",
                      "path", t);
  }
  // Whether a JPEG file holds its end-of-image marker after its image's first scan: libjpeg decodes a truncated
  // file without an error, the missing rows grey. The markers before the scan are walked by their lengths, so
  // an embedded thumbnail's end marker does not count.
  static bool jpeg_is_whole(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    const std::string b((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    auto at = [&](size_t i) { return static_cast<unsigned char>(b[i]); };
    if (b.size() < 4 || at(0) != 0xFF || at(1) != 0xD8) return false;
    size_t i = 2;
    while (i + 4 <= b.size()) {
      if (at(i) != 0xFF) return false;
      const unsigned marker = at(i + 1);
      if (marker == 0xFF) {  // fill byte
        ++i;
        continue;
      }
      const size_t length = size_t(at(i + 2)) << 8 | at(i + 3);
      if (marker == 0xDA) return b.find("\xFF\xD9", i + 2 + length) != std::string::npos;
      i += 2 + length;
    }
    return false;
  }
  static constexpr int kNone = std::numeric_limits<int>::min();
  static constexpr int kNearestReach = 10000;  // frames searched each way for a file that is there
  // The frames an unreadable one is replaced by, nearest first, the earlier of two as near: a movie's last
  // frames (B-frames OpenImageIO cannot decode) or a few damaged files in a row still end in a frame.
  static std::vector<int> readable_neighbours(int t) {
    std::vector<int> u;
    for (int k = 1; k <= 4; ++k) u.insert(u.end(), {t - k, t + k});
    return u;
  }
  // The nearest frame to t whose file is there, the earlier of two as near (kNone: none within reach).
  static int nearest_existing(int t, const Params& p, const std::string& base) {
    for (int k = 1; k <= kNearestReach; ++k)
      for (int u : {t - k, t + k}) {
        const Source s = source(u, p, base);
        if (s.subimage >= 0 && fs::exists(s.path)) return u;
      }
    return kNone;
  }

  // A file type's codes as floats (as OpenImageIO reads them) and their conversion, per channel.
  struct Tables {
    std::vector<float> levels;
    color::CodeTables colour;
  };

  static std::shared_ptr<const Tables> code_levels(OIIO::TypeDesc format) {  // the levels alone: raw or linear
    static const auto make = [](OIIO::TypeDesc f, size_t n) {
      auto t = std::make_shared<Tables>();
      std::vector<unsigned char> codes(n * f.size());
      for (size_t i = 0; i < n; ++i) {
        if (n == 256) codes[i] = static_cast<unsigned char>(i);
        else reinterpret_cast<uint16_t*>(codes.data())[i] = static_cast<uint16_t>(i);
      }
      t->levels.resize(n);
      OIIO::convert_pixel_values(f, codes.data(), OIIO::TypeDesc::FLOAT, t->levels.data(), int(n));
      return std::shared_ptr<const Tables>(t);
    };
    static const std::shared_ptr<const Tables> eight = make(OIIO::TypeDesc::UINT8, 256),
                                               sixteen = make(OIIO::TypeDesc::UINT16, 65536);
    return format == OIIO::TypeDesc::UINT8 ? eight : sixteen;
  }

  // The levels and their conversion from `from` to linear; null where the conversion mixes channels.
  static std::shared_ptr<const Tables> code_tables(OIIO::TypeDesc format, const std::string& from) {
    static std::mutex mutex;
    static std::map<std::pair<std::string, size_t>, std::shared_ptr<const Tables>> memo;
    const std::shared_ptr<const Tables> levels = code_levels(format);
    std::lock_guard<std::mutex> lock(mutex);
    auto& slot = memo[{from, levels->levels.size()}];
    if (!slot) {
      auto t = std::make_shared<Tables>(*levels);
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
    for (size_t k = 0; k < colour.size() && !t.colour[k].empty(); ++k)  // (no colour tables: raw or linear)
      table[size_t(colour[k])] = t.colour[k].data();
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
    throw Unreadable(why, "", "path", frame);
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

  // The format of every frame of a sequence: its first frame's (the graph's first; 0 x 0 for a movie or where that
  // file does not open). A frame of another size is a bad frame (a stray render in the folder), not a new format.
  // Its header is read once per process and content (by the file's digest), not at every frame.
  static std::pair<int, int> sequence_format(const Params& p, const std::string& base) {
    if (filepattern::is_movie(p.string("path"))) return {0, 0};
    const Source first = source(p.range_first(), p, base);
    const Digest d = file_digest(first.path);
    if (d == Digest{}) return {0, 0};
    static std::mutex mutex;
    static std::unordered_map<Digest, std::pair<int, int>, DigestHash> formats;
    {
      std::lock_guard<std::mutex> lock(mutex);
      if (auto it = formats.find(d); it != formats.end()) return it->second;
    }
    std::pair<int, int> format{0, 0};
    if (auto in = OIIO::ImageInput::open(first.path)) format = {in->spec().full_width, in->spec().full_height};
    std::lock_guard<std::mutex> lock(mutex);
    return formats[d] = format;
  }

  static std::string space(const Params& p) {
    const std::string& cs = p.string("colorspace");
    return cs == "auto" ? color::default_space_for(p.string("path")) : cs;
  }

  void fingerprint(int t, const Params& p, const std::string& base, Hasher& h) const override {
    Source s = source(t, p, base);
    Digest d = file_digest(s.path);
    if (d.null()) {
      const std::string& missing = p.string("missing");
      if (missing == "error") throw missing_file(s, t);
      if (missing == "nearest") {
        const int u = nearest_existing(t, p, base);
        if (u == kNone) throw missing_file(s, t);
        const Source n = source(u, p, base);
        h.str("nearest").digest(file_digest(n.path)).i64(n.subimage);
      } else {
        h.str("missing");
      }
    } else {
      h.digest(d).i64(s.subimage);
      // Whether this file reads is known only once it is decoded: the neighbours it would be replaced by count.
      if (p.string("unreadable") == "nearest")
        for (int u : readable_neighbours(t)) {
          const Source n = source(u, p, base);
          h.digest(file_digest(n.path)).i64(n.subimage);
        }
    }
    h.digest(color::conversion_id(space(p), color::kLinear));
    if (!filepattern::is_movie(p.string("path"))) h.digest(file_digest(source(p.range_first(), p, base).path));
  }

  // A grey picture's Y as R = G = B, as compositing applications read one: every node that takes a frame takes
  // it (with colorspace raw a grey file stays Y, a matte's data).
  static Image grey_as_rgb(Image im) {
    const int y = im.channel("Y");
    if (y < 0 || im.channel("R") >= 0 || im.channel("G") >= 0 || im.channel("B") >= 0) return im;
    std::vector<std::string> names;
    for (int c = 0; c < im.nchannels(); ++c) {
      if (c == y) names.insert(names.end(), {"R", "G", "B"});
      else names.push_back(im.channels[size_t(c)]);
    }
    Image out(im.width, im.height, im.data, names);
    const int nc = im.nchannels(), mc = out.nchannels();
    const size_t n = size_t(im.data.width()) * im.data.height();
    for (size_t i = 0; i < n; ++i) {
      const float* src = im.pixels.data() + i * size_t(nc);
      float* dst = out.pixels.data() + i * size_t(mc);
      for (int c = 0; c < nc; ++c) {
        if (c == y) *dst++ = src[c], *dst++ = src[c], *dst++ = src[c];
        else *dst++ = src[c];
      }
    }
    return out;
  }

  // One file's pixels, scene-linear and premultiplied. A file that cannot be decoded throws Unreadable.
  static Image read_file(const Source& s, const Params& p, int frame, std::pair<int, int> format) {
    OIIO::ImageSpec config;
    config.attribute("oiio:UnassociatedAlpha", 1);  // convert colour before premultiplying
    auto in = OIIO::ImageInput::open(s.path, &config);
    if (!in) throw Unreadable("cannot read " + s.path + ": " + OIIO::geterror(), "", "path", frame);
    if (std::string(in->format_name()) == "jpeg" && !jpeg_is_whole(s.path))
      throw Unreadable("cannot read " + s.path + ": the JPEG ends before its image does (a truncated file)", "", "path",
                       frame);
    if (s.subimage != 0 && !in->seek_subimage(s.subimage, 0))
      throw Unreadable("movie " + s.path + " has no frame " + std::to_string(s.subimage), "", "path", frame);
    const OIIO::ImageSpec& spec = in->spec();
    if (format.first > 0 && (spec.full_width != format.first || spec.full_height != format.second))
      throw Unreadable(s.path + " is " + std::to_string(spec.full_width) + " x " + std::to_string(spec.full_height) +
                           ", not the sequence's " + std::to_string(format.first) + " x " +
                           std::to_string(format.second) + " (its first frame's)",
                       "", "path", frame);
    const double pixels = double(spec.width) * spec.height;
    if (pixels > double(p.integer("max_pixels")))
      throw Unreadable(s.path + " is " + std::to_string(spec.width) + "x" + std::to_string(spec.height) +
                           " pixels, more than max_pixels (" + std::to_string(p.integer("max_pixels")) + ")",
                       "", "path", frame);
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
        read_coded(*in, s, frame, spec.format, *tables, im);
        pixels::premultiply(im);
        return grey_as_rgb(std::move(im));
      }
    }
    if (!converts && coded && spec.channelformats.empty()) {
      // Codes to floats by a table over the whole buffer: OpenImageIO's conversion per scanline costs more
      // than the PNG's decode (docs/io-bench.md).
      read_coded(*in, s, frame, spec.format, *code_levels(spec.format), im);
      if (!associated) pixels::premultiply(im);
      return from == "raw" ? im : grey_as_rgb(std::move(im));
    }
    // The subimage is already current: naming it again makes the movie reader seek twice,
    // which fails on a movie's last frame.
    if (!in->read_image(OIIO::TypeDesc::FLOAT, im.pixels.data())) read_failed(*in, s, frame);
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
                         "", "path", frame);
    }
    if (converts) {
      if (associated) pixels::unpremultiply(im);
      color::convert(im, from, color::kLinear);
      pixels::premultiply(im);
    } else if (!associated) {
      pixels::premultiply(im);
    }
    return from == "raw" ? im : grey_as_rgb(std::move(im));
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    const int t = ctx.frame();
    Source s = source(t, p, ctx.base_dir());
    int used = t;
    double flagged = 0;
    auto out = [&](Image im) {
      return Outputs{{"image", std::make_shared<const Value>(std::move(im))},
                     {"flagged", std::make_shared<const Value>(flagged)},
                     {"read_frame", std::make_shared<const Value>(double(used))}};
    };
    if (!fs::exists(s.path)) {
      const std::string& missing = p.string("missing");
      if (missing == "error") throw missing_file(s, t);
      if (missing == "black") return out(Image(0, 0, Box{}, {"R", "G", "B", "A"}));
      used = nearest_existing(t, p, ctx.base_dir());
      if (used == kNone) throw missing_file(s, t);
      s = source(used, p, ctx.base_dir());
      flagged = 1;
    }
    const std::pair<int, int> format = sequence_format(p, ctx.base_dir());
    try {
      return out(read_file(s, p, used, format));
    } catch (const Unreadable&) {
      if (flagged != 0 || p.string("unreadable") != "nearest") throw;  // (a substitute that does not read either)
      for (int u : readable_neighbours(t)) {
        const Source n = source(u, p, ctx.base_dir());
        if (n.subimage < 0 || !fs::exists(n.path)) continue;
        try {
          Image im = read_file(n, p, u, format);
          used = u;
          flagged = 2;
          return out(std::move(im));
        } catch (const Unreadable&) {
        }
      }
      throw;
    }
  }

};

}  // namespace

void register_read() { Registry::instance().add(std::make_shared<Read>()); }

}  // namespace swg::nodes
