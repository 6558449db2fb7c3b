"""A run on a Dask cluster (`swgraph run GRAPH --dask ADDRESS|local:N`, `Graph.run(dask=...)`) over a shared cache.

The work is split by what the engine already knows. The sequential nodes and the coupled groups (and what they
read) are chains, one per set that depends on itself, each cut into frame segments that run one after the
other on whichever worker is free, the chains side by side; the rest, frame-parallel, runs in frame ranges, a
range once every chain has reached its last frame. Every task
is one engine run on a worker over the same cache directory: a value made by one task is a cache hit for the
next, and the cache's atomic writes and checksums mean a task killed half-way (a worker that dies) leaves
nothing that is believed; Dask runs the task again elsewhere. Nothing here is imported without --dask."""
import os
import time

from .errors import GraphError


def connect(dask):
    """(client, cluster or None) for 'local:N', a scheduler's address, or a distributed.Client."""
    import distributed
    if isinstance(dask, distributed.Client):
        return dask, None
    if isinstance(dask, str) and dask.startswith("local:"):
        try:
            n = int(dask.split(":", 1)[1])
        except ValueError:
            n = 0
        if n < 1:
            raise GraphError(f"'{dask}': local:N takes a number of worker processes, 1 or more", port="--dask")
        # One thread per worker: the engine parallelises inside a task, and a worker is a process of its own.
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=40)
        return distributed.Client(cluster), cluster
    if isinstance(dask, str) and "://" in dask:
        try:
            return distributed.Client(dask, timeout=30), None
        except (OSError, TimeoutError) as e:
            raise GraphError(f"cannot reach the Dask scheduler at {dask}: {e}", port="--dask") from None
    raise GraphError(f"'{dask}' is not a scheduler address (tcp://host:8786) nor local:N", port="--dask")


def _upstream(graph, name):
    """The nodes `name` reads, directly or not (itself included)."""
    seen, stack = set(), [name]
    while stack:
        n = stack.pop()
        if n in seen or n not in graph.nodes:
            continue
        seen.add(n)
        stack.extend(c.node for c in graph.nodes[n].inputs.values())
    return seen


def chains(graph, targets):
    """The sequential nodes and coupled-group members that the targets read, directly or not, as independent
    chains: two are one chain where one reads the other (through anything) or they share a group."""
    grouped = {m: i for i, g in enumerate(graph.groups) for m in g["members"]}
    reach = set().union(*(_upstream(graph, t) for t in targets)) if targets else set()
    ordered = sorted(n for n in reach
                     if n in grouped or (graph._spec(graph.nodes[n].type) or {}).get("sequential"))
    owner = {n: n for n in ordered}  # union-find

    def root(n):
        while owner[n] != n:
            owner[n] = owner[owner[n]]
            n = owner[n]
        return n
    for n in ordered:
        for m in _upstream(graph, n) & owner.keys():
            owner[root(m)] = root(n)
    by_group = {}
    for n in ordered:
        if n in grouped:
            first = by_group.setdefault(grouped[n], n)
            owner[root(n)] = root(first)
    out = {}
    for n in ordered:
        out.setdefault(root(n), []).append(n)
    return sorted(out.values())


def plan(graph, frame_list, targets, workers):
    """The run's tasks in submission order: (kind, [(node, frames)], [indices of the tasks it waits for]). Each
    chain is cut into segments run one after the other (a segment runs the chain through its piece's last
    frame: the engine computes only what the cache lacks); the chains, independent, side by side; a piece of
    the frame-parallel work once every chain has reached its last frame."""
    tasks = []
    last = {}  # chain index -> its latest segment's task
    wanted = {t: set(graph.write_frames(t, frame_list)) for t in targets}  # (a mosaic's Write: the last frame)
    found = chains(graph, targets)
    for piece in _pieces(frame_list, 4 * workers):
        upto = [f for f in frame_list if f <= piece[-1]]
        for c, chain in enumerate(found):
            tasks.append(("chain", [(n, upto) for n in chain], [last[c]] if c in last else []))
            last[c] = len(tasks) - 1
        part = [(t, sorted(wanted[t] & set(piece))) for t in targets]
        part = [(t, fs) for t, fs in part if fs]
        if part:
            tasks.append(("frames", part, sorted(last.values())))
    return tasks


def _pieces(frames, parts):
    size = max(1, -(-len(frames) // parts))
    return [frames[i:i + size] for i in range(0, len(frames), size)]


def _run_task(graph, targets, cache_dir, memory_limit, jobs, after=None, topic=None, task=0, explain=False,
              history="", history_out=""):
    """On a worker: one engine run of [(node, frames)] over the shared cache; its report. `after`: the tasks it
    waits for (futures passed as an argument are Dask's dependencies; their values are not used). `topic`: where its
    progress goes (the client's progress line), a message a tenth of a second at most, and the last. It
    leaves its history entries in `history_out`, for the client to merge into `history`; with `explain` it
    explains each recomputed (node, frame) against `history` as it was when the run began."""
    from .graph import open_cache
    engine = graph.engine(open_cache(cache_dir, memory_limit))
    progress = None
    if topic:
        from distributed import get_worker
        worker, last = get_worker(), [0.0]

        def progress(node, frame, done, total, cached):
            now = time.monotonic()
            if done == total or now - last[0] >= 0.1:
                last[0] = now
                worker.log_event(topic, {"task": task, "node": node, "frame": frame, "done": done, "total": total,
                                         "cached": cached})
    return engine.run(targets, jobs, explain, history, progress, history_out)


def run(graph, dask, frame_list, targets, cache, jobs=1, progress=None, memory_limit=None, explain=False,
        history=""):
    """The run's report, as Graph.run's. `history`: the file a local run keeps, what each (node, frame) was
    computed from: every task reads it as it was when the run began (explaining against it with `explain`), and
    their entries are merged into it at the end."""
    from .graph import DEFAULT_MEMORY_LIMIT
    cache_dir = getattr(cache, "directory", cache)
    if not cache_dir:
        raise GraphError("a run on a cluster needs a cache directory every worker can reach (--cache on a shared "
                         "filesystem)", port="--cache")
    cache_dir = os.path.abspath(cache_dir)
    client, cluster = connect(dask)
    try:
        workers = max(1, len(client.scheduler_info().get("workers", {})) or 1)
        memory = memory_limit or DEFAULT_MEMORY_LIMIT
        futures = []
        token = f"{os.getpid()}-{time.time_ns()}"
        topic = f"swgraph-progress-{token}" if progress else None
        # Every run keeps the history (what each (node, frame) was computed from), as a local run does, so that a
        # later --explain, here or on this machine, compares against it.
        parts = os.path.join(os.path.dirname(history), f"parts-{token}") if history else ""
        told = dict(explain=explain, history=history)
        for kind, work, after in plan(graph, frame_list, targets, workers):
            # (futures passed as an argument are Dask's dependencies; their values are not used)
            futures.append(client.submit(_run_task, graph, work, cache_dir, memory, jobs, [futures[i] for i in after],
                                         topic, len(futures),
                                         history_out=os.path.join(parts, f"{len(futures)}.txt") if parts else "",
                                         **told, pure=False, retries=3))
        outputs = {name: len(graph._spec(n.type)["outputs"]) for name, n in graph.nodes.items()}
        return _gather(client, futures, topic, progress, outputs)
    finally:
        if parts:
            _merge_history(history, parts)  # what finished, even where something failed, as a local run keeps
        if cluster is not None:
            client.close()
            cluster.close()


def _gather(client, futures, topic, progress, outputs):
    import distributed
    started = time.monotonic()
    report = {"seconds": 0.0, "nodes": {}, "explanations": []}
    tasks, last = {}, {}  # task -> (done, total) as its last message said; the last message
    explained = {}  # (unit in graph order, frame) -> why: each is recomputed by one task, explained once

    def heard(event):
        m = event[1]
        tasks[m["task"]] = (m["done"], m["total"])
        last.update(m)
        known = list(tasks.values())
        # Tasks not started yet count as the ones heard from: an estimate until every task has spoken.
        total = max(int(sum(t for _, t in known) * len(futures) / len(known)), 1)
        last["shown"] = (sum(d for d, _ in known), total)
        progress(m["node"], m["frame"], *last["shown"], m["cached"])
    if topic:
        client.subscribe_topic(topic, heard)
    try:
        for future in distributed.as_completed(futures):
            try:
                part = future.result()
            except GraphError:
                for f in futures:
                    f.cancel()
                raise
            for name, s in part["nodes"].items():
                merged = report["nodes"].setdefault(name, {"seconds": 0.0, "input_seconds": 0.0, "cache_bytes": 0,
                                                           "frames_computed": set(), "frames_cached": set()})
                for k in ("seconds", "input_seconds", "cache_bytes"):
                    merged[k] += s.get(k, 0)
                merged["frames_computed"].update(s["frames_computed"])
                merged["frames_cached"].update(s["frames_cached"])
            for where, line in zip(part["explained_at"], part["explanations"]):
                explained.setdefault(tuple(where), line)
    finally:
        if topic:
            client.unsubscribe_topic(topic)
    done = sum(t for _, t in tasks.values())
    if progress and tasks and last["shown"] != (done, done):  # the end, where its message came before the others'
        progress(last["node"], last["frame"], done, done, last["cached"])
    report["seconds"] = time.monotonic() - started
    report["explanations"] = [explained[k] for k in sorted(explained)]  # graph order, then frames, as locally
    for name, s in report["nodes"].items():
        # Counted as a local run counts: a (node, frame) that any task computed is computed, once; one that the
        # tasks only found cached (a later task reading an earlier one's value among them) is cached.
        s["frames_cached"] = sorted(s["frames_cached"] - s["frames_computed"])
        s["frames_computed"] = sorted(s["frames_computed"])
        k = outputs[name]
        s["computed"], s["cached"] = k * len(s["frames_computed"]), k * len(s["frames_cached"])
    return report


def _merge_history(history, parts):
    """The tasks' history entries (unit, frame: what it was computed from) into the graph's history file, a
    (unit, frame) a task wrote replacing the file's; the parts folder removed."""
    import shutil
    entries = {}

    def read(path):
        found = {}
        with open(path) as f:
            for line in f:
                fields = line.rstrip("\n").split("\t")
                if len(fields) == 4:
                    found.setdefault((fields[0], int(fields[1])), []).append(line if line.endswith("\n") else line + "\n")
        return found
    if os.path.exists(history):
        entries.update(read(history))
    if os.path.isdir(parts):
        for name in sorted(os.listdir(parts), key=lambda n: int(n.split(".")[0]) if n.split(".")[0].isdigit() else -1):
            if name.endswith(".txt") and name.split(".")[0].isdigit():
                entries.update(read(os.path.join(parts, name)))
    if entries:
        tmp = f"{history}.{os.getpid()}.tmp"
        with open(tmp, "w") as f:
            for key in sorted(entries):
                f.writelines(entries[key])
        os.replace(tmp, history)
    shutil.rmtree(parts, ignore_errors=True)
