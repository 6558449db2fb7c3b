"""Tests of the benchmark baselines (python/swgraph/baselines.py) on synthetic data made here."""
import cv2
import numpy as np
import pytest

from swgraph import baselines


def iou(a, b):
    union = np.count_nonzero(a | b)
    return np.count_nonzero(a & b) / union if union else 1.0


def disc(h, w, cy, cx, r):
    y, x = np.mgrid[:h, :w]
    return (y - cy) ** 2 + (x - cx) ** 2 <= r * r


# ---------------------------------------------------------------------------------------------- MOG2

def panning_scene(n=40, h=60, w=80, step=2, sq=12, seed=0):
    """A textured world seen by a camera panning right by `step` px/frame, a square moving over it.

    Frame i shows world[:, i*step : i*step + w]; so frame i's pixel x is frame 0's pixel x + i*step and
    to_frame0[i] is an exact integer translation.  The square moves in the frame (down-right diagonal
    bounce) independently of the pan.  Returns frames (linear RGB float32), homographies, true masks.
    """
    rng = np.random.default_rng(seed)
    world_w = w + step * (n - 1)
    blocks = rng.uniform(0.05, 0.6, size=(h // 6 + 1, world_w // 6 + 1, 3)).astype(np.float32)
    world = np.kron(blocks, np.ones((6, 6, 1), np.float32))[:h, :world_w]   # 6 px blocks of colour
    frames, Hs, truths = [], [], []
    for i in range(n):
        f = world[:, i * step:i * step + w].copy()
        y0 = 5 + (i * 1) % (h - sq - 10)
        x0 = 5 + (i * 3) % (w - sq - 10)
        m = np.zeros((h, w), bool)
        m[y0:y0 + sq, x0:x0 + sq] = True
        f[m] = (0.95, 0.9, 0.1)
        f = np.clip(f + rng.normal(0, 0.004, f.shape).astype(np.float32), 0, 1)
        frames.append(f)
        Hs.append(np.array([[1, 0, i * step], [0, 1, 0], [0, 0, 1]], np.float64))
        truths.append(m)
    return frames, Hs, truths


def test_mog2_finds_moving_square_under_pan():
    frames, Hs, truths = panning_scene()
    masks = baselines.mog2_stabilised(frames, Hs, history=100)
    assert len(masks) == len(frames)
    assert all(m.shape == frames[0].shape[:2] and m.dtype == bool for m in masks)
    late = range(len(frames) // 2, len(frames))
    ious = [iou(masks[i], truths[i]) for i in late]
    assert min(ious) > 0.5, ious
    assert np.mean(ious) > 0.8, ious
    # false foreground: foreground outside the square, as a fraction of the frame's background
    false_fg = [np.count_nonzero(masks[i] & ~truths[i]) / np.count_nonzero(~truths[i]) for i in late]
    assert max(false_fg) < 0.02, false_fg


def test_mog2_static_scene_is_background_and_identity_shapes():
    frames, Hs, _ = panning_scene(n=10, step=0, sq=0)     # no pan, no square: nothing is foreground
    masks = baselines.mog2_stabilised(frames, Hs)
    assert sum(np.count_nonzero(m) for m in masks) == 0
    assert baselines.mog2_stabilised([], []) == []
    with pytest.raises(ValueError):
        baselines.mog2_stabilised(frames, Hs[:-1])


def test_mog2_rotating_subpixel_pan_has_no_false_foreground():
    """A smooth world seen through a camera that rotates and pans by fractions of a pixel: no foreground."""
    rng = np.random.default_rng(2)
    world = cv2.GaussianBlur(rng.uniform(0, 1, (200, 300, 3)).astype(np.float32), (0, 0), 3)
    h, w = 60, 80
    frames, Hs = [], []
    cam0 = np.array([[1, 0, 50], [0, 1, 40], [0, 0, 1]], np.float64)             # frame 0 -> world
    for i in range(25):
        a = np.deg2rad(0.3 * i)
        cam = np.array([[np.cos(a), -np.sin(a), 50 + 1.7 * i], [np.sin(a), np.cos(a), 40 + 0.6 * i], [0, 0, 1]])
        frames.append(cv2.warpPerspective(world, cam, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP))
        Hs.append(np.linalg.inv(cam0) @ cam)
    masks = baselines.mog2_stabilised(frames, Hs)
    assert max(m.mean() for m in masks) < 0.005


def test_mog2_canvas_is_capped():
    frames, Hs, _ = panning_scene(n=3, step=0, sq=0)
    Hs[2] = np.array([[1, 0, 1e6], [0, 1, 0], [0, 0, 1]], np.float64)   # a wild homography
    masks = baselines.mog2_stabilised(frames, Hs, max_canvas_side=200)
    assert not masks[2].any()             # the far-away frame falls off the canvas: all background
    T, size = baselines._canvas([f.shape[:2] for f in frames], Hs, 200)
    assert max(size) <= 200


# ------------------------------------------------------------------------------------------- GrabCut

def disc_frame(h=120, w=160, seed=1):
    rng = np.random.default_rng(seed)
    truth = disc(h, w, 60, 85, 30)
    f = np.empty((h, w, 3), np.float32)
    f[:] = (0.1, 0.35, 0.6)
    f[truth] = (0.8, 0.3, 0.1)
    f = np.clip(f + rng.normal(0, 0.05, f.shape).astype(np.float32), 0, 1)
    return f, truth


def test_grabcut_refines_a_blurred_shifted_prior():
    f, truth = disc_frame()
    prior = np.roll(truth.astype(np.float32), (4, -5), axis=(0, 1))      # shifted 4 down, 5 left
    prior = cv2.GaussianBlur(prior, (0, 0), 4)
    assert iou(prior >= 0.5, truth) < 0.85                                # the prior alone is poor
    mask = baselines.grabcut_from_prior(f, prior)
    assert mask.shape == truth.shape and mask.dtype == bool
    assert iou(mask, truth) > 0.9, iou(mask, truth)


def test_grabcut_degenerate_priors():
    f, _ = disc_frame()
    z = baselines.grabcut_from_prior(f, np.zeros(f.shape[:2], np.float32))
    assert z.dtype == bool and not z.any()
    o = baselines.grabcut_from_prior(f, np.ones(f.shape[:2], np.float32))
    assert o.dtype == bool and o.all()                                   # no background seeds: prior >= 0.5
    tiny = np.zeros(f.shape[:2], np.float32)
    tiny[10:12, 10:12] = 1.0                                             # 4 sure-FG pixels: too few
    t = baselines.grabcut_from_prior(f, tiny)
    np.testing.assert_array_equal(t, tiny >= 0.5)
    with pytest.raises(ValueError):
        baselines.grabcut_from_prior(f, np.zeros((5, 5), np.float32))


# ---------------------------------------------------------------------------------- information flow

def test_info_flow_without_alphamat_raises_clearly(monkeypatch):
    monkeypatch.setattr(baselines, "_info_flow_impl", lambda: None)  # neither cv2 nor the core has it
    with pytest.raises(RuntimeError, match="alphamat"):
        baselines.info_flow(np.zeros((8, 8, 3), np.uint8), np.full((8, 8), 128, np.uint8))


def test_info_flow_glue_with_a_stand_in_alphamat(monkeypatch):
    """The conversions around infoFlow, with a stand-in that returns the trimap as its 8-bit alpha."""
    seen = {}

    def fake_info_flow(image, tmap):
        seen["image"] = image
        return tmap.copy()

    monkeypatch.setattr(baselines.cv2, "alphamat", type("alphamat", (), {"infoFlow": staticmethod(fake_info_flow)}),
                        raising=False)
    tri = np.array([[0, 128], [255, 255]], np.uint8)
    rgb = np.array([[[1.0, 0.0, 0.0]] * 2] * 2, np.float32)                # float linear RGB: red
    a = baselines.info_flow(rgb, tri)
    assert a.dtype == np.float32
    np.testing.assert_allclose(a, tri / 255.0, atol=1e-6)
    assert seen["image"].dtype == np.uint8 and tuple(seen["image"][0, 0]) == (0, 0, 255)   # BGR
    bgr = np.zeros((2, 2, 3), np.uint8)
    bgr[..., 1] = 77
    baselines.info_flow(bgr, tri)
    assert seen["image"] is not None and (seen["image"] == bgr).all()       # uint8 is used as is
    with pytest.raises(ValueError):
        baselines.info_flow(bgr, tri.astype(np.float32))


@pytest.mark.skipif(not baselines.alphamat_available(),
                    reason="cv::alphamat is missing: the PyPI cv2 wheels are built without it and this core "
                           "was built against an OpenCV without the contrib alphamat module")
def test_info_flow_recovers_a_soft_disc():
    h = w = 60
    y, x = np.mgrid[:h, :w]
    d = np.sqrt((y - 30.0) ** 2 + (x - 30.0) ** 2)
    alpha = np.clip(18.0 - d, 0.0, 3.0) / 3.0                             # soft edge 3 px wide
    fg, bg = np.array([40, 60, 220.0]), np.array([200, 180, 30.0])       # BGR
    img = (alpha[..., None] * fg + (1 - alpha[..., None]) * bg + 0.5).astype(np.uint8)
    tri = np.full((h, w), 128, np.uint8)
    tri[d <= 12] = 255
    tri[d >= 24] = 0
    a = baselines.info_flow(img, tri)
    assert a.shape == (h, w) and a.dtype == np.float32
    assert 0.0 <= a.min() and a.max() <= 1.0
    u = tri == 128
    assert np.mean(np.abs(a[u] - alpha[u])) < 0.05
