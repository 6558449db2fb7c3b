"""The swgraph command: run, nodes, dot, cache, synth, eval, pose, correct."""
import argparse
import json
import os
import sys
import threading

import yaml

from . import _core
from .errors import GraphError
from .graph import CACHE_DIR_NAME, node_types, open_cache, shown_path
from .graphfile import load
from .progress import ProgressPrinter


def _parse_set(text):
    """NODE.PARAM=VALUE or NODE.PARAM@FRAME=VALUE; the value is read as YAML (2.0, true, [1, 2], text)."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise GraphError(f"--set '{text}': write NODE.PARAM=VALUE or NODE.PARAM@FRAME=VALUE", port="--set")
    target, raw = text.split("=", 1)
    node, param = target.split(".", 1)
    frame = None
    if "@" in param:
        param, f = param.split("@", 1)
        try:
            frame = int(f)
        except ValueError:
            raise GraphError(f"--set '{text}': '{f}' is not a frame number", node, param) from None
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return node, param, frame, value


def cmd_run(args):
    graph = load(args.graph)
    for s in args.set or []:
        node, param, frame, value = _parse_set(s)
        if node not in graph.nodes:
            raise GraphError(f"--set names no node '{node}'", port="--set")
        graph.nodes[node].set(param, value, frame)
    graph.resolve_range()  # frames: auto, from the paths as set
    if args.frames and graph.widen(args.frames) and not args.quiet:
        print(f"swgraph: --frames {args.frames} reaches beyond {args.graph}'s range: running with frames {graph.frames}",
              file=sys.stderr)
    cache = open_cache(args.cache or graph.default_cache_dir(), _size(args.memory), args.cache_compression)
    progress = None if args.quiet else ProgressPrinter()
    report = graph.run(frames=args.frames, jobs=args.jobs, cache=cache, explain=args.explain, progress=progress,
                       dask=args.dask)
    flags = graph.frame_flags(report, args.frames, cache) if args.stats or not args.quiet else []
    if args.stats:
        stats = {"seconds": report["seconds"], "nodes": report["nodes"], "flags": flags}
        with open(args.stats, "w") as f:
            json.dump(stats, f, indent=2)
    if args.explain:
        for line in report["explanations"]:
            print(line)
    if not args.quiet:
        computed = sum(n["computed"] for n in report["nodes"].values())
        cached = sum(n["cached"] for n in report["nodes"].values())
        for f in flags:
            print(f"{f['node']} @{f['frame']}: {f['message']}", file=sys.stderr)
        print(f"swgraph: {computed} computed, {cached} cached in {report['seconds']:.2f} s", file=sys.stderr)
        written = _written(graph)
        if written:
            print("outputs: " + ", ".join(written), file=sys.stderr)
        for p in report.get("previews", []):
            print(f"preview: {os.path.relpath(p)}", file=sys.stderr)
    return 0


def _size(text):
    """512M, 4G, 1.5G or a number of bytes."""
    units = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
    t = str(text).strip().upper().rstrip("B")
    try:
        return int(float(t[:-1]) * units[t[-1]]) if t and t[-1] in units else int(t)
    except ValueError:
        raise GraphError(f"--memory '{text}' is not a size (write 512M or 4G)", port="--memory") from None


def _written(graph):
    return [os.path.relpath(os.path.join(graph.base_dir, p)) for _, p in graph.write_paths(graph.output_nodes())]


def cmd_nodes(args):
    types = node_types()
    if args.markdown:
        from .nodedocs import write_pages
        chosen = {args.type: types[args.type]} if args.type in types else types
        for name in write_pages(chosen, args.markdown):
            print(os.path.join(args.markdown, name))
        return 0
    if args.type:
        if args.type not in types:
            import difflib
            near = difflib.get_close_matches(args.type, list(types), 1)
            raise GraphError(f"unknown node type '{args.type}'" + (f" (did you mean '{near[0]}'?)" if near else ""))
        names = [args.type]
    else:
        names = sorted(types)
    for name in names:
        spec = types[name]
        flags = [f for f in ("sequential", "sink") if spec[f]]
        print(f"{name} (version {spec['version']}{', ' + ', '.join(flags) if flags else ''}): {spec['doc']}")
        for p in spec["inputs"]:
            print(f"  input  {p['name']}: {p['type']}{' (optional)' if p['optional'] else ''}  {p['doc']}")
        for p in spec["outputs"]:
            print(f"  output {p['name']}: {p['type']}  {p['doc']}")
        for p in spec["params"]:
            kind = p["type"] + (f" of {p['size']}" if p["size"] else "") + (
                f" {{{', '.join(p['choices'])}}}" if p["choices"] else "")
            if p.get("min") is not None or p.get("max") is not None:
                kind += " in [%s, %s]" % tuple("%g" % p[k] if p.get(k) is not None else "" for k in ("min", "max"))
            print(f"  param  {p['name']}: {kind} = {json.dumps(p['default'])}  {p['doc']}")
        if len(names) > 1:
            print()
    return 0


def cmd_dot(args):
    graph = load(args.graph)
    print("digraph swgraph {")
    print("  rankdir=LR; node [shape=box, style=rounded];")
    for i, g in enumerate(graph.groups):
        print(f"  subgraph cluster_{i} {{ label=\"coupled x{g['iterations']}\"; style=dashed; "
              + " ".join(f'"{m}";' for m in g["members"]) + " }")
    outputs = set(graph.output_nodes())
    for n in graph.nodes.values():
        style = ", peripheries=2" if n.name in outputs else ""
        print(f'  "{n.name}" [label="{n.name}\\n{n.type}"{style}];')
    for n in graph.nodes.values():
        for port, c in n.inputs.items():
            label = f"{c.output} -> {port}" + (f" @{c.offset:+d}" if c.offset else "")
            print(f'  "{c.node}" -> "{n.name}" [label="{label}"];')
    print("}")
    return 0


def cmd_cache(args):
    if args.cache:
        directory = args.cache
    elif args.graph:
        directory = os.path.join(os.path.dirname(os.path.abspath(args.graph)), CACHE_DIR_NAME)
    else:
        directory = os.path.join(os.getcwd(), CACHE_DIR_NAME)
    if not os.path.isdir(directory):
        raise GraphError(f"no cache at {directory}")
    cache = open_cache(directory)
    if args.action == "stats":
        s = cache.stats()
        print(f"cache {directory}: {s['values']} values ({s['value_bytes'] / 1e6:.1f} MB), "
              f"{s['actions']} actions, {s['temporaries']} temporary files")
        shares = sorted(s["by_node"].items(), key=lambda kv: -kv[1][1])
        if shares:
            width = max(len(name or "(no record)") for name, _ in shares)
            print(f"  {'node':<{width}}  values       MB")
            for name, (values, size) in shares:
                print(f"  {name or '(no record)':<{width}}  {values:6d}  {size / 1e6:7.1f}")
        if args.graph:
            # What the graph's nodes keep in memory only: cheaper to compute again than to read back.
            specs = node_types()
            memory = sorted(name for name, n in load(args.graph).nodes.items()
                            if n.type in specs and not specs[n.type]["disk_cache"])
            if memory:
                print("  in memory only (cheaper to compute again than to read back): " + ", ".join(memory))
    elif args.action == "verify":
        r = cache.verify()
        for path in r["damaged"]:
            print(f"removed damaged entry {path}")
        for path in r["temporaries"]:
            print(f"removed a killed run's temporary file {path}")
        print(f"cache {directory}: {r['checked']} entries checked, {len(r['damaged'])} damaged and removed")
        return 1 if r["damaged"] else 0
    else:
        cache.clean()
        print(f"cache {directory}: cleaned")
    return 0


def cmd_synth(args):
    from .synthnode import write_clip
    progress = None if args.quiet else ProgressPrinter()
    from .synth import VIEWS
    views = list(VIEWS) if args.views == "all" else [] if args.views == "none" else args.views.split(",")
    unknown = [v for v in views if v not in VIEWS]
    if unknown:
        raise GraphError(f"--views: unknown view '{unknown[0]}' (views: {', '.join(VIEWS)}, all, none)")
    report = write_clip(args.preset, args.out, seed=args.seed, frames=args.frames, jobs=args.jobs, progress=progress,
                        views=views)
    if not args.quiet:
        print(f"swgraph: wrote {args.preset} to {args.out} (image, alpha, background, depth sequences and "
              f"groundtruth.json) in {report['seconds']:.1f} s", file=sys.stderr)
    return 0


def cmd_eval(args):
    from .evaluate import evaluate, format_table
    results = evaluate(args.run, args.truth)
    if not results:
        raise GraphError(f"nothing in {args.run} could be scored against {args.truth} "
                         "(name outputs *matte*, *background*, camera*.json or pose*.json)")
    print(format_table(results))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return 0


def cmd_pose(args):
    from .corrections import export_pose
    text = export_pose(args.graph, args.node, args.frame, args.out, args.cache)
    if not args.out:
        print(text)
    return 0


def cmd_correct(args):
    from .corrections import correct
    print(correct(args.graph, args.node, args.frame, args.pose), file=sys.stderr)
    return 0


def cmd_ui(args):
    try:
        from .ui.server import Server
    except ImportError as e:
        raise GraphError(f"swgraph ui needs {e.name} (make setup installs it)") from None
    server = Server(args.graph, args.host, args.port, args.cache, args.jobs)
    url = server.start()
    print(f"swgraph ui: {shown_path(os.path.abspath(args.graph))} at {url}", flush=True)
    if not args.no_browser:
        import webbrowser
        webbrowser.open(url)
    try:
        threading.Event().wait()
    finally:
        server.stop()
    return 0


def job_count(text):
    """--jobs: 0 (every core) up to 4 per core; more only queues work and memory."""
    limit = 4 * (os.cpu_count() or 1)
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
    if not 0 <= n <= limit:
        raise argparse.ArgumentTypeError(f"{n} is not 0 (every core) to {limit} (4 per core on this machine)")
    return n


def build_parser():
    p = argparse.ArgumentParser(prog="swgraph", description="Layered video editing as a node graph.")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="evaluate a graph's outputs")
    r.add_argument("graph")
    r.add_argument("--frames", help="frames to evaluate, e.g. 1-20,30,40-60x2 (default: the graph's range)")
    r.add_argument("--set", action="append", metavar="NODE.PARAM[@FRAME]=VALUE",
                   help="override a parameter, or key it at one frame")
    r.add_argument("--cache", help=f"cache directory (default: {CACHE_DIR_NAME} beside the graph file)")
    r.add_argument("--memory", default="2G",
                   help="size of the in-memory value cache in front of the disk cache (default: 2G)")
    r.add_argument("--cache-compression", choices=list(_core.CACHE_COMPRESSIONS),
                   help=f"how the disk cache stores images (default: {_core.DEFAULT_CACHE_COMPRESSION}, the fastest "
                        "to write of the lossless codecs that compress; zip: about 2/3 of its size, 3-4x slower)")
    r.add_argument("--jobs", type=job_count, default=0, help="frames computed in parallel (default: all cores)")
    r.add_argument("--explain", action="store_true", help="say why each recomputed (node, frame) was recomputed")
    r.add_argument("--stats", metavar="FILE", help="write per-node computed/cached counts and seconds, and the flagged frames, as JSON")
    r.add_argument("--quiet", action="store_true", help="no progress, no flagged frames and no summary")
    r.add_argument("--dask", metavar="ADDRESS", help="run on a Dask cluster: a scheduler's tcp://host:8786, or local:N "
                   "(N worker processes here); the cache must be a folder every worker reaches (docs/cluster.md)")
    r.set_defaults(fn=cmd_run)
    n = sub.add_parser("nodes", help="list node types with their ports and parameters")
    n.add_argument("type", nargs="?")
    n.add_argument("--markdown", metavar="DIR", help="write one page per node type (and an index) into DIR "
                   "(docs/nodes)")
    n.set_defaults(fn=cmd_nodes)
    d = sub.add_parser("dot", help="print a graph in Graphviz dot")
    d.add_argument("graph")
    d.set_defaults(fn=cmd_dot)
    sy = sub.add_parser("synth", help="write a synthetic dancer clip with its ground truth")
    from .synth import PRESETS
    sy.add_argument("preset", choices=list(PRESETS))
    sy.add_argument("--out", required=True, help="folder for the sequences and groundtruth.json")
    sy.add_argument("--seed", type=int, default=0)
    sy.add_argument("--frames", type=int, help="number of frames (default: the preset's)")
    sy.add_argument("--views", default="all",
                    help="virtual views to render as well: all (default), none, or names: left,up,dolly")
    sy.add_argument("--jobs", type=job_count, default=0)
    sy.add_argument("--quiet", action="store_true")
    sy.set_defaults(fn=cmd_synth)
    ev = sub.add_parser("eval", help="score a run's outputs against ground truth")
    ev.add_argument("run", help="folder of a run's written outputs")
    ev.add_argument("truth", help="a `swgraph synth` clip folder, or a DAVIS annotation folder")
    ev.add_argument("--json", metavar="FILE", help="also write the scores, per frame, as JSON")
    ev.set_defaults(fn=cmd_eval)
    po = sub.add_parser("pose", help="print (or write) the pose a Track node found at a frame, as a pose file")
    po.add_argument("graph")
    po.add_argument("--node", required=True)
    po.add_argument("--frame", type=int, required=True)
    po.add_argument("--out", metavar="FILE", help="write it here instead of printing it")
    po.add_argument("--cache", help="cache directory")
    po.set_defaults(fn=cmd_pose)
    co = sub.add_parser("correct", help="key a Track node's pose at a frame in the graph file (the tracker restarts there)")
    co.add_argument("graph")
    co.add_argument("--node", required=True)
    co.add_argument("--frame", type=int, required=True)
    co.add_argument("--pose", required=True, metavar="FILE", help="pose file (JSON or YAML; see `swgraph pose`)")
    co.set_defaults(fn=cmd_correct)
    u = sub.add_parser("ui", help="the viewer in a browser: scrub, drag a joint where the tracker slipped, Apply, see the run")
    u.add_argument("graph")
    u.add_argument("--host", default="127.0.0.1", help="address to listen on (default: 127.0.0.1, this machine only)")
    u.add_argument("--port", type=int, default=8765, help="port (default: 8765; 0: any free one)")
    u.add_argument("--no-browser", action="store_true", help="print the URL only")
    u.add_argument("--cache", help=f"cache directory (default: {CACHE_DIR_NAME} beside the graph file)")
    u.add_argument("--jobs", type=job_count, default=0, help="frames computed in parallel (default: all cores)")
    u.set_defaults(fn=cmd_ui)
    c = sub.add_parser("cache", help="inspect, verify or empty a cache")
    c.add_argument("action", choices=["stats", "verify", "clean"])
    c.add_argument("graph", nargs="?", help="the graph whose default cache to use")
    c.add_argument("--cache", help="cache directory")
    c.set_defaults(fn=cmd_cache)
    return p


def main(argv=None):
    import signal
    # Output piped into `head` and closed: end quietly, as every command-line tool does (no traceback).
    if hasattr(signal, "SIGPIPE"):
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except GraphError as e:
        print(f"swgraph: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("swgraph: interrupted (the cache stays valid)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
