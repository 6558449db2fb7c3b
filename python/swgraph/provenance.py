"""Where a benchmark's numbers come from: the commit a page's header names."""
import os
import subprocess


def publish(lines, markdown=None):
    """A benchmark's page: printed, and written to `markdown` where one is given (its --markdown)."""
    print("\n".join(lines))
    if markdown:
        with open(markdown, "w") as f:
            f.write("\n".join(lines) + "\n")


def commit(folder=None):
    """The short hash of the git checkout holding `folder` (default: this package's), or "?" outside one."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=folder or os.path.dirname(os.path.abspath(__file__))).stdout.strip() or "?"
    except OSError:
        return "?"
