// What the module's files share: python/bindings.cpp (the product) and python/bindings_lab.cpp (the
// algorithms alone, for the tests and benchmarks).
#pragma once
#include <string>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "graph/value.h"

namespace swg::bindings {

// A numpy array H x W (x C) as an Image with these channels (defaults by C: Y, Y A, R G B, R G B A).
Image image_from_array(pybind11::array_t<float, pybind11::array::c_style | pybind11::array::forcecast> a,
                       std::vector<std::string> channels, int width, int height, int x, int y);

void bind_lab(pybind11::module_& m);

}  // namespace swg::bindings
