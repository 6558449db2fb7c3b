#pragma once
namespace swg::nodes {
// SplineRefine: a smooth B-spline boundary fitted to a probabilistic matte, and the final matte (paper 2.2).
void register_spline_refine();
}
