// Transform values as OpenCV matrices and back.
#pragma once
#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "graph/value.h"

namespace swg::geometry {

inline cv::Matx33d matrix_of(const Transform& t) {
  cv::Matx33d m;
  for (int i = 0; i < 9; ++i) m.val[i] = t.m[i];
  return m;
}

// A Transform value, normalised so that m(2, 2) = 1.
inline ValuePtr transform_value(const cv::Matx33d& m, const std::string& model) {
  Transform t;
  for (int i = 0; i < 9; ++i) t.m[i] = m.val[i] / m.val[8];
  t.model = model;
  return std::make_shared<const Value>(t);
}

}  // namespace swg::geometry
