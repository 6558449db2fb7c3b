"""`python -m swgraph.bench cluster`: the engine benchmark's graph and the astaire graph run cold on this machine
and on Dask LocalClusters of 1 and 2 worker processes, side by side in one run; the scheduling overhead per
task; and, from the local run's own split of node time into the chains (serial) and the rest, a projection of
a long shot on N machines."""
import datetime
import os
import platform
import shutil
import statistics
import tempfile
import time

from . import provenance
from .graphfile import load

def _graphs(args, root):
    from .bench import ENGINE_GRAPH
    engine = os.path.join(root, "engine", "g.yaml")
    os.makedirs(os.path.dirname(engine))
    with open(engine, "w") as f:
        f.write(ENGINE_GRAPH.format(last=args.frames - 1, w=args.width, h=args.height))
    # The checkout's graphs/ (the graph reads its paint script beside it), without a cache or outputs.
    graphs = os.path.join(os.getcwd(), "graphs")
    shutil.copytree(graphs, os.path.join(root, "astaire"), ignore=shutil.ignore_patterns(".swgraph-cache", "out"))
    astaire = os.path.join(root, "astaire", "astaire.yaml")
    return [("engine benchmark's graph", engine, None), ("astaire.yaml", astaire, args.astaire_frames)]


def _run(path, frames, dask, cache):
    g = load(path)
    t0 = time.perf_counter()
    report = g.run(frames=frames, jobs=2 if dask is None else 1, cache=cache, dask=dask)
    return time.perf_counter() - t0, report, g


def bench_cluster(args):
    import distributed
    from . import cluster
    root = tempfile.mkdtemp(prefix="swgraph-bench-cluster-")
    rows, projections = [], []
    clients = {}
    try:
        for n in (1, 2):
            lc = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                          silence_logs=40)
            clients[n] = (distributed.Client(lc), lc)
        for label, path, frames in _graphs(args, root):
            walls = {k: [] for k in ("local", "local:1", "local:2")}
            local_report, g = None, None
            for rep in range(args.repeats):
                for key in walls:  # alternated, each into an empty cache
                    cache = os.path.join(root, f"cache-{rep}-{key}")
                    out = os.path.join(os.path.dirname(path), "out")
                    shutil.rmtree(out, ignore_errors=True)
                    dask = None if key == "local" else clients[int(key.split(":")[1])][0]
                    wall, report, g = _run(path, frames, dask, cache)
                    walls[key].append(wall)
                    if key == "local":
                        local_report = report
                    shutil.rmtree(cache, ignore_errors=True)
            g.resolve_range()
            frame_list = g._frames(frames)
            nframes = len(frame_list)
            med = {k: statistics.median(v) for k, v in walls.items()}
            ntasks = {w: len(cluster.plan(g, frame_list, g.output_nodes(), w)) for w in (1, 2)}
            overhead = (med["local:1"] - med["local"]) / ntasks[1]
            rows.append((label, nframes, med, ntasks, overhead))
            # The chains' node time is serial whatever the machines; the rest divides among them.
            chains = cluster.chains(g, g.output_nodes())
            in_chain = {n for c in chains for n in c}
            nodes = local_report["nodes"]
            chain_s = sum(s["seconds"] for n, s in nodes.items() if n in in_chain) / nframes
            rest_s = sum(s["seconds"] for n, s in nodes.items() if n not in in_chain) / nframes
            projections.append((label, chain_s, rest_s, overhead, len(chains)))
    finally:
        for client, lc in clients.values():
            client.close()
            lc.close()
        shutil.rmtree(root, ignore_errors=True)

    lines = ["# A run on a Dask cluster, beside a run on this machine", "",
             f"`python -m swgraph.bench cluster --repeats {args.repeats}"
             + (f" --frames {args.frames}" if args.frames != 170 else "")
             + (f" --width {args.width} --height {args.height}" if (args.width, args.height) != (854, 480) else "")
             + (f" --astaire-frames {args.astaire_frames}" if args.astaire_frames else "")
             + (f" --markdown {args.markdown}" if args.markdown else "")
             + f"` ({datetime.date.today()}, {platform.machine()}, {os.cpu_count()} cores, commit "
             f"{provenance.commit()}; each run cold, into an empty cache; medians of {args.repeats}, the three "
             "alternated). A LocalCluster's workers are processes of this machine, one thread each, started before "
             "the runs; a local run uses `--jobs 2`.", "",
             "| graph | frames | local `--jobs 2` (s) | `local:1` (s) | `local:2` (s) | tasks (1 / 2 workers) "
             "| overhead a task (s) |", "|---|---:|---:|---:|---:|---:|---:|"]
    for label, nframes, med, ntasks, overhead in rows:
        lines.append(f"| {label} | {nframes} | {med['local']:.2f} | {med['local:1']:.2f} | {med['local:2']:.2f} | "
                     f"{ntasks[1]} / {ntasks[2]} | {overhead:.2f} |")
    lines += ["", "The overhead a task is `local:1`'s wall time less the local run's, over its tasks: scheduling, "
              "each task's engine and graph set up in its worker, and the values kept in memory only (Read, Synth, "
              "Over, ...) made again by each task that needs them. On this 2-core machine `local:2` shares the cores "
              "the local run's two jobs use, so it shows the split working, not a speed-up.", "",
              "## A 2,000-frame shot on N machines, on paper", "",
              "From the local run's own node time per frame, split into the chains' (sequential nodes and coupled "
              "groups: a frame waits for the one before, so it is serial however many machines there are) and the "
              "rest (frame-parallel, divided among the machines' cores): T(N) = max(chains, (chains + rest) / 2N) "
              "x 2,000 frames for N machines like this one (2 cores each), plus the overhead a task times the tasks "
              "a machine runs (4 frame ranges per machine, each with a chain segment per chain); a shared "
              "filesystem as fast as this disk assumed. A bound, not a measurement: the local run itself reaches "
              "(chains + rest) / wall time of the cores it has.", "",
              "| graph | chains, s a frame | rest, s a frame | N = 1 | 2 | 4 | 8 | 16 | 32 |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for label, chain_s, rest_s, overhead, nchains in projections:
        cells = []
        for n in (1, 2, 4, 8, 16, 32):
            t = max(chain_s, (chain_s + rest_s) / (2 * n)) * 2000 + overhead * 4 * (nchains + 1)
            cells.append(f"{t / 60:.1f} min")
        lines.append(f"| {label} | {chain_s:.3f} | {rest_s:.3f} | " + " | ".join(cells) + " |")
    lines += ["", "What stays serial is the chains: for the astaire graph the tracker coupled with RegisterBG and the "
              "mosaic; beyond the N where (chains + rest) / 2N falls below the chains, more machines do not help a "
              "single shot (a batch of shots, each its own chain, runs side by side)."]
    provenance.publish(lines, args.markdown)
    return 0
