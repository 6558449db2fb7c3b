"""The graph files users run: each loads, validates and runs end to end (on its first frames)."""
import os
import shutil

import pytest

from conftest import ROOT, run_cli
from swgraph.loaders import shared_data_path


def test_astaire_graph_runs_end_to_end(tmp_path):
    shutil.copy(os.path.join(ROOT, "graphs", "astaire.yaml"), tmp_path / "astaire.yaml")
    shutil.copytree(os.path.join(ROOT, "graphs", "paint"), tmp_path / "paint")  # the room's depth painting
    r = run_cli("run", tmp_path / "astaire.yaml", "--frames", "0-2", "--quiet", "--stats", tmp_path / "s.json")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out" / "astaire"
    for name in ("plate.0002.png", "matte.0002.png", "background.0002.exr", "mosaic.0002.exr", "comp.0002.exr",
                 "comp.0002.jpg", "render.0002.exr", "render.0002.jpg", "room_sides.0002.jpg", "render.mp4"):
        assert (out / name).exists(), name
    r = run_cli("dot", tmp_path / "astaire.yaml")
    assert r.returncode == 0 and '"plate" -> "register"' in r.stdout and '"track" -> "register"' in r.stdout


@pytest.mark.skipif(shared_data_path() is None, reason="../shared/data is absent (a user's checkout has no ../shared)")
@pytest.mark.parametrize("clip", ["car-shadow", "dance-twirl", "breakdance"])
def test_davis_graphs_run_on_their_first_frames(clip, tmp_path):
    graph = os.path.join(ROOT, "graphs", f"{clip}.yaml")
    # Outputs into tmp_path (--set), so the test leaves the checkout as it was.
    r = run_cli("run", graph, "--frames", "0-2", "--quiet", "--cache", tmp_path / "cache",
                "--set", f"write_background.path={tmp_path}/background.####.exr",
                "--set", f"write_mosaic.path={tmp_path}/mosaic.####.exr")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "mosaic.0002.exr").exists() and (tmp_path / "background.0002.exr").exists()


@pytest.mark.skipif(shared_data_path() is None, reason="../shared/data is absent (a user's checkout has no ../shared)")
def test_cones_graph_renders_the_other_views(tmp_path):
    graph = os.path.join(ROOT, "graphs", "cones.yaml")
    r = run_cli("run", graph, "--frames", "4", "--quiet", "--cache", tmp_path / "cache",
                "--set", f"write.path={tmp_path}/view.#.png")
    assert r.returncode == 0, r.stderr
    import cv2
    import numpy as np
    from swgraph import loaders, metrics
    data = loaders.load_middlebury(os.path.join(shared_data_path(), "middlebury-cones"))
    view = cv2.cvtColor(cv2.imread(str(tmp_path / "view.4.png")), cv2.COLOR_BGR2RGB).astype(np.float32) / 255
    assert metrics.psnr(view, data.views[4]) > 22  # the whole view, its unseen border strip included
