"""`swgraph eval RUN_OUTPUT GROUND_TRUTH`: score what a run wrote against ground truth.

RUN_OUTPUT is a folder of written sequences (name.####.ext; Write's output) and, for
non-image outputs, JSON files {frame: value}. Each output is scored by its kind, read
from its name:
  *matte*, *alpha*, *mask*   mattes: J and F (at alpha 0.5), SAD and MSE against soft ground truth
  *background*, *plate*      the clean background: PSNR and SSIM
  camera*.json               3x3 transforms to frame 0: mean corner error (px)
  pose*.json                 joint positions (links x 2 x 2): mean joint error (px), PCK@10px
GROUND_TRUTH is a clip written by `swgraph synth` (it holds groundtruth.json) or a
DAVIS annotation folder (NNNNN.png masks, frame n = file n).
"""
import json
import os
import re

import numpy as np

from . import metrics
from .errors import GraphError

_SEQUENCE = re.compile(r"^(?P<name>.+?)\.(?P<frame>\d+)\.(?P<ext>png|exr|jpg|jpeg|tif|tiff)$", re.IGNORECASE)


def sequences(folder):
    """name -> {frame: path} for every numbered image sequence in a folder."""
    found = {}
    for f in sorted(os.listdir(folder)):
        m = _SEQUENCE.match(f)
        if m:
            found.setdefault(m.group("name"), {})[int(m.group("frame"))] = os.path.join(folder, f)
    return found


def read_linear(path):
    """An image file as float32 H x W x C over its display window, values as stored (8/16-bit
    scaled to [0, 1], no colour conversion), read by the same Read node a graph uses."""
    from .graph import Graph
    g = Graph(frames="0-0", base_dir=os.path.dirname(os.path.abspath(path)))
    g.node("Read", "r", path=os.path.basename(path), colorspace="raw")
    try:
        img = g.value("r.image", 0).full()
    except GraphError as e:
        raise GraphError(f"cannot read {path}: {e.message}") from None
    return img[..., 0] if img.shape[2] == 1 else img


def _kind(name):
    low = name.lower()
    if any(k in low for k in ("matte", "alpha", "mask")):
        return "matte"
    if "background" in low or "plate" in low:
        return "background"
    if low.startswith("camera"):
        return "camera"
    if low.startswith("pose"):
        return "pose"
    return None


class GroundTruth:
    def __init__(self, folder):
        self.folder = folder
        truth_file = os.path.join(folder, "groundtruth.json")
        if os.path.exists(truth_file):
            with open(truth_file) as f:
                self.truth = json.load(f)
            self.kind = "synthetic"
            seqs = sequences(folder)
            self.alpha = seqs.get("alpha", {})
            self.background = seqs.get("background", {})
        else:
            masks = {int(os.path.splitext(f)[0]): os.path.join(folder, f)
                     for f in os.listdir(folder) if re.match(r"^\d+\.png$", f)}
            if not masks:
                raise GraphError(f"{folder} holds neither groundtruth.json (a `swgraph synth` clip) "
                                 "nor DAVIS annotations (NNNNN.png)")
            self.kind = "davis"
            self.truth = None
            self.alpha = masks
            self.background = {}

    def matte(self, frame):
        path = self.alpha.get(frame)
        if path is None:
            return None
        a = read_linear(path)
        a = a[..., 0] if a.ndim == 3 else a
        return (a > 0).astype(np.float32) if self.kind == "davis" else a


def _matte_channel(img):
    if img.ndim == 2:
        return img
    return img[..., 3] if img.shape[2] == 4 else img[..., 0]


def evaluate(run_folder, truth_folder):
    """{output name: {"kind", "frames", "metrics": {name: mean}, "per_frame": {name: {frame: value}}}}"""
    if not os.path.isdir(run_folder):
        raise GraphError(f"no run output folder {run_folder}")
    if not os.path.isdir(truth_folder):
        raise GraphError(f"no ground-truth folder {truth_folder}")
    gt = GroundTruth(truth_folder)
    results = {}
    for name, frames in sequences(run_folder).items():
        kind = _kind(name)
        if kind == "matte":
            results[name] = _score(frames, lambda f, p: _score_matte(gt, f, p))
        elif kind == "background" and gt.background:
            results[name] = _score(frames, lambda f, p: _score_background(gt, f, p))
        if name in results:
            results[name]["kind"] = kind
    for f in sorted(os.listdir(run_folder)):
        if not f.endswith(".json") or gt.truth is None:
            continue
        kind = _kind(f)
        with open(os.path.join(run_folder, f)) as fh:
            values = {int(k): v for k, v in json.load(fh).items()}
        if kind == "camera":
            w, h = gt.truth["width"], gt.truth["height"]
            per = {t: metrics.corner_error(np.array(v), np.array(gt.truth["frames"][str(t)]["to_frame0"]), w, h)
                   for t, v in values.items() if str(t) in gt.truth["frames"]}
            results[f] = _summary({"corner_error_px": per}, "camera")
        elif kind == "pose":
            per_err, per_pck = {}, {}
            for t, v in values.items():
                if str(t) not in gt.truth["frames"]:
                    continue
                pred = np.asarray(v, dtype=np.float64).reshape(-1, 2)
                true = np.asarray(gt.truth["frames"][str(t)]["joints"], dtype=np.float64).reshape(-1, 2)
                per_err[t] = metrics.joint_error(pred, true)
                per_pck[t] = metrics.pck(pred, true, 10.0)
            results[f] = _summary({"joint_error_px": per_err, "pck@10px": per_pck}, "pose")
    return results


def _score(frames, fn):
    per = {}
    for t, path in sorted(frames.items()):
        scores = fn(t, path)
        if scores is None:
            continue
        for k, v in scores.items():
            per.setdefault(k, {})[t] = v
    return _summary(per, None)


def _summary(per, kind):
    out = {"kind": kind, "frames": len(next(iter(per.values()), {})),
           "metrics": {k: float(np.mean(list(v.values()))) if v else float("nan") for k, v in per.items()},
           "per_frame": {k: {str(t): float(x) for t, x in v.items()} for k, v in per.items()}}
    return out


def _score_matte(gt, t, path):
    true = gt.matte(t)
    if true is None:
        return None
    pred = _matte_channel(read_linear(path))
    if pred.shape != true.shape:
        raise GraphError(f"{path} is {pred.shape[1]}x{pred.shape[0]} but the ground truth is "
                         f"{true.shape[1]}x{true.shape[0]}")
    scores = {"J": metrics.jaccard(pred >= 0.5, true >= 0.5), "F": metrics.boundary_f(pred >= 0.5, true >= 0.5)}
    if gt.kind == "synthetic":
        pred = np.clip(pred, 0.0, 1.0)
        scores["SAD"] = metrics.sad(pred, true)
        scores["MSE"] = metrics.mse(pred, true)
    return scores


def _score_background(gt, t, path):
    if t not in gt.background:
        return None
    pred = read_linear(path)[..., :3]
    true = read_linear(gt.background[t])[..., :3]
    return {"PSNR": metrics.psnr(np.clip(pred, 0, 1), np.clip(true, 0, 1)),
            "SSIM": metrics.ssim(np.clip(pred, 0, 1), np.clip(true, 0, 1))}


def format_table(results):
    lines = [f"{'output':28s} {'kind':10s} {'frames':>6s}  metrics (mean over frames)"]
    for name, r in sorted(results.items()):
        m = "  ".join(f"{k} {v:.4f}" for k, v in r["metrics"].items())
        lines.append(f"{name:28s} {str(r['kind']):10s} {r['frames']:6d}  {m}")
    return "\n".join(lines)
