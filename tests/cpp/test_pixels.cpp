// pixels::parallel_filter: OpenCV's filters over row bands give the one call's result bit for bit.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "nodes/common/pixels.h"

namespace {

bool identical(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0 &&
         cv::countNonZero(a.reshape(1) != a.reshape(1)) == 0 && cv::countNonZero(b.reshape(1) != b.reshape(1)) == 0;
}

TEST(Pixels, ParallelFilterIsTheOneCallsResult) {
  cv::setNumThreads(4);  // four bands of the 150 rows, whatever the machine
  cv::Mat frame(200, 190, CV_32FC3);
  cv::randu(frame, cv::Scalar::all(0), cv::Scalar::all(1));
  // A view into a larger frame (as Track's region): the filters read the frame around it in both cases.
  const cv::Mat region = frame(cv::Rect(20, 30, 150, 150));
  for (int border : {cv::BORDER_REPLICATE, cv::BORDER_DEFAULT}) {
    SCOPED_TRACE(border);
    auto blur = [&](const cv::Mat& in, cv::Mat& out) { cv::GaussianBlur(in, out, cv::Size(), 2.0, 2.0, border); };
    auto sobel = [&](const cv::Mat& in, cv::Mat& out) { cv::Sobel(in, out, CV_32F, 1, 0, 3, 0.125, 0, border); };
    cv::Mat whole, banded(region.size(), region.type());
    blur(region, whole);
    swg::pixels::parallel_filter(region, banded, blur);
    EXPECT_TRUE(identical(whole, banded));
    // On a matrix of its own (the blurred plane), borders are extrapolated at its edges in both cases.
    cv::Mat gx, gx_banded(whole.size(), whole.type());
    sobel(whole, gx);
    swg::pixels::parallel_filter(whole, gx_banded, sobel);
    EXPECT_TRUE(identical(gx, gx_banded));
    // A band that is not a view (a copy) extrapolates at its own edges: the test sees the difference.
    cv::Mat copied(region.size(), region.type());
    swg::pixels::parallel_filter(region, copied, [&](const cv::Mat& in, cv::Mat& out) { blur(in.clone(), out); });
    EXPECT_FALSE(identical(whole, copied));
  }
  cv::setNumThreads(-1);
}

}  // namespace
