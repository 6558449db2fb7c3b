"""`python -m swgraph.bench io`: Read and Write beside OpenCV on the same frames, ms per frame.

The frames are made here (the synthetic astaire scene, 854 x 480, as 8-bit sRGB JPEG and PNG and its matte as an
8-bit PNG), so the table needs no data set. Each node is timed inside a graph run (its own compute, inputs
excluded, one job, a fresh memory cache each run); OpenCV is timed doing the same job from the same files or
values, as a user would write it with cv2 and numpy: the sRGB decode by a 256-entry table, the encode by
numpy's power (python/swgraph/srgb.py)."""
import datetime
import os
import platform
import shutil
import statistics
import tempfile
import time

import numpy as np

from . import _core, provenance
from .graph import Graph
from . import srgb
from .pynode import register_node


@register_node
class BenchMatte:
    doc = "bench io: an 8-bit PNG as a matte (A), for Write's matte case"
    outputs = [("image", "Image", "the matte (A)")]
    params = [("path", "string", "", "the PNG, #### for the frame")]
    disk_cache = False

    def compute(self, ctx):
        import cv2
        path = ctx.param("path").replace("####", f"{ctx.frame:04d}")
        a = cv2.imread(path, cv2.IMREAD_UNCHANGED).astype(np.float32) / 255.0
        return {"image": _core.Image(np.ascontiguousarray(a[..., None]), ["A"], a.shape[1], a.shape[0], 0, 0)}


def _node_ms(build, node, frames, repeats):
    """Median ms per frame of `node`'s own compute in a graph that `build(g, k)` makes for run k, cold each run
    (run k reads its own copy of the frames, so that no run finds the one before's encodes in Write's memory)."""
    runs = []
    for k in range(repeats):
        g = Graph(frames=f"0-{frames - 1}")
        build(g, k)
        report = g.run(nodes=[node], jobs=1, cache=_core.Cache("", 4 << 30))
        runs.append(1000 * report["nodes"][node]["seconds"] / frames)
    return statistics.median(runs)


def _cv_ms(job, frames, repeats):
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for t in range(frames):
            job(t)
        runs.append(1000 * (time.perf_counter() - t0) / frames)
    return statistics.median(runs)


def bench_io(args):
    os.environ["OPENCV_IO_ENABLE_OPENEXR"] = "1"  # pip's OpenCV writes EXR only when asked
    import cv2
    from .synth import Scene
    n, repeats = args.frames, args.repeats
    root = tempfile.mkdtemp(prefix="swgraph-bench-io-")
    try:
        scene = Scene("astaire")
        linear, mattes, mattes_float = [], [], []
        for t in range(n):
            r = scene.render(t)
            linear.append(np.ascontiguousarray(r["image"]))
            mattes_float.append(np.ascontiguousarray(r["alpha"], np.float32))  # what Write is given
            mattes.append(np.round(np.clip(r["alpha"], 0, 1) * 255).astype(np.uint8))
            bgr8 = np.round(srgb.encode(r["image"])[..., ::-1] * 255).astype(np.uint8)
            for k in range(repeats):  # run k's copy: one pixel differs
                bgr8[0, 0, 0], matte = k, mattes[-1].copy()
                matte[0, 0] = k
                cv2.imwrite(os.path.join(root, f"plate.r{k}.{t:04d}.jpg"), bgr8, [cv2.IMWRITE_JPEG_QUALITY, 95])
                cv2.imwrite(os.path.join(root, f"plate.r{k}.{t:04d}.png"), bgr8)
                cv2.imwrite(os.path.join(root, f"matte.r{k}.{t:04d}.png"), matte)
        out = os.path.join(root, "out")
        os.makedirs(out)
        p = lambda name: os.path.join(root, name)  # noqa: E731
        # The decode table a cv2 user would make (sRGB is exact per 8-bit code) and the frames as 8-bit BGR.
        codes = np.arange(256) / 255.0
        decode = srgb.decode(codes).astype(np.float32)

        def cv_read_jpeg(t):
            bgr = cv2.imread(p(f"plate.r0.{t:04d}.jpg"), cv2.IMREAD_COLOR)
            return decode[cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)]

        def cv_write(ext, params):
            def job(t):
                bgr8 = np.round(srgb.encode(linear[t])[..., ::-1] * 255).astype(np.uint8)
                cv2.imwrite(os.path.join(out, f"cv.{t:04d}{ext}"), bgr8, params)
            return job

        def cv_exr(compression):
            def job(t):
                cv2.imwrite(os.path.join(out, f"cv.{t:04d}.exr"), np.ascontiguousarray(linear[t][..., ::-1]),
                            [cv2.IMWRITE_EXR_TYPE, cv2.IMWRITE_EXR_TYPE_HALF, cv2.IMWRITE_EXR_COMPRESSION, compression])
            return job

        def read(name, **kw):  # name: "plate.{k}.####.jpg", {k} run k's copy
            def build(g, k):
                return g.node("Read", "r", path=p(name.format(k=f"r{k}")), **kw)
            return build

        def write(path, source="plate.{k}.####.png", **kw):
            def build(g, k):
                src = read(source)(g, k)
                g.node("Write", "w", image=src.image, path=os.path.join(out, path), **kw)
            return build

        def write_matte(g, k):
            m = g.node("BenchMatte", "m", path=p(f"matte.r{k}.####.png"))
            g.node("Write", "w", image=m.image, path=os.path.join(out, "m.####.png"))

        rows = [
            ("Read a JPEG (sRGB) to linear float RGB",
             _node_ms(read("plate.{k}.####.jpg"), "r", n, repeats),
             _cv_ms(cv_read_jpeg, n, repeats), "cv2.imread, cvtColor, a 256-entry decode table"),
            ("Read an 8-bit PNG matte as it is (colorspace raw)",
             _node_ms(read("matte.{k}.####.png", colorspace="raw"), "r", n, repeats),
             _cv_ms(lambda t: cv2.imread(p(f"matte.r0.{t:04d}.png"), cv2.IMREAD_UNCHANGED).astype(np.float32) / 255,
                    n, repeats), "cv2.imread, / 255"),
            ("Write linear RGB as an 8-bit sRGB PNG", _node_ms(write("w.####.png"), "w", n, repeats),
             _cv_ms(cv_write(".png", []), n, repeats), "numpy sRGB encode, cv2.imwrite (its defaults)"),
            ("Write linear RGB as an sRGB JPEG", _node_ms(write("w.####.jpg"), "w", n, repeats),
             _cv_ms(cv_write(".jpg", [cv2.IMWRITE_JPEG_QUALITY, 95]), n, repeats),
             "numpy sRGB encode, cv2.imwrite quality 95"),
            ("Write a matte (A) as an 8-bit PNG", _node_ms(write_matte, "w", n, repeats),
             _cv_ms(lambda t: cv2.imwrite(os.path.join(out, f"cvm.{t:04d}.png"),
                                          np.round(np.clip(mattes_float[t], 0, 1) * 255).astype(np.uint8)), n, repeats),
             "numpy float -> 8-bit, cv2.imwrite"),
            ("Write linear RGB as a half-float EXR (piz, the default)", _node_ms(write("w.####.exr"), "w", n, repeats),
             _cv_ms(cv_exr(cv2.IMWRITE_EXR_COMPRESSION_PIZ), n, repeats), "cv2.imwrite, half, PIZ"),
            ("Write linear RGB as a half-float EXR (zip)",
             _node_ms(write("w.####.exr", compression="zip"), "w", n, repeats),
             _cv_ms(cv_exr(cv2.IMWRITE_EXR_COMPRESSION_ZIP), n, repeats), "cv2.imwrite, half, ZIP"),
        ]
    finally:
        shutil.rmtree(root, ignore_errors=True)
    commit = provenance.commit()
    lines = ["# Read and Write beside OpenCV", "",
             f"`python -m swgraph.bench io --frames {n} --repeats {repeats}` ({datetime.date.today()}, "
             f"{platform.machine()}, {os.cpu_count()} cores, commit {commit}; synthetic astaire frames, 854 x 480; "
             f"ms per frame, median of {repeats} runs)", "",
             "| job | swgraph node | OpenCV | OpenCV does |", "|---|---:|---:|---|"]
    for job, ours, theirs, how in rows:
        lines.append(f"| {job} | {ours:.1f} | {'' if theirs is None else f'{theirs:.1f}'} | {how} |")
    provenance.publish(lines, args.markdown)
    return 0
