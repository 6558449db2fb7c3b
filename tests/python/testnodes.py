"""Node types for engine tests only: cheap, deterministic, and counted."""
import os

import numpy as np

import swgraph

COUNT_FILE = os.environ.get("SWGRAPH_TEST_COUNTS")


def _count(kind):
    if COUNT_FILE:  # one line per compute, appended (works across processes and threads)
        with open(COUNT_FILE, "a") as f:
            f.write(kind + "\n")


@swgraph.register_node
class TestNumber:
    doc = "value = frame * scale + bias"
    outputs = [("value", "Number", "the number")]
    params = [("scale", "float", 1.0, "per-frame slope"), ("bias", "float", 0.0, "offset")]

    def compute(self, ctx):
        _count("TestNumber")
        return {"value": ctx.frame * ctx.param("scale") + ctx.param("bias")}


@swgraph.register_node
class TestRunningSum:
    doc = "Sequential: total(t) = total(t-1) + value(t) * gain"
    sequential = True
    inputs = [("value", "Number", "added each frame")]
    outputs = [("total", "Number", "the running total")]
    params = [("gain", "float", 1.0, "factor on each value")]

    def compute(self, ctx):
        _count("TestRunningSum")
        prev = ctx.previous("total")
        value = ctx.input("value")  # absent (None) before the first frame of an offset connection
        return {"total": (prev or 0.0) + (value or 0.0) * ctx.param("gain")}


@swgraph.register_node
class TestRamp:
    doc = "An image whose pixels are value + x/width (R) and y/height (G)"
    inputs = [("value", "Number", "added to every pixel")]
    outputs = [("image", "Image", "RGBA")]
    params = [("width", "int", 64, "width"), ("height", "int", 48, "height")]

    def compute(self, ctx):
        _count("TestRamp")
        w, h = ctx.param("width"), ctx.param("height")
        v = np.float32(ctx.input("value"))
        y, x = np.mgrid[0:h, 0:w].astype(np.float32)
        img = np.stack([x / w + v, y / h + v, np.full_like(x, v), np.ones_like(x)], axis=-1)
        return {"image": img}


@swgraph.register_node
class TestWindowSum:
    doc = "Sum of its input over frames t-radius..t+radius (declares the frames it needs)"
    inputs = [("value", "Number", "summed")]
    outputs = [("sum", "Number", "the window sum")]
    params = [("radius", "int", 1, "half width")]

    def needs(self, t, params, connected):
        return [("value", f) for f in range(t - params["radius"], t + params["radius"] + 1)]

    def compute(self, ctx):
        _count("TestWindowSum")
        r = ctx.param("radius")
        vals = [ctx.input("value", f) for f in range(ctx.frame - r, ctx.frame + r + 1)]
        return {"sum": float(sum(v for v in vals if v is not None))}


def _figure_background(h, w, kind):
    """TestFigure's background (TestFigureMask tells the figure from it)."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    if kind == "textured":
        return np.stack([0.3 + 0.1 * np.sin(xx * 0.07 + 2 * k) * np.cos(yy * 0.05 - k) for k in range(3)], -1)
    return np.full((h, w, 3), 0.3)


@swgraph.register_node
class TestFigure:
    doc = "A figure of a skeleton moving at known speeds over a background, for Track's hard cases"
    version = 2
    outputs = [("image", "Image", "RGB"), ("pose", "Floats", "the true pose")]
    params = [("skeleton", "string", "upper_body", "skeleton name"),
              ("texture", "choice", "textured", "link appearance", ["textured", "uniform", "none"]),
              ("background", "choice", "textured", "background", ["textured", "flat"]),
              ("shift", "floats", [0.0, 0.0], "root motion, px per frame"),
              ("spin", "float", 0.02, "arm angle change, radians per frame"),
              ("grow", "float", 0.0, "torso scale change per frame"),
              ("jump", "int", -1, "from this frame on the figure is 25 px further right"),
              ("gain", "float", 1.0, "image gain (saturates above 1)"),
              ("width", "int", 320, "width"), ("height", "int", 320, "height")]

    def compute(self, ctx):
        from swgraph.skeleton import Skeleton
        sk = Skeleton.load(ctx.param("skeleton"))
        t, w, h = ctx.frame, ctx.param("width"), ctx.param("height")
        state = sk.rest_state(w / 2, h * 0.75)
        dx, dy = ctx.param("shift")
        state[0] += dx * t + (25 if 0 <= ctx.param("jump") <= t else 0)
        state[1] += dy * t
        for i, l in enumerate(sk.links):
            if "arm" in l.name:  # arms held out from the body (by 45 degrees more than at rest)
                side = 1 if l.name.startswith("l_") else -1
                state[2 + i] += (-0.8 * side if "upper" in l.name else 0.0) + ctx.param("spin") * t * (1 if "upper" in l.name else -0.5)
        state[2 + len(sk.links)] += ctx.param("grow") * t
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
        img = _figure_background(h, w, ctx.param("background"))
        joints, dirs, lengths = sk.forward(state)
        if ctx.param("texture") != "none":
            for i, l in enumerate(sk.links):
                d = np.array([np.cos(dirs[i]), np.sin(dirs[i])])
                rel = np.stack([xx - joints[i][0], yy - joints[i][1]], -1)
                along = rel @ d
                across = rel @ np.array([-d[1], d[0]])
                u = np.clip(along / lengths[i], 0, 1)
                dist = np.hypot(along - u * lengths[i], across)
                inside = dist < l.width / 2
                for k in range(3):
                    if ctx.param("texture") == "textured":  # moves with the link, stretches with its length
                        c = 0.55 + 0.25 * np.sin(u * (9 + 2 * i) + k * 2.1) * np.cos(across * 0.35 + i + k)
                    else:
                        c = np.full_like(u, 0.8)
                    img[..., k] = np.where(inside, c, img[..., k])
        img = np.minimum(img * ctx.param("gain"), 1.0)
        return {"image": img.astype(np.float32), "pose": sk.joint_positions(state).reshape(-1)}


@swgraph.register_node
class TestFigureMask:
    doc = "TestFigure's figure as a mask: where the image differs from its background"
    inputs = [("image", "Image", "a TestFigure image")]
    outputs = [("matte", "Image", "A")]
    params = [("background", "choice", "textured", "TestFigure's background", ["textured", "flat"])]

    def compute(self, ctx):
        im = ctx.input("image").pixels[..., :3]
        bg = _figure_background(im.shape[0], im.shape[1], ctx.param("background"))
        return {"matte": (np.abs(im - bg).max(-1) > 1e-3).astype(np.float32)[..., None]}


# Arrays a test made, served by TestPlanes under a key (one key per test: the key is what is hashed).
PLANES = {}


@swgraph.register_node
class TestPlanes:
    doc = "Images a test put in testnodes.PLANES[key]: each output is (array, channels) or absent"
    version = 1
    disk_cache = False
    outputs = [("image", "Image", "RGB"), ("background", "Image", "RGBA"), ("matte", "Image", "A"),
               ("truth", "Image", "A")]
    params = [("key", "string", "", "PLANES key")]

    def compute(self, ctx):
        from swgraph.synthnode import swimage
        planes = PLANES[ctx.param("key")]
        return {port: swimage(a, channels) for port, (a, channels) in planes.items()}


@swgraph.register_node
class TestTransform:
    doc = "A translation by (dx, dy) px"
    version = 1
    outputs = [("transform", "Transform", "the translation")]
    params = [("dx", "float", 0.0, "x shift"), ("dy", "float", 0.0, "y shift")]

    def compute(self, ctx):
        return {"transform": {"matrix": [1, 0, ctx.param("dx"), 0, 1, ctx.param("dy"), 0, 0, 1],
                              "model": "translation"}}


@swgraph.register_node
class TestSlidingSquare:
    doc = "A static textured background with a square sliding across it (no mask says where)"
    version = 1
    disk_cache = False
    outputs = [("image", "Image", "RGB"), ("background", "Image", "RGB"), ("square", "Image", "A")]
    params = [("speed", "float", 10.0, "px per frame")]

    def compute(self, ctx):
        from swgraph.synthnode import swimage
        h, w = 80, 200
        y, x = np.mgrid[0:h, 0:w].astype(np.float32)
        bg = np.stack([0.3 + 0.1 * np.sin(x / 5), 0.3 + 0.1 * np.cos(y / 4), 0.3 + 0.05 * np.sin((x + y) / 7)], -1)
        x0 = 20 + ctx.param("speed") * ctx.frame
        square = ((x >= x0) & (x < x0 + 20) & (y >= 30) & (y < 50)).astype(np.float32)
        image = square[..., None] * np.array([0.9, 0.1, 0.1], np.float32) + (1 - square[..., None]) * bg
        return {"image": swimage(image, ["R", "G", "B"]), "background": swimage(bg, ["R", "G", "B"]),
                "square": swimage(square[..., None], ["A"])}


@swgraph.register_node
class TestPassCount:
    doc = "out = 1 + its own out from the coupled group's previous pass over this frame (1 on the first pass)"
    inputs = [("other", "Number", "read, not used (closes the loop)", True)]
    outputs = [("out", "Number", "the passes so far")]

    def compute(self, ctx):
        ctx.input("other")
        before = ctx.previous_pass("out")
        return {"out": (before or 0.0) + 1.0}


@swgraph.register_node
class TestSparePass:
    doc = "out = 1 + other (0 without); spare = 10 out, made only where it is wanted; seen: 1 before a later pass"
    inputs = [("other", "Number", "the group's other member", True)]
    outputs = [("out", "Number", ""), ("spare", "Number", ""), ("seen", "Number", "")]

    passes = []  # (frame, later_pass_follows, spare wanted) of every compute, for the tests to read

    def compute(self, ctx):
        out = 1.0 + (ctx.input("other") or 0.0)
        TestSparePass.passes.append((ctx.frame, ctx.later_pass_follows(), ctx.wanted("spare")))
        result = {"out": out, "seen": 1.0 if ctx.later_pass_follows() else 0.0}
        if ctx.wanted("spare"):
            result["spare"] = 10 * out
        return result
