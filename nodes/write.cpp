#include "nodes/write.h"

#include <algorithm>
#include <atomic>
#include <list>
#include <memory>
#include <cerrno>
#include <csignal>
#include <mutex>
#include <set>
#include <filesystem>
#include <sys/stat.h>
#include <unistd.h>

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

// The files this process encoded last, by what they were made from (the image's digest and how it is
// written): the same image written the same way again (a still held over a clip) is these bytes again.
class RecentEncodes {
 public:
  std::shared_ptr<const std::vector<unsigned char>> find(const Digest& key) {
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto it = entries_.begin(); it != entries_.end(); ++it)
      if (it->first == key) {
        entries_.splice(entries_.begin(), entries_, it);
        return entries_.front().second;
      }
    return nullptr;
  }
  void add(const Digest& key, std::vector<unsigned char> bytes) {
    if (bytes.empty() || bytes.size() > kBytes / 4) return;
    std::lock_guard<std::mutex> lock(mutex_);
    bytes_ += bytes.size();
    entries_.emplace_front(key, std::make_shared<const std::vector<unsigned char>>(std::move(bytes)));
    while (bytes_ > kBytes) {
      bytes_ -= entries_.back().second->size();
      entries_.pop_back();
    }
  }

 private:
  static constexpr size_t kBytes = size_t(64) << 20;
  std::mutex mutex_;
  std::list<std::pair<Digest, std::shared_ptr<const std::vector<unsigned char>>>> entries_;
  size_t bytes_ = 0;
};

RecentEncodes& recent_encodes() {
  static RecentEncodes r;
  return r;
}

bool stat_file(const std::string& path, FileRecord& rec) {
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) return false;
  rec.path = path;
  rec.size = int64_t(st.st_size);
  rec.mtime_ns = int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
  return true;
}

std::string lower_ext(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  return ext;
}

// Temporary files of runs that were killed mid-write: removed once per folder per process, when something is
// next written there (a run also removes them at its start: Graph.run).
void remove_stale_temporaries_once(const fs::path& folder) {
  static std::mutex m;
  static std::set<std::string> done;
  {
    std::lock_guard<std::mutex> lock(m);
    if (!done.insert(folder.string()).second) return;
  }
  remove_stale_temporaries(folder.string());
}

// The channels a Write keeps: as named (space or comma separated; rgb and rgba shorthand), or by default
// all for EXR and the colour (and alpha) for formats that hold no more.
Image select_channels(const Image& im, const std::string& spec, bool exr, int frame) {
  std::vector<std::string> names;
  if (spec == "rgb" || spec == "rgba") {
    names = {"R", "G", "B"};
    if (spec == "rgba") names.push_back("A");
  } else {
    std::string token;
    for (char ch : spec + " ") {
      if (ch == ' ' || ch == ',') {
        if (!token.empty()) names.push_back(token);
        token.clear();
      } else {
        token += ch;
      }
    }
  }
  if (names.empty()) {
    if (exr || im.nchannels() <= 4 || im.channel("R") < 0 || im.channel("G") < 0 || im.channel("B") < 0) return im;
    names = {"R", "G", "B"};
    if (im.channel("A") >= 0) names.push_back("A");
  }
  std::vector<int> from;
  for (const std::string& n : names) {
    const int c = im.channel(n);
    if (c < 0) throw GraphError("the image has no channel '" + n + "' to write", "", "channels", frame);
    from.push_back(c);
  }
  Image out(im.width, im.height, im.data, names);
  const size_t pixels_n = size_t(im.data.width()) * im.data.height();
  const int nc = im.nchannels(), k = int(names.size());
  for (size_t i = 0; i < pixels_n; ++i)
    for (int j = 0; j < k; ++j) out.pixels[i * k + size_t(j)] = im.pixels[i * nc + size_t(from[size_t(j)])];
  return out;
}

// The 8-bit encoders of an image's channels into colour space `cs` (its colour channels converted, the others
// as data), or none where any would not be exact.
std::vector<std::shared_ptr<const color::Code8>> encoders8(const Image& im, const std::string& cs) {
  const color::Quantize8 quantize = pixels::quantize8;
  std::vector<int> role(size_t(im.nchannels()), -1);  // the colour channel (0 R, 1 G, 2 B) of each, or -1
  const std::vector<int> colour = color::colour_channels(im);
  for (size_t k = 0; k < colour.size(); ++k) role[size_t(colour[k])] = int(k);
  std::vector<std::shared_ptr<const color::Code8>> out;
  for (int r : role) {
    out.push_back(color::encoder8(color::kLinear, cs, r, quantize));
    if (!out.back()) return {};
  }
  return out;
}

class Write final : public DeclaredNode {
 public:
  Write() {
    spec_.type = "Write";
    spec_.doc = "Writes the image to a file per frame (name.####.exr, .png, .jpg), converting from scene-linear.";
    spec_.version = 3;
    spec_.sink = true;
    spec_.inputs = {{"image", ValueType::Image, "what to write"}};
    spec_.outputs = {{"file", ValueType::File, "the file written"}};
    spec_.params = {
        {"path", ParamType::Path, std::string(), "output file or sequence pattern, relative to the graph file"},
        {"colorspace", ParamType::String, std::string("auto"),
         "OCIO colour space to write R, G, B (or Y); auto: linear for EXR, sRGB otherwise. A and other data "
         "channels are written as they are"},
        {"datatype", ParamType::Choice, std::string("auto"), "pixel type; auto: half for EXR, uint8 otherwise",
         {"auto", "uint8", "uint16", "half", "float"}},
        {"every", ParamType::Int, int64_t(-1),
         "frames written: N every Nth frame of a run from its first, and its last; 0 the last only; -1 auto: 0 for "
         "an image that grows every frame (a Mosaic's), else 1"},
        {"compression", ParamType::String, std::string("auto"),
         "EXR: a codec (none, rle, zips, zip, piz, pxr24, b44, dwaa, ...; auto: piz); "
         "PNG: a zlib level 0-9 (auto: 1 with run-length deflate and the Sub filter, as OpenCV writes them)"},
        {"preview", ParamType::Path, std::string(),
         "optional mp4 made from the written frames after a run (needs ffmpeg)"},
        {"channels", ParamType::String, std::string(),
         "channels to write, in order (\"R G B A\", or rgb, rgba); empty: all for EXR, R G B and A if there "
         "for other formats"},
    };
  }
  static std::string target(int t, const Params& p, const std::string& base) {
    const std::string& pattern = p.string("path");
    if (pattern.empty()) throw GraphError("no path given", "", "path", t);
    return resolve_path(base, filepattern::for_frame(pattern, t));
  }

  void fingerprint(int t, const Params& p, const std::string& base, Hasher& h) const override {
    h.str(target(t, p, base));  // a sink's identity is where it writes
  }

  Outputs compute(const ComputeContext& ctx) const override {
    const Params& p = ctx.params();
    std::string path = target(ctx.frame(), p, ctx.base_dir());
    std::string ext = lower_ext(path);
    bool exr = ext == ".exr";
    Hasher made_from;
    made_from.digest(digest_of(*ctx.input("image"))).str(ext);
    for (const char* name : {"colorspace", "datatype", "compression", "channels"}) made_from.str(p.string(name));
    const Digest encode_key = made_from.finish();
    if (auto bytes = recent_encodes().find(encode_key)) {
      fs::create_directories(fs::path(path).parent_path());
      const std::string tmp = temporary_name(path);
      const std::string why = write_file_bytes(tmp, *bytes);
      if (!why.empty()) throw GraphError("cannot write " + path + ": " + why, "", "path", ctx.frame());
      return finish(tmp, path, ctx.frame(), *bytes);
    }
    Image im = select_channels(ctx.image("image"), p.string("channels"), exr, ctx.frame());
    std::string cs = p.string("colorspace");
    if (cs == "auto") cs = color::default_space_for(path);
    // Only data channels (a matte's A): written as they are, quantized over the whole buffer at once.
    const bool data_only = color::colour_channels(im).empty();
    std::string dt = p.string("datatype");
    if (dt == "auto") dt = exr ? "half" : "uint8";
    OIIO::TypeDesc type = dt == "uint8" ? OIIO::TypeDesc::UINT8
                          : dt == "uint16" ? OIIO::TypeDesc::UINT16
                          : dt == "half"   ? OIIO::TypeDesc::HALF
                                           : OIIO::TypeDesc::FLOAT;
    // An 8-bit file in a colour space: each channel by an exact table of its codes, not the conversion per pixel
    // (the conversion per pixel costs a third of an sRGB PNG's write).
    std::vector<std::shared_ptr<const color::Code8>> encoders;
    if (type == OIIO::TypeDesc::UINT8 && cs != color::kLinear && cs != "raw" && !exr && !data_only)
      encoders = encoders8(im, cs);
    if (!data_only && cs != color::kLinear && cs != "raw") {
      pixels::unpremultiply(im);
      if (encoders.empty()) color::convert(im, color::kLinear, cs);
      if (exr) pixels::premultiply(im);  // EXR stores associated alpha; other formats do not
    } else if (!exr) {
      pixels::unpremultiply(im);
    }
    // Formats without data windows get the whole display window, black outside the data.
    const Box data_window = im.data;
    Image out = std::move(im);
    if (!exr && !(out.data == Box{0, 0, out.width, out.height})) {
      Image full(out.width, out.height, Box{0, 0, out.width, out.height}, out.channels);
      Box inside = out.data.intersected(full.data);
      for (int y = inside.y0; y < inside.y1; ++y)
        std::copy(out.row(y) + size_t(inside.x0 - out.data.x0) * out.nchannels(),
                  out.row(y) + size_t(inside.x1 - out.data.x0) * out.nchannels(),
                  full.row(y) + size_t(inside.x0) * out.nchannels());
      out = std::move(full);
    }
    if (out.data.empty() || out.nchannels() == 0)
      throw GraphError("nothing to write: the image is empty", "", "image", ctx.frame());
    fs::create_directories(fs::path(path).parent_path());
    std::string tmp = temporary_name(path);
    OIIO::ImageSpec spec = image_spec(out, type);
    const std::string& compression = p.string("compression");
    if (exr) {
      // OpenEXR's codecs (a level after a colon for zip, zips, dwaa, dwab); anything else would quietly be zip.
      static const std::set<std::string> codecs = {"none", "rle",  "zip",   "zips", "piz",
                                                   "pxr24", "b44", "b44a", "dwaa", "dwab"};
      const std::string codec = compression.substr(0, compression.find(':'));
      if (compression != "auto" && !codecs.count(codec))
        throw GraphError("'" + compression + "' is not an OpenEXR compression (none, rle, zip, zips, piz, pxr24, "
                         "b44, b44a, dwaa, dwab)", "", "compression", ctx.frame());
      // PIZ: lossless, and on footage and on renders both faster and smaller than zip (docs/io-bench.md).
      spec.attribute("compression", compression == "auto" ? std::string("piz") : compression);
    } else {
      spec.attribute("oiio:UnassociatedAlpha", 1);
      if (ext == ".png") {
        // OpenCV's PNG default: the Sub filter and run-length deflate at level 1, about twice as fast as
        // libpng's adaptive filters for a photo (14% larger); the node beside OpenCV: docs/io-bench.md.
        int level = 1;
        spec.attribute("png:filter", 0x10);  // PNG_FILTER_SUB
        if (compression == "auto") spec.attribute("compression", "rle");
        if (compression != "auto") {
          if (compression.size() != 1 || compression[0] < '0' || compression[0] > '9')
            throw GraphError("PNG compression is a zlib level 0-9, not '" + compression + "'", "", "compression",
                             ctx.frame());
          level = compression[0] - '0';
        }
        spec.attribute("png:compressionLevel", level);
      }
    }
    spec.attribute("oiio:ColorSpace", cs);
    // The pixels in the file's type first, over the whole buffer at once: OpenImageIO's conversion row by row
    // as it writes costs more (the same conversion, so the same bytes).
    std::vector<unsigned char> stored;
    const void* data = out.pixels.data();
    OIIO::TypeDesc given = OIIO::TypeDesc::FLOAT;
    if (!encoders.empty()) {
      stored.assign(out.pixels.size(), 0);  // black outside the data window, as a converted 0 would be
      const int nc = out.nchannels();
      const Box inside = data_window.intersected(out.data);
      for (int y = inside.y0; y < inside.y1; ++y) {
        const size_t row = (size_t(y - out.data.y0) * out.data.width() + size_t(inside.x0 - out.data.x0)) * nc;
        const float* src = out.pixels.data() + row;
        uint8_t* dst = stored.data() + row;
        for (int x = inside.x0; x < inside.x1; ++x, src += nc, dst += nc)
          for (int c = 0; c < nc; ++c) dst[c] = encoders[size_t(c)]->encode(src[c]);
      }
      data = stored.data();
      given = OIIO::TypeDesc::UINT8;
    } else if (type == OIIO::TypeDesc::UINT8) {
      stored.resize(out.pixels.size());
      pixels::quantize8(out.pixels.data(), stored.data(), out.pixels.size());
      data = stored.data();
      given = type;
    } else if (type != OIIO::TypeDesc::FLOAT) {
      stored.resize(out.pixels.size() * type.size());
      constexpr size_t kChunk = size_t(1) << 28;  // values per call (it counts in int)
      for (size_t i = 0; i < out.pixels.size(); i += kChunk)
        if (!OIIO::convert_pixel_values(OIIO::TypeDesc::FLOAT, out.pixels.data() + i, type,
                                        stored.data() + i * type.size(),
                                        int(std::min(kChunk, out.pixels.size() - i))))
          throw GraphError("cannot convert the pixels to " + dt, "", "datatype", ctx.frame());
      data = stored.data();
      given = type;
    }
    std::vector<unsigned char> encoded;
    const std::string why = write_image_file(tmp, spec, given, data, &encoded);
    if (!why.empty()) throw GraphError("cannot write " + path + ": " + why, "", "path", ctx.frame());
    Outputs record = finish(tmp, path, ctx.frame(), encoded);
    recent_encodes().add(encode_key, std::move(encoded));
    return record;
  }

  // The written temporary file renamed into place, and its record: its digest from the bytes written (empty:
  // the format wrote the file itself, which is read back).
  static Outputs finish(const std::string& tmp, const std::string& path, int frame,
                        const std::vector<unsigned char>& bytes) {
    std::error_code renamed;
    fs::rename(tmp, path, renamed);
    if (renamed) {
      fs::remove(tmp, renamed);
      throw GraphError("cannot write " + path + ": " + renamed.message(), "", "path", frame);
    }
    remove_stale_temporaries_once(fs::path(path).parent_path());
    FileRecord rec;
    const bool there = stat_file(path, rec);
    rec.content =
        bytes.empty() || !there ? file_digest(path) : file_digest_of_written(path, rec.size, rec.mtime_ns, bytes);
    return {{"file", std::make_shared<const Value>(rec)}};
  }

  bool still_valid(const Outputs& cached) const override {
    auto it = cached.find("file");
    if (it == cached.end()) return false;
    const auto* rec = std::get_if<FileRecord>(it->second.get());
    FileRecord now;
    if (!rec || !stat_file(rec->path, now) || now.size != rec->size) return false;
    // Touched since (or written by another run sharing the cache, the same bytes): its bytes decide.
    return now.mtime_ns == rec->mtime_ns || file_digest(rec->path) == rec->content;
  }
};

}  // namespace

void register_write() { Registry::instance().add(std::make_shared<Write>()); }

}  // namespace swg::nodes
