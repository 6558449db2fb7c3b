"""Human effort as the paper counts it: a simulated user watches the coarse matte and
corrects the tracker (a pose key, which restarts it) wherever the matte's Jaccard index
against ground truth drops below a threshold. Corrections per 100 frames is the score
(the paper: 33 restarts in 170 frames, 19 per 100)."""
import numpy as np

from . import metrics


def full_alpha(image):
    """An image value's first channel over its whole format (zero outside its data window)."""
    x0, y0, x1, y1 = image.data_window
    w, h = image.width, image.height
    out = np.zeros((h, w), np.float32)
    cx0, cy0, cx1, cy1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
    if cx1 > cx0 and cy1 > cy0:
        out[cy0:cy1, cx0:cx1] = image.pixels[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0, 0]
    return out


def simulate_user(graph, track, frames, correct_pose, truth_mask, cache, threshold=0.6, matte=None):
    """Runs `track` frame by frame; where J(matte > 0.5, truth) < threshold, keys the pose from
    correct_pose(t) at that frame (once per frame) and goes on from there.
    matte: the port scored (default: the Track node's own matte).
    Returns {"corrections": [frames], "j": [per frame], "pose": {frame: pose}}."""
    node = graph.nodes[track]
    port = matte or f"{track}.matte"
    corrections, js, poses = [], [], {}
    for t in frames:
        j = metrics.jaccard(full_alpha(graph.value(port, t, cache=cache)) > 0.5, truth_mask(t))
        if j < threshold and t != frames[0] and t not in corrections:
            node.set("pose", [float(v) for v in correct_pose(t)], frame=t)
            corrections.append(t)
            j = metrics.jaccard(full_alpha(graph.value(port, t, cache=cache)) > 0.5, truth_mask(t))
        js.append(j)
        poses[t] = np.asarray(graph.value(f"{track}.pose", t, cache=cache))
    return {"corrections": corrections, "j": js, "pose": poses}


def simulate_painter(graph, frames, port, truth_mask, cache, write_key, threshold=0.6):
    """The roto artist's correction: frame by frame, where J(port > 0.5, truth) < threshold, paints the
    figure's matte at that frame (write_key(t, mask): a key file the graph reads) and goes on from there.
    Returns {"corrections": [frames], "j": [per frame, after any key]}."""
    corrections, js = [], []
    for t in frames:
        j = metrics.jaccard(full_alpha(graph.value(port, t, cache=cache)) > 0.5, truth_mask(t))
        if j < threshold and t != frames[0]:
            write_key(t, truth_mask(t))
            corrections.append(t)
            j = metrics.jaccard(full_alpha(graph.value(port, t, cache=cache)) > 0.5, truth_mask(t))
        js.append(j)
    return {"corrections": corrections, "j": js}
