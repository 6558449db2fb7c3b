"""`python -m swgraph.bench ui`: how long the viewer waits for a frame's preview from a warm cache.

A graph over the synthetic astaire clip (Track coupled with RegisterBG, MattePrior and SplineRefine, 854 x 480)
is run once; then each preview the page asks for (`GET /api/image/...png` over HTTP, the server in this process)
is timed beside reading the same cached value in Python (`Graph.value(..., cached_only=True)`), and beside that
read plus `cv2.imencode` to PNG at OpenCV's default level: what a script showing the frame would do."""
import datetime
import os
import platform
import shutil
import statistics
import tempfile
import time
import urllib.request

from . import provenance
from .graphfile import load

GRAPH = """\
frames: 0-{last}
nodes:
  plate: {{type: Synth, preset: astaire}}
  track:
    type: Track
    image: plate.image
    background: register.prior_background
    skeleton: full19
    pose: {pose}
  register: {{type: RegisterBG, image: plate.image, mask: track.matte, model: translation}}
  matte_prior: {{type: MattePrior, image: plate.image, coarse: track.matte, background: register.prior_background}}
  refine: {{type: SplineRefine, matte: matte_prior.matte, coarse: track.matte, likelihood: matte_prior.likelihood}}
  write: {{type: Write, image: refine.matte, path: out/matte.####.png}}
coupled:
  - {{nodes: [track, register], iterations: 2}}
outputs: [write]
"""


def bench_ui(args):
    import cv2
    from .ui.server import Server
    root = tempfile.mkdtemp(prefix="swgraph-bench-ui-")
    try:
        from .synth import Scene
        pose = str([round(float(v), 3) for v in Scene("astaire", 0).truth(0).joints.reshape(-1)])  # frame 0's
        path = os.path.join(root, "g.yaml")
        with open(path, "w") as f:
            f.write(GRAPH.format(last=args.frames - 1, pose=pose))
        g = load(path)
        g.run(cache=os.path.join(root, "cache"))
        server = Server(path, port=0, cache=os.path.join(root, "cache"))
        server.start()
        cases = [("the registered background (RGBA, on disk in the cache)", "register", "background", None),
                 ("the final matte (A, on disk)", "refine", "matte", "A"),
                 ("the coarse matte (A, on disk)", "track", "matte", "A")]
        rows = []
        frames = list(range(args.frames))
        for label, node, output, channel in cases:
            url = f"{server.base}/api/image/{node}/{output}/{{t}}.png?token={server.token}" + \
                (f"&channel={channel}" if channel else "")
            g2 = server.session.graph()

            def http(t):
                with urllib.request.urlopen(url.format(t=t)) as r:
                    r.read()

            def python(t):
                g2.value(f"{node}.{output}", t, cache=server.session.cache, cached_only=True)

            def python_png(t):
                px = g2.value(f"{node}.{output}", t, cache=server.session.cache, cached_only=True).full()
                cv2.imencode(".png", (px.clip(0, 1) * 255).astype("uint8")[..., :3])
            for fn in (http, python, python_png):
                fn(0)  # once before timing: the process's first request starts its workers
            rows.append((label, *[_ms(fn, frames, args.repeats) for fn in (http, python, python_png)]))
        server.stop()
    finally:
        shutil.rmtree(root, ignore_errors=True)
    lines = ["# The viewer's previews", "",
             f"`python -m swgraph.bench ui --frames {args.frames} --repeats {args.repeats}` "
             f"({datetime.date.today()}, {platform.machine()}, {os.cpu_count()} cores, commit {provenance.commit()}; "
             f"the synthetic astaire clip, 854 x 480, from a warm cache (values in the memory cache, as in a viewer session); ms per preview, the median over "
             f"{args.repeats} passes over {args.frames} frames)", "",
             "| preview | `GET /api/image/...png` | Python: `Graph.value(cached_only=True)` | the same + `cv2.imencode` PNG |",
             "|---|---:|---:|---:|"]
    for label, a, b, c in rows:
        lines.append(f"| {label} | {a:.1f} | {b:.1f} | {c:.1f} |")
    provenance.publish(lines, args.markdown)
    return 0


def _ms(fn, frames, repeats):
    times = []
    for _ in range(repeats):
        for t in frames:
            t0 = time.perf_counter()
            fn(t)
            times.append(1000 * (time.perf_counter() - t0))
    return statistics.median(times)
