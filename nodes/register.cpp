#include "nodes/register.h"

#include "nodes/checkerboard.h"
#include "nodes/depth_paint.h"
#include "nodes/trifocal_transfer.h"
#include "nodes/framehold.h"
#include "nodes/propagate.h"
#include "nodes/hole_fill.h"
#include "nodes/layer_merge.h"
#include "nodes/matte_prior.h"
#include "nodes/mosaic.h"
#include "nodes/motion.h"
#include "nodes/over.h"
#include "nodes/premult.h"
#include "nodes/read.h"
#include "nodes/spline_refine.h"
#include "nodes/register_bg.h"
#include "nodes/track.h"
#include "nodes/video_layer.h"
#include "nodes/warp.h"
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
    register_propagate();
    register_motion();
    register_matte_prior();
    register_spline_refine();
    register_warp();
    register_trifocal_transfer();
    register_depth_paint();
    register_hole_fill();
    register_layer_merge();
    register_video_layer();
    return true;
  }();
  (void)done;
}

}  // namespace swg::nodes
