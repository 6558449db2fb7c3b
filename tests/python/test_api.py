"""The Python API: building, running, reading values, and round-tripping through graph files."""
import os

import numpy as np
import pytest

import swgraph
from conftest import run_cli


def ramp_graph(tmp_path, frames="0-9"):
    g = swgraph.Graph(frames=frames, base_dir=str(tmp_path))
    n = g.node("TestNumber", "n", scale=0.1)
    s = g.node("TestRunningSum", "acc", value=n.value)
    r = g.node("TestRamp", "ramp", value=s.total, width=32, height=16)
    g.node("Write", "out", image=r.image, path="out/ramp.####.exr", datatype="float")
    g.outputs = {"ramp": "out"}
    return g


def test_values_come_back_as_numpy(tmp_path):
    g = ramp_graph(tmp_path)
    g.run(cache=str(tmp_path / "cache"))
    img = g.value("ramp.image", 3, cache=str(tmp_path / "cache"))
    assert img.channels == ["R", "G", "B", "A"]
    assert img.pixels.shape == (16, 32, 4) and img.pixels.dtype == np.float32
    total = 0.1 * (0 + 1 + 2 + 3)
    assert img.pixels[0, 0, 2] == pytest.approx(total, abs=1e-6)
    assert not img.pixels.flags.writeable
    assert g.value("acc.total", 3) == pytest.approx(total)


def test_saved_graph_runs_identically_from_the_cli(tmp_path):
    g = ramp_graph(tmp_path)
    g.nodes["n"].set("bias", 2.0, frame=5)  # a per-frame key
    g.run(cache=str(tmp_path / "c1"))
    first = (tmp_path / "out" / "ramp.0007.exr").read_bytes()
    os.makedirs(tmp_path / "graphs")
    g.save(tmp_path / "graphs" / "ramp.yaml")
    loaded = swgraph.load(str(tmp_path / "graphs" / "ramp.yaml"))
    assert loaded.to_dict() == swgraph.load(str(tmp_path / "graphs" / "ramp.yaml")).to_dict()
    assert loaded.nodes["out"].params["path"] == os.path.join("..", "out", "ramp.####.exr")  # rebased
    assert loaded.nodes["n"].params["bias"] == swgraph.Keyed(None, {5: 2.0})
    (tmp_path / "out" / "ramp.0007.exr").unlink()
    r = run_cli("run", tmp_path / "graphs" / "ramp.yaml", "--quiet", "--cache", tmp_path / "c2")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "ramp.0007.exr").read_bytes() == first


def test_python_node_errors_name_the_node_and_frame(tmp_path):
    g = swgraph.Graph(frames="0-2", base_dir=str(tmp_path))
    g.node("TestWindowSum", "w", value="missing.value")
    with pytest.raises(swgraph.GraphError) as e:
        g.run(nodes=["w"])
    assert e.value.node == "w" and e.value.port == "value"


def test_nodes_that_need_other_frames(tmp_path):
    g = swgraph.Graph(frames="0-5", base_dir=str(tmp_path))
    n = g.node("TestNumber", "n")
    g.node("TestWindowSum", "w", value=n.value, radius=1)
    assert g.value("w.sum", 2) == 1 + 2 + 3
    assert g.value("w.sum", 0) == 0 + 1  # frame -1 is outside the range: absent
    assert g.value("w.sum", 5) == 4 + 5


def test_port_refs_with_offsets(tmp_path):
    g = swgraph.Graph(frames="0-5", base_dir=str(tmp_path))
    n = g.node("TestNumber", "n")
    s = g.node("TestRunningSum", "s", value=n.value.at(-1))
    assert g.value("s.total", 3) == 0 + 1 + 2  # frame 0 reads frame -1, which does not exist


def test_a_python_node_may_leave_out_what_a_coupled_groups_first_pass_does_not_need():
    g = swgraph.Graph(frames="0-1")
    g.node("TestSparePass", "a", other="relay.total")
    g.node("TestRunningSum", "relay", value="a.out")
    g.couple(["a", "relay"], 2)
    from testnodes import TestSparePass
    TestSparePass.passes.clear()
    g.run(nodes=["relay"], jobs=1)
    assert TestSparePass.passes == [(0, True, False), (0, False, True), (1, True, False), (1, False, True)]
    # Pass 1: a.out = 1 (spare left out: nothing in the group reads it), relay = 1 (+ its total at t-1);
    # pass 2 (the last, everything wanted): a.out = 1 + relay.
    assert g.value("a.out", 0) == 2.0 and g.value("a.spare", 0) == 20.0
    assert g.value("a.seen", 0) == 0.0  # the last pass's: no pass follows it


def test_a_python_node_sees_its_previous_pass_in_a_coupled_group():
    g = swgraph.Graph(frames="0-1")
    g.node("TestPassCount", "count", other="relay.total")
    g.node("TestRunningSum", "relay", value="count.out")
    g.node("TestPassCount", "alone")
    g.couple(["count", "relay"], 3)
    g.run(nodes=["relay", "alone"])
    assert g.value("count.out", 0) == 3.0  # None on the first pass, then each pass's own
    assert g.value("count.out", 1) == 3.0  # nothing carried over from frame 0's passes
    assert g.value("alone.out", 0) == 1.0  # outside a group: always None


def test_import_swgraph_loads_no_pip_opencv_nor_dask():
    # The core links Debian's OpenCV; pip's (the synthetic scenes', the benchmarks') is loaded only where used.
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k != "SWGRAPH_PLUGINS"}
    r = subprocess.run([sys.executable, "-c", "import sys, swgraph; print('cv2' in sys.modules, "
                        "'distributed' in sys.modules or 'aiohttp' in sys.modules)"],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0 and r.stdout.strip() == "False False", r.stderr  # nor Dask, nor the viewer's server
