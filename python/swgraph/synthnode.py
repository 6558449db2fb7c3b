"""Synth: the synthetic dancer scenes (synth.py) as a source node, and
`swgraph synth`, which writes a clip with its ground truth."""
import functools
import json
import os

import numpy as np

from . import synth
from .errors import GraphError
from .pynode import register_node

DEPTH_CHANNELS = ["background.Z", "figure.Z", "occluder.Z"]  # 0 where a layer has no surface


@functools.lru_cache(maxsize=4)
def scene(preset, seed):
    return synth.Scene(preset, seed)


@register_node
class Synth:
    doc = "A synthetic dancer scene with exact ground truth (presets: " + ", ".join(synth.PRESETS) + ")"
    version = 1
    disk_cache = False  # re-rendering a frame (~50 ms) is cheaper than loading its five layers
    outputs = [("image", "Image", "the frame: linear RGB with sensor noise"),
               ("alpha", "Image", "ground-truth soft matte of the visible figure (A)"),
               ("background", "Image", "ground-truth clean background plate in this frame (RGB)"),
               ("depth", "Image", "per-layer depth: " + ", ".join(DEPTH_CHANNELS)),
               ("camera", "Transform", "ground-truth background motion: this frame's pixels -> frame 0's")]
    params = [("preset", "choice", "astaire", "scene preset", list(synth.PRESETS)),
              ("seed", "int", 0, "random seed of textures and motion"),
              ("view", "choice", "camera", "the real camera, or a virtual one (exact, noise-free renders for "
               "judging novel views): " + ", ".join(f"{v.name} {v.translation}" for v in synth.VIEWS.values()),
               ["camera"] + list(synth.VIEWS))]

    def compute(self, ctx):
        s = scene(ctx.param("preset"), ctx.param("seed"))
        r = s.render(ctx.frame)
        if ctx.param("view") != "camera":
            v = s.render_view(ctx.frame, ctx.param("view"), rendered=r)
            r = dict(r, image=v["image"], alpha=v["alpha"], depth=v["depth"])
        depth = np.nan_to_num(r["depth"], posinf=0.0)
        return {"image": swimage(r["image"], ["R", "G", "B"]),
                "alpha": swimage(r["alpha"][..., None], ["A"]),
                "background": swimage(r["background"], ["R", "G", "B"]),
                "depth": swimage(depth, DEPTH_CHANNELS),
                "camera": {"matrix": r["truth"].to_frame0, "model": s.p.camera}}


@functools.lru_cache(maxsize=4)
def scene3d(preset, seed, width, height):
    from . import synth3d
    return synth3d.scene(preset, width=width, height=height, seed=seed)


@register_node
class Scene3D:
    doc = ("A synthetic static 3-D scene of textured planes in layers (synth3d presets: room, box, planes, planar): each "
           "layer alone from the reference camera, and the exact view from the camera param, for judging novel views")
    version = 1
    disk_cache = False
    frame_free = True  # a static scene: one render for every frame
    outputs = [("layer0", "Image", "layer 0 alone (the background): R G B A Z L"),
               ("layer1", "Image", "layer 1 alone (the middle objects; empty in one-layer presets)"),
               ("layer2", "Image", "layer 2 alone (the near objects; empty in one-layer presets)"),
               ("view", "Image", "every layer seen from `camera`, exactly: R G B A Z L")]
    params = [("preset", "choice", "room", "scene preset", ["room", "box", "planes", "planar"]),
              ("seed", "int", 0, "texture seed"),
              ("width", "int", 854, "px"), ("height", "int", 480, "px"),
              ("camera", "floats", [0.0] * 6, "the view's camera: tx ty tz, tilt pan roll (degrees)")]

    def compute(self, ctx):
        for side in ("width", "height"):
            if not 16 <= ctx.param(side) <= 1 << 14:
                raise GraphError(f"{side} must be 16 to 16384 px", port=side, frame=ctx.frame)
        s = scene3d(ctx.param("preset"), ctx.param("seed"), ctx.param("width"), ctx.param("height"))
        ch = ["R", "G", "B", "A", "Z", "L"]
        out = {f"layer{i}": swimage(s.layer_image([i], with_id=True), ch) for i in range(3)}
        out["view"] = swimage(s.layer_image(None, camera=tuple(ctx.param("camera")), with_id=True), ch)
        return out


def swimage(array, channels):
    from ._core import Image
    return Image(np.ascontiguousarray(array, dtype=np.float32), channels)


def ground_truth(s, frames):
    """Everything the renderer knew, per frame, as plain data."""
    sk = s.skeleton
    return {
        "preset": s.name, "seed": s.seed, "width": s.p.width, "height": s.p.height,
        "camera_model": s.p.camera, "depths": dict(zip(["background", "figure", "occluder"], s.p.depths)),
        "focal": s.p.focal, "intrinsics": s.intrinsics().tolist(),
        "views": {v.name: {"translation": list(v.translation), "rotation": np.eye(3).tolist(),
                           "intrinsics": s.intrinsics().tolist(), "files": f"view_{v.name}.####.png",
                           "layer_transfer": {layer: s.layer_transfer(z, v).tolist() for layer, z in
                                              zip(("background", "figure", "occluder"), s.p.depths)}}
                  for v in synth.VIEWS.values()},
        "skeleton": {"name": sk.name, "links": [
            {"name": l.name, "parent": (sk.links[l.parent].name if l.parent >= 0 else None),
             "length": l.length, "width": l.width, "scalable": l.scalable} for l in sk.links],
            "state": ["root_x", "root_y"] + [f"{l.name}.angle" for l in sk.links] +
                     [f"{sk.links[i].name}.scale" for i in sk.scalable]},
        "frames": {str(t): _frame_truth(s.truth(t)) for t in frames},
    }


def _frame_truth(tr):
    return {"state": tr.state.tolist(), "joints": tr.joints.tolist(), "draw_order": tr.order,
            "to_plate": tr.to_plate.tolist(), "to_frame0": tr.to_frame0.tolist(),
            "skirt": tr.skirt.tolist(), "torso_still": bool(tr.still)}


def write_clip(preset, out_dir, seed=0, frames=None, jobs=0, progress=None, views=None):
    """Render a preset to image sequences and groundtruth.json in out_dir (through the engine).
    views: names of virtual cameras to render too (default: all of synth.VIEWS)."""
    views = list(synth.VIEWS) if views is None else list(views)
    for v in views:
        if v not in synth.VIEWS:
            raise KeyError(f"unknown virtual view '{v}' (views: {', '.join(synth.VIEWS)})")
    from .graph import Graph
    s = scene(preset, seed)
    last = s.frames - 1 if frames is None else frames - 1
    out_dir = os.path.abspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    g = Graph(frames=f"0-{last}", base_dir=out_dir)
    src = g.node("Synth", "synth", preset=preset, seed=seed)
    g.node("Write", "image", image=src.image, path="image.####.png")
    g.node("Write", "alpha", image=src.alpha, path="alpha.####.png", colorspace="raw", datatype="uint16")
    g.node("Write", "background", image=src.background, path="background.####.exr")
    g.node("Write", "depth", image=src.depth, path="depth.####.exr", datatype="float")
    names = ["image", "alpha", "background", "depth"]
    for v in views:
        view = g.node("Synth", f"synth_{v}", preset=preset, seed=seed, view=v)
        g.node("Write", f"view_{v}", image=view.image, path=f"view_{v}.####.png")
        names.append(f"view_{v}")
    g.outputs = {n: n for n in names}
    report = g.run(jobs=jobs, progress=progress)
    truth = ground_truth(s, range(0, last + 1))
    tmp = os.path.join(out_dir, "groundtruth.json.tmp")
    with open(tmp, "w") as f:
        json.dump(truth, f)
    os.replace(tmp, os.path.join(out_dir, "groundtruth.json"))
    return report
