#include "value.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace swg {

const char* value_type_name(ValueType t) {
  switch (t) {
    case ValueType::Image: return "Image";
    case ValueType::Transform: return "Transform";
    case ValueType::Number: return "Number";
    case ValueType::File: return "File";
    case ValueType::Floats: return "Floats";
  }
  return "?";
}

Box Box::united(const Box& o) const {
  if (empty()) return o;
  if (o.empty()) return *this;
  return {std::min(x0, o.x0), std::min(y0, o.y0), std::max(x1, o.x1), std::max(y1, o.y1)};
}

Box Box::intersected(const Box& o) const {
  Box b{std::max(x0, o.x0), std::max(y0, o.y0), std::min(x1, o.x1), std::min(y1, o.y1)};
  if (b.empty()) return {};
  return b;
}

Image::Image(int w, int h, Box data_window, std::vector<std::string> channel_names)
    : width(w), height(h), data(data_window), channels(std::move(channel_names)),
      pixels(size_t(data_window.width()) * data_window.height() * channels.size(), 0.0f) {}

Image Image::uninitialised(int w, int h, Box data_window, std::vector<std::string> channel_names) {
  Image im;
  im.width = w, im.height = h, im.data = data_window, im.channels = std::move(channel_names);
  im.pixels.resize(size_t(data_window.width()) * data_window.height() * im.channels.size());
  return im;
}

int Image::channel(const std::string& name) const {
  auto it = std::find(channels.begin(), channels.end(), name);
  return it == channels.end() ? -1 : static_cast<int>(it - channels.begin());
}

ValueType type_of(const Value& v) {
  switch (v.index()) {
    case 0: return ValueType::Image;
    case 1: return ValueType::Transform;
    case 2: return ValueType::Number;
    case 3: return ValueType::File;
    default: return ValueType::Floats;
  }
}

namespace {

void hash_image_header(Hasher& h, const Image& im) {
  h.i64(im.width).i64(im.height).i64(im.data.x0).i64(im.data.y0).i64(im.data.x1).i64(im.data.y1);
  h.i64(static_cast<int64_t>(im.channels.size()));
  for (const auto& c : im.channels) h.str(c);
}

// Little writer/reader for the compact binary form.
struct Writer {
  std::string out;
  void raw(const void* p, size_t n) { out.append(static_cast<const char*>(p), n); }
  void i64(int64_t v) { raw(&v, sizeof v); }
  void f64(double v) { raw(&v, sizeof v); }
  void str(const std::string& s) { i64(static_cast<int64_t>(s.size())); raw(s.data(), s.size()); }
};
struct Reader {
  const std::string& in;
  size_t pos = 0;
  bool ok = true;
  bool raw(void* p, size_t n) {
    if (!ok || pos + n > in.size()) return ok = false;
    if (n) std::memcpy(p, in.data() + pos, n);  // an empty image's pixels have no address to copy to
    pos += n;
    return true;
  }
  int64_t i64() { int64_t v = 0; raw(&v, sizeof v); return v; }
  double f64() { double v = 0; raw(&v, sizeof v); return v; }
  std::string str() {
    int64_t n = i64();
    if (!ok || n < 0 || pos + size_t(n) > in.size()) { ok = false; return {}; }
    std::string s = in.substr(pos, size_t(n));
    pos += size_t(n);
    return s;
  }
};

}  // namespace

Digest digest_of(const Value& v) {
  Hasher h;
  h.i64(static_cast<int64_t>(type_of(v)));
  if (auto* im = std::get_if<Image>(&v)) {
    hash_image_header(h, *im);
    h.bytes(im->pixels.data(), im->pixels.size() * sizeof(float));
  } else if (auto* tr = std::get_if<Transform>(&v)) {
    for (double x : tr->m) h.f64(x);
    h.str(tr->model);
  } else if (auto* x = std::get_if<double>(&v)) {
    h.f64(*x);
  } else if (auto* f = std::get_if<FileRecord>(&v)) {
    h.str(f->path).i64(f->size).digest(f->content);
  } else if (auto* l = std::get_if<Floats>(&v)) {
    h.i64(static_cast<int64_t>(l->size()));
    h.bytes(l->data(), l->size() * sizeof(double));
  }
  return h.finish();
}

size_t byte_size(const Value& v) {
  if (auto* im = std::get_if<Image>(&v)) return sizeof(Image) + im->pixels.size() * sizeof(float);
  if (auto* l = std::get_if<Floats>(&v)) return sizeof(Value) + l->size() * sizeof(double);
  return sizeof(Value) + 64;
}

namespace {
// Equal, or within `tolerance` (an infinity equals itself, a NaN only a NaN).
inline bool close(double x, double y, double tolerance) {
  return x == y || std::fabs(x - y) <= tolerance || (std::isnan(x) && std::isnan(y));
}
}  // namespace

bool differs_by_more_than(const Value& a, const Value& b, double tolerance) {
  if (a.index() != b.index()) return true;
  if (auto* x = std::get_if<Image>(&a)) {
    const auto& y = std::get<Image>(b);
    if (!(x->data == y.data) || x->channels != y.channels || x->width != y.width || x->height != y.height)
      return true;
    const float* p = x->pixels.data();
    const float* q = y.pixels.data();
    for (size_t i = 0; i < x->pixels.size(); ++i)  // stops at the first difference: most checks end early
      if (!close(p[i], q[i], tolerance)) return true;
    return false;
  }
  if (auto* x = std::get_if<Transform>(&a)) {
    const auto& y = std::get<Transform>(b);
    for (int i = 0; i < 9; ++i)
      if (!close(x->m[i], y.m[i], tolerance)) return true;
    return false;
  }
  if (auto* x = std::get_if<double>(&a)) return !close(*x, std::get<double>(b), tolerance);
  if (auto* x = std::get_if<Floats>(&a)) {
    const auto& y = std::get<Floats>(b);
    if (x->size() != y.size()) return true;
    for (size_t i = 0; i < x->size(); ++i)
      if (!close((*x)[i], y[i], tolerance)) return true;
    return false;
  }
  return !(digest_of(a) == digest_of(b));
}

std::string serialize(const Value& v) {
  Writer w;
  w.i64(static_cast<int64_t>(type_of(v)));
  if (auto* im = std::get_if<Image>(&v)) {
    w.i64(im->width); w.i64(im->height);
    w.i64(im->data.x0); w.i64(im->data.y0); w.i64(im->data.x1); w.i64(im->data.y1);
    w.i64(static_cast<int64_t>(im->channels.size()));
    for (const auto& c : im->channels) w.str(c);
    w.raw(im->pixels.data(), im->pixels.size() * sizeof(float));
  } else if (auto* tr = std::get_if<Transform>(&v)) {
    for (double x : tr->m) w.f64(x);
    w.str(tr->model);
  } else if (auto* x = std::get_if<double>(&v)) {
    w.f64(*x);
  } else if (auto* f = std::get_if<FileRecord>(&v)) {
    w.str(f->path); w.i64(f->size); w.i64(f->mtime_ns);
    w.i64(int64_t(f->content.hi)); w.i64(int64_t(f->content.lo));
  } else if (auto* l = std::get_if<Floats>(&v)) {
    w.i64(static_cast<int64_t>(l->size()));
    w.raw(l->data(), l->size() * sizeof(double));
  }
  return w.out;
}

bool deserialize(const std::string& bytes, Value& out) {
  Reader r{bytes};
  int64_t tag = r.i64();
  if (!r.ok) return false;
  switch (static_cast<ValueType>(tag)) {
    case ValueType::Image: {
      Image im;
      im.width = int(r.i64()); im.height = int(r.i64());
      im.data.x0 = int(r.i64()); im.data.y0 = int(r.i64()); im.data.x1 = int(r.i64()); im.data.y1 = int(r.i64());
      int64_t n = r.i64();
      if (!r.ok || n < 0 || n > 1024) return false;
      for (int64_t i = 0; i < n; ++i) im.channels.push_back(r.str());
      size_t count = size_t(im.data.width()) * im.data.height() * size_t(n);
      if (!r.ok || r.pos + count * sizeof(float) != bytes.size()) return false;
      im.pixels.resize(count);
      r.raw(im.pixels.data(), count * sizeof(float));
      out = std::move(im);
      break;
    }
    case ValueType::Transform: {
      Transform t;
      for (double& x : t.m) x = r.f64();
      t.model = r.str();
      out = std::move(t);
      break;
    }
    case ValueType::Number: out = r.f64(); break;
    case ValueType::File: {
      FileRecord f;
      f.path = r.str(); f.size = r.i64(); f.mtime_ns = r.i64();
      f.content.hi = uint64_t(r.i64()); f.content.lo = uint64_t(r.i64());
      out = std::move(f);
      break;
    }
    case ValueType::Floats: {
      int64_t n = r.i64();
      if (!r.ok || n < 0 || r.pos + size_t(n) * sizeof(double) != bytes.size()) return false;
      Floats l(static_cast<size_t>(n));
      r.raw(l.data(), l.size() * sizeof(double));
      out = std::move(l);
      break;
    }
    default: return false;
  }
  return r.ok && r.pos == bytes.size();
}

}  // namespace swg
