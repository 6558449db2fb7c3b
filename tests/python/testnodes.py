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
