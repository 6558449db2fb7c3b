// The values that flow along ports. Immutable once made; shared by pointer.
#pragma once
#include <array>
#include <memory>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include "hash.h"

namespace swg {

enum class ValueType { Image, Transform, Number, File, Floats };
const char* value_type_name(ValueType t);

// Pixel box, half-open: [x0, x1) x [y0, y1).
struct Box {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  int width() const { return x1 > x0 ? x1 - x0 : 0; }
  int height() const { return y1 > y0 ? y1 - y0 : 0; }
  bool empty() const { return width() == 0 || height() == 0; }
  bool operator==(const Box& o) const { return x0 == o.x0 && y0 == o.y0 && x1 == o.x1 && y1 == o.y1; }
  Box united(const Box& o) const;
  Box intersected(const Box& o) const;
};

// std::allocator that leaves elements default-initialised (uninitialised floats) on resize(n): a frame-sized
// buffer that is about to be written in full is not zeroed first. Explicit values (Image's constructor
// zero-fills) are constructed as given.
template <class T>
struct DefaultInitAllocator : std::allocator<T> {
  template <class U>
  struct rebind {
    using other = DefaultInitAllocator<U>;
  };
  DefaultInitAllocator() = default;
  template <class U>
  DefaultInitAllocator(const DefaultInitAllocator<U>&) noexcept {}
  template <class U>
  void construct(U* p) noexcept {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};
using PixelBuffer = std::vector<float, DefaultInitAllocator<float>>;

// Scene-linear float32 image with named channels (R G B A Z ...), a display
// window [0,width) x [0,height) and a data window that holds the pixels,
// interleaved, row-major. Outside the data window every channel is zero.
struct Image {
  int width = 0, height = 0;
  Box data;
  std::vector<std::string> channels;
  PixelBuffer pixels;

  Image() = default;
  Image(int w, int h, Box data_window, std::vector<std::string> channel_names);  // all zero
  // For a maker that writes every pixel of the data window itself: no zero-fill first.
  static Image uninitialised(int w, int h, Box data_window, std::vector<std::string> channel_names);
  int nchannels() const { return static_cast<int>(channels.size()); }
  int channel(const std::string& name) const;  // index or -1
  float* row(int y) { return pixels.data() + size_t(y - data.y0) * data.width() * nchannels(); }
  const float* row(int y) const { return pixels.data() + size_t(y - data.y0) * data.width() * nchannels(); }
};

// 3x3 row-major planar transform with the motion model that produced it.
struct Transform {
  std::array<double, 9> m{1, 0, 0, 0, 1, 0, 0, 0, 1};
  std::string model = "identity";
};

// What a sink wrote: enough to tell later whether the file is still in place.
struct FileRecord {
  std::string path;
  int64_t size = 0;
  int64_t mtime_ns = 0;  // when it was written: not part of its digest (two runs writing the same bytes agree)
  Digest content;        // of the file's bytes as written
};

// A list of numbers (a pose: every link's start and end point, x y x y ...).
using Floats = std::vector<double>;

using Value = std::variant<Image, Transform, double, FileRecord, Floats>;
using ValuePtr = std::shared_ptr<const Value>;

ValueType type_of(const Value& v);
Digest digest_of(const Value& v);
size_t byte_size(const Value& v);

// Whether any element of b is further than `tolerance` from a's (for a coupled
// group's convergence); true when the types or shapes differ, or a NaN meets a number.
bool differs_by_more_than(const Value& a, const Value& b, double tolerance);

// Compact binary form for every value (images too; the disk store prefers EXR).
std::string serialize(const Value& v);
bool deserialize(const std::string& bytes, Value& out);

}  // namespace swg
