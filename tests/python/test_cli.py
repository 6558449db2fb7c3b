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
