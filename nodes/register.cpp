#include "nodes/register.h"

#include "nodes/checkerboard.h"
#include "nodes/framehold.h"
#include "nodes/mosaic.h"
#include "nodes/over.h"
#include "nodes/premult.h"
#include "nodes/read.h"
#include "nodes/register_bg.h"
#include "nodes/track.h"
#include "nodes/write.h"

namespace swg::nodes {

void register_builtin() {
  static bool done = [] {
    register_read();
    register_write();
    register_over();
    register_premult();
    register_checkerboard();
    register_register_bg();
    register_mosaic();
    register_track();
    register_framehold();
    return true;
  }();
  (void)done;
}

}  // namespace swg::nodes
