"""A frame of footage holding NaN or infinite values: Read says so (file, frame, count), or reads them as 0,
so that nothing downstream (a mosaic accumulating over frames) carries them on."""
import os

import numpy as np
import pytest
import yaml

import swgraph
import testnodes
from swgraph.errors import GraphError


def nan_file(tmp_path):
    image = np.full((12, 16, 3), 0.25, np.float32)
    image[2, 3] = [np.nan, 0.5, 0.5]
    image[5, 7] = [np.inf, -np.inf, 0.5]
    blank = np.zeros((12, 16, 1), np.float32)
    testnodes.PLANES["nonfinite"] = {"image": (image, ["R", "G", "B"]), "background": (np.zeros((12, 16, 4), np.float32),
                                     list("RGBA")), "matte": (blank, ["A"]), "truth": (blank, ["A"])}
    g = swgraph.Graph(frames="1", base_dir=str(tmp_path))
    g.node("TestPlanes", "src", key="nonfinite")
    g.node("Write", "w", image="src.image", path="nan.####.exr", datatype="float")
    g.run(nodes=["w"], cache=swgraph._core.Cache("", 1 << 24))
    return image


def reader(tmp_path, **params):
    g = swgraph.Graph(frames="1", base_dir=str(tmp_path))
    g.node("Read", "r", path="nan.####.exr", **params)
    return g


def test_a_nan_frame_is_an_error_naming_the_file_frame_and_count(tmp_path):
    nan_file(tmp_path)
    with pytest.raises(GraphError) as e:
        reader(tmp_path).value("r.image", 1)
    text = str(e.value)
    assert "nan.0001.exr" in text and "3 values" in text and "frame 1" in text and "\n" not in text, text


def test_nonfinite_zero_reads_them_as_zero_and_keep_keeps_them(tmp_path):
    image = nan_file(tmp_path)
    zero = reader(tmp_path, nonfinite="zero").value("r.image", 1).full()[..., :3]
    assert np.isfinite(zero).all()
    assert zero[2, 3, 0] == 0 and zero[5, 7, 0] == 0 and zero[5, 7, 1] == 0
    np.testing.assert_allclose(zero[0, 0], image[0, 0], rtol=1e-6)
    kept = reader(tmp_path, nonfinite="keep").value("r.image", 1).full()[..., :3]
    assert np.isnan(kept[2, 3, 0]) and np.isinf(kept[5, 7, 0])


def test_with_keep_the_background_and_the_mosaic_never_carry_a_nan_on(tmp_path):
    # A textured plate panning 2 px a frame, frame 2 with a block of NaN and one of infinities, read as it is.
    rng = np.random.default_rng(3)
    import cv2
    texture = cv2.GaussianBlur(rng.random((80, 140, 3)).astype(np.float32), (0, 0), 2)
    blank = np.zeros((64, 96, 1), np.float32)
    for t in range(5):
        frame = np.ascontiguousarray(texture[8:72, 2 * t:2 * t + 96])
        if t == 2:
            frame[20:30, 40:60] = np.nan
            frame[40:44, 10:20, 1] = np.inf
        testnodes.PLANES[f"pan{t}"] = {"image": (frame, ["R", "G", "B"]), "matte": (blank, ["A"]), "truth": (blank, ["A"]),
                                       "background": (np.zeros((64, 96, 4), np.float32), list("RGBA"))}
        g = swgraph.Graph(frames=str(t), base_dir=str(tmp_path))
        g.node("TestPlanes", "src", key=f"pan{t}")
        g.node("Write", "w", image="src.image", path="pan.####.exr", datatype="float")
        g.run(nodes=["w"], cache=swgraph._core.Cache("", 1 << 24))
    g = swgraph.Graph(frames="0-4", base_dir=str(tmp_path))
    g.node("Read", "plate", path="pan.####.exr", nonfinite="keep")
    g.node("RegisterBG", "register", image="plate.image", model="translation")
    g.node("Mosaic", "mosaic", background="register.background", to_frame0="register.to_frame0")
    cache = swgraph._core.Cache("", 1 << 28)
    assert not np.isfinite(g.value("plate.image", 2, cache=cache).full()).all()
    for t in range(5):
        for port in ("register.background", "register.prior_background"):
            assert np.isfinite(g.value(port, t, cache=cache).full()).all(), (port, t)
    mosaic = g.value("mosaic.mosaic", 4, cache=cache)
    assert np.isfinite(mosaic.full()[..., :4]).all()
    # The pan is still found through the bad frame: 2 px a frame.
    shift = np.asarray(g.value("register.to_frame0", 4, cache=cache)["matrix"]).reshape(3, 3)[0, 2]
    assert abs(shift - 8) < 0.5, shift


def test_with_keep_tracks_templates_cut_on_a_nan_frame_carry_none_on(tmp_path):
    # The synthetic dancer's first frame with a block of NaN over his torso, where Track cuts its templates.
    import re
    from conftest import ROOT
    g = swgraph.Graph(frames="0-2", base_dir=str(tmp_path))
    g.node("Synth", "src", preset="astaire")
    g.node("Write", "w", image="src.image", path="plate.####.exr", datatype="float")
    g.run(nodes=["w"], cache=swgraph._core.Cache("", 1 << 28))
    frame0 = swgraph.Graph(frames="0", base_dir=str(tmp_path))
    frame0.node("Read", "r", path="plate.####.exr", nonfinite="keep")
    image = frame0.value("r.image", 0).full()[..., :3].copy()
    image[180:260, 400:450] = np.nan
    testnodes.PLANES["nan-dancer"] = {"image": (image, ["R", "G", "B"]), "matte": (image[..., :1] * 0, ["A"]),
                                      "truth": (image[..., :1] * 0, ["A"]),
                                      "background": (np.zeros(image.shape[:2] + (4,), np.float32), list("RGBA"))}
    poisoned = swgraph.Graph(frames="0", base_dir=str(tmp_path))
    poisoned.node("TestPlanes", "src", key="nan-dancer")
    poisoned.node("Write", "w", image="src.image", path="plate.####.exr", datatype="float")
    poisoned.run(nodes=["w"], cache=swgraph._core.Cache("", 1 << 28))
    with open(os.path.join(ROOT, "graphs", "astaire.yaml")) as f:
        pose = yaml.safe_load(re.search(r"^    pose: (\[.*\])$", f.read(), re.M).group(1))
    g = swgraph.Graph(frames="0-2", base_dir=str(tmp_path))
    g.node("Read", "plate", path="plate.####.exr", nonfinite="keep")
    g.node("Track", "track", image="plate.image", skeleton="full19", pose=pose)
    cache = swgraph._core.Cache("", 1 << 29)
    assert np.isnan(g.value("plate.image", 0, cache=cache).full()).any()
    for t in range(3):
        assert np.isfinite(g.value("track.templates", t, cache=cache).full()).all(), t
        assert np.isfinite(np.asarray(g.value("track.pose", t, cache=cache))).all(), t
