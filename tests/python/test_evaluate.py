"""`swgraph eval`: scores of known outputs against synthetic and DAVIS ground truth."""
import json
import os
import shutil

import cv2
import numpy as np
import pytest

from conftest import run_cli
from swgraph import metrics
from swgraph.evaluate import evaluate
from swgraph.loaders import shared_data_path


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    out = tmp_path_factory.mktemp("clip")
    r = run_cli("synth", "astaire", "--out", out, "--frames", "4", "--quiet")
    assert r.returncode == 0, r.stderr
    return out


def test_ground_truth_scores_perfectly_and_a_damaged_matte_does_not(clip, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    truth = json.loads((clip / "groundtruth.json").read_text())
    eroded = {}
    for t in range(4):
        shutil.copy(clip / f"alpha.{t:04d}.png", run / f"matte_gt.{t:04d}.png")
        a = cv2.imread(str(clip / f"alpha.{t:04d}.png"), cv2.IMREAD_UNCHANGED)
        eroded[t] = cv2.erode(a, np.ones((7, 7), np.uint8))
        cv2.imwrite(str(run / f"matte_eroded.{t:04d}.png"), eroded[t])
    (run / "camera.json").write_text(json.dumps({t: truth["frames"][str(t)]["to_frame0"] for t in range(4)}))
    shifted = {}
    for t in range(4):
        m = np.array(truth["frames"][str(t)]["to_frame0"])
        shifted[t] = (np.array([[1, 0, 2.0], [0, 1, 0], [0, 0, 1]]) @ m).tolist()
    (run / "camera_shifted.json").write_text(json.dumps(shifted))
    (run / "pose.json").write_text(json.dumps({t: truth["frames"][str(t)]["joints"] for t in range(4)}))
    r = run_cli("eval", run, clip, "--json", tmp_path / "scores.json")
    assert r.returncode == 0, r.stderr
    scores = json.loads((tmp_path / "scores.json").read_text())
    gt = scores["matte_gt"]["metrics"]
    assert gt == {"J": 1.0, "F": 1.0, "SAD": 0.0, "MSE": 0.0}
    bad = scores["matte_eroded"]
    assert bad["frames"] == 4
    expected_j = np.mean([metrics.jaccard(eroded[t] >= 32768,
                                          cv2.imread(str(clip / f"alpha.{t:04d}.png"), -1) >= 32768)
                          for t in range(4)])
    assert bad["metrics"]["J"] == pytest.approx(expected_j, abs=1e-3) and bad["metrics"]["J"] < 0.95
    assert bad["metrics"]["SAD"] > 0
    assert scores["camera.json"]["metrics"]["corner_error_px"] == pytest.approx(0.0, abs=1e-9)
    assert scores["camera_shifted.json"]["metrics"]["corner_error_px"] == pytest.approx(2.0)
    assert scores["pose.json"]["metrics"] == {"joint_error_px": 0.0, "pck@10px": 1.0}
    assert "matte_eroded" in r.stdout and "J " in r.stdout


def test_background_psnr(clip, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(clip / "background.0001.exr", run / "background.0001.exr")
    res = evaluate(str(run), str(clip))
    assert res["background"]["metrics"]["PSNR"] == float("inf")
    assert res["background"]["metrics"]["SSIM"] == pytest.approx(1.0)


@pytest.mark.skipif(shared_data_path() is None, reason="../shared/data is absent (a user's checkout has no ../shared)")
def test_davis_annotations_as_ground_truth(tmp_path):
    ann = os.path.join(shared_data_path(), "davis2016", "Annotations", "480p", "dance-twirl")
    run = tmp_path / "run"
    run.mkdir()
    for t in range(3):
        shutil.copy(os.path.join(ann, f"{t:05d}.png"), run / f"mask.{t:04d}.png")
    res = evaluate(str(run), ann)
    assert res["mask"]["frames"] == 3 and res["mask"]["metrics"] == {"J": 1.0, "F": 1.0}


def test_bad_folders_are_one_line_errors(tmp_path):
    r = run_cli("eval", tmp_path / "nope", tmp_path)
    assert r.returncode == 2 and "no run output folder" in r.stderr and "Traceback" not in r.stderr
    (tmp_path / "empty").mkdir()
    r = run_cli("eval", tmp_path / "empty", tmp_path / "empty")
    assert r.returncode == 2 and "neither groundtruth.json" in r.stderr
