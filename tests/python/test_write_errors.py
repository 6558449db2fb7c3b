"""A Write that cannot finish its file (a full disk, a file-size limit) fails the run with one line naming
the file and the reason, leaves nothing under the final name, and the next run with room writes it."""
import os
import subprocess
import sys

import pytest

import swgraph

HERE = os.path.dirname(os.path.abspath(__file__))

# The file-size limit stands in for a full disk: every write past it fails with EFBIG, as one past a
# full disk fails with ENOSPC (SIGXFSZ ignored, so the write returns the error instead of killing).
SCRIPT = r"""
import resource, signal, sys
import swgraph
from swgraph import _core
folder, ext, limit, cache = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
g = swgraph.Graph(frames="1-2", base_dir=folder)
g.node("CheckerBoard", "c", width=256, height=256, size=1.0, color0=[0.9, 0.1, 0.2, 1.0], velocity=[0.5, 0.25])
g.node("Write", "w", image="c.image", path="out.####." + ext)
if limit > 0:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
try:
    g.run(nodes=["w"], cache=cache or _core.Cache("", 1 << 28), jobs=1)
except swgraph.errors.GraphError as e:
    print("GRAPHERROR " + str(e))
    sys.exit(3)
print("OK")
"""


def run(folder, ext, limit, cache=""):
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    return subprocess.run([sys.executable, "-c", SCRIPT, str(folder), ext, str(limit), cache], capture_output=True,
                          text=True, env=env, timeout=120)


@pytest.mark.parametrize("ext", ["png", "jpg", "exr"])
def test_a_write_past_the_room_left_is_one_line_and_leaves_no_file(tmp_path, ext):
    r = run(tmp_path, ext, 600)
    lines = [l for l in r.stdout.splitlines() if l.startswith("GRAPHERROR")]
    assert r.returncode == 3 and len(lines) == 1, (r.returncode, r.stdout, r.stderr[-2000:])
    assert "out.0001." + ext in lines[0] or "out.0002." + ext in lines[0], lines[0]
    assert "File too large" in lines[0], lines[0]
    left = sorted(os.listdir(tmp_path))
    assert left == [], left  # no partial file under a final name, no temporary
    r = run(tmp_path, ext, 0)  # room again: the outputs are written, whole
    assert r.returncode == 0 and "OK" in r.stdout, r.stderr[-2000:]
    g = swgraph.Graph(frames="1-2", base_dir=str(tmp_path))
    g.node("Read", "r", path="out.####." + ext)
    for t in (1, 2):
        assert g.value("r.image", t).full().shape[:2] == (256, 256)


def test_a_cache_on_a_full_disk_says_why(tmp_path):
    out, cache = tmp_path / "out", tmp_path / "cache"
    out.mkdir()
    r = run(out, "exr", 600, str(cache))
    lines = [l for l in r.stdout.splitlines() if l.startswith("GRAPHERROR")]
    assert r.returncode == 3 and len(lines) == 1, (r.returncode, r.stdout, r.stderr[-2000:])
    assert "File too large" in lines[0], lines[0]
    r = run(out, "exr", 0, str(cache))  # room again: the run completes from what the cache holds whole
    assert r.returncode == 0 and "OK" in r.stdout, r.stderr[-2000:]
    assert sorted(os.listdir(out)) == ["out.0001.exr", "out.0002.exr"]
