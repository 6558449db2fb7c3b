#include "nodes/common/pixels.h"

#include <algorithm>
#include <cmath>

#include "graph/error.h"

namespace swg::pixels {

void parallel_filter(const cv::Mat& src, cv::Mat& dst, const std::function<void(const cv::Mat&, cv::Mat&)>& fn) {
  CV_Assert(dst.rows == src.rows && dst.cols == src.cols);
  constexpr int kMinRows = 16;  // a band's filter set-up and its border rows cost about this many rows
  const int bands = std::clamp(src.rows / kMinRows, 1, std::max(1, cv::getNumThreads()));
  if (bands == 1) {
    fn(src, dst);
    return;
  }
  cv::parallel_for_(cv::Range(0, bands), [&](const cv::Range& r) {
    for (int k = r.start; k < r.end; ++k) {
      const cv::Range rows(src.rows * k / bands, src.rows * (k + 1) / bands);
      cv::Mat out = dst.rowRange(rows);  // (the filter writes into the view: its size and type match)
      fn(src.rowRange(rows), out);
      CV_Assert(out.data == dst.ptr(rows.start));
    }
  }, bands);
}

static void scale_by_alpha(Image& im, bool divide) {
  const int a = im.channel("A");
  if (a < 0) return;
  const int nc = im.nchannels();
  const int z = im.channel("Z");  // depth is not a colour: never scaled
  if (nc - 1 - (z >= 0) == 0) return;  // a matte alone: nothing to scale
  parallel_rows(im.data.y0, im.data.y1, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y) {
      float* p = im.row(y);
      for (int x = 0; x < im.data.width(); ++x, p += nc) {
        float alpha = p[a];
        if (divide && alpha <= 0.0f) continue;
        float s = divide ? 1.0f / alpha : alpha;
        for (int c = 0; c < nc; ++c)
          if (c != a && c != z) p[c] *= s;
      }
    }
  });
}

void require_full_frame(const Image& image, const std::string& port, int frame) {
  if (image.width == 0 || image.height == 0)
    throw GraphError("needs a frame and got an image of no size (a Read's missing frame, as black?)", "", port, frame);
  if (!(image.data == Box{0, 0, image.width, image.height}))
    throw GraphError("needs an image whose data window is its whole format", "", port, frame);
}

std::array<int, 3> rgb_channels(const Image& image, const std::string& port, int frame) {
  const std::array<int, 3> c{image.channel("R"), image.channel("G"), image.channel("B")};
  if (c[0] < 0 || c[1] < 0 || c[2] < 0) throw GraphError("needs R, G and B channels", "", port, frame);
  return c;
}

const Image& matte_in_format(const Image& image, int width, int height, Image& blank, const std::string& what,
                             const std::string& against, const std::string& port, int frame) {
  if (image.width == 0 && image.height == 0) {
    blank = Image(width, height, Box{0, 0, 0, 0}, image.channels.empty() ? std::vector<std::string>{"A"} : image.channels);
    return blank;
  }
  if (image.width != width || image.height != height)
    throw GraphError(what + "'s format differs from " + against + "'s (" + std::to_string(image.width) + " x " +
                         std::to_string(image.height) + " against " + std::to_string(width) + " x " +
                         std::to_string(height) + ")",
                     "", port, frame);
  return image;
}

int matte_channel(const Image& image) {
  const int a = image.channel("A");
  if (a >= 0) return a;
  if (image.nchannels() == 1) return 0;
  // A grey mask saved as colour (R = G = B at every pixel, nothing else): its R.
  const int r = image.channel("R"), g = image.channel("G"), b = image.channel("B");
  if (image.nchannels() != 3 || r < 0 || g < 0 || b < 0) return -1;
  for (size_t i = 0; i + 2 < image.pixels.size(); i += 3)
    if (image.pixels[i + size_t(r)] != image.pixels[i + size_t(g)] ||
        image.pixels[i + size_t(r)] != image.pixels[i + size_t(b)])
      return -1;
  return r;
}

int require_matte_channel(const Image& image, const std::string& what, const std::string& port, int frame) {
  const int c = matte_channel(image);
  if (c < 0)
    throw GraphError("the " + what + " has no A channel, and more than one channel that differ (a colour-coded label "
                     "image? a " + what + " is white on black, or grey)",
                     "", port, frame);
  return c;
}

cv::Mat binary_mask(const Image& matte, double threshold, const std::string& port, int frame) {
  const int c = require_matte_channel(matte, "mask", port, frame);
  cv::Mat out(matte.height, matte.width, CV_8U, cv::Scalar(0));
  const Box box = matte.data.intersected(Box{0, 0, matte.width, matte.height});
  for (int y = box.y0; y < box.y1; ++y) {
    const float* p = matte.row(y) + size_t(box.x0 - matte.data.x0) * matte.nchannels() + c;
    uchar* o = out.ptr<uchar>(y);
    for (int x = box.x0; x < box.x1; ++x, p += matte.nchannels())
      if (*p > threshold) o[x] = 255;
  }
  return out;
}

cv::Mat matte_mat(const Image& matte, const std::string& port, int frame) {
  return matte_mat(matte, cv::Rect(0, 0, matte.width, matte.height), port, frame);
}

cv::Mat matte_mat(const Image& matte, const cv::Rect& window, const std::string& port, int frame) {
  const int c = require_matte_channel(matte, "matte", port, frame);
  cv::Mat out(window.height, window.width, CV_32F, cv::Scalar(0));
  const Box box = matte.data.intersected(Box{0, 0, matte.width, matte.height})
                      .intersected(Box{window.x, window.y, window.x + window.width, window.y + window.height});
  const int nc = matte.nchannels();
  for (int y = box.y0; y < box.y1; ++y) {
    const float* p = matte.row(y) + size_t(box.x0 - matte.data.x0) * nc + c;
    float* o = out.ptr<float>(y - window.y) - window.x;
    for (int x = box.x0; x < box.x1; ++x, p += nc) o[x] = *p;
  }
  return out;
}

cv::Mat rgb_mat(const Image& image, const std::string& port, int frame) {
  return rgb_mat(image, cv::Rect(0, 0, image.width, image.height), port, frame);
}

cv::Mat rgb_mat(const Image& image, const cv::Rect& window, const std::string& port, int frame) {
  require_full_frame(image, port, frame);
  const auto [r, g, b] = rgb_channels(image, port, frame);
  CV_Assert((window & cv::Rect(0, 0, image.width, image.height)) == window);
  cv::Mat out(window.height, window.width, CV_32FC3);
  const int nc = image.nchannels();
  for (int y = 0; y < window.height; ++y) {
    const float* p = image.row(window.y + y) + size_t(window.x) * nc;
    cv::Vec3f* o = out.ptr<cv::Vec3f>(y);
    for (int x = 0; x < window.width; ++x, p += nc) o[x] = cv::Vec3f(p[r], p[g], p[b]);
  }
  return out;
}

namespace {
// Whether the image's own buffer is a width x height matrix of exactly these channels (a view can share it).
bool is_full_buffer(const Image& image, int width, int height, const std::vector<std::string>& channels) {
  return image.width == width && image.height == height && image.data == Box{0, 0, width, height} &&
         image.channels == channels;
}
}  // namespace

cv::Mat rgb_view(const Image& image, const std::string& port, int frame) {
  if (!is_full_buffer(image, image.width, image.height, {"R", "G", "B"})) return rgb_mat(image, port, frame);
  return cv::Mat(image.height, image.width, CV_32FC3, const_cast<float*>(image.pixels.data()));
}

cv::Mat rgba_mat(const Image& image, int width, int height, const std::string& port, int frame) {
  return rgba_mat(image, width, height, cv::Rect(0, 0, width, height), port, frame);
}

cv::Mat rgba_mat(const Image& image, int width, int height, const cv::Rect& window, const std::string& port,
                 int frame) {
  const auto [r, g, b] = rgb_channels(image, port, frame);
  const int a = image.channel("A");  // none: an opaque plate, seen everywhere it has data
  if (image.width != width || image.height != height)
    throw GraphError("its format differs from the image's", "", port, frame);
  cv::Mat out(window.height, window.width, CV_32FC4, cv::Scalar::all(0));
  const Box box = image.data.intersected(Box{0, 0, width, height})
                      .intersected(Box{window.x, window.y, window.x + window.width, window.y + window.height});
  const int nc = image.nchannels();
  for (int y = box.y0; y < box.y1; ++y) {
    const float* p = image.row(y) + size_t(box.x0 - image.data.x0) * nc;
    cv::Vec4f* o = out.ptr<cv::Vec4f>(y - window.y) - window.x;
    for (int x = box.x0; x < box.x1; ++x, p += nc) o[x] = cv::Vec4f(p[r], p[g], p[b], a < 0 ? 1.0f : p[a]);
  }
  return out;
}

cv::Mat rgba_view(const Image& image, int width, int height, const std::string& port, int frame) {
  if (!is_full_buffer(image, width, height, {"R", "G", "B", "A"})) return rgba_mat(image, width, height, port, frame);
  return cv::Mat(height, width, CV_32FC4, const_cast<float*>(image.pixels.data()));
}

Image image_of(const cv::Mat& mat, const cv::Rect& window, const std::string& channel) {
  CV_Assert(mat.type() == CV_32F);
  return image_of_window(mat(window), window, mat.cols, mat.rows, channel);
}

Image image_of_window(const cv::Mat& inside, const cv::Rect& window, int width, int height,
                      const std::string& channel) {
  CV_Assert(inside.type() == CV_32F && inside.size() == window.size());
  Image im(width, height, Box{window.x, window.y, window.x + window.width, window.y + window.height}, {channel});
  for (int y = 0; y < window.height; ++y)
    std::copy(inside.ptr<float>(y), inside.ptr<float>(y) + window.width, im.row(window.y + y));
  return im;
}

void quantize8(const float* src, uint8_t* dst, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    float s = src[i] * 255.0f;
    s = 0.0f <= s ? s : 0.0f;  // NaN: 0
    s = s > 255.0f ? 255.0f : s;
    const int whole = static_cast<int>(s);                      // s - whole is exact: rounding half away from
    dst[i] = static_cast<uint8_t>(whole + (s - float(whole) >= 0.5f));  // 0 as std::round, but vectorized
  }
}

void unpremultiply(Image& image) { scale_by_alpha(image, true); }
void premultiply(Image& image) { scale_by_alpha(image, false); }

Image cropped_to_alpha(const Image& im) {
  const int nc = im.nchannels(), a = im.channel("A");
  Box b{im.data.x1, im.data.y1, im.data.x0, im.data.y0};
  for (int y = im.data.y0; y < im.data.y1 && a >= 0; ++y) {
    const float* row = im.row(y);
    for (int x = im.data.x0; x < im.data.x1; ++x)
      if (row[size_t(x - im.data.x0) * nc + a] > 0) {
        b.x0 = std::min(b.x0, x), b.x1 = std::max(b.x1, x + 1);
        b.y0 = std::min(b.y0, y), b.y1 = std::max(b.y1, y + 1);
      }
  }
  if (b.x1 <= b.x0) return Image(im.width, im.height, Box{0, 0, 0, 0}, im.channels);
  Image out(im.width, im.height, b, im.channels);
  for (int y = b.y0; y < b.y1; ++y)
    std::copy(im.row(y) + size_t(b.x0 - im.data.x0) * nc, im.row(y) + size_t(b.x1 - im.data.x0) * nc, out.row(y));
  return out;
}

}  // namespace swg::pixels
