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
