#include "nodes/common/flow.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace swg::flow {

cv::Mat grey(const cv::Mat& rgb) {
  CV_Assert(rgb.type() == CV_32FC3);
  cv::Mat g(rgb.size(), CV_8U);
  for (int y = 0; y < rgb.rows; ++y) {
    const cv::Vec3f* p = rgb.ptr<cv::Vec3f>(y);
    uint8_t* o = g.ptr<uint8_t>(y);
    for (int x = 0; x < rgb.cols; ++x) {
      const float l = 0.2126f * p[x][0] + 0.7152f * p[x][1] + 0.0722f * p[x][2];
      o[x] = cv::saturate_cast<uint8_t>(255.0f * std::sqrt(std::clamp(l, 0.0f, 1.0f)));
    }
  }
  return g;
}

cv::Mat dis(const cv::Mat& now, const cv::Mat& before, const std::string& preset) {
  auto d = cv::DISOpticalFlow::create(preset == "ultrafast" ? cv::DISOpticalFlow::PRESET_ULTRAFAST
                                      : preset == "fast"    ? cv::DISOpticalFlow::PRESET_FAST
                                                            : cv::DISOpticalFlow::PRESET_MEDIUM);
  cv::Mat f;
  d->calc(now, before, f);
  return f;
}

cv::Rect window_around(const cv::Mat& matte, double margin) {
  cv::Mat nonzero;
  cv::findNonZero(matte > 0.01f, nonzero);
  if (nonzero.empty()) return {};
  const cv::Rect box = cv::boundingRect(nonzero);
  const int grow = int(std::ceil(margin * std::max(box.width, box.height))) + 16;
  return cv::Rect(box.x - grow, box.y - grow, box.width + 2 * grow, box.height + 2 * grow) &
         cv::Rect(0, 0, matte.cols, matte.rows);
}

}  // namespace swg::flow
