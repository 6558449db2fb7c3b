#pragma once
namespace swg::nodes {
// Over: premultiplied A over B (Porter-Duff), every channel, data windows united.
void register_over();
}
