"""Benchmarks: `python -m swgraph.bench engine` (medians of several runs, side by side
with a plain OpenCV/numpy script doing the same work without the framework)."""
import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

from . import _core
from .graph import Graph
from .graphfile import load
from .srgb import encode as srgb_encode

# Luminance of linear RGB, Rec. 709 primaries (the C++ side: nodes/common/color.h).
REC709_LUMINANCE = np.array([0.2126, 0.7152, 0.0722], np.float32)

ENGINE_GRAPH = """\
frames: 0-{last}
nodes:
  background: {{type: CheckerBoard, width: {w}, height: {h}, size: 40, velocity: [-3, 0],
               color0: [0.04, 0.05, 0.06, 1], color1: [0.30, 0.28, 0.25, 1]}}
  figure:     {{type: CheckerBoard, width: {w}, height: {h}, size: 12, box: [300, 120, 420, 400],
               velocity: [1.5, 0], color0: [0.6, 0.1, 0.08, 1], color1: [0.9, 0.7, 0.2, 1]}}
  comp:       {{type: Over, A: figure.image, B: background.image}}
  write_exr:  {{type: Write, image: comp.image, path: out/comp.####.exr}}
  write_png:  {{type: Write, image: comp.image, path: out/comp.####.png}}
outputs: [write_exr, write_png]
"""


def checker(w, h, size, c0, c1, dx, dy, box=None):
    x0, y0, x1, y1 = (0, 0, w, h) if box is None else (int(np.floor(box[0] + dx)), int(np.floor(box[1] + dy)),
                                                       int(np.floor(box[2] + dx)), int(np.floor(box[3] + dy)))
    ys, xs = np.mgrid[y0:y1, x0:x1]
    odd = ((np.floor((xs + 0.5 - dx) / size) + np.floor((ys + 0.5 - dy) / size)).astype(np.int64) & 1).astype(bool)
    out = np.zeros((h, w, 4), np.float32)
    out[y0:y1, x0:x1] = np.where(odd[..., None], np.float32(c1), np.float32(c0))
    return out


def baseline_opencv(directory, frames, w, h):
    """The same images made by a plain script: numpy for pixels, OpenCV to write EXR (half) and PNG."""
    os.environ["OPENCV_IO_ENABLE_OPENEXR"] = "1"  # pip's OpenCV reads and writes EXR only when asked
    import cv2
    os.makedirs(directory, exist_ok=True)
    for t in range(frames):
        bg = checker(w, h, 40, [0.04, 0.05, 0.06, 1], [0.30, 0.28, 0.25, 1], -3 * t, 0)
        fg = checker(w, h, 12, [0.6, 0.1, 0.08, 1], [0.9, 0.7, 0.2, 1], 1.5 * t, 0, box=(300, 120, 420, 400))
        comp = fg + bg * (1 - fg[..., 3:4])
        rgb = np.clip(comp[..., :3] / np.maximum(comp[..., 3:4], 1e-12), 0, 1)
        srgb = srgb_encode(rgb)
        rgba = np.concatenate([srgb, comp[..., 3:4]], axis=-1)
        cv2.imwrite(os.path.join(directory, f"comp.{t:04d}.exr"), cv2.cvtColor(comp, cv2.COLOR_RGBA2BGRA),
                    [cv2.IMWRITE_EXR_TYPE, cv2.IMWRITE_EXR_TYPE_HALF])
        cv2.imwrite(os.path.join(directory, f"comp.{t:04d}.png"),
                    cv2.cvtColor(np.round(rgba * 255).astype(np.uint8), cv2.COLOR_RGBA2BGRA))


def bench_engine(args):
    results = {"cold": [], "warm": [], "warm_cli": [], "edit": [], "baseline": []}
    counts = {}
    swgraph_cmd = os.path.join(os.path.dirname(sys.executable), "swgraph")
    for rep in range(args.repeats):
        root = tempfile.mkdtemp(prefix="swgraph-bench-")
        try:
            path = os.path.join(root, "g.yaml")
            with open(path, "w") as f:
                f.write(ENGINE_GRAPH.format(last=args.frames - 1, w=args.width, h=args.height))
            graph = load(path)
            cache = os.path.join(root, "cache")
            t0 = time.perf_counter()
            cold = graph.run(cache=cache, jobs=args.jobs)
            results["cold"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            warm = graph.run(cache=cache, jobs=args.jobs)
            results["warm"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            subprocess.run([swgraph_cmd, "run", path, "--quiet", "--cache", cache], check=True)
            results["warm_cli"].append(time.perf_counter() - t0)
            k = args.frames // 2
            graph.nodes["comp"].set("mix", 0.5, frame=k)
            t0 = time.perf_counter()
            edit = graph.run(cache=cache, jobs=args.jobs)
            results["edit"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            baseline_opencv(os.path.join(root, "baseline"), args.frames, args.width, args.height)
            results["baseline"].append(time.perf_counter() - t0)
            counts = {"cold_computed": sum(n["computed"] for n in cold["nodes"].values()),
                      "warm_computed": sum(n["computed"] for n in warm["nodes"].values()),
                      "edit_computed": {n: v["computed"] for n, v in edit["nodes"].items()},
                      "edit_key_frame": k}
        finally:
            shutil.rmtree(root, ignore_errors=True)
    med = {k: statistics.median(v) for k, v in results.items()}
    report = {"machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} cores",
              "frames": args.frames, "size": f"{args.width}x{args.height}", "repeats": args.repeats,
              "median_seconds": med, "runs": results, "counts": counts}
    n = args.frames
    print(f"engine benchmark: {n} frames at {args.width}x{args.height}, CheckerBoard x2 -> Over -> Write EXR + PNG, "
          f"median of {args.repeats} runs, {report['machine']}")
    print(f"{'case':44s} {'seconds':>8s} {'frames/s':>9s} {'vs cold':>8s}")
    rows = [("cold run (empty cache)", "cold"), ("warm re-run, same process", "warm"),
            ("warm re-run, new `swgraph run` process", "warm_cli"),
            (f"after one key at frame {n // 2} (comp.mix)", "edit"),
            ("plain numpy + cv2.imwrite script, no cache", "baseline")]
    for label, key in rows:
        print(f"{label:44s} {med[key]:8.3f} {n / med[key]:9.1f} {100 * med[key] / med['cold']:7.1f}%")
    print(f"computed (output, frame) pairs: cold {counts['cold_computed']}, warm {counts['warm_computed']}, "
          f"after the key: {counts['edit_computed']}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
    return 0


def bench_graph(args):
    """A user's graph from the command line: a cold run into an empty cache, then warm re-runs; with --markdown,
    a page with where a cold frame goes (each node's compute, ms a frame, beside the wall time) and the cache's
    size, per node."""
    import datetime
    from . import provenance
    swgraph_cmd = os.path.join(os.path.dirname(sys.executable), "swgraph")
    cold, warm, engine_warm, sizes, node_stats = [], [], [], [], []
    for rep in range(args.repeats):
        cache = tempfile.mkdtemp(prefix="swgraph-bench-cache-")
        stats = os.path.join(cache, "stats.json")
        try:
            t0 = time.perf_counter()
            subprocess.run([swgraph_cmd, "run", args.graph, "--quiet", "--cache", cache, "--stats", stats], check=True)
            cold.append(time.perf_counter() - t0)
            with open(stats) as f:
                node_stats.append(json.load(f)["nodes"])
            sizes.append(sum(os.path.getsize(os.path.join(d, n)) for d, _, files in os.walk(cache) for n in files))
            t0 = time.perf_counter()
            subprocess.run([swgraph_cmd, "run", args.graph, "--quiet", "--cache", cache, "--stats", stats], check=True)
            warm.append(time.perf_counter() - t0)
            with open(stats) as f:
                s = json.load(f)
            assert all(n["computed"] == 0 for n in s["nodes"].values()), "a warm run computed something"
            engine_warm.append(s["seconds"])
        finally:
            shutil.rmtree(cache, ignore_errors=True)
    t0 = time.perf_counter()
    subprocess.run([swgraph_cmd, "nodes"], check=True, stdout=subprocess.DEVNULL)
    startup = time.perf_counter() - t0
    c, w, e = statistics.median(cold), statistics.median(warm), statistics.median(engine_warm)
    print(f"graph benchmark: {args.graph}, `swgraph run` in a new process each time, median of {args.repeats}, "
          f"{platform.machine()}, {os.cpu_count()} cores")
    print(f"cold run (empty cache)        {c:8.2f} s")
    print(f"warm re-run (computes nothing) {w:7.2f} s  = {100 * w / c:.1f}% of cold; of which the engine "
          f"{e:.3f} s and starting Python with the module's libraries {startup:.2f} s (`swgraph nodes`)")
    if args.markdown:
        from .graphfile import load
        g = load(args.graph)
        g.resolve_range()
        frames = g.range[1] - g.range[0] + 1
        names = sorted(node_stats[0], key=lambda n: -statistics.median(r[n]["seconds"] for r in node_stats))
        node_sum = sum(statistics.median(r[n]["seconds"] for r in node_stats) for n in names)
        lines = [f"# The graph {os.path.basename(args.graph)}, end to end", "",
                 f"`python -m swgraph.bench graph {args.graph} --repeats {args.repeats} --markdown {args.markdown}` "
                 f"({datetime.date.today()}, {platform.machine()}, {os.cpu_count()} cores, commit "
                 f"{provenance.commit()}; each run a new `swgraph run` process, {frames} frames; medians of "
                 f"{args.repeats})", "",
                 "| run | seconds | frames/s |", "|---|---:|---:|",
                 f"| cold, an empty cache | {c:.2f} | {frames / c:.2f} |",
                 f"| warm re-run (computes nothing; the engine {e:.3f} s, starting Python {startup:.2f} s) | {w:.2f} | |",
                 "", f"Where a cold frame goes: each node's own compute (its inputs' waits excluded), ms a frame; "
                 f"their sum is {1000 * node_sum / frames:.0f} ms a frame of the two cores' time against "
                 f"{1000 * c / frames:.0f} ms a frame of wall time. The cache: {statistics.median(sizes) / 1e9:.2f} GB "
                 "on disk; each node's share is what it sent there, before compression.", "",
                 "| node | ms a frame | MB sent to the disk cache |", "|---|---:|---:|"]
        for n in names:
            ms = 1000 * statistics.median(r[n]["seconds"] for r in node_stats) / frames
            mb = statistics.median(r[n].get("cache_bytes", 0) for r in node_stats) / 1e6
            lines.append(f"| {n} | {ms:.1f} | {mb:.0f} |")
        with open(args.markdown, "w") as f:
            f.write("\n".join(lines) + "\n")
        print("\n".join(lines))
    return 0


def _ecc_pyramid(cv2, template, image, mask, motion, levels, warp):
    """cv2.findTransformECC coarse to fine (its own Gaussian pyramid), as a user would wrap it."""
    tp, ip, mp = [template], [image], [mask]
    for _ in range(levels - 1):
        tp.append(cv2.pyrDown(tp[-1]))
        ip.append(cv2.pyrDown(ip[-1]))
        mp.append(cv2.resize(cv2.erode(mp[-1], None), (ip[-1].shape[1], ip[-1].shape[0]),
                             interpolation=cv2.INTER_NEAREST))
    scale = np.diag([0.5 ** (levels - 1), 0.5 ** (levels - 1), 1.0])
    w = scale @ warp @ np.linalg.inv(scale)
    for l in range(levels - 1, -1, -1):
        w2 = (w[:2] if motion != cv2.MOTION_HOMOGRAPHY else w).astype(np.float32)
        try:
            _, w2 = cv2.findTransformECC(tp[l], ip[l], w2, motion,
                                         (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4), mp[l], 5)
        except cv2.error:
            pass  # ECC gave up at this level: keep the estimate from the level above
        w = np.vstack([w2, [0, 0, 1]]) if motion != cv2.MOTION_HOMOGRAPHY else w2.astype(np.float64)
        if l:
            up = np.diag([2.0, 2.0, 1.0])
            w = up @ w @ np.linalg.inv(up)
    return w


def bench_registerbg(args):
    """RegisterBG beside cv2.findTransformECC (with a pyramid, the same model and mask) on synthetic scenes
    with exact camera motion: mean corner error of the motion composed to frame 0, and ms per frame."""
    import cv2
    from . import metrics
    from .graph import Graph
    from .synth import Scene
    # auto/1: auto choosing its model every frame (rechoose 1) beside auto's default, which keeps a choice
    cases = [("astaire", "translation", cv2.MOTION_TRANSLATION), ("astaire", "auto", None),
             ("astaire", "auto/1", None),
             ("rotation_zoom", "affine", cv2.MOTION_AFFINE), ("rotation_zoom", "auto", None),
             ("rotation_zoom", "auto/1", None),
             ("perspective", "homography", cv2.MOTION_HOMOGRAPHY), ("perspective", "auto", None),
             ("perspective", "auto/1", None)]
    n = args.frames
    print(f"RegisterBG benchmark: {n} frames at 854x480 per scene, medians of {args.repeats} runs, "
          f"{platform.machine()}, {os.cpu_count()} cores; corner error of the motion to frame 0 (px)")
    print("RegisterBG: the node (registration + background reconstruction); alone: its registration step on ECC's "
          "inputs (the same greys and masks), ECC ms / alone ms last")
    print(f"{'scene':14s} {'model':12s} {'RegisterBG ms':>13s} {'err mean':>9s} {'err max':>8s}   "
          f"{'ECC ms':>7s} {'err mean':>9s} {'err max':>8s}   {'alone ms':>8s} {'err mean':>9s} {'err max':>8s}")
    rows = []
    for preset, model, ecc_motion in cases:
        scene = Scene(preset)
        frames = [scene.render(t) for t in range(n)]
        ours_ms, ecc_ms = [], []
        for rep in range(args.repeats):
            g = Graph(frames=f"0-{n - 1}")
            s = g.node("Synth", "s", preset=preset)
            name, _, every = model.partition("/")
            g.node("RegisterBG", "rb", image=s.image, mask=s.alpha, model=name,
                   **({"rechoose": int(every)} if every else {}))
            cache = _core.Cache("", 2 << 30)  # cold every time
            report = g.run(nodes=["rb"], jobs=1, cache=cache)
            ours_ms.append(1000 * report["nodes"]["rb"]["seconds"] / n)
        errs = [metrics.corner_error(g.value("rb.to_frame0", t, cache=cache)["matrix"], scene.truth(t).to_frame0,
                                     854, 480)
                for t in range(n)]
        ecc_err = []
        if ecc_motion is not None:
            greys = [(f["image"] @ REC709_LUMINANCE).astype(np.float32) for f in frames]
            masks = [(cv2.dilate((f["alpha"] > 0.5).astype(np.uint8),
                                 cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))) == 0).astype(np.uint8) * 255
                     for f in frames]
            for rep in range(args.repeats):
                to0, prev_w, spent, ecc_err = np.eye(3), np.eye(3), 0.0, [0.0]
                for t in range(1, n):
                    t0 = time.perf_counter()
                    w = _ecc_pyramid(cv2, greys[t - 1], greys[t], masks[t], ecc_motion, 4, prev_w)
                    spent += time.perf_counter() - t0
                    prev_w = w
                    to0 = to0 @ np.linalg.inv(w)  # ECC's warp maps the template (previous) into the input
                    ecc_err.append(metrics.corner_error(to0, scene.truth(t).to_frame0, 854, 480))
                ecc_ms.append(1000 * spent / n)
            # The registration step alone, like for like with ECC: the same greys and masks (both frames'),
            # from the previous motion, no background reconstruction.
            alone_ms, alone_err = [], [0.0]
            for rep in range(args.repeats):
                to0, prev_h, spent, alone_err = np.eye(3), np.eye(3), 0.0, [0.0]
                for t in range(1, n):
                    t0 = time.perf_counter()
                    r = _core.register_images(greys[t - 1], greys[t], masks[t - 1], masks[t], model=model,
                                              initial=prev_h.ravel().tolist())
                    spent += time.perf_counter() - t0
                    prev_h = np.asarray(r["H"]).reshape(3, 3)
                    to0 = to0 @ prev_h
                    alone_err.append(metrics.corner_error(to0, scene.truth(t).to_frame0, 854, 480))
                alone_ms.append(1000 * spent / n)
        row = {"scene": preset, "model": model, "ms": statistics.median(ours_ms), "err_mean": float(np.mean(errs)),
               "err_max": float(np.max(errs)), "models": [g.value("rb.transform", t, cache=cache)["model"] for t in range(1, n)]}
        line = f"{preset:14s} {model:12s} {row['ms']:13.1f} {row['err_mean']:9.3f} {row['err_max']:8.3f}"
        if ecc_ms:
            row.update(ecc_ms=statistics.median(ecc_ms), ecc_err_mean=float(np.mean(ecc_err)),
                       ecc_err_max=float(np.max(ecc_err)), alone_ms=statistics.median(alone_ms),
                       alone_err_mean=float(np.mean(alone_err)), alone_err_max=float(np.max(alone_err)))
            line += (f"   {row['ecc_ms']:7.1f} {row['ecc_err_mean']:9.3f} {row['ecc_err_max']:8.3f}"
                     f"   {row['alone_ms']:8.1f} {row['alone_err_mean']:9.3f} {row['alone_err_max']:8.3f}"
                     f" {row['ecc_ms'] / row['alone_ms']:6.2f}x")
        if model.startswith("auto"):
            chosen = {m: row["models"].count(m) for m in sorted(set(row["models"]))}
            line += f"   chose {chosen}"
        print(line)
        rows.append(row)
    # Speed against error: the knobs that trade one for the other, on the astaire translation case.
    print("\nspeed against error, astaire, model translation (stride: pixels skipped at full resolution; "
          "iterations: Gauss-Newton steps per level; levels: pyramid)")
    print(f"{'stride':>6s} {'iters':>5s} {'levels':>6s} {'ms/frame':>9s} {'err mean':>9s} {'err max':>8s}")
    scene = Scene("astaire")
    sweep = []
    for stride, iterations, levels in [(1, 12, 4), (2, 12, 4), (4, 12, 4), (8, 12, 4), (16, 12, 4), (8, 4, 4), (8, 12, 2), (8, 12, 5)]:
        ms = []
        for rep in range(args.repeats):
            g = Graph(frames=f"0-{n - 1}")
            s = g.node("Synth", "s", preset="astaire")
            g.node("RegisterBG", "rb", image=s.image, mask=s.alpha, model="translation", stride=stride,
                   iterations=iterations, levels=levels)
            cache = _core.Cache("", 2 << 30)  # cold every time
            ms.append(1000 * g.run(nodes=["rb"], jobs=1, cache=cache)["nodes"]["rb"]["seconds"] / n)
        errs = [metrics.corner_error(g.value("rb.to_frame0", t, cache=cache)["matrix"], scene.truth(t).to_frame0,
                                     854, 480)
                for t in range(n)]
        sweep.append({"stride": stride, "iterations": iterations, "levels": levels, "ms": statistics.median(ms),
                      "err_mean": float(np.mean(errs)), "err_max": float(np.max(errs))})
        r = sweep[-1]
        print(f"{stride:6d} {iterations:5d} {levels:6d} {r['ms']:9.1f} {r['err_mean']:9.3f} {r['err_max']:8.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"cases": rows, "sweep": sweep}, f, indent=2)
    return 0


def bench_davis(args):
    """A DAVIS background graph (nodes plate, masks, register, mosaic) scored on the real frames over
    the ground-truth background pixels: how well each registered previous frame predicts the current
    one, and how well the final mosaic, carried back into every frame, reproduces it."""
    import cv2
    from . import metrics
    graph = load(args.graph)
    first, last = graph.range
    t0 = time.perf_counter()
    report = graph.run(nodes=["mosaic"], cache=_core.Cache("", 4 << 30))
    seconds = time.perf_counter() - t0
    mosaic = graph.value("mosaic.mosaic", last)
    mx0, my0, mx1, my1 = mosaic.data_window
    reg_psnr, mos_psnr, coverage = [], [], []
    prev = None
    for t in range(first, last + 1):
        frame = graph.value("plate.image", t).pixels[..., :3]
        bg = graph.value("masks.image", t).pixels[..., 0] < 0.5
        h, w = bg.shape
        if prev is not None:
            H = np.asarray(graph.value("register.transform", t)["matrix"])  # this frame -> previous
            warped = cv2.warpPerspective(prev[0], H, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                         borderValue=(-1, -1, -1))
            wm = cv2.warpPerspective(prev[1].astype(np.uint8), H, (w, h),
                                     flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP) > 0
            use = bg & wm & (warped >= 0).all(axis=-1)
            reg_psnr.append(metrics.psnr(np.clip(warped[use], 0, 1), np.clip(frame[use], 0, 1)))
        to0 = np.asarray(graph.value("register.to_frame0", t)["matrix"])
        shift = np.array([[1, 0, -mx0], [0, 1, -my0], [0, 0, 1.0]])
        back = cv2.warpPerspective(np.ascontiguousarray(mosaic.pixels[..., :4]), shift @ to0, (w, h),
                                   flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
        use = bg & (back[..., 3] > 0.999)
        coverage.append(use.sum() / max(1, bg.sum()))
        mos_psnr.append(metrics.psnr(np.clip(back[..., :3][use], 0, 1), np.clip(frame[use], 0, 1)))
        prev = (frame, bg)
    models = [graph.value("register.transform", t)["model"] for t in range(first + 1, last + 1)]
    print(f"DAVIS background benchmark: {args.graph}, frames {first}-{last}, {platform.machine()}, "
          f"{os.cpu_count()} cores, one run ({seconds:.1f} s, "
          f"{'Track + RegisterBG' if 'track' in graph.nodes else 'RegisterBG'} "
          f"{1000 * report['nodes']['register']['seconds'] / (last - first + 1):.0f} ms/frame)")
    print(f"registered previous frame vs frame, over ground-truth background: PSNR mean {np.mean(reg_psnr):.2f} dB, "
          f"worst {np.min(reg_psnr):.2f} dB")
    print(f"final mosaic carried into each frame vs the frame, over ground-truth background it covers: "
          f"PSNR mean {np.mean(mos_psnr):.2f} dB, worst {np.min(mos_psnr):.2f} dB, coverage {np.mean(coverage):.3f}")
    print("models chosen:", {m: models.count(m) for m in sorted(set(models))})
    fallbacks = [int(graph.value("register.fallback", t)) for t in range(first, last + 1)]
    skipped = [t for t in range(first, last + 1) if graph.value("mosaic.skipped", t)]
    print("RegisterBG fallbacks (frames):", {c: [t for t, f in zip(range(first, last + 1), fallbacks) if f == c]
                                            for c in sorted(set(fallbacks) - {0})} or "none",
          "; Mosaic skipped frames:", skipped or "none")
    if "track" in graph.nodes:
        _davis_track(graph, args)
    return 0


def _davis_track(graph, args):
    """The coarse matte of a graph's Track node (started from frame 0's mask only) against the annotations,
    and the simulated user's corrections (each re-fits the skeleton to that frame's true mask, starting
    from the tracked pose)."""
    import tempfile
    from . import metrics
    from .effort import full_alpha, simulate_user
    from .skeleton import SKELETON_DIR
    first, last = graph.range
    frames = list(range(first, last + 1))
    gts = [graph.value("masks.image", t).pixels[..., 0] > 0.5 for t in frames]
    preds = [full_alpha(graph.value("track.matte", t)) > 0.5 for t in frames]
    jf = metrics.j_and_f(preds, gts)
    flagged = sum(graph.value("track.flagged", t) > 0 for t in frames)
    print(f"coarse matte (Track, first-frame mask only) vs annotations: J mean {jf['J_mean']:.3f}, "
          f"F mean {jf['F_mean']:.3f} (frame 0, fitted to its mask: J {jf['J'][0]:.3f}); "
          f"{sum(j < 0.6 for j in jf['J'])} frames with J < 0.6; {flagged} frames flagged by Track")
    if not args.effort:
        return
    node = graph.nodes["track"]
    name = node.params.get("skeleton", "full19")
    skeleton = name if os.path.exists(name) else os.path.join(SKELETON_DIR, name + ".yaml")
    size = float(node.params.get("size", 1.0))
    with tempfile.TemporaryDirectory() as tmp:
        cache = _core.Cache(tmp, 1 << 30)

        def correct_pose(t):
            current = [float(v) for v in graph.value("track.pose", t, cache=cache)]
            return _core.fit_pose_to_mask(skeleton, size, gts[t - first].astype(np.uint8), current)

        res = simulate_user(graph, "track", frames, correct_pose, lambda t: gts[t - first], cache)
    n = len(res["corrections"])
    print(f"simulated user (a correction wherever J < 0.6, the skeleton re-fitted to that frame's true mask): "
          f"{n} corrections in {len(frames)} frames = {100 * n / len(frames):.1f} per 100; then J mean "
          f"{np.mean(res['j'][1:]):.3f}; at frames {res['corrections']}")


def _person_graph(path, root, clip, sets=()):
    """The person graph file at `path` on the DAVIS-layout clip root/{JPEGImages,Annotations}/480p/clip, with
    each node.param=value of `sets`, its range the plate's files."""
    graph = load(path)
    graph.nodes["plate"].set("path", os.path.join(root, "JPEGImages", "480p", clip, "#####.jpg"))
    graph.nodes["masks"].set("path", os.path.join(root, "Annotations", "480p", clip, "#####.png"))
    for item in sets or []:
        key, value = item.split("=", 1)
        node, param = key.split(".", 1)
        graph.nodes[node].set(param, yaml.safe_load(value))
    graph.range_from_disk()
    return graph


def _matte_j(graph, port, cache, frames, gts):
    """J of the matte at `port` (> 0.5) against the true masks over every frame but the first."""
    from . import metrics
    from .effort import full_alpha
    return metrics.j_and_f([full_alpha(graph.value(port, t, cache=cache)) > 0.5 for t in frames][1:], gts[1:])["J_mean"]


def bench_person(args):
    """graphs/person.yaml (or another person graph) on DAVIS clips, scored against the annotations: every
    matte along the way beside PoseDetect's segmentation alone, Track's automatic restarts, the end-to-end
    time of its compute, and with --effort the simulated user judging the written matte."""
    import datetime
    import subprocess
    from . import metrics, provenance
    from .effort import full_alpha, simulate_user
    from .skeleton import SKELETON_DIR
    from .loaders import shared_data_path
    root = args.data or os.path.join(shared_data_path() or "../shared/data", "davis2016")
    commit = provenance.commit(os.path.dirname(os.path.abspath(args.graph)))
    out = []

    def emit(line=""):
        print(line)
        out.append(line)

    emit(f"`python -m swgraph.bench person {args.graph} --clips {args.clips}{' --effort' if args.effort else ''}{' --sizes' if args.sizes else ''}` "
          f"({datetime.date.today()}, {platform.machine()}, {os.cpu_count()} cores, commit {commit}, one run per clip, "
          f"--jobs {args.jobs}; J and F over every frame but the first, each matte > 0.5)")
    emit()
    rows = [("PoseDetect's segmentation alone", "pose.segmentation"), ("coarse (Track's capsules)", "track.matte"),
            ("Propagate: the previous frame's matte carried by the flow", "carry.matte"),
            ("MattePrior", "matte_prior.matte"), ("SplineRefine soft", "refine.matte"),
            ("SplineRefine binary (the spline's inside)", "refine.binary"),
            ("SplineRefine region (the matte opened, closed, filtered)", "refine.region")]
    shape = load(args.graph)
    rows = [r for r in rows if r[1].split(".")[0] in shape.nodes]
    written_port = str(shape.nodes["write_matte"].inputs["image"])  # the matte the graph writes
    rows = [(label + " (written: write_matte)" if port == written_port else label, port) for label, port in rows]
    written = next((label for label, port in rows if port == written_port), None)
    if written is None:
        rows.append((f"{written_port} (written: write_matte)", written_port))
        written = rows[-1][0]
    results = {}

    def clip_graph(clip):
        return _person_graph(args.graph, root, clip, args.set)

    def written_j(graph, cache, frames, gts):
        return _matte_j(graph, written_port, cache, frames, gts)

    def end_to_end(clip):
        """Wall seconds of `swgraph run` of the graph file on the clip as a user runs it: a new process, its
        outputs written, a fresh disk cache (copied beside a temporary folder's outputs, so the checkout is
        left as it was)."""
        work = tempfile.mkdtemp(prefix="swgraph-bench-person-")
        try:
            shutil.copy(args.graph, os.path.join(work, "graph.yaml"))
            cmd = [os.path.join(os.path.dirname(sys.executable), "swgraph"), "run", os.path.join(work, "graph.yaml"),
                   "--quiet", "--jobs", str(args.jobs), "--cache", os.path.join(work, "cache"),
                   "--set", "plate.path=" + os.path.join(root, "JPEGImages", "480p", clip, "#####.jpg"),
                   "--set", "masks.path=" + os.path.join(root, "Annotations", "480p", clip, "#####.png")]
            for s in args.set or []:
                cmd += ["--set", s]
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True)
            return time.perf_counter() - t0
        finally:
            shutil.rmtree(work, ignore_errors=True)

    for clip in args.clips.split(","):
        graph = clip_graph(clip)
        first, last = graph.range
        frames = list(range(first, last + 1))
        cache = _core.Cache("", 8 << 30)
        t0 = time.perf_counter()
        report = graph.run(nodes=[r[1].split(".")[0] for r in rows], cache=cache, jobs=args.jobs)
        seconds = time.perf_counter() - t0
        gts = [graph.value("masks.image", t, cache=cache).pixels[..., 0] > 0.5 for t in frames]
        res = {"frames": len(frames), "seconds": seconds, "rows": {}}
        for label, port in rows:
            jf = metrics.j_and_f([full_alpha(graph.value(port, t, cache=cache)) > 0.5 for t in frames][1:], gts[1:])
            res["rows"][label] = (jf["J_mean"], jf["F_mean"])
        res["restarts"] = int(sum(graph.value("track.auto_restart", t, cache=cache) > 0 for t in frames))
        res["flagged"] = int(sum(graph.value("track.flagged", t, cache=cache) > 0 for t in frames))
        res["detected"] = int(sum(graph.value("pose.confidence", t, cache=cache) > 0 for t in frames))
        res["size"] = graph.value("track.figure_size", first, cache=cache)
        res["ms"] = {n: 1000 * v["seconds"] / len(frames) for n, v in report["nodes"].items() if v["computed"]}
        res["end_to_end"] = end_to_end(clip)
        if args.sizes:
            # The written matte with Track's size set to 0.9 and 1.1 of the auto estimate.
            res["sizes"] = {}
            for factor in (0.9, 1.1):
                g = clip_graph(clip)
                g.nodes["track"].set("size", round(factor * res["size"], 3))
                c = _core.Cache("", 8 << 30)
                g.run(nodes=[written_port.split(".")[0]], cache=c, jobs=args.jobs)
                res["sizes"][factor] = written_j(g, c, frames, gts)
            res["sizes"][1.0] = res["rows"][written][0]
        if args.effort:
            node = graph.nodes["track"]
            name = node.params.get("skeleton", "full19")
            skeleton = name if os.path.exists(name) else os.path.join(SKELETON_DIR, name + ".yaml")

            def correct_pose(t):
                current = [float(v) for v in graph.value("track.pose", t, cache=cache)]
                size = graph.value("track.figure_size", t, cache=cache)
                return _core.fit_pose_to_mask(skeleton, size, gts[t - first].astype(np.uint8), current)

            sim = simulate_user(graph, "track", frames, correct_pose, lambda t: gts[t - first], cache, matte=written_port)
            res["corrections"] = len(sim["corrections"])
            res["effort_j"] = float(np.mean(sim["j"][1:]))
            res["restarts_effort"] = int(sum(graph.value("track.auto_restart", t, cache=cache) > 0 for t in frames))
            if "keys" in graph.nodes:
                # The roto artist's correction instead: the matte painted where it is wrong, on a fresh graph.
                import cv2
                from .effort import simulate_painter
                with tempfile.TemporaryDirectory() as folder:
                    g = clip_graph(clip)
                    g.nodes["keys"].set("path", os.path.join(folder, "#####.png"))
                    c = _core.Cache("", 8 << 30)

                    def write_key(t, mask):
                        cv2.imwrite(os.path.join(folder, "%05d.png" % t), mask.astype(np.uint8) * 255)

                    painted = simulate_painter(g, frames, written_port, lambda t: gts[t - first], c, write_key)
                res["keys"] = len(painted["corrections"])
                res["keys_j"] = float(np.mean(painted["j"][1:]))
        results[clip] = res
    clips = list(results)
    emit("| matte | " + " | ".join(f"{c} J / F" for c in clips) + " |")
    emit("|---|" + "---:|" * len(clips))
    for label, _ in rows:
        emit(f"| {label} | " + " | ".join("%.3f / %.3f" % results[c]["rows"][label] for c in clips) + " |")
    emit("| frames PoseDetect found the figure on | " + " | ".join(f"{results[c]['detected']} of {results[c]['frames']}" for c in clips) + " |")
    emit("| Track: automatic restarts / flagged frames | " + " | ".join(f"{results[c]['restarts']} / {results[c]['flagged']}" for c in clips) + " |")
    emit("| Track: size (auto) | " + " | ".join(f"{results[c]['size']:.3g}" for c in clips) + " |")
    if args.sizes:
        emit("| written matte's J with size 0.9 / 1.0 / 1.1 x auto (spread) | " + " | ".join(
            "%.3f / %.3f / %.3f (%.3f)" % (*(results[c]["sizes"][f] for f in (0.9, 1.0, 1.1)),
                                          max(results[c]["sizes"].values()) - min(results[c]["sizes"].values()))
            for c in clips) + " |")
    if args.effort:
        emit("| simulated user (a correction wherever the written matte's J < 0.6): corrections per 100 frames, then J; "
              "automatic restarts (not corrections) | " + " | ".join(
                  f"{100 * results[c]['corrections'] / results[c]['frames']:.1f}, then {results[c]['effort_j']:.3f}; "
                  f"{results[c]['restarts_effort']}" for c in clips) + " |")
        if all("keys" in results[c] for c in clips):
            emit("| simulated roto artist (the matte painted as a key wherever the written matte's J < 0.6): keys per "
                 "100 frames, then J | " + " | ".join(
                     f"{100 * results[c]['keys'] / results[c]['frames']:.1f}, then {results[c]['keys_j']:.3f}"
                     for c in clips) + " |")
    emit("| compute, every node, memory cache (frames/s) | " + " | ".join(
        f"{results[c]['frames'] / results[c]['seconds']:.1f}" for c in clips) + " |")
    emit("| end to end: `swgraph run` in a new process, outputs written, a fresh disk cache (frames/s) | " +
         " | ".join(f"{results[c]['frames'] / results[c]['end_to_end']:.1f}" for c in clips) + " |")
    emit()
    for c in clips:
        emit(f"{c}: ms per frame by node: " + ", ".join(f"{n} {v:.0f}" for n, v in sorted(results[c]["ms"].items(), key=lambda kv: -kv[1])))
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write("\n".join(out) + "\n")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return 0


# The clips a user's footage differs from the shipped ones by: where the mask is given, the framing, the
# figure's size in the frame. Each is made from a DAVIS clip and its own annotations, so each has ground truth.
PERSON_VARIANTS = {
    "as shipped": "the clip as it is",
    "re-encoded": "each frame decoded and encoded again as JPEG (quality 95): the same clip to the eye, so the change "
                  "in J is how far the result swings with the input's least change",
    "reversed": "the frames in reverse: the last frame's mask given",
    "cropped": "the middle 60% of each frame (514 x 288)",
    "from frame 30": "the clip from its frame 30, renumbered from 0",
    "small": "each frame at 0.35 of its size in the middle of the frame, its edges repeated outwards; 40 frames",
}


def _make_person_variant(root, clip, variant, folder):
    """A DAVIS-layout folder (folder/JPEGImages/480p/x, folder/Annotations/480p/x) of `clip` as `variant`."""
    import cv2
    images, masks = (os.path.join(folder, kind, "480p", "x") for kind in ("JPEGImages", "Annotations"))
    os.makedirs(images)
    os.makedirs(masks)
    names = sorted(f[:-4] for f in os.listdir(os.path.join(root, "JPEGImages", "480p", clip)) if f.endswith(".jpg"))
    names = {"reversed": names[::-1], "from frame 30": names[30:], "small": names[:40]}.get(variant, names)
    for i, name in enumerate(names):
        if variant not in ("cropped", "small", "re-encoded"):
            # (the files themselves: a JPEG encoded again is a slightly different clip)
            shutil.copy(os.path.join(root, "JPEGImages", "480p", clip, name + ".jpg"), os.path.join(images, "%05d.jpg" % i))
            shutil.copy(os.path.join(root, "Annotations", "480p", clip, name + ".png"), os.path.join(masks, "%05d.png" % i))
            continue
        image = cv2.imread(os.path.join(root, "JPEGImages", "480p", clip, name + ".jpg"))
        mask = cv2.imread(os.path.join(root, "Annotations", "480p", clip, name + ".png"), cv2.IMREAD_GRAYSCALE)
        h, w = mask.shape
        if variant == "cropped":
            y, x = h // 5, w // 5
            image, mask = image[y:h - y, x:w - x], mask[y:h - y, x:w - x]
        elif variant == "small":
            image = cv2.resize(image, None, fx=0.35, fy=0.35, interpolation=cv2.INTER_AREA)
            mask = cv2.resize(mask, (image.shape[1], image.shape[0]), interpolation=cv2.INTER_AREA)
            top, left = (h - image.shape[0]) // 2, (w - image.shape[1]) // 2
            pad = (top, h - image.shape[0] - top, left, w - image.shape[1] - left)
            image = cv2.copyMakeBorder(image, *pad, cv2.BORDER_REPLICATE)
            mask = np.where(cv2.copyMakeBorder(mask, *pad, cv2.BORDER_CONSTANT, value=0) > 127, 255, 0).astype(np.uint8)
        cv2.imwrite(os.path.join(images, "%05d.jpg" % i), image, [cv2.IMWRITE_JPEG_QUALITY, 95])
        cv2.imwrite(os.path.join(masks, "%05d.png" % i), mask)


def bench_person_variants(args):
    """The written matte's J of a person graph on variants of DAVIS clips (PERSON_VARIANTS), as shipped and
    with each --against setting, side by side: how far a result holds on footage unlike the shipped clips."""
    import datetime
    from . import provenance
    from .loaders import shared_data_path
    root = args.data or os.path.join(shared_data_path() or "../shared/data", "davis2016")
    commit = provenance.commit(os.path.dirname(os.path.abspath(args.graph)))
    configs = [("as shipped", [])] + [(a, [a]) for a in args.against or []]
    variants = [v for v in PERSON_VARIANTS if v in args.variants.split(",")]
    written_port = str(load(args.graph).nodes["write_matte"].inputs["image"])
    out = []

    def emit(line=""):
        print(line, flush=True)
        out.append(line)

    emit(f"`python -m swgraph.bench variants {args.graph} --clips {args.clips}"
         + "".join(f" --against {a}" for a in args.against or []) + f"` ({datetime.date.today()}, {platform.machine()}, "
         f"{os.cpu_count()} cores, commit {commit}, --jobs {args.jobs}): the written matte's J over every frame but "
         "the first (> 0.5), and Track's automatic restarts")
    emit()
    for v in variants:
        emit(f"- {v}: {PERSON_VARIANTS[v]}")
    emit()
    emit("| clip | variant | " + " | ".join(c for c, _ in configs) + " |")
    emit("|---|---|" + "---:|" * len(configs))
    sums = [[] for _ in configs]
    with tempfile.TemporaryDirectory(prefix="swgraph-variants-") as work:
        for clip in args.clips.split(","):
            for v in variants:
                folder = os.path.join(work, clip, v.replace(" ", "-"))
                _make_person_variant(root, clip, v, folder)
                cells = []
                for k, (_, sets) in enumerate(configs):
                    graph = _person_graph(args.graph, folder, "x", sets)
                    frames = list(range(graph.range[0], graph.range[1] + 1))
                    cache = _core.Cache("", 8 << 30)
                    graph.run(nodes=[written_port.split(".")[0], "track"], cache=cache, jobs=args.jobs)
                    gts = [graph.value("masks.image", t, cache=cache).pixels[..., 0] > 0.5 for t in frames]
                    j = _matte_j(graph, written_port, cache, frames, gts)
                    restarts = int(sum(graph.value("track.auto_restart", t, cache=cache) > 0 for t in frames))
                    sums[k].append(j)
                    cells.append(f"{j:.3f} ({restarts})")
                emit(f"| {clip} | {v} | " + " | ".join(cells) + " |")
    emit("| mean | | " + " | ".join(f"{np.mean(s):.3f}" for s in sums) + " |")
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write("\n".join(out) + "\n")
    return 0


# How far (px, standard deviation per coordinate) `bench track --starts` moves each joint of the start
# pose: well under what a user's click can place, so a difference it makes is the tracker's sensitivity.
START_JITTER_PX = 0.1


def _track_graph(preset, n, coupled, model="translation", iterations=2, start=0, overrides=()):
    """start: 0, the true pose at frame 0; k > 0, that pose moved by START_JITTER_PX noise of seed k.
    overrides: (node, param, frame, value) set where the graph has that node (`--set`, as in swgraph run)."""
    from .graph import Graph
    from .synth import Scene
    scene = Scene(preset)
    g = Graph(frames=f"0-{n - 1}")
    g.node("Synth", "plate", preset=preset)
    pose0 = scene.truth(0).joints.reshape(-1)
    if start:
        pose0 = pose0 + np.random.default_rng(start).normal(0.0, START_JITTER_PX, pose0.shape)
    pose0 = pose0.tolist()
    if coupled:
        g.node("Track", "track", image="plate.image", background="register.prior_background", pose=pose0)
        g.node("RegisterBG", "register", image="plate.image", mask="track.matte", model=model)
        g.couple(["track", "register"], iterations)
    else:
        g.node("Track", "track", image="plate.image", pose=pose0)
    for node, param, frame, value in overrides:
        if node in g.nodes:
            g.nodes[node].set(param, value, frame)
    return g, scene


def _track_run(preset, label, coupled, n, start, overrides=()):
    """One row of bench track: Track alone or coupled over n frames of a preset, from start pose `start`."""
    import tempfile
    from . import metrics
    from .effort import full_alpha
    with tempfile.TemporaryDirectory() as tmp:
        cache = _core.Cache(tmp, 1 << 30)  # released with the run (open_cache would keep it)
        g, scene = _track_graph(preset, n, coupled, start=start, overrides=overrides)
        truth = [scene.render(t)["alpha"] > 0.5 for t in range(n)]  # outside the timing
        report = g.run(nodes=["track"], jobs=1, cache=cache)
        spent = sum(v["seconds"] for k, v in report["nodes"].items() if k in ("track", "register"))
        # What the user waits for: the run less the synthetic plates' making (a Read would be cheap),
        # so the engine and the disk cache's writes count.
        wall = report["seconds"] - report["nodes"]["plate"]["seconds"]
        errs, js, corner = [], [], []
        for t in range(n):
            pose = np.asarray(g.value("track.pose", t, cache=cache)).reshape(-1, 2, 2)
            errs.append(float(np.linalg.norm(pose - scene.truth(t).joints, axis=2).mean()))
            js.append(metrics.jaccard(full_alpha(g.value("track.matte", t, cache=cache)) > 0.5, truth[t]))
            if coupled:
                corner.append(metrics.corner_error(g.value("register.to_frame0", t, cache=cache)["matrix"],
                                                   scene.truth(t).to_frame0, 854, 480))
        del cache
    return {"scene": preset, "graph": label, "start": start, "ms": 1000 * spent / n, "wall_ms": 1000 * wall / n,
            "joint_err": float(np.mean(errs)), "joint_err_median": float(np.median(errs)),
            "j_mean": float(np.mean(js)), "j_below": int(sum(j < 0.6 for j in js)),
            "corner_err": float(np.mean(corner)) if corner else None}


def bench_track(args):
    """Track on the synthetic presets with the pose given at frame 0 only: mean joint error, coarse-matte J,
    RegisterBG corner error inside the coupled loop, ms per frame; then the simulated user's corrections."""
    import tempfile
    from . import metrics
    from .effort import full_alpha, simulate_user
    from .synth import Scene
    print(f"Track benchmark: {args.frames} frames at 854x480 per scene, {platform.machine()}, {os.cpu_count()} cores; "
          f"pose given at frame 0 only; joint error = mean distance of every link's two end points to the truth (px); "
          f"ms/frame: the nodes' compute; wall ms: the run less the synthetic plates' making (engine and disk cache in)")
    from .cli import _parse_set
    overrides = [_parse_set(text) for text in args.set or []]
    if overrides:
        print("set: " + ", ".join(args.set))
    if args.starts > 1:
        print(f"each row: {args.starts} runs, from the true start pose and from it moved by {START_JITTER_PX} px "
              f"noise (seeds 1-{args.starts - 1}); times are medians, errors means, J's range in brackets")
    print(f"{'scene':13s} {'graph':22s} {'ms/frame':>8s} {'wall ms':>8s} {'joint err':>9s} {'median':>7s} {'J mean':>7s} "
          f"{'J<0.6':>6s} {'corner err':>10s}")
    rows = []
    for preset in ([] if args.no_runs else args.presets.split(",")):
        for label, coupled in (("Track alone", False), ("Track+RegisterBG x2", True)):
            runs = [_track_run(preset, label, coupled, args.frames, start, overrides)
                    for start in range(args.starts)]
            row = {"scene": preset, "graph": label, "starts": runs,
                   "j_range": [min(r["j_mean"] for r in runs), max(r["j_mean"] for r in runs)]}
            for k in ("ms", "wall_ms"):
                row[k] = float(np.median([r[k] for r in runs]))
            for k in ("joint_err", "joint_err_median", "j_mean", "j_below", "corner_err"):
                row[k] = float(np.mean([r[k] for r in runs])) if coupled or k != "corner_err" else None
            rows.append(row)
            spread = f" ({row['j_range'][0]:.3f}-{row['j_range'][1]:.3f})" if len(runs) > 1 else ""
            print(f"{preset:13s} {label:22s} {row['ms']:8.1f} {row['wall_ms']:8.1f} {row['joint_err']:9.2f} {row['joint_err_median']:7.2f} "
                  f"{row['j_mean']:7.3f} {row['j_below']:6.0f} " +
                  (f"{row['corner_err']:10.3f}" if coupled else f"{'-':>10s}") + spread, flush=True)
    print("\nsimulated user (paper 2.1: a correction wherever the coarse matte's J < 0.6; it re-initialises "
          "the tracker from the true pose there), Track+RegisterBG x2:")
    effort = []
    for preset in ([] if args.no_effort else args.presets.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            g, scene = _track_graph(preset, args.frames, True)
            masks = {}

            def truth_mask(t):
                if t not in masks:
                    masks[t] = scene.render(t)["alpha"] > 0.5
                return masks[t]

            res = simulate_user(g, "track", list(range(args.frames)), lambda t: scene.truth(t).joints.reshape(-1),
                                truth_mask, _core.Cache(tmp, 1 << 30))
        n_corr = len(res["corrections"])
        errs = [float(np.linalg.norm(res["pose"][t].reshape(-1, 2, 2) - scene.truth(t).joints, axis=2).mean())
                for t in range(args.frames)]
        effort.append({"scene": preset, "corrections": res["corrections"], "per_100": 100 * n_corr / args.frames,
                       "j_mean": float(np.mean(res["j"])), "joint_err": float(np.mean(errs))})
        print(f"  {preset:13s} {n_corr} corrections in {args.frames} frames = {100 * n_corr / args.frames:.1f} per 100; "
              f"then J mean {np.mean(res['j']):.3f}, joint err {np.mean(errs):.2f} px; at frames {res['corrections']}")
    # Speed against error: the knobs that trade one for the other, Track alone on the first frames of astaire.
    m = min(args.frames, 60)
    print(f"\nspeed against error, Track alone, astaire frames 0-{m - 1} (step: px between template samples; "
          f"levels: blur levels; iterations: solver iterations per level)")
    print(f"{'step':>5s} {'levels':>6s} {'iters':>5s} {'ms/frame':>9s} {'joint err':>9s} {'J mean':>7s}")
    sweep = []
    scene = Scene("astaire")
    truth = [scene.render(t)["alpha"] > 0.5 for t in range(m)]
    for step, levels, iterations in [(2, 2, 10), (3, 2, 10), (4, 2, 10), (6, 2, 10), (3, 1, 10), (3, 3, 10),
                                     (3, 4, 10), (3, 2, 5), (3, 2, 20)]:
        with tempfile.TemporaryDirectory() as tmp:
            cache = _core.Cache(tmp, 1 << 30)
            g, _ = _track_graph("astaire", m, False)
            g.nodes["track"].set("step", float(step)).set("levels", levels).set("iterations", iterations)
            report = g.run(nodes=["track"], jobs=1, cache=cache)
            errs = [float(np.linalg.norm(np.asarray(g.value("track.pose", t, cache=cache)).reshape(-1, 2, 2) -
                                         scene.truth(t).joints, axis=2).mean()) for t in range(m)]
            js = [metrics.jaccard(full_alpha(g.value("track.matte", t, cache=cache)) > 0.5, truth[t]) for t in range(m)]
        r = {"step": step, "levels": levels, "iterations": iterations,
             "ms": 1000 * report["nodes"]["track"]["seconds"] / m, "joint_err": float(np.mean(errs)),
             "j_mean": float(np.mean(js))}
        sweep.append(r)
        print(f"{step:5d} {levels:6d} {iterations:5d} {r['ms']:9.1f} {r['joint_err']:9.2f} {r['j_mean']:7.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"runs": rows, "effort": effort, "sweep": sweep}, f, indent=2)
    return 0


def bench_background(args):
    """Background reconstruction on synthetic astaire: the coupled Track + RegisterBG -> Mosaic against the
    paper's Figure 2 baseline (the whole frame stabilised by its dominant motion, then a per-pixel temporal
    median), both carried back into every frame and scored against the true clean background."""
    import tempfile
    import cv2
    from . import metrics
    from .graph import Graph
    from .synth import Scene
    n = args.frames
    scene = Scene("astaire")
    renders = [scene.render(t) for t in range(n)]
    truth_bg = [r["background"] for r in renders]
    h, w = truth_bg[0].shape[:2]

    def score(canvas, seen, origin, to0):
        """PSNR of a frame-0 canvas carried into each frame, over the pixels it has, and its coverage."""
        psnr, cover = [], []
        shift = np.array([[1, 0, -origin[0]], [0, 1, -origin[1]], [0, 0, 1.0]])
        for t in range(n):
            M = shift @ to0[t]
            back = cv2.warpPerspective(canvas, M, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
            ok = cv2.warpPerspective(seen.astype(np.uint8), M, (w, h), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP) > 0
            psnr.append(metrics.psnr(np.clip(back[ok], 0, 1), np.clip(truth_bg[t][ok], 0, 1)))
            cover.append(ok.mean())
        return float(np.mean(psnr)), float(np.min(psnr)), float(np.mean(cover))

    print(f"Background reconstruction, synthetic astaire, {n} frames at 854x480, {platform.machine()}, "
          f"{os.cpu_count()} cores; each result carried back into every frame vs the true clean background")
    with tempfile.TemporaryDirectory() as tmp:
        g, _ = _track_graph("astaire", n, True, model="auto")
        g.node("Mosaic", "mosaic", background="register.background", to_frame0="register.to_frame0")
        t0 = time.perf_counter()
        g.run(nodes=["mosaic"], jobs=1, cache=tmp)
        ours_s = time.perf_counter() - t0
        mos = g.value("mosaic.mosaic", n - 1, cache=tmp)
        to0 = [np.asarray(g.value("register.to_frame0", t, cache=tmp)["matrix"]) for t in range(n)]
        x0, y0, x1, y1 = mos.data_window
        ours = score(np.ascontiguousarray(mos.pixels[..., :3]), mos.pixels[..., 3] > 0.999, (x0, y0), to0)
    # Figure 2: dominant motion of the whole frame (pyramid ECC, nothing masked), then a median.
    t0 = time.perf_counter()
    greys = [(r["image"] @ REC709_LUMINANCE).astype(np.float32) for r in renders]
    full = np.full((h, w), 255, np.uint8)
    base_to0, prev_w, acc = [np.eye(3)], np.eye(3), np.eye(3)
    for t in range(1, n):
        wt = _ecc_pyramid(cv2, greys[t - 1], greys[t], full, cv2.MOTION_TRANSLATION, 4, prev_w)
        prev_w = wt
        acc = acc @ np.linalg.inv(wt)
        base_to0.append(acc.copy())
    corners = np.array([[0, 0, 1], [w, 0, 1], [0, h, 1], [w, h, 1]], np.float64).T
    pts = np.hstack([(M @ corners)[:2] / (M @ corners)[2] for M in base_to0])
    bx0, by0 = np.floor(pts.min(axis=1)).astype(int)
    bx1, by1 = np.ceil(pts.max(axis=1)).astype(int)
    shift = np.array([[1, 0, -bx0], [0, 1, -by0], [0, 0, 1.0]])
    stack = np.full((n, by1 - by0, bx1 - bx0, 3), np.nan, np.float32)
    for t in range(n):
        M = shift @ base_to0[t]
        warped = cv2.warpPerspective(renders[t]["image"], M, (bx1 - bx0, by1 - by0), flags=cv2.INTER_LINEAR,
                                     borderValue=(np.nan, np.nan, np.nan))
        stack[t] = warped
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # pixels no frame saw: NaN, marked unseen below
        median = np.nanmedian(stack, axis=0)
    base_s = time.perf_counter() - t0
    seen = np.isfinite(median).all(axis=-1)
    baseline = score(np.nan_to_num(median).astype(np.float32), seen, (bx0, by0), base_to0)
    print(f"{'method':58s} {'PSNR mean':>9s} {'worst':>6s} {'coverage':>8s} {'seconds':>8s}")
    print(f"{'Track + RegisterBG (auto) x2 -> Mosaic (ours)':58s} {ours[0]:9.2f} {ours[1]:6.2f} {ours[2]:8.3f} {ours_s:8.1f}")
    print(f"{'dominant-motion stabilisation (pyramid ECC) + median (Fig. 2)':58s} {baseline[0]:9.2f} {baseline[1]:6.2f} "
          f"{baseline[2]:8.3f} {base_s:8.1f}")
    return 0


def _matte_sources(clip, n):
    """A graph ending in MattePrior -> SplineRefine (nodes track, matte_prior, refine, and register when
    coupled), the frames it scores and their true masks."""
    from .synth import Scene
    if clip in ("astaire", "fast", "occlusion"):
        g, scene = _track_graph(clip, n, True)
        g.node("MattePrior", "matte_prior", image="plate.image", coarse="track.matte",
               background="register.prior_background", confidence="track.confidence", figure_model="colour")
        g.node("SplineRefine", "refine", matte="matte_prior.matte", likelihood="matte_prior.likelihood")
        frames = list(range(n))
        return g, frames, lambda t: scene.render(t)["alpha"] > 0.5
    graph = load(clip if os.path.exists(clip) else os.path.join("graphs", clip + ".yaml"))  # run from the checkout
    first, last = graph.range
    frames = list(range(first, min(last, first + n - 1) + 1))
    return graph, frames, lambda t: graph.value("masks.image", t).pixels[..., 0] > 0.5


def bench_matte(args):
    """J and F of the coarse matte, MattePrior and SplineRefine against the truth, beside MOG2 on stabilised
    frames and grabCut seeded from the prior, on the same frames in one run; then the alphamatting images."""
    from . import baselines, metrics
    from .effort import full_alpha
    print(f"Matte benchmark: {platform.machine()}, {os.cpu_count()} cores; J and F over all frames but the first "
          f"(DAVIS: frame 0's mask given only); grabCut on every {args.grabcut_step}th frame (its own row)")
    for clip in [c for c in args.clips.split(",") if c]:  # --clips "": only the sweep and alphamatting
        with tempfile.TemporaryDirectory() as tmp:
            cache = _core.Cache(tmp, 2 << 30)
            g, frames, truth_at = _matte_sources(clip, args.frames)
            # the paper's start: the boundary from the template matte's outline (the graphs start from the matte's)
            g.node("SplineRefine", "refine_coarse", matte="matte_prior.matte", coarse="track.matte",
                   likelihood="matte_prior.likelihood")
            report = g.run(nodes=["refine", "refine_coarse"], frames=f"{frames[0]}-{frames[-1]}", cache=cache)
            ms = {k: 1000 * report["nodes"][k]["seconds"] / len(frames)
                  for k in ("matte_prior", "refine", "refine_coarse", "track")}
            truth = [truth_at(t) for t in frames]
            rows = {}
            for label, port, cut in (("coarse (Track)", "track.matte", 0.5), ("MattePrior", "matte_prior.matte", 0.5),
                                     ("SplineRefine binary", "refine.binary", 0.5),
                                     ("SplineRefine soft > 0.5", "refine.matte", 0.5),
                                     ("SplineRefine from Track's outline", "refine_coarse.binary", 0.5),
                                     ("  its soft > 0.5", "refine_coarse.matte", 0.5)):
                rows[label] = [full_alpha(g.value(port, t, cache=cache)) > cut for t in frames]
            images = [np.clip(g.value("plate.image", t, cache=cache).pixels[..., :3], 0, 1) for t in frames]
            to0 = [np.asarray(g.value("register.to_frame0", t, cache=cache)["matrix"]) for t in frames]
            t0 = time.perf_counter()
            rows["MOG2, stabilised"] = baselines.mog2_stabilised(images, to0)
            mog_ms = 1000 * (time.perf_counter() - t0) / len(frames)
            print(f"\n{clip}: frames {frames[0]}-{frames[-1]}; ms/frame: Track {ms['track']:.1f} (with RegisterBG), "
                  f"MattePrior {ms['matte_prior']:.1f}, SplineRefine {ms['refine']:.1f} (from Track's outline "
                  f"{ms['refine_coarse']:.1f}), MOG2 {mog_ms:.1f}")
            if args.alone:  # the engine runs other frames' nodes beside them on the same cores: time them alone
                with tempfile.TemporaryDirectory() as tmp_alone:
                    alone = g.run(nodes=["refine"], frames=f"{frames[0]}-{frames[-1]}", jobs=1,
                                  cache=_core.Cache(tmp_alone, 2 << 30))
                a = {k: 1000 * alone["nodes"][k]["seconds"] / len(frames) for k in ("matte_prior", "refine")}
                print(f"  one job (nothing beside them): MattePrior {a['matte_prior']:.1f} + SplineRefine "
                      f"{a['refine']:.1f} = {a['matte_prior'] + a['refine']:.1f} ms/frame "
                      f"({1000 / (a['matte_prior'] + a['refine']):.1f} frames/s)")
            print(f"  {'matte':30s} {'J mean':>7s} {'F mean':>7s}")
            for label, preds in rows.items():
                jf = metrics.j_and_f(preds, truth)
                print(f"  {label:30s} {jf['J_mean']:7.3f} {jf['F_mean']:7.3f}", flush=True)
            sub = list(range(0, len(frames), args.grabcut_step)) if len(frames) > args.grabcut_step else list(range(len(frames)))
            t0 = time.perf_counter()
            cut = [baselines.grabcut_from_prior(images[i], full_alpha(g.value("matte_prior.prior", frames[i], cache=cache)))
                   for i in sub]
            gc_ms = 1000 * (time.perf_counter() - t0) / len(sub)
            for label, preds in (("grabCut from the prior", cut),
                                 ("SplineRefine binary, same frames", [rows["SplineRefine binary"][i] for i in sub])):
                jf = metrics.j_and_f(preds, [truth[i] for i in sub], skip_first=True)
                print(f"  {label:30s} {jf['J_mean']:7.3f} {jf['F_mean']:7.3f}" +
                      (f"   ({gc_ms:.0f} ms/frame)" if label.startswith("grab") else ""), flush=True)
    if args.effort:
        _bench_matte_effort(args)
    if args.sweep:
        _bench_matte_sweep(args)
    if args.alphamatting:
        _bench_alphamatting(args)
    return 0


def _bench_matte_effort(args):
    """The simulated user of the paper's count, judging the final matte: on synthetic astaire a correction (the
    true pose keyed on Track) wherever SplineRefine's binary matte has J < 0.6; and the same user judging the
    coarse matte, in the same run."""
    from .effort import simulate_user
    from .synth import Scene
    scene = Scene("astaire")
    for port in ("refine.binary", "track.matte"):
        with tempfile.TemporaryDirectory() as tmp:
            cache = _core.Cache(tmp, 2 << 30)
            g, frames, truth_at = _matte_sources("astaire", args.frames)
            res = simulate_user(g, "track", frames, lambda t: scene.truth(t).joints.reshape(-1).tolist(), truth_at,
                                cache, matte=port)
        n = len(res["corrections"])
        print(f"\nsimulated user on astaire judging {port} (a correction from the true pose wherever J < 0.6): "
              f"{n} corrections in {len(frames)} frames = {100 * n / len(frames):.1f} per 100; then J mean "
              f"{np.mean(res['j'][1:]):.3f}; at frames {res['corrections']}", flush=True)


def _bench_matte_sweep(args):
    """ms per frame against J and F for SplineRefine's control points, iterations and pyramid levels (one
    tracked astaire run shared by all settings)."""
    from . import metrics
    from .effort import full_alpha
    n = args.sweep_frames
    settings = [{}, {"iterations": 1}, {"iterations": 6}, {"max_controls": 4}, {"max_controls": 12},
                {"levels": 2}, {"levels": 3}, {"search": 2}, {"search": 8}, {"mdl": 4.0}, {"sharpness": 0.5}]
    with tempfile.TemporaryDirectory() as tmp:
        cache = _core.Cache(tmp, 2 << 30)
        g, frames, truth_at = _matte_sources("astaire", n)
        g.run(nodes=["matte_prior"], cache=cache)
        truth = [truth_at(t) for t in frames]
        print(f"\nSplineRefine sweep (astaire frames 0-{n - 1}, MattePrior computed once; each setting on its own, "
              f"the rest at their defaults)")
        print(f"  {'setting':22s} {'ms/frame':>8s} {'J':>6s} {'F':>6s} {'controls':>8s}")
        points = []
        for k, setting in enumerate(settings):
            name = f"sweep{k}"
            g.node("SplineRefine", name, matte="matte_prior.matte", likelihood="matte_prior.likelihood", **setting)
            times = []
            for run in range(3):
                # a new cache key for this node alone (upstream stays cached), the same result: a median of 3
                g.nodes[name].set("mdl", float(setting.get("mdl", 1.0)) + 1e-9 * run)
                report = g.run(nodes=[name], cache=cache)
                times.append(1000 * report["nodes"][name]["seconds"] / n)
            preds = [full_alpha(g.value(f"{name}.binary", t, cache=cache)) > 0.5 for t in frames]
            jf = metrics.j_and_f(preds, truth)
            controls = np.mean([g.value(f"{name}.controls", t, cache=cache) for t in frames])
            label = ", ".join(f"{a}={b}" for a, b in setting.items()) or "defaults"
            print(f"  {label:22s} {statistics.median(times):8.1f} {jf['J_mean']:6.3f} {jf['F_mean']:6.3f} {controls:8.0f}",
                  flush=True)
            points.append((label, statistics.median(times), jf["J_mean"], jf["F_mean"]))
    if args.plot:
        _plot_speed_against_error(points, args.plot)
        print(f"  plot: {args.plot}")


def _plot_speed_against_error(points, path, title="SplineRefine: J (filled), F (ring)", yfmt="{:.3f}"):
    """ms per frame (x) against two scores (J filled, F hollow, or as `title` says), one labelled point per
    setting, as a PNG."""
    import cv2
    w, h, left, bottom, top, right = 900, 560, 70, 50, 30, 250
    img = np.full((h, w, 3), 255, np.uint8)
    xs = [p[1] for p in points]
    ys = [v for p in points for v in p[2:]]
    x0, x1 = 0.0, max(xs) * 1.1
    y0, y1 = np.floor(min(ys) * 50) / 50, np.ceil(max(ys) * 50) / 50 + 0.01
    px = lambda x: int(left + (x - x0) / (x1 - x0) * (w - left - right))  # noqa: E731
    py = lambda y: int(h - bottom - (y - y0) / (y1 - y0) * (h - bottom - top))  # noqa: E731
    cv2.line(img, (left, h - bottom), (w - right, h - bottom), (0, 0, 0), 1)
    cv2.line(img, (left, h - bottom), (left, top), (0, 0, 0), 1)
    for k in range(6):
        x = x0 + (x1 - x0) * k / 5
        cv2.putText(img, f"{x:.0f}", (px(x) - 10, h - bottom + 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
        y = y0 + (y1 - y0) * k / 5
        cv2.putText(img, yfmt.format(y), (8, py(y) + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.putText(img, "ms per frame", (w // 2 - 120, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    cv2.putText(img, title, (left + 10, top - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
    colours = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
               (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207), (0, 0, 0)]
    for k, (label, ms, j, f) in enumerate(points):
        c = colours[k % len(colours)][::-1]
        cv2.circle(img, (px(ms), py(j)), 5, c, -1, cv2.LINE_AA)
        cv2.circle(img, (px(ms), py(f)), 5, c, 1, cv2.LINE_AA)
        cv2.circle(img, (w - right + 15, top + 20 + 22 * k), 5, c, -1, cv2.LINE_AA)
        cv2.putText(img, label, (w - right + 28, top + 25 + 22 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    cv2.imwrite(path, img)


def _bench_alphamatting(args):
    """Soft mattes on the alphamatting.com images with a trimap as the prior (no background plate: the colour
    models of MattePrior decide), SAD and MSE over the trimap's unknown region, beside infoFlow."""
    import cv2
    from . import baselines, metrics
    from .effort import full_alpha
    from .loaders import shared_data_path
    root = os.path.join(args.data or shared_data_path() or "../shared/data", "alphamatting")
    if not os.path.isdir(root):
        print(f"alphamatting: {root} is absent, skipped")
        return
    names = sorted(os.listdir(os.path.join(root, "gt_training_lowres")))
    print(f"\nalphamatting (Trimap{args.trimap}; SAD = sum |alpha - truth| / 1000 and MSE over the unknown region)")
    print(f"  {'image':8s} {'MattePrior SAD':>14s} {'MSE':>7s} {'+SplineRefine':>13s} {'MSE':>7s} {'infoFlow SAD':>12s} "
          f"{'MSE':>7s} {'ms ours':>8s} {'ms infoFlow':>11s}")
    sums = np.zeros(6)
    for name in names[:args.images]:
        with tempfile.TemporaryDirectory() as tmp:
            tri = cv2.imread(os.path.join(root, "trimap_training_lowres", f"Trimap{args.trimap}", name), cv2.IMREAD_GRAYSCALE)
            cv2.imwrite(os.path.join(tmp, "trimap.png"), tri)  # one channel: the matte (the file may be RGB)
            g = Graph(frames="0")
            g.node("Read", "plate", path=os.path.join(root, "input_training_lowres", name))
            g.node("Read", "trimap", path=os.path.join(tmp, "trimap.png"), colorspace="raw")
            g.node("MattePrior", "matte_prior", image="plate.image", coarse="trimap.image", blur=0.0, max_blur=0.0,
                   figure_model="colour")
            g.node("SplineRefine", "refine", matte="matte_prior.matte", likelihood="matte_prior.likelihood")
            cache = _core.Cache(tmp, 1 << 30)
            t0 = time.perf_counter()
            g.run(nodes=["refine"], cache=cache)
            ours_ms = 1000 * (time.perf_counter() - t0)
            gt = cv2.imread(os.path.join(root, "gt_training_lowres", name), cv2.IMREAD_GRAYSCALE) / 255.0
            unknown = (tri > 0) & (tri < 255)
            a_prior = full_alpha(g.value("matte_prior.matte", 0, cache=cache))
            a_refine = full_alpha(g.value("refine.matte", 0, cache=cache))
            t0 = time.perf_counter()
            a_flow = baselines.info_flow(cv2.imread(os.path.join(root, "input_training_lowres", name)), tri)
            flow_ms = 1000 * (time.perf_counter() - t0)
        row = [metrics.sad(a_prior, gt, unknown), metrics.mse(a_prior, gt, unknown), metrics.sad(a_refine, gt, unknown),
               metrics.mse(a_refine, gt, unknown), metrics.sad(a_flow, gt, unknown), metrics.mse(a_flow, gt, unknown)]
        sums += row
        print(f"  {name[:-4]:8s} {row[0]:14.2f} {row[1]:7.4f} {row[2]:13.2f} {row[3]:7.4f} {row[4]:12.2f} {row[5]:7.4f} "
              f"{ours_ms:8.0f} {flow_ms:11.0f}", flush=True)
    m = sums / max(1, min(len(names), args.images))
    print(f"  {'mean':8s} {m[0]:14.2f} {m[1]:7.4f} {m[2]:13.2f} {m[3]:7.4f} {m[4]:12.2f} {m[5]:7.4f}")


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m swgraph.bench")
    sub = p.add_subparsers(dest="which", required=True)
    e = sub.add_parser("engine", help="cold, warm and edited runs against a plain script")
    e.add_argument("--frames", type=int, default=170)
    e.add_argument("--width", type=int, default=854)
    e.add_argument("--height", type=int, default=480)
    e.add_argument("--repeats", type=int, default=3)
    e.add_argument("--jobs", type=int, default=0)
    e.add_argument("--json")
    e.set_defaults(fn=bench_engine)
    rb = sub.add_parser("registerbg", help="RegisterBG beside cv2.findTransformECC on synthetic scenes")
    rb.add_argument("--frames", type=int, default=40)
    rb.add_argument("--repeats", type=int, default=3)
    rb.add_argument("--json")
    rb.set_defaults(fn=bench_registerbg)
    dv = sub.add_parser("davis", help="a DAVIS background graph scored on its real frames")
    dv.add_argument("graph")
    dv.add_argument("--effort", action="store_true", help="also run the simulated user on the Track node")
    dv.set_defaults(fn=bench_davis)
    pe = sub.add_parser("person", help="a person graph (graphs/person.yaml) on DAVIS clips, every matte scored")
    pe.add_argument("graph", nargs="?", default=os.path.join("graphs", "person.yaml"))
    pe.add_argument("--clips", default="dance-twirl,breakdance")
    pe.add_argument("--data", help="the DAVIS 2016 folder (default: davis2016 in $SWGRAPH_DATA, else in "
                    "../shared/data beside the project)")
    pe.add_argument("--set", action="append", help="node.param=value for every clip")
    pe.add_argument("--jobs", type=int, default=2)
    pe.add_argument("--effort", action="store_true", help="also run the simulated user on the written matte")
    pe.add_argument("--sizes", action="store_true", help="also the written matte with size 0.9 and 1.1 x auto")
    pe.add_argument("--json")
    pe.add_argument("--markdown", help="also write the table to this file (docs/person-bench.md)")
    pe.set_defaults(fn=bench_person)
    va = sub.add_parser("variants", help="a person graph's written matte on variants of DAVIS clips (reversed, "
                        "cropped, from frame 30, a small figure), as shipped and with other settings side by side")
    va.add_argument("graph", nargs="?", default=os.path.join("graphs", "person.yaml"))
    va.add_argument("--clips", default="dance-twirl,breakdance")
    va.add_argument("--variants", default=",".join(PERSON_VARIANTS))
    va.add_argument("--data", help="the DAVIS 2016 folder (default: as for person)")
    va.add_argument("--against", action="append", metavar="NODE.PARAM=VALUE",
                    help="one more column: the graph with this setting")
    va.add_argument("--jobs", type=int, default=2)
    va.add_argument("--markdown", help="also write the table to this file (docs/person-variants.md)")
    va.set_defaults(fn=bench_person_variants)
    tr = sub.add_parser("track", help="Track (alone and coupled with RegisterBG) on synthetic scenes, and the "
                        "simulated user's corrections")
    tr.add_argument("--presets", default="astaire,fast,occlusion")
    tr.add_argument("--frames", type=int, default=170)
    tr.add_argument("--no-runs", action="store_true", help="skip the per-scene runs (only the effort and the sweep)")
    tr.add_argument("--no-effort", action="store_true", help="skip the simulated user")
    tr.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE",
                    help="a parameter of track or register in every row's graph (repeatable), e.g. track.levels=1")
    tr.add_argument("--starts", type=int, default=1,
                    help="runs per row from start poses moved by %s px noise (the tracker's sensitivity)" % START_JITTER_PX)
    tr.add_argument("--json")
    tr.set_defaults(fn=bench_track)
    bgp = sub.add_parser("background", help="background reconstruction beside the paper's Figure 2 baseline")
    bgp.add_argument("--frames", type=int, default=170)
    bgp.set_defaults(fn=bench_background)
    mt = sub.add_parser("matte", help="MattePrior and SplineRefine (J, F) beside MOG2 and grabCut, and the "
                        "alphamatting images beside infoFlow")
    mt.add_argument("--clips", default="astaire,dance-twirl,breakdance")
    mt.add_argument("--frames", type=int, default=170, help="frames per clip at most")
    mt.add_argument("--grabcut-step", type=int, default=5)
    mt.add_argument("--alphamatting", action="store_true")
    mt.add_argument("--sweep", action="store_true", help="SplineRefine speed against error as its settings change")
    mt.add_argument("--alone", action="store_true",
                    help="also time MattePrior and SplineRefine with one job (no other node beside them)")
    mt.add_argument("--effort", action="store_true", help="the simulated user on astaire, judging the final matte")
    mt.add_argument("--sweep-frames", type=int, default=40)
    mt.add_argument("--plot", default=os.path.join("out", "bench", "matte_sweep.png"),
                    help="where the sweep's plot goes ('' for none)")
    mt.add_argument("--trimap", type=int, default=1)
    mt.add_argument("--images", type=int, default=8)
    mt.add_argument("--data", help="the real data's folder (default: $SWGRAPH_DATA, else ../shared/data beside the "
                    "project)")
    mt.set_defaults(fn=bench_matte)
    rn = sub.add_parser("render", help="TrifocalTransfer and HoleFill: novel views of the synthetic room and of "
                        "Middlebury cones against the real views, beside cv2.inpaint and a plain forward warp; speed "
                        "beside cv::warpPerspective")
    rn.add_argument("--preset", default="room", choices=["room", "box", "planes", "planar"])
    rn.add_argument("--width", type=int, default=854)
    rn.add_argument("--height", type=int, default=480)
    rn.add_argument("--repeats", type=int, default=30)
    rn.add_argument("--sweep", action="store_true", help="HoleFill's knobs swept: ms against PSNR")
    rn.add_argument("--markdown", help="also write the tables to this file (docs/render-bench.md)")
    rn.add_argument("--plot", default="docs/render_sweep.png", help="where --sweep draws its plot")
    rn.set_defaults(fn=lambda args: __import__("swgraph.bench_ibr", fromlist=["run"]).run(args))
    gr = sub.add_parser("graph", help="cold and warm `swgraph run` of a graph file")
    gr.add_argument("graph")
    gr.add_argument("--repeats", type=int, default=3)
    gr.add_argument("--markdown", help="also write a page: the runs, each node's ms a frame, the cache's size "
                    "(docs/demo-bench.md)")
    gr.set_defaults(fn=bench_graph)
    io = sub.add_parser("io", help="Read and Write beside OpenCV on the same frames")
    io.add_argument("--frames", type=int, default=30)
    io.add_argument("--repeats", type=int, default=3)
    io.add_argument("--markdown", help="also write the table to this file (docs/io-bench.md)")
    io.set_defaults(fn=lambda args: __import__("swgraph.bench_io", fromlist=["bench_io"]).bench_io(args))
    ui = sub.add_parser("ui", help="the viewer's previews from a warm cache beside reading the value in Python")
    ui.add_argument("--frames", type=int, default=8)
    ui.add_argument("--repeats", type=int, default=5)
    ui.add_argument("--markdown", help="also write the table to this file (docs/ui-bench.md)")
    ui.set_defaults(fn=lambda args: __import__("swgraph.bench_ui", fromlist=["bench_ui"]).bench_ui(args))
    cl = sub.add_parser("cluster", help="the engine benchmark's graph and astaire.yaml here and on Dask LocalClusters "
                        "of 1 and 2 workers; a projection of a long shot on N machines")
    cl.add_argument("--frames", type=int, default=170, help="the engine benchmark's graph's frames")
    cl.add_argument("--width", type=int, default=854)
    cl.add_argument("--height", type=int, default=480)
    cl.add_argument("--astaire-frames", help="a part of astaire.yaml's range (default: all of it)")
    cl.add_argument("--repeats", type=int, default=3)
    cl.add_argument("--markdown", help="also write the page to this file (docs/cluster-bench.md)")
    cl.set_defaults(fn=lambda args: __import__("swgraph.bench_cluster", fromlist=["bench_cluster"]).bench_cluster(args))
    args = p.parse_args(argv)
    return args.fn(args)


if __name__ == "__main__":
    sys.exit(main())
