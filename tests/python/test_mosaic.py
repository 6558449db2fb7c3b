"""Mosaic: backgrounds carried into frame 0 and averaged with weights favouring frame 0."""
import math

import cv2
import numpy as np
import pytest

import swgraph
from swgraph import metrics
from swgraph.synth import Scene


@swgraph.register_node
class TestConstantPlate:
    doc = "A 32x16 RGBA background of value frame + 1, seen everywhere; moved `shift` px per frame"
    outputs = [("background", "Image", "RGBA"), ("to_frame0", "Transform", "frame t -> frame 0")]
    params = [("shift", "float", 0.0, "px per frame")]

    def compute(self, ctx):
        t = ctx.frame
        rgba = np.ones((16, 32, 4), np.float32)
        rgba[..., :3] = t + 1
        m = np.array([[1, 0, ctx.param("shift") * t], [0, 1, 0], [0, 0, 1]], np.float64)
        return {"background": swgraph.Image(rgba, ["R", "G", "B", "A"]),
                "to_frame0": {"matrix": m, "model": "translation"}}


def test_weights_fall_exponentially_from_frame_0():
    g = swgraph.Graph(frames="0-2")
    src = g.node("TestConstantPlate", "src")
    g.node("Mosaic", "m", background=src.background, to_frame0=src.to_frame0, decay=2.0)
    w = [math.exp(-t / 2.0) for t in range(3)]
    for t in range(3):
        px = g.value("m.mosaic", t).pixels
        expected = sum(w[k] * (k + 1) for k in range(t + 1)) / sum(w[:t + 1])
        np.testing.assert_allclose(px[8, 8, :3], expected, rtol=1e-5)
        assert px[8, 8, 3] == 1.0
        assert px[8, 8, 4] == pytest.approx(math.log(sum(w[:t + 1])), rel=1e-5)


def test_the_mosaic_grows_and_never_seen_pixels_stay_unseen():
    g = swgraph.Graph(frames="0-3")
    src = g.node("TestConstantPlate", "src", shift=10.0)
    g.node("Mosaic", "m", background=src.background, to_frame0=src.to_frame0)
    m = g.value("m.mosaic", 3)
    assert m.data_window == (0, 0, 62, 16) and (m.width, m.height) == (32, 16)
    g2 = swgraph.Graph(frames="0-1")
    plate = g2.node("TestConstantPlate", "src", shift=50.0)  # a gap between the two footprints
    g2.node("Mosaic", "m", background=plate.background, to_frame0=plate.to_frame0)
    px = g2.value("m.mosaic", 1).pixels
    gap = px[:, 33:49]
    assert (gap[..., 3] == 0).all() and (gap[..., :3] == 0).all() and np.isneginf(gap[..., 4]).all()


def test_synthetic_mosaic_matches_the_plate():
    n = 30
    g = swgraph.Graph(frames=f"0-{n - 1}")
    s = g.node("Synth", "s", preset="astaire")
    rb = g.node("RegisterBG", "rb", image=s.image, mask=s.alpha, model="translation")
    g.node("Mosaic", "m", background=rb.background, to_frame0=rb.to_frame0)
    m = g.value("m.mosaic", n - 1)
    x0, y0, x1, y1 = m.data_window
    assert x1 - x0 > 854 + 30  # the pan widened it
    scene = Scene("astaire")
    shift = np.array([[1, 0, x0], [0, 1, y0], [0, 0, 1.0]])
    truth = cv2.warpPerspective(scene.plate, scene.truth(0).to_plate @ shift, (x1 - x0, y1 - y0),
                                flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP)
    seen = m.pixels[..., 3] > 0
    assert seen.mean() > 0.95
    assert metrics.psnr(np.clip(m.pixels[..., :3][seen], 0, 1), np.clip(truth[seen], 0, 1)) > 33


@swgraph.register_node
class TestBadMotionPlate:
    doc = "TestConstantPlate with 10 px a frame, and to_frame0 replaced at frame `bad`"
    outputs = [("background", "Image", "RGBA"), ("to_frame0", "Transform", "frame t -> frame 0")]
    params = [("bad", "int", -1, "the frame"), ("kind", "string", "fold", "fold, runaway, nan or singular")]

    def compute(self, ctx):
        t = ctx.frame
        rgba = np.ones((16, 32, 4), np.float32)
        rgba[..., :3] = t + 1
        m = np.array([[1, 0, 10.0 * t], [0, 1, 0], [0, 0, 1]], np.float64)
        if t == ctx.param("bad"):
            m = {"fold": np.array([[1, 0, 0], [0, 1, 0], [-0.05, 0, 1.0]]),  # z < 0 at the right edge
                 "runaway": np.array([[1, 0, 1e7], [0, 1, 0], [0, 0, 1.0]]),
                 "nan": np.array([[1, 0, np.nan], [0, 1, 0], [0, 0, 1.0]]),
                 "singular": np.array([[1, 0, 0], [1, 0, 0], [0, 0, 1.0]])}[ctx.param("kind")]
        return {"background": swgraph.Image(rgba, ["R", "G", "B", "A"]),
                "to_frame0": {"matrix": m, "model": "homography"}}


@pytest.mark.parametrize("kind", ["fold", "runaway", "nan", "singular"])
def test_a_frame_that_cannot_be_placed_is_skipped_and_the_run_goes_on(kind):
    g = swgraph.Graph(frames="0-4")
    src = g.node("TestBadMotionPlate", "src", bad=2, kind=kind)
    g.node("Mosaic", "m", background=src.background, to_frame0=src.to_frame0, max_size=1000)
    g.run(nodes=["m"])
    assert [g.value("m.skipped", t) for t in range(5)] == [0, 0, 1, 0, 0]
    before, at = g.value("m.mosaic", 1), g.value("m.mosaic", 2)
    assert at.data_window == before.data_window
    np.testing.assert_array_equal(at.pixels, before.pixels)
    # The frames after it are placed as they would be with it left out.
    g2 = swgraph.Graph(frames="0-4")
    good = g2.node("TestConstantPlate", "src", shift=10.0)
    g2.node("Mosaic", "m", background=good.background, to_frame0=good.to_frame0)
    after = g.value("m.mosaic", 4)
    assert after.data_window == (0, 0, 72, 16)
    px = after.pixels
    w = [math.exp(-t / 30.0) for t in range(5)]
    # Column 25 (frame 0's 25) was seen by frames 0, 1 and 2 (2 left out): frames 0 and 1 only.
    np.testing.assert_allclose(px[8, 25, :3], (w[0] * 1 + w[1] * 2) / (w[0] + w[1]), rtol=1e-5)
    # Column 45 was seen by frames 2, 3 and 4: only 3 and 4 count.
    np.testing.assert_allclose(px[8, 45, :3], (w[3] * 4 + w[4] * 5) / (w[3] + w[4]), rtol=1e-5)
    full = g2.value("m.mosaic", 4).pixels
    assert not np.allclose(full[8, 45, :3], px[8, 45, :3])  # with frame 2 placed it differs


def test_a_first_frame_that_cannot_be_placed_leaves_the_mosaic_empty_until_one_can():
    g = swgraph.Graph(frames="0-1")
    src = g.node("TestBadMotionPlate", "src", bad=0, kind="fold")
    g.node("Mosaic", "m", background=src.background, to_frame0=src.to_frame0)
    assert g.value("m.skipped", 0) == 1 and g.value("m.skipped", 1) == 0
    first = g.value("m.mosaic", 0)
    assert first.data_window == (0, 0, 0, 0)  # nothing placed
    second = g.value("m.mosaic", 1)
    assert second.data_window == (10, 0, 42, 16)
    np.testing.assert_allclose(second.pixels[..., :3], 2.0)
