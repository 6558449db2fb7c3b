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

// Where to follow a matte (CV_32F over the whole frame): the box of its pixels above 0.01 grown by `margin` x
// its larger side, and 16 px, each way (how far its figure may move in a frame), within the frame; empty
// where the matte is.
cv::Rect window_around(const cv::Mat& matte, double margin);

}  // namespace swg::flow
