"""The caching rules, checked directly: what is recomputed, and that the answers never change."""
import json
import os
import signal
import subprocess
import time

import numpy as np
import pytest

import swgraph
from swgraph import _core
from conftest import SWGRAPH, run_cli, tree_snapshot

GRAPH = """\
frames: 0-19
nodes:
  n:    {type: TestNumber, scale: 0.5}
  acc:  {type: TestRunningSum, value: n.value}
  ramp: {type: TestRamp, value: acc.total, width: 40, height: 30}
  bg:   {type: CheckerBoard, width: 40, height: 30, size: 5, velocity: [1, 0]}
  comp: {type: Over, A: ramp.image, B: bg.image, mix: 0.5}
  out:  {type: Write, image: comp.image, path: out/comp.####.exr, datatype: float}
outputs: [out]
"""


@pytest.fixture
def graph_file(tmp_path):
    p = tmp_path / "g.yaml"
    p.write_text(GRAPH)
    return p


def run(graph_file, *extra, counts=None):
    stats = graph_file.parent / "stats.json"
    env = {"SWGRAPH_TEST_COUNTS": str(counts)} if counts else None
    r = run_cli("run", graph_file, "--quiet", "--stats", stats, *extra, env=env)
    assert r.returncode == 0, r.stderr
    return json.loads(stats.read_text())


def outputs(tmp_path):
    return {p: (tmp_path / "out" / p).read_bytes() for p in sorted(os.listdir(tmp_path / "out"))}


def test_stats_file_shape(graph_file):
    s = run(graph_file)
    assert isinstance(s["seconds"], float)
    assert set(s["nodes"]) == {"n", "acc", "ramp", "bg", "comp", "out"}
    acc = s["nodes"]["acc"]
    assert acc == {"computed": 20, "cached": 0, "seconds": acc["seconds"], "input_seconds": acc["input_seconds"],
                   "cache_bytes": acc["cache_bytes"], "frames_computed": list(range(20)), "frames_cached": []}
    assert isinstance(acc["seconds"], float) and isinstance(acc["input_seconds"], float)
    assert acc["cache_bytes"] > 0  # a sequential node's values go to disk (its next frame's state)


def test_warm_run_computes_nothing(graph_file, tmp_path):
    run(graph_file)
    counts = tmp_path / "counts.txt"
    s = run(graph_file, counts=counts)
    assert all(n["computed"] == 0 for n in s["nodes"].values()), s
    assert all(n["cache_bytes"] == 0 for n in s["nodes"].values()), s  # nothing sent to the disk again
    assert s["nodes"]["out"]["cached"] == 20
    assert not counts.exists()  # no Python node ran at all


def test_key_at_frame_k_recomputes_only_what_it_affects(graph_file, tmp_path):
    run(graph_file)
    s = run(graph_file, "--set", "n.bias@12=3.0")
    # n is not sequential: frames 12-19 hold the key. acc is sequential: 12-19 change.
    assert s["nodes"]["n"]["computed"] == 8
    assert s["nodes"]["acc"]["computed"] == 8 and s["nodes"]["acc"]["cached"] == 12
    # bg's key is unchanged at every frame, but CheckerBoard keeps values in memory only, so a new
    # process makes again the 8 frames that comp needs; the other 12 are never touched.
    assert (s["nodes"]["bg"]["computed"], s["nodes"]["bg"]["cached"]) == (8, 12)
    assert s["nodes"]["out"]["computed"] == 8
    edited = outputs(tmp_path)
    # Bit-identical to a cold run of the edited graph.
    text = GRAPH.replace("scale: 0.5}", "scale: 0.5, bias: {12: 3.0}}")
    cold_dir = tmp_path / "cold"
    cold_dir.mkdir()
    (cold_dir / "g.yaml").write_text(text)
    run(cold_dir / "g.yaml")
    assert outputs(cold_dir) == edited


def test_early_cutoff_stops_at_an_unchanged_value(graph_file):
    run(graph_file)
    # frame 0 of n is 0 * scale whatever the scale: acc@0 need not recompute
    s = run(graph_file, "--set", "n.scale=0.5000", "--frames", "0")
    assert s["nodes"]["acc"]["computed"] == 0
    s = run(graph_file, "--set", "n.scale=2", "--frames", "0")
    assert s["nodes"]["n"]["computed"] == 1 and s["nodes"]["acc"]["computed"] == 0


def test_jobs_and_frame_order_do_not_change_a_bit(tmp_path):
    results = []
    for i, extra in enumerate([("--jobs", "1"), ("--jobs", "2"), ("--jobs", "2", "--frames", "19-19,0-18")]):
        d = tmp_path / f"r{i}"
        d.mkdir()
        (d / "g.yaml").write_text(GRAPH)
        run(d / "g.yaml", *extra)
        results.append(outputs(d))
    reverse = tmp_path / "rev"
    reverse.mkdir()
    (reverse / "g.yaml").write_text(GRAPH)
    for f in range(19, -1, -1):
        run(reverse / "g.yaml", "--frames", str(f))
    results.append(outputs(reverse))
    assert all(r == results[0] for r in results[1:])


def test_deleted_output_file_is_written_again(graph_file, tmp_path):
    run(graph_file)
    (tmp_path / "out" / "comp.0004.exr").unlink()
    s = run(graph_file)
    assert s["nodes"]["out"]["computed"] == 1
    assert (tmp_path / "out" / "comp.0004.exr").exists()


def test_damaged_cache_entries_are_recomputed(graph_file, tmp_path):
    run(graph_file)
    before = outputs(tmp_path)
    cache = tmp_path / ".swgraph-cache"
    damaged = 0
    for d, _, files in os.walk(cache / "values"):
        for f in files:
            with open(os.path.join(d, f), "r+b") as fh:
                fh.seek(os.path.getsize(os.path.join(d, f)) // 2)
                fh.write(b"\xff\x00\xff\x00")
            damaged += 1
    assert damaged > 0
    for p in (tmp_path / "out").iterdir():
        p.unlink()
    run(graph_file)
    assert outputs(tmp_path) == before


def test_cache_commands(graph_file, tmp_path):
    run(graph_file)
    r = run_cli("cache", "stats", graph_file)
    assert r.returncode == 0 and "values" in r.stdout
    r = run_cli("cache", "verify", graph_file)
    assert r.returncode == 0 and "0 damaged" in r.stdout, r.stdout
    victim = next(p for p in (tmp_path / ".swgraph-cache" / "actions").rglob("*.act"))
    victim.write_text("not an action")
    r = run_cli("cache", "verify", graph_file)
    assert r.returncode == 1 and "1 damaged" in r.stdout
    r = run_cli("cache", "clean", graph_file)
    assert r.returncode == 0
    assert not list((tmp_path / ".swgraph-cache").rglob("*.act"))


def test_cache_stats_says_what_each_node_keeps_on_disk(graph_file, tmp_path):
    run(graph_file)
    r = run_cli("cache", "stats", graph_file)
    assert r.returncode == 0, r.stderr
    rows = {l.split()[0]: l.split()[1:] for l in r.stdout.splitlines()[2:] if not l.startswith("  in memory")}
    # ramp's images are on disk (20 frames, each its own), bg and comp in memory only; n and acc keep numbers
    # (equal numbers are one value).
    assert rows["ramp"][0] == "20" and float(rows["ramp"][1]) > 0, r.stdout
    assert "bg" not in rows and "comp" not in rows, r.stdout
    assert 0 < int(rows["acc"][0]) <= 20 and 0 < int(rows["n"][0]) <= 20, r.stdout
    on_disk = sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(tmp_path / ".swgraph-cache" / "values")
                  for f in fs)
    assert sum(float(v[1]) for v in rows.values()) == pytest.approx(on_disk / 1e6, abs=0.05 * len(rows))
    assert "in memory only (cheaper to compute again than to read back): bg, comp" in r.stdout


def test_a_frame_free_node_over_a_held_still_is_computed_once(tmp_path):
    # DepthPaint is frame-free: over a FrameHold its ingredients are the same at every frame, so one frame's
    # result is every frame's. The moving checkerboard it is merged with is not, and neither is the merge's input.
    g = swgraph.Graph(frames="0-5", base_dir=str(tmp_path))
    g.node("CheckerBoard", "moving", width=40, height=30, size=5, velocity=[1, 0])
    g.node("FrameHold", "still", image="moving.image", frame=2)
    g.node("DepthPaint", "depth", image="still.image", script_text="base: 4\nops: []\n")
    g.node("VideoLayer", "layer", image="moving.image", depth=2)
    g.node("LayerMerge", "merge", back="depth.layer", front="layer.layer")
    report = g.run(nodes=["merge"], jobs=1, cache=_core.Cache("", 1 << 30))
    depth = report["nodes"]["depth"]
    assert depth["frames_computed"] == [0] and depth["frames_cached"] == [1, 2, 3, 4, 5], depth
    assert report["nodes"]["merge"]["frames_computed"] == list(range(6))
    assert report["nodes"]["moving"]["frames_computed"] == list(range(6))
    held = g.value("depth.layer", 2).full()
    for t in range(6):
        np.testing.assert_array_equal(g.value("depth.layer", t).full(), held)
    assert not np.array_equal(g.value("merge.layer", 0).full(), g.value("merge.layer", 5).full())


def test_explain_says_which_key_changed(graph_file):
    run(graph_file)
    r = run_cli("run", graph_file, "--quiet", "--explain", "--set", "n.bias@15=1")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert any(l.startswith("n @15: changed: parameter bias = 1 (key at frame 15)") for l in lines), lines
    assert any(l.startswith("acc @16: changed: upstream n.value at frame 16") for l in lines), lines
    assert not any(l.startswith("acc @14") for l in lines)


def test_killed_runs_leave_nothing_a_later_run_reads_as_valid(tmp_path):
    graph = GRAPH.replace("0-19", "0-59").replace("width: 40, height: 30", "width: 320, height: 240")
    (tmp_path / "g.yaml").write_text(graph)
    cache = tmp_path / ".swgraph-cache"
    for delay in (0.0, 0.3, 0.6, 0.9):
        p = subprocess.Popen([SWGRAPH, "run", str(tmp_path / "g.yaml"), "--quiet"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # the kill lands a delay after the run has begun writing, however slowly the process started
        deadline = time.monotonic() + 120
        while not cache.exists() and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(delay)
        p.send_signal(signal.SIGKILL)
        p.wait()
    r = run_cli("cache", "verify", tmp_path / "g.yaml")
    assert "0 damaged" in r.stdout, r.stdout
    run(tmp_path / "g.yaml")
    cold = tmp_path / "cold"
    cold.mkdir()
    (cold / "g.yaml").write_text(graph)
    run(cold / "g.yaml")
    assert outputs(tmp_path) == outputs(cold)
    assert not [p for p in (tmp_path / "out").iterdir() if ".tmp-" in p.name]


def test_a_warm_run_removes_a_killed_runs_temporary_outputs(tmp_path):
    """A run that writes nothing (everything cached) still clears what a killed run left half-written."""
    (tmp_path / "g.yaml").write_text(GRAPH)
    run(tmp_path / "g.yaml")
    dead = subprocess.Popen(["true"])
    dead.wait()  # a process id that is gone
    stale = tmp_path / "out" / f".img.0003.tmp-{dead.pid}-0.png"
    alive = tmp_path / "out" / f".img.0004.tmp-{os.getpid()}-0.png"  # a running process's: left alone
    mine = tmp_path / "out" / "notes.txt"
    for f in (stale, alive, mine):
        f.write_bytes(b"partial")
    r = run_cli("run", tmp_path / "g.yaml", "--stats", tmp_path / "stats.json")
    assert r.returncode == 0, r.stderr
    assert not stale.exists() and alive.exists() and mine.exists()


def test_a_nodes_seconds_leave_out_the_inputs_it_waited_for(tmp_path):
    """An upstream value kept in memory only is computed again inside the fetch of a new process's run:
    that time is the upstream's (and the downstream's input_seconds), not the downstream's compute."""
    nap = 0.05

    @swgraph.register_node
    class TestSlowNumber:
        disk_cache = False
        outputs = [("value", "Number", "the frame, after a nap")]

        def compute(self, ctx):
            time.sleep(nap)
            return {"value": float(ctx.frame)}

    def graph(width):
        g = swgraph.Graph(frames="0-3")
        g.node("TestRamp", "ramp", value=g.node("TestSlowNumber", "slow").value, width=width, height=4)
        return g

    graph(8).run(nodes=["ramp"], cache=_core.Cache(str(tmp_path), 1 << 30))
    s = graph(9).run(nodes=["ramp"], cache=_core.Cache(str(tmp_path), 1 << 30))  # a new memory: slow is gone from it
    assert s["nodes"]["slow"]["computed"] == 4 and s["nodes"]["slow"]["seconds"] >= 4 * nap
    assert s["nodes"]["ramp"]["computed"] == 4
    assert s["nodes"]["ramp"]["input_seconds"] >= 4 * nap
    assert s["nodes"]["ramp"]["seconds"] < 2 * nap  # its own work on a 9 x 4 image, without the naps


def _exr_compression(path):
    """The compression byte of an OpenEXR header (0 none, 1 rle, 2 zips, 3 zip, 4 piz)."""
    head = open(path, "rb").read(4096)
    at = head.index(b"compression\x00compression\x00")
    return head[at + len(b"compression\x00compression\x00") + 4]


def _cached_images(cache_dir):
    return [os.path.join(d, f) for d, _, files in os.walk(cache_dir / "values") for f in files if f.endswith(".exr")]


def test_cache_compression_is_lossless_and_a_cache_of_any_reads_back(graph_file, tmp_path):
    codes = {"none": 0, "rle": 1, "zips": 2, "zip": 3, "piz": 4}
    assert set(_core.CACHE_COMPRESSIONS) <= set(codes) and _core.DEFAULT_CACHE_COMPRESSION in codes
    run(graph_file, "--cache-compression", "zip")
    written = outputs(tmp_path)
    images = _cached_images(tmp_path / ".swgraph-cache")
    assert images and all(_exr_compression(p) == codes["zip"] for p in images)
    # Another compression reads the zip cache: nothing upstream of the deleted files is recomputed.
    for p in (tmp_path / "out").iterdir():
        p.unlink()
    s = run(graph_file, "--cache-compression", "rle")
    assert s["nodes"]["out"]["computed"] == 20 and s["nodes"]["ramp"]["computed"] == 0
    assert outputs(tmp_path) == written
    for name in _core.CACHE_COMPRESSIONS:  # each one from cold: the same files, its own codec in the cache
        d = tmp_path / name
        d.mkdir()
        (d / "g.yaml").write_text(GRAPH)
        run(d / "g.yaml", "--cache-compression", name)
        assert outputs(d) == written, name
        assert all(_exr_compression(p) == codes[name] for p in _cached_images(d / ".swgraph-cache")), name
    with pytest.raises(swgraph.GraphError, match="unknown cache compression 'lzw'.*rle, zip"):
        _core.Cache(str(tmp_path / "bad"), 1 << 20, "lzw")


@swgraph.register_node
class TestTwoImages:
    doc = "two constant images per frame: a (frame / 10) and b (1 - frame / 10)"
    outputs = [("a", "Image", "frame / 10"), ("b", "Image", "1 - frame / 10")]

    def compute(self, ctx):
        a = np.full((4, 6, 1), ctx.frame / 10, np.float32)
        return {"a": swgraph.Image(a, ["A"]), "b": swgraph.Image(1 - a, ["A"])}


def test_an_output_nothing_reads_stays_in_memory_and_is_computed_again_when_asked_for(tmp_path):
    def graph():
        g = swgraph.Graph(frames="0-2", base_dir=str(tmp_path))
        g.node("TestTwoImages", "two")
        g.node("Write", "w", image="two.a", path="a.####.exr")
        return g

    graph().run(cache=_core.Cache(str(tmp_path / "c"), 1 << 30))
    assert len(_cached_images(tmp_path / "c")) == 3  # a, read by the Write, at each frame; b not
    fresh = _core.Cache(str(tmp_path / "c"), 1 << 30)  # a new process's memory
    for t in range(3):
        np.testing.assert_array_equal(graph().value("two.b", t, cache=fresh).pixels, 1 - np.float32(t / 10))
    s = graph().run(cache=_core.Cache(str(tmp_path / "c"), 1 << 30))
    assert s["nodes"]["w"]["cached"] == 3 and s["nodes"]["two"]["computed"] == 0  # a warm run stays warm


CONCURRENT = """\
frames: 0-39
nodes:
  a: {type: CheckerBoard, size: 24, velocity: [3, 1]}
  b: {type: CheckerBoard, size: 40}
  comp: {type: Over, A: a.image, B: b.image, mix: 0.5}
  reg: {type: RegisterBG, image: comp.image}
  exr: {type: Write, image: reg.background, path: out/bg.####.exr}
  png: {type: Write, image: comp.image, path: out/comp.####.png}
outputs: [exr, png]
"""


def test_two_runs_sharing_a_cache_agree_leave_no_orphans_and_the_next_run_rewrites_nothing(tmp_path):
    # Both write the same bytes: a file's record is its path, size and bytes (not when it was written), so the
    # two runs' records are one value, and whichever file was renamed last is the one recorded.
    for rep in range(3):
        folder = tmp_path / f"rep{rep}"
        folder.mkdir()
        path = folder / "g.yaml"
        path.write_text(CONCURRENT)
        runs = [subprocess.Popen([SWGRAPH, "run", str(path), "--quiet"], stderr=subprocess.PIPE, text=True)
                for _ in range(2)]
        assert all(r.wait(timeout=300) == 0 for r in runs), [r.stderr.read() for r in runs]
        s = run_cli("run", path, "--quiet", "--stats", folder / "s.json")
        assert s.returncode == 0, s.stderr
        nodes = json.loads((folder / "s.json").read_text())["nodes"]
        assert all(n["computed"] == 0 for n in nodes.values()), nodes
        single = tmp_path / f"single{rep}"
        single.mkdir()
        (single / "g.yaml").write_text(CONCURRENT)
        assert run_cli("run", single / "g.yaml", "--quiet").returncode == 0
        stats = [_core.Cache(str(f / ".swgraph-cache"), 0).stats() for f in (folder, single)]
        assert stats[0]["values"] == stats[1]["values"] and stats[0]["actions"] == stats[1]["actions"]


def test_an_output_touched_but_unchanged_stays_cached_and_one_changed_is_written_again(tmp_path):
    path = tmp_path / "g.yaml"
    path.write_text(CONCURRENT.replace("0-39", "0-3"))
    assert run_cli("run", path, "--quiet").returncode == 0
    png = tmp_path / "out" / "comp.0002.png"
    before = png.read_bytes()
    os.utime(png, ns=(1, 1))  # same bytes, another time: still the output
    s = run_cli("run", path, "--quiet", "--stats", tmp_path / "s.json")
    assert json.loads((tmp_path / "s.json").read_text())["nodes"]["png"]["computed"] == 0, s.stderr
    png.write_bytes(before[:-1] + bytes([before[-1] ^ 1]))  # same size, other bytes: written again
    run_cli("run", path, "--quiet", "--stats", tmp_path / "s.json")
    assert json.loads((tmp_path / "s.json").read_text())["nodes"]["png"]["computed"] == 1
    assert png.read_bytes() == before


def test_every_value_a_tracking_run_stores_reads_back_as_it_was(tmp_path):
    # Track's templates (channels L0.R ... L1.B, then W) are the state its next frame starts from: read back in
    # another order they fail their digest, and a later process recomputes the group from frame 0.
    from ui_graph import ui_graph
    graph_file = ui_graph(tmp_path, frames="0-5")
    r = run_cli("run", graph_file, "--quiet")
    assert r.returncode == 0, r.stderr
    r = run_cli("cache", "verify", graph_file)
    assert r.returncode == 0 and " 0 damaged" in r.stdout, r.stdout
    # In a new process, a change that reaches the group at frame 4 only (RegisterBG's mask there)
    # recomputes frames 4 and 5: frame 3's templates come from the disk.
    text = graph_file.read_text().replace("    model: translation\n",
                                          "    model: translation\n    persistence: {default: 8, 4: 1}\n")
    graph_file.write_text(text)
    stats = run(graph_file)
    track = stats["nodes"]["track"]
    per_frame = (track["computed"] + track["cached"]) // 6
    assert track["computed"] == 2 * per_frame, track  # frames 4 and 5, not 0-5


def test_a_process_running_into_many_cache_folders_keeps_the_last_few_not_every_one(tmp_path):
    # Each cache keeps up to its memory limit of values: one per folder ever used grew a benchmark's process
    # by a limit's worth per run (1.7 GB a run of the engine benchmark's graph), and a cluster's workers alike.
    import gc
    import weakref
    from swgraph import graph as graph_module
    first = weakref.ref(swgraph.open_cache(str(tmp_path / "c0")))
    for i in range(1, 4):
        swgraph.open_cache(str(tmp_path / f"c{i}"))
    gc.collect()
    kept = [k for k in graph_module._caches if k.startswith(str(tmp_path))]
    assert kept == [str(tmp_path / "c2"), str(tmp_path / "c3")][-graph_module.KEPT_CACHES:]
    assert first() is None  # its memory given back
    again = swgraph.open_cache(str(tmp_path / "c3"))
    assert again is swgraph.open_cache(str(tmp_path / "c3"))  # the same folder: the same cache, values kept


@swgraph.register_node
class TestCheckpointed:
    doc = "Sequential, its image kept at checkpoints: image(t) = image(t-1) + 1, and a count of its computes"
    sequential = True
    checkpoint_every = 4
    outputs = [("image", "Image", "the running count (A)"), ("count", "Number", "the same, a number")]
    computed = []

    def compute(self, ctx):
        TestCheckpointed.computed.append(ctx.frame)
        prev = ctx.previous("image")
        a = (prev.pixels if prev is not None else np.zeros((3, 5, 1), np.float32)) + 1
        return {"image": swgraph.Image(a, ["A"]), "count": float(a[0, 0, 0])}


def test_a_checkpointed_node_keeps_every_nth_frame_on_disk_and_makes_the_others_again_from_there(tmp_path):
    def graph(last=10):
        g = swgraph.Graph(frames=f"0-{last}", base_dir=str(tmp_path))
        g.node("TestCheckpointed", "acc")
        g.node("Write", "w", image="acc.image", path="acc.####.exr")
        return g

    TestCheckpointed.computed.clear()
    graph().run(cache=_core.Cache(str(tmp_path / "c"), 1 << 30))
    assert TestCheckpointed.computed == list(range(11))
    assert len(_cached_images(tmp_path / "c")) == 4  # frames 0, 4, 8 and the range's last, 10
    # A new process asking for frame 7 makes 5, 6 and 7 again, from frame 4's, and gets what the run had.
    TestCheckpointed.computed.clear()
    fresh = _core.Cache(str(tmp_path / "c"), 1 << 30)
    np.testing.assert_array_equal(graph().value("acc.image", 7, cache=fresh).pixels, np.full((3, 5, 1), 8, np.float32))
    assert TestCheckpointed.computed == [5, 6, 7]
    assert graph().value("acc.count", 9, cache=fresh) == 10 and TestCheckpointed.computed == [5, 6, 7]  # (on disk)
    # A warm run computes nothing; a range made longer goes on from the last frame kept.
    TestCheckpointed.computed.clear()
    s = graph().run(cache=_core.Cache(str(tmp_path / "c"), 1 << 30))
    assert s["nodes"]["acc"]["computed"] == 0 and TestCheckpointed.computed == []
    graph(12).run(cache=_core.Cache(str(tmp_path / "c"), 1 << 30))
    assert TestCheckpointed.computed == [11, 12]
    # Every image of a long run lost: frame 3000 is made in a loop forward from frame 0, not a recursion 3000
    # deep.
    long = swgraph.Graph(frames="0-3000", base_dir=str(tmp_path))
    long.node("TestCheckpointed", "acc")
    long.run(nodes=["acc"], cache=_core.Cache(str(tmp_path / "long"), 1 << 30))
    for f in _cached_images(tmp_path / "long"):
        os.remove(f)
    TestCheckpointed.computed.clear()
    assert long.value("acc.image", 3000, cache=_core.Cache(str(tmp_path / "long"), 1 << 30)).pixels[0, 0, 0] == 3001
    assert TestCheckpointed.computed == list(range(3001))


def test_a_frame_hold_of_the_first_or_last_frame_follows_the_graphs_range(tmp_path):
    # A clip numbered from 1001 holds its own first frame (a graph written for frames from 0 works on it).
    def held(frames, frame=None):
        g = swgraph.Graph(frames=frames, base_dir=str(tmp_path))
        g.node("CheckerBoard", "moving", width=40, height=30, size=5, velocity=[1, 0])
        g.node("FrameHold", "still", image="moving.image", **({} if frame is None else {"frame": frame}))
        first, last = (int(f) for f in frames.split("-"))
        return g, [g.value("still.image", t).full() for t in (first, last)], first, last

    for frames in ("0-4", "1001-1005"):
        g, (a, b), first, last = held(frames)  # default: first
        np.testing.assert_array_equal(a, g.value("moving.image", first).full())
        np.testing.assert_array_equal(b, a)
        g, (a, _), first, last = held(frames, "last")
        np.testing.assert_array_equal(a, g.value("moving.image", last).full())
    g = swgraph.Graph(frames="0-4", base_dir=str(tmp_path))
    g.node("CheckerBoard", "moving", width=40, height=30, size=5)
    g.node("FrameHold", "still", image="moving.image", frame="middle")
    with pytest.raises(swgraph.GraphError, match="still.*frame.*first, last"):
        g.run(nodes=["still"], cache=_core.Cache("", 1 << 20))
