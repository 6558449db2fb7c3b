// Dense optical flow between two frames (OpenCV's DIS), shared by the nodes that follow pixels.
#pragma once
#include <string>

#include <opencv2/core.hpp>

namespace swg::flow {

// 8-bit grey for the flow, gamma-encoded (sqrt of linear luminance) so that shadows keep their texture.
cv::Mat grey(const cv::Mat& linear_rgb);

// The flow from `now` to `before` (8-bit grey, one size): where each pixel of `now` was. preset: DIS's
// "ultrafast", "fast" or "medium".
cv::Mat dis(const cv::Mat& now, const cv::Mat& before, const std::string& preset);

}  // namespace swg::flow
