#pragma once
namespace swg::nodes {
// TrifocalTransfer: a layer rendered from a virtual camera by point-line-point transfer (paper section 3.2).
void register_trifocal_transfer();
}
