"""Every benchmark command the documentation names exists, with the options it is shown with."""
import functools
import glob
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
COMMAND = re.compile(r"python -m swgraph\.bench ([a-z_-]+)([^`\n|)]*)")


@functools.lru_cache(maxsize=None)
def help_text(sub):
    r = subprocess.run([sys.executable, "-m", "swgraph.bench", sub, "--help"], capture_output=True, text=True,
                       timeout=120)
    return r.returncode, r.stdout


def test_every_benchmark_command_in_the_docs_exists():
    pages = [os.path.join(ROOT, "README.md")] + sorted(glob.glob(os.path.join(ROOT, "docs", "*.md")))
    found = 0
    for page in pages:
        with open(page) as f:
            text = f.read()
        for m in COMMAND.finditer(text):
            found += 1
            code, usage = help_text(m.group(1))
            where = f"{os.path.relpath(page, ROOT)}: {m.group(0).strip()}"
            assert code == 0, f"{where}: no such benchmark command"
            for option in re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", m.group(2)):
                assert option in usage, f"{where}: the command has no {option}"
    assert found >= 10  # the pages do name their commands


def test_the_node_pages_are_the_declarations(tmp_path):
    # docs/nodes/ is made by `swgraph nodes --markdown`: a page that differs from what the nodes declare now
    # (a port, a default, a range) is stale. The built-in types only: no test plugins.
    env = {k: v for k, v in os.environ.items() if k != "SWGRAPH_PLUGINS"}
    swgraph_cli = os.path.join(os.path.dirname(sys.executable), "swgraph")
    r = subprocess.run([swgraph_cli, "nodes", "--markdown", str(tmp_path)], capture_output=True, text=True, env=env,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    made = sorted(os.listdir(tmp_path))
    committed = sorted(os.listdir(os.path.join(ROOT, "docs", "nodes")))
    assert made == committed, "run `swgraph nodes --markdown docs/nodes` and commit its pages"
    for name in made:
        with open(os.path.join(ROOT, "docs", "nodes", name)) as f, open(tmp_path / name) as g:
            assert f.read() == g.read(), f"docs/nodes/{name} is stale: run `swgraph nodes --markdown docs/nodes`"
