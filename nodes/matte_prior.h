#pragma once
namespace swg::nodes {
// MattePrior: the probabilistic matte of paper equation 1 (template prior x background difference).
void register_matte_prior();
}
