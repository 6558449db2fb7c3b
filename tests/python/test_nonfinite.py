"""A frame of footage holding NaN or infinite values: Read says so (file, frame, count), or reads them as 0,
so that nothing downstream (a mosaic accumulating over frames) carries them on."""
import numpy as np
import pytest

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
