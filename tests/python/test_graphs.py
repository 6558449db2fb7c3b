"""The graph files users run: each loads, validates and runs end to end (on its first frames)."""
import os
import shutil

from conftest import ROOT, run_cli


def test_astaire_graph_runs_end_to_end(tmp_path):
    shutil.copy(os.path.join(ROOT, "graphs", "astaire.yaml"), tmp_path / "astaire.yaml")
    r = run_cli("run", tmp_path / "astaire.yaml", "--frames", "0-2", "--quiet", "--stats", tmp_path / "s.json")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out" / "astaire"
    for name in ("plate.0002.png", "background.0002.exr", "mosaic.0002.exr", "comp.0002.exr", "comp.0002.jpg"):
        assert (out / name).exists(), name
    r = run_cli("dot", tmp_path / "astaire.yaml")
    assert r.returncode == 0 and '"plate" -> "register"' in r.stdout
