"""`python -m swgraph.bench render`: multi-layer image-based rendering measured (issue 6).

- Synthetic (synth3d 'room', exact ground truth): the three layers merged once into the reference view,
  novel views along a camera path by TrifocalTransfer, holes filled by HoleFill; PSNR and SSIM against the
  exact render over the whole image, inside the holes within a layer and inside the disocclusions, beside
  cv2.inpaint (Telea, Navier-Stokes) of the same holes and a plain forward warp with a z-buffer.
- Middlebury cones: im2 and its disparity to im6 as the pair, transferred to the positions of the other
  views; PSNR against the real views, beside the plain forward warp and cv2.inpaint.
- Speed: one 854x480 frame of three layers, the stages timed in C++ beside cv::warpPerspective of the
  same float RGBA frame in one loop; then the transfer and the warp alone, alternating.
"""
import os
import statistics

import cv2
import numpy as np

from . import _core, metrics, provenance
from .graph import Graph, Keyed

CH = ["R", "G", "B", "A", "Z", "L"]

# The synthetic camera path: the virtual camera's centre (scene units; the room is 8 deep) and turn.
PATH = [(0.25, 0, 0, 0, 0, 0), (-0.25, 0, 0, 0, 0, 0), (0, -0.2, 0, 0, 0, 0), (0.3, 0, 0, 0, 2, 0),
        (0, 0, 0.6, 0, 0, 0), (0.15, -0.1, 0.3, 1, -2, 1), (-0.4, 0.1, 0, 0, -3, 0), (0.5, 0, 0, 0, 0, 0)]


def plain_forward_warp(rgb, z, focal, camera):
    """The baseline a user would write: back-project every pixel by its depth, project, z-buffer (numpy)."""
    from . import synth3d
    h, w = z.shape
    ok = (z > 0) & np.isfinite(z)
    f, cx, cy = synth3d.camera_for(w, h, focal)
    x, y, zz = synth3d.project(synth3d.backproject(np.where(ok, z, np.nan), (f, cx, cy)), (f, cx, cy), camera)
    ix, iy = np.floor(x), np.floor(y)
    keep = ok & (zz > 1e-6) & (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    return _zbuffer(rgb, np.flatnonzero(keep.ravel()), (iy[keep] * w + ix[keep]).astype(np.int64), zz[keep])


def _zbuffer(rgb, source, target, depth):
    """Each source pixel (flat index) to its target pixel, the nearest (smallest depth) winning: the
    forward-mapped image and where anything landed."""
    h, w = rgb.shape[:2]
    order = np.lexsort((depth, target))  # by target, nearest first
    target, first = np.unique(target[order], return_index=True)
    out = np.zeros((h * w, rgb.shape[2]), np.float32)
    out[target] = rgb.reshape(-1, rgb.shape[2])[source[order][first]]
    covered = np.zeros(h * w, bool)
    covered[target] = True
    return out.reshape(h, w, -1), covered.reshape(h, w)


def inpaint(rgb, holes, method):
    """cv2.inpaint of an RGB float image in [0, 1] (it works on 8 bits) over the hole mask, radius 3."""
    u8 = np.clip(rgb * 255 + 0.5, 0, 255).astype(np.uint8)
    flag = cv2.INPAINT_TELEA if method == "telea" else cv2.INPAINT_NS
    out = cv2.inpaint(u8, holes.astype(np.uint8) * 255, 3, flag).astype(np.float32) / 255
    return np.where(holes[..., None], out, rgb)


def _scores(pred, truth, regions):
    row = {}
    for name, m in regions.items():
        if m.sum() < 20:
            row[name] = (float("nan"), float("nan"))
            continue
        row[name] = (metrics.psnr(np.clip(pred, 0, 1), truth, mask=m), metrics.ssim(np.clip(pred, 0, 1), truth, mask=m))
    return row


def _room_graph(preset, width, height, path, fill_params=None):
    g = Graph(frames=f"0-{len(path) - 1}")
    g.node("Scene3D", "scene", preset=preset, width=width, height=height)
    g.node("LayerMerge", "merge1", back="scene.layer0", front="scene.layer1")
    g.node("LayerMerge", "merge2", back="merge1.layer", front="scene.layer2", hidden="merge1.hidden")
    g.node("TrifocalTransfer", "render", layer="merge2.layer", hidden="merge2.hidden",
           camera=Keyed(list(map(float, path[0])), {t: list(map(float, c)) for t, c in enumerate(path)}))
    g.node("HoleFill", "fill", image="render.image", reference="merge2.layer", exposed="render.exposed",
           **(fill_params or {}))
    # The regions every method is scored in: the default HoleFill's kinds (one computation when fill is it:
    # cache keys are by content, not by name).
    g.node("HoleFill", "regions", image="render.image", reference="merge2.layer", exposed="render.exposed")
    g.node("HoleFill", "fill_within", image="render.image", reference="merge2.layer", interlayer="none",
           rest="leave")
    return g


def bench_synthetic(preset="room", width=854, height=480, path=PATH, fill_params=None):
    from . import synth3d
    scene = synth3d.scene(preset, width=width, height=height)
    g = _room_graph(preset, width, height, path, fill_params)
    reference = g.value("merge2.layer", 0).pixels
    methods = ["HoleFill (EWA + exposed)", "EWA, disocclusions by Telea", "Telea (all holes)",
               "Navier-Stokes (all holes)", "plain warp + Telea"]
    sums = {m: {} for m in methods}
    hole_share = []
    for t, cam in enumerate(path):
        truth = scene.render(tuple(cam))["rgb"]
        view = g.value("render.image", t).pixels
        filled = g.value("fill.image", t).pixels
        kinds = g.value("regions.holes", t).pixels[..., 0]
        within = g.value("fill_within.image", t).pixels
        holes = view[..., 3] <= 0
        hole_share.append(float(holes.mean()))
        regions = {"all": np.ones(holes.shape, bool), "covered": ~holes,
                   "within a layer": kinds == 1, "disocclusion": kinds == 2}
        # Regions come from HoleFill's kinds of the same transfer; 'left open' pixels count in 'all' only.
        within_open = within[..., 3] <= 0
        plain, covered = plain_forward_warp(reference[..., :3], reference[..., 4], 0, tuple(cam))
        preds = {
            methods[0]: filled[..., :3],
            methods[1]: inpaint(within[..., :3], within_open, "telea"),
            methods[2]: inpaint(view[..., :3], holes, "telea"),
            methods[3]: inpaint(view[..., :3], holes, "ns"),
            methods[4]: inpaint(plain, ~covered, "telea"),
        }
        for m, p in preds.items():
            for region, score in _scores(p, truth, regions).items():
                sums[m].setdefault(region, []).append(score)
    return methods, sums, hole_share


def _load_cones():
    from . import loaders
    root = loaders.shared_data_path()
    if root is None:
        return None
    path = os.path.join(root, "middlebury-cones")
    return loaders.load_middlebury(path) if os.path.isdir(path) else None


def bench_cones(views=(3, 4, 5, 6, 0, 1, 7, 8)):
    data = _load_cones()
    if data is None:
        return None
    im2 = data.views[2]
    h, w = im2.shape[:2]
    d = data.disp[2]  # px to im6, NaN unknown
    flow = np.dstack([-d, np.where(np.isfinite(d), 0.0, np.nan)]).astype(np.float32)
    layer = np.dstack([im2, np.ones((h, w, 1), np.float32)])
    pair = _core.ibr_pair(flow)
    centre = np.array(pair["centre"])
    rows = []
    for k in views:
        s = (k - 2) / 4.0
        cam = [*(s * centre), 0.0, 0.0, 0.0]
        view = _core.ibr_render_pair(layer, ["R", "G", "B", "A"], flow, 0.0, cam)
        # The reference as graphs/cones.yaml gives it (im2, no depth channel): HoleFill takes the depths the
        # view was transferred at.
        filled, kinds, summary = _core.ibr_fill_holes(view, np.dstack([layer, np.zeros((h, w, 1), np.float32)]),
                                                      ["R", "G", "B", "A", "L"])
        truth = data.views[k]
        holes = view[..., 3] <= 0
        # The plain warp: x_k = x - s d, nearest (largest disparity) first.
        ok = np.isfinite(d)
        ys, xs = np.nonzero(ok)
        tx = np.floor(xs + 0.5 - s * d[ok]).astype(np.int64)
        keep = (tx >= 0) & (tx < w)
        plain, plain_cov = _zbuffer(im2, (ys * w + xs)[keep], ys[keep] * w + tx[keep], -d[ok][keep])  # larger disparity: nearer
        # Pixels the view sees beyond im2's frame are nobody's to fill: leave out the strip at that side.
        strip = int(np.ceil(abs(s) * np.nanmax(d)))
        inside = np.ones((h, w), bool)
        if s > 0:
            inside[:, w - strip:] = False
        elif s < 0:
            inside[:, :strip] = False
        covered_both = ~holes & plain_cov & inside
        hole_eval = holes & inside
        row = {"view": k, "s": s, "holes": float(hole_eval.mean()),
               "transfer": metrics.psnr(view[..., :3], truth, mask=covered_both),
               "plain warp": metrics.psnr(plain, truth, mask=covered_both)}
        for name, pred in (("EWA", filled[..., :3]), ("Telea", inpaint(view[..., :3], holes, "telea")),
                           ("NS", inpaint(view[..., :3], holes, "ns"))):
            row["holes " + name] = metrics.psnr(np.clip(pred, 0, 1), truth, mask=hole_eval)
            row["all " + name] = metrics.psnr(np.clip(pred, 0, 1), truth, mask=inside)
        row["all plain+Telea"] = metrics.psnr(inpaint(plain, ~plain_cov, "telea"), truth, mask=inside)
        rows.append(row)
    return pair, rows


def bench_speed(preset="room", width=854, height=480, repeats=30, camera=(0.15, -0.1, 0.3, 1, -2, 1),
                fill_params=None):
    g = _room_graph(preset, width, height, [camera])
    layer = np.ascontiguousarray(g.value("merge2.layer", 0).pixels)
    hidden = np.ascontiguousarray(g.value("merge2.hidden", 0).full())
    fp = fill_params or {}
    t = _core.ibr_timings(layer, hidden, 0.0, list(camera), repeats, fp.get("search", 8), fp.get("max_radius", 8.0),
                          fp.get("intralayer", "ewa") == "ewa",
                          **({"edge_margin": fp["edge_margin"]} if "edge_margin" in fp else {}))
    return {k: (statistics.median(v) if isinstance(v, list) else v) for k, v in t.items()}


SWEEP = [("search 2", {"search": 2}), ("search 4", {"search": 4}), ("search 8 (default)", {}),
         ("search 16", {"search": 16}), ("max_radius 2", {"max_radius": 2.0}),
         ("no EWA (pull-push)", {"intralayer": "none"}), ("edge_margin 0", {"edge_margin": 0})]


def sweep(args):
    """HoleFill's knobs against its time and the room's PSNR (all pixels, and inside the holes within a layer)."""
    from .bench import _plot_speed_against_error
    points = []
    print(f"\nHoleFill sweep, synthetic '{args.preset}' {args.width}x{args.height}, {len(PATH)} views; HoleFill ms "
          f"median of {args.repeats}")
    print(f"{'setting':22s}{'ms':>8s}{'PSNR all':>10s}{'within':>9s}{'between':>9s}")
    for label, params in SWEEP:
        methods, sums, _ = bench_synthetic(args.preset, args.width, args.height, fill_params=params)
        mean = {r: statistics.mean(v[0] for v in sums[methods[0]][r] if np.isfinite(v[0])) for r in sums[methods[0]]}
        ms = bench_speed(args.preset, args.width, args.height, args.repeats, fill_params=params)["hole_fill"]
        print(f"{label:22s}{ms:8.2f}{mean['all']:10.2f}{mean['within a layer']:9.2f}{mean['disocclusion']:9.2f}")
        points.append((label, ms, mean["all"], mean["within a layer"]))
    _plot_speed_against_error(points, args.plot, title="HoleFill: PSNR all (filled), within a layer (ring)",
                              yfmt="{:.2f}")
    print(f"plot: {args.plot}")


def _synthetic_table(preset, width, height):
    methods, sums, share = bench_synthetic(preset, width, height)
    regions = ["all", "covered", "within a layer", "disocclusion"]
    lines = [f"Synthetic `{preset}` {width} x {height}, {len(PATH)} views along a path, holes "
             f"{100 * statistics.mean(share):.1f}% of the pixels: mean PSNR dB / SSIM against the exact render "
             "(a region without pixels in a scene: -)", "",
             "| method | " + " | ".join(regions) + " |", "|---|" + "---:|" * len(regions)]
    for m in methods:
        cells = []
        for r in regions:
            vals = [v for v in sums[m].get(r, []) if np.isfinite(v[0])]
            cells.append(f"{statistics.mean(v[0] for v in vals):.2f} / {statistics.mean(v[1] for v in vals):.3f}"
                         if vals else "-")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return lines


def run(args):
    if getattr(args, "sweep", False):
        return sweep(args)
    import datetime
    import platform
    out = [f"`python -m swgraph.bench render --preset {args.preset} --repeats {args.repeats}` "
           f"({datetime.date.today()}, {platform.machine()}, {os.cpu_count()} cores, commit {provenance.commit()})", ""]
    for preset in dict.fromkeys([args.preset, "planes"]):
        out += _synthetic_table(preset, args.width, args.height) + [""]

    cones = bench_cones()
    if cones is None:
        out += ["middlebury-cones: ../shared/data not found, skipped", ""]
    else:
        pair, rows = cones
        out += [f"Middlebury cones: im2 and its disparity to im6 -> view k at s = (k - 2) / 4 of the baseline, "
                f"HoleFill given the reference as `graphs/cones.yaml` gives it (no depth channel); pair model "
                f"{pair['model']}, focal {pair['focal']:.0f} px ({pair['focal_source']}), {pair['inliers']} of "
                f"{pair['samples']} samples inliers; PSNR dB against the real view, without the strip it sees "
                "beyond im2's frame", "",
                "| view | holes | transfer | plain warp | holes: HoleFill / Telea / NS | "
                "all: HoleFill / Telea / NS / plain warp + Telea |", "|---:|---:|---:|---:|---:|---:|"]
        for r in rows:
            out.append(f"| {r['view']} | {100 * r['holes']:.1f}% | {r['transfer']:.2f} | {r['plain warp']:.2f} | "
                       f"{r['holes EWA']:.2f} / {r['holes Telea']:.2f} / {r['holes NS']:.2f} | "
                       f"{r['all EWA']:.2f} / {r['all Telea']:.2f} / {r['all NS']:.2f} / {r['all plain+Telea']:.2f} |")
        out.append("")

    sp = bench_speed(args.preset, args.width, args.height, args.repeats)
    total = sp["transfer_with_hidden"] + sp["hole_fill"]
    out.append(f"Speed, {args.width} x {args.height}, three layers merged once, median of {args.repeats} runs, "
               f"{sp['threads']} OpenCV threads (ms): transfer alone {sp['transfer']:.2f}, with the hidden pixels' "
               f"exposure {sp['transfer_with_hidden']:.2f}, HoleFill {sp['hole_fill']:.2f}: {total:.2f} ms = "
               f"{1000 / total:.0f} frames/s; cv::warpPerspective of the float RGBA frame "
               f"{sp['warp_perspective']:.2f} ms (transfer / warp {sp['transfer'] / sp['warp_perspective']:.2f}x); "
               f"the two alone, alternating: transfer {sp['transfer_paired']:.2f}, warp "
               f"{sp['warp_perspective_paired']:.2f} ms ({sp['transfer_paired'] / sp['warp_perspective_paired']:.2f}x)")
    print("\n".join(out))
    if getattr(args, "markdown", None):
        with open(args.markdown, "w") as f:
            f.write("# Novel views: TrifocalTransfer and HoleFill beside inpainting\n\n" + "\n".join(out) + "\n")
    return 0
