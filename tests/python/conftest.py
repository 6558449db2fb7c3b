import os
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
SHARED_DATA = os.path.join(ROOT, "..", "shared", "data")
SWGRAPH = os.path.join(os.path.dirname(sys.executable), "swgraph")
# The engine-test node types (tests/python/testnodes.py), for this process and for CLI runs.
os.environ["SWGRAPH_PLUGINS"] = os.path.join(HERE, "testnodes.py")

import swgraph  # noqa: E402  (after SWGRAPH_PLUGINS is set)


def run_cli(*args, cwd=None, env=None):
    """Run the swgraph command; returns CompletedProcess with text stdout/stderr."""
    full_env = dict(os.environ)
    full_env.update(env or {})
    return subprocess.run([SWGRAPH, *map(str, args)], capture_output=True, text=True, cwd=cwd, env=full_env)


@pytest.fixture
def cli():
    return run_cli


def write_graph(path, text):
    path.write_text(text)
    return path


def tree_snapshot(root):
    """Every file under root with its size and mtime, to prove nothing changed."""
    snap = {}
    for d, _, files in os.walk(root):
        for f in files:
            p = os.path.join(d, f)
            st = os.stat(p)
            snap[os.path.relpath(p, root)] = (st.st_size, st.st_mtime_ns)
    return snap
