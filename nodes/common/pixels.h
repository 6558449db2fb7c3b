// Small pixel helpers shared by nodes.
#pragma once
#include <array>
#include <functional>
#include <string>

#include <opencv2/core.hpp>

#include "graph/value.h"

namespace swg::pixels {

// Run fn(y0, y1) over row bands in parallel (OpenCV's pool); fn must only
// write rows in its band, which keeps results independent of thread count.
inline void parallel_rows(int y_begin, int y_end, const std::function<void(int, int)>& fn) {
  if (y_end <= y_begin) return;
  cv::parallel_for_(cv::Range(y_begin, y_end), [&](const cv::Range& r) { fn(r.start, r.end); });
}

// fn(src's rows, dst's same rows) over one row band per thread, in parallel, for a filter (OpenCV's
// GaussianBlur, Sobel, ...) that writes dst, already allocated with its size and type. A band is a view into
// src, and OpenCV's filters read a view's real neighbours beyond its rows (unless BORDER_ISOLATED),
// extrapolating only at the edges of the matrix it views: the result is the one call's over the whole,
// bit for bit (OpenCV 4.6 runs these filters on one thread).
void parallel_filter(const cv::Mat& src, cv::Mat& dst, const std::function<void(const cv::Mat&, cv::Mat&)>& fn);

// The image over the bounding box of its pixels with alpha (A) above 0; an empty data window when none.
Image cropped_to_alpha(const Image& image);

// Throws a GraphError naming port and frame unless the image's data window is its whole format.
void require_full_frame(const Image& image, const std::string& port, int frame);

// Indices of R, G and B; throws a GraphError naming port and frame if one is missing.
std::array<int, 3> rgb_channels(const Image& image, const std::string& port, int frame);

// A matte input over a width x height format: one that is nothing (0 x 0: a Read's missing frame read as
// black) as an empty one (kept in `blank`); any other must have that format, else a GraphError
// "<what>'s format differs from <against>'s" naming port and frame.
const Image& matte_in_format(const Image& image, int width, int height, Image& blank, const std::string& what,
                             const std::string& against, const std::string& port, int frame);

// The channel that holds a matte: A, or the only channel, or R of an R G B image whose three are equal at
// every pixel (a grey mask saved as colour); -1 if none.
int matte_channel(const Image& image);
// The same, or the error that says why there is none (`what`: "mask" or "matte", as the caller names it).
int require_matte_channel(const Image& image, const std::string& what, const std::string& port, int frame);

// 255 where the matte channel exceeds `threshold`, over the image's whole format (CV_8U).
// Throws a GraphError naming port and frame if the image has no matte channel.
cv::Mat binary_mask(const Image& matte, double threshold, const std::string& port = "", int frame = 0);

// The matte channel over the whole format as CV_32F (0 outside the data window); or over `window` only
// (a window.size() Mat: a node that works inside a window copies no more than it).
cv::Mat matte_mat(const Image& matte, const std::string& port = "", int frame = 0);
cv::Mat matte_mat(const Image& matte, const cv::Rect& window, const std::string& port, int frame);

// R, G, B of a full-frame image as CV_32FC3 (throws naming port and frame otherwise); or of `window`.
cv::Mat rgb_mat(const Image& image, const std::string& port, int frame);
// The same, sharing the image's pixels (no copy) where it already is a full-frame R, G, B buffer: read the
// matrix only, and only while the image lives.
cv::Mat rgb_view(const Image& image, const std::string& port, int frame);
cv::Mat rgb_mat(const Image& image, const cv::Rect& window, const std::string& port, int frame);

// R, G, B, A over a width x height format as CV_32FC4 (0 outside the data window; A = 1 where the image has
// no A); the format must match. Or over `window` of that format only.
cv::Mat rgba_mat(const Image& image, int width, int height, const std::string& port, int frame);
cv::Mat rgba_mat(const Image& image, int width, int height, const cv::Rect& window, const std::string& port,
                 int frame);
// The same over the whole format, sharing the image's pixels (no copy) where it already is a full-frame
// R, G, B, A buffer: read the matrix only, and only while the image lives.
cv::Mat rgba_view(const Image& image, int width, int height, const std::string& port, int frame);

// One channel named `channel` holding `mat` (CV_32F, the whole format) inside `window`.
Image image_of(const cv::Mat& mat, const cv::Rect& window, const std::string& channel);
// The same from a window.size() Mat of the window alone, in a width x height format.
Image image_of_window(const cv::Mat& inside, const cv::Rect& window, int width, int height,
                      const std::string& channel);

// Floats to 8-bit codes as OpenImageIO converts them (x * 255 clamped to 0..255, NaN 0, rounded half away from 0),
// in one pass a compiler vectorizes: OpenImageIO's own conversion costs as much as a matte's PNG encode.
void quantize8(const float* src, uint8_t* dst, size_t n);

// Divide colour by alpha where alpha > 0 (and multiply back).
void unpremultiply(Image& image);
void premultiply(Image& image);

}  // namespace swg::pixels
