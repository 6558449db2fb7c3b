"""A run on a Dask LocalCluster of 2 worker processes over a shared cache gives the files of a local run, a
correction recomputes what it recomputes locally, a worker killed mid-run costs nothing but time, and a node's
error is the same one line."""
import os
import signal
import shutil
import threading

import pytest

import swgraph
from swgraph.corrections import key_pose
from ui_graph import ui_graph

distributed = pytest.importorskip("distributed", reason="needs dask[distributed] (make setup installs it)")

ENGINE_GRAPH = """\
frames: 0-23
nodes:
  a: {type: CheckerBoard, size: 24, velocity: [3, 1]}
  b: {type: CheckerBoard, size: 40, color0: [0.8, 0.2, 0.1, 1], color1: [0.1, 0.3, 0.9, 1]}
  comp: {type: Over, A: a.image, B: b.image, mix: 0.5}
  exr: {type: Write, image: comp.image, path: out/comp.####.exr}
  png: {type: Write, image: comp.image, path: out/comp.####.png}
outputs: [exr, png]
"""


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                       silence_logs=40)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def files(folder):
    out = {}
    for d, _, names in os.walk(folder):
        for n in names:
            p = os.path.join(d, n)
            with open(p, "rb") as f:
                out[os.path.relpath(p, folder)] = f.read()
    return out


def two_copies(tmp_path, make):
    local, farm = make(tmp_path / "local"), make(tmp_path / "farm")
    return local, farm


def engine_graph(folder):
    folder.mkdir(parents=True)
    (folder / "g.yaml").write_text(ENGINE_GRAPH)
    return folder / "g.yaml"


def tracked_graph(folder):
    path = ui_graph(folder, frames="0-11")
    text = path.read_text().replace("coupled:\n", """\
  mosaic: {type: Mosaic, background: register.background, to_frame0: register.to_frame0}
  write_mosaic: {type: Write, image: mosaic.mosaic, path: out/mosaic.####.exr}
coupled:
""").replace("outputs: [write_matte]", "outputs: [write_matte, write_mosaic]")
    path.write_text(text)
    return path


@pytest.mark.parametrize("make", [engine_graph, tracked_graph], ids=["engine-graph", "astaire-tracked"])
def test_a_cluster_run_writes_the_files_of_a_local_run(tmp_path, client, make):
    local, farm = two_copies(tmp_path, make)
    here = swgraph.load(str(local)).run()
    report = swgraph.load(str(farm)).run(dask=client)
    assert files(local.parent / "out") == files(farm.parent / "out")
    # --stats counts as a local run counts: each (node, frame) once, computed by whichever task made it.
    counts = lambda r: {n: (s["computed"], s["cached"], s["frames_computed"], s["frames_cached"])  # noqa: E731
                        for n, s in r["nodes"].items() if s["computed"] or s["cached"]}
    assert counts(report) == counts(here)
    assert sorted(files(farm.parent / "out")) == sorted(files(local.parent / "out")) != []
    assert report["nodes"]["png" if make is engine_graph else "write_matte"]["computed"] > 0
    if make is tracked_graph:  # the growing mosaic is written at the range's last frame only, as locally
        assert [n for n in files(farm.parent / "out") if "mosaic" in n] == ["mosaic.0011.exr"]


def test_a_correction_recomputes_on_the_cluster_what_it_recomputes_locally(tmp_path, client):
    local, farm = two_copies(tmp_path, tracked_graph)
    for path in (local, farm):
        g = swgraph.load(str(path))
        g.run(dask=client if path is farm else None)
        pose = list(g.value("track.pose", 6))
        key_pose(str(path), "track", 6, [v + 2.0 for v in pose])
    again_local = swgraph.load(str(local)).run(explain=True)
    again_farm = swgraph.load(str(farm)).run(dask=client, explain=True)
    # --explain: the same lines, in the same order (the correction's key at frame 6, the frames after it)
    assert again_farm["explanations"] == again_local["explanations"] != []
    assert again_farm["explanations"][0].startswith("track+register @6: changed: track.parameter pose")
    for node in ("track", "register", "write_matte"):
        assert again_farm["nodes"][node]["computed"] == again_local["nodes"][node]["computed"] > 0, node
        assert again_farm["nodes"][node]["cached"] == again_local["nodes"][node]["cached"], node
    # Mosaic keeps its images on disk at every 10th frame: both make frames 6-11 again, and frames 1-5 too
    # where a process's memory no longer holds frame 5's (a new local process; a worker that did not make it).
    for again in (again_local, again_farm):
        assert set(range(6, 12)) <= set(again["nodes"]["mosaic"]["frames_computed"]) <= set(range(1, 12))
    outputs = len(swgraph.node_types()["Track"]["outputs"])
    assert again_farm["nodes"]["track"]["computed"] == 6 * outputs  # frames 6-11
    assert files(local.parent / "out") == files(farm.parent / "out")


def test_a_worker_killed_during_the_run_and_the_run_completes_with_the_same_files(tmp_path, client):
    local, farm = two_copies(tmp_path, tracked_graph)
    swgraph.load(str(local)).run()
    pids = client.run(os.getpid)  # worker address -> process id
    heard, killed = threading.Event(), []

    def kill_a_busy_worker():
        # Once the run is under way, a worker that is running a task is killed, its task half done.
        heard.wait(120)
        busy = [w for w, tasks in client.processing().items() if tasks]
        if busy:
            os.kill(pids[busy[0]], signal.SIGKILL)
            killed.append(busy[0])
    killer = threading.Thread(target=kill_a_busy_worker)
    killer.start()
    swgraph.load(str(farm)).run(dask=client, progress=lambda *a: heard.set())
    killer.join()
    assert killed, "no worker was running a task once the run was under way"
    assert files(local.parent / "out") == files(farm.parent / "out")
    client.wait_for_workers(2, timeout=60)  # the nanny has started another


def test_a_node_error_on_a_worker_is_the_same_one_line_as_locally(tmp_path, client):
    folder = tmp_path / "bad"
    folder.mkdir()
    (folder / "img").mkdir()
    import numpy as np
    import cv2
    for t in range(6):
        if t != 4:
            cv2.imwrite(str(folder / "img" / f"{t:04d}.png"), np.full((20, 30, 3), 40 * t, np.uint8))
    (folder / "g.yaml").write_text("frames: 0-5\nnodes:\n  plate:\n    type: Read\n    path: img/####.png\n"
                                   "  w: {type: Write, image: plate.image, path: out/w.####.png}\noutputs: [w]\n")
    with pytest.raises(swgraph.GraphError) as here:
        swgraph.load(str(folder / "g.yaml")).run()
    with pytest.raises(swgraph.GraphError) as there:
        swgraph.load(str(folder / "g.yaml")).run(dask=client)
    assert str(there.value) == str(here.value)
    assert "g.yaml:5: node 'plate' (Read), parameter 'path', frame 4" in str(here.value)


def test_the_progress_is_each_node_and_frame_as_a_local_run_reports_it(tmp_path, client):
    path = engine_graph(tmp_path / "p")
    heard = []
    swgraph.load(str(path)).run(dask=client, progress=lambda *a: heard.append(a))
    nodes = {node for node, frame, done, total, cached in heard}
    assert {"exr", "png"} <= nodes and all(0 <= frame <= 23 for _, frame, *_ in heard)
    node, frame, done, total, cached = heard[-1]
    assert done == total > 0 and all(d <= t for _, _, d, t, _ in heard)


def test_swgraph_run_dask_local_from_the_command_line(tmp_path):
    from conftest import run_cli
    path = engine_graph(tmp_path / "cli")
    r = run_cli("run", path, "--dask", "local:2", "--quiet")
    assert r.returncode == 0, r.stderr
    assert len(files(path.parent / "out")) == 48
    r = run_cli("run", path, "--dask", "local:0", "--quiet")
    assert r.returncode == 2 and "local:N takes a number of worker processes" in r.stderr
    r = run_cli("run", path, "--dask", "nowhere", "--quiet")
    assert r.returncode == 2 and "is not a scheduler address" in r.stderr
    shutil.rmtree(path.parent / "out")


TWO_CHAINS = """\
frames: 0-11
nodes:
  a: {type: CheckerBoard, width: 160, height: 120, size: 24, velocity: [3, 1]}
  b: {type: CheckerBoard, width: 160, height: 120, size: 40, velocity: [-2, 0]}
  ra: {type: RegisterBG, image: a.image, model: translation}
  rb: {type: RegisterBG, image: b.image, model: translation}
  ma: {type: Mosaic, background: ra.background, to_frame0: ra.to_frame0}
  wa: {type: Write, image: ra.background, path: out/a.####.exr}
  wb: {type: Write, image: rb.background, path: out/b.####.exr}
  wm: {type: Write, image: ma.mosaic, path: out/m.####.exr}
outputs: [wa, wb, wm]
"""


def test_independent_chains_run_side_by_side_and_write_the_files_of_a_local_run(tmp_path, client):
    from swgraph import cluster
    for name in ("local", "farm"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "g.yaml").write_text(TWO_CHAINS)
    g = swgraph.load(str(tmp_path / "farm" / "g.yaml"))
    assert cluster.chains(g, g.output_nodes()) == [["ma", "ra"], ["rb"]]
    tasks = cluster.plan(g, list(range(12)), g.output_nodes(), workers=2)
    chain_tasks = [(i, work, after) for i, (kind, work, after) in enumerate(tasks) if kind == "chain"]
    # Each chain's segments wait for that chain's segment before, never for the other chain's.
    for i, work, after in chain_tasks:
        mine = {n for n, _ in work}
        assert all({n for n, _ in tasks[j][1]} == mine for j in after), (i, after)
    assert len(chain_tasks) == 2 * len([t for t in tasks if t[0] == "frames"])
    swgraph.load(str(tmp_path / "local" / "g.yaml")).run()
    g.run(dask=client)
    assert files(tmp_path / "local" / "out") == files(tmp_path / "farm" / "out") != {}
