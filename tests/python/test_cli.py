"""The run command's reporting: progress, quiet, memory limit."""
from conftest import run_cli

GRAPH = """\
frames: 1-6
nodes:
  bg:  {type: CheckerBoard, width: 16, height: 16}
  out: {type: Write, image: bg.image, path: out/bg.####.png}
outputs: [out]
"""


def test_progress_lines_in_a_log_and_nothing_when_quiet(tmp_path):
    g = tmp_path / "g.yaml"
    g.write_text(GRAPH)
    r = run_cli("run", g)
    assert r.returncode == 0
    lines = r.stderr.splitlines()
    assert any("12/12" in l and "frames/s" in l and "ETA" in l for l in lines), lines  # the last task
    assert "12 computed, 0 cached" in r.stderr
    assert "outputs: " in r.stderr and "bg.####.png" in r.stderr
    r = run_cli("run", g, "--quiet")
    assert r.returncode == 0 and r.stderr == "" and r.stdout == ""


def test_memory_limit_option(tmp_path):
    g = tmp_path / "g.yaml"
    g.write_text(GRAPH)
    # A limit too small for any image: values are remade when needed, results the same.
    r = run_cli("run", g, "--quiet", "--memory", "1K", "--cache", tmp_path / "c")
    assert r.returncode == 0, r.stderr
    r = run_cli("run", g, "--quiet", "--memory", "lots")
    assert r.returncode != 0 and "is not a size" in r.stderr


PLUGIN = '''
import numpy as np
import swgraph

@swgraph.register_node
class TestRunawayPlate:
    doc = "a 32x16 plate moved 10 px a frame; its motion to frame 0 runs away at frame 3"
    outputs = [("background", "Image", "RGBA"), ("to_frame0", "Transform", "frame t -> frame 0")]

    def compute(self, ctx):
        t = ctx.frame
        m = np.array([[1, 0, 1e7 if t == 3 else 10.0 * t], [0, 1, 0], [0, 0, 1]], np.float64)
        return {"background": swgraph.Image(np.ones((16, 32, 4), np.float32), ["R", "G", "B", "A"]),
                "to_frame0": {"matrix": m, "model": "translation"}}
'''

FLAGGED = """\
frames: 1-5
nodes:
  plate: {type: TestRunawayPlate}
  mosaic: {type: Mosaic, background: plate.background, to_frame0: plate.to_frame0}
  out: {type: Write, image: mosaic.mosaic, path: out/m.####.exr}
outputs: [out]
"""


def test_a_flagged_frame_is_one_line_on_stderr_and_in_the_stats(tmp_path):
    import json
    (tmp_path / "plugin.py").write_text(PLUGIN)
    g = tmp_path / "g.yaml"
    g.write_text(FLAGGED)
    env = {"SWGRAPH_PLUGINS": str(tmp_path / "plugin.py")}
    for run in ("computed", "cached"):  # the second run reads the flags from the cache
        r = run_cli("run", g, "--stats", tmp_path / "stats.json", env=env)
        assert r.returncode == 0, r.stderr
        lines = [l for l in r.stderr.splitlines() if l.startswith("mosaic @")]
        assert lines == ["mosaic @3: the frame cannot be placed (to_frame0 folds it or runs away): left out"], (run, r.stderr)
        flags = json.loads((tmp_path / "stats.json").read_text())["flags"]
        assert [(f["node"], f["frame"], f["output"], f["value"]) for f in flags] == [("mosaic", 3, "skipped", 1.0)]
    assert (tmp_path / "out" / "m.0005.exr").exists()  # the run went on past the frame
    r = run_cli("run", g, "--quiet", env=env)
    assert r.returncode == 0 and r.stderr == ""


def test_the_flag_report_does_not_evaluate_a_node_the_run_left_out(tmp_path):
    import json
    (tmp_path / "plugin.py").write_text(PLUGIN)
    g = tmp_path / "g.yaml"
    # The mosaic is in the graph but not in its outputs: reporting flags must not compute it.
    g.write_text(FLAGGED.replace("outputs: [out]", "  plate_out: {type: Write, image: plate.background, "
                                 "path: out/p.####.exr}\noutputs: [plate_out]"))
    env = {"SWGRAPH_PLUGINS": str(tmp_path / "plugin.py")}
    r = run_cli("run", g, "--stats", tmp_path / "stats.json", "--cache", tmp_path / "c", env=env)
    assert r.returncode == 0, r.stderr
    assert "mosaic @" not in r.stderr
    assert json.loads((tmp_path / "stats.json").read_text())["flags"] == []
    g.write_text(FLAGGED)  # now it is asked for: nothing of it is in the cache yet
    r = run_cli("run", g, "--stats", tmp_path / "stats.json", "--cache", tmp_path / "c", env=env)
    assert r.returncode == 0, r.stderr
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["nodes"]["mosaic"]["computed"] > 0 and stats["nodes"]["mosaic"]["cached"] == 0
