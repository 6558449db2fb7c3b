#include "nodes/common/pixels.h"

#include "graph/error.h"

namespace swg::pixels {

static void scale_by_alpha(Image& im, bool divide) {
  const int a = im.channel("A");
  if (a < 0) return;
  const int nc = im.nchannels();
  const int z = im.channel("Z");  // depth is not a colour: never scaled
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
  if (!(image.data == Box{0, 0, image.width, image.height}))
    throw GraphError("needs an image whose data window is its whole format", "", port, frame);
}

std::array<int, 3> rgb_channels(const Image& image, const std::string& port, int frame) {
  const std::array<int, 3> c{image.channel("R"), image.channel("G"), image.channel("B")};
  if (c[0] < 0 || c[1] < 0 || c[2] < 0) throw GraphError("needs R, G and B channels", "", port, frame);
  return c;
}

int matte_channel(const Image& image) {
  const int a = image.channel("A");
  return a >= 0 ? a : (image.nchannels() == 1 ? 0 : -1);
}

cv::Mat binary_mask(const Image& matte, double threshold, const std::string& port, int frame) {
  const int c = matte_channel(matte);
  if (c < 0) throw GraphError("the mask has no A channel (and more than one channel)", "", port, frame);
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

void unpremultiply(Image& image) { scale_by_alpha(image, true); }
void premultiply(Image& image) { scale_by_alpha(image, false); }

}  // namespace swg::pixels
