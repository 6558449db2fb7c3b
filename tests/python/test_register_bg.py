"""RegisterBG against the synthetic scenes' exact camera motion, and on the hard cases."""
import cv2
import numpy as np
import pytest

import swgraph
from swgraph import metrics
from swgraph.synth import Scene


def run_register(preset, frames, **params):
    g = swgraph.Graph(frames=f"0-{frames - 1}")
    s = g.node("Synth", "s", preset=preset)
    g.node("RegisterBG", "rb", image=s.image, mask=s.alpha, **params)
    g.run(nodes=["rb"])
    return g, Scene(preset)


def corner_errors(g, scene, frames):
    return [metrics.corner_error(g.value("rb.to_frame0", t)["matrix"], scene.truth(t).to_frame0,
                                 scene.p.width, scene.p.height) for t in range(frames)]


def test_translation_camera_is_recovered_to_a_fraction_of_a_pixel():
    g, scene = run_register("astaire", 20, model="translation")
    errs = corner_errors(g, scene, 20)
    assert errs[0] == 0.0
    assert np.mean(errs) < 0.25 and max(errs) < 0.5, errs
    assert all(g.value("rb.to_frame0", t)["model"] == "translation" for t in range(20))
    assert 0.5 < g.value("rb.confidence", 19) <= 1.0


def test_auto_picks_the_simplest_model_the_scene_supports():
    g, scene = run_register("astaire", 12, model="auto")
    models = [g.value("rb.transform", t)["model"] for t in range(1, 12)]
    assert models.count("translation") >= 7, models
    assert np.mean(corner_errors(g, scene, 12)) < 0.25
    g, scene = run_register("rotation_zoom", 16, model="auto")
    models = [g.value("rb.transform", t)["model"] for t in range(4, 16)]  # rotation builds up from frame 0
    assert sum(m != "translation" for m in models) >= 9, models
    assert np.mean(corner_errors(g, scene, 16)) < 0.15


def test_auto_keeps_its_choice_for_rechoose_frames_and_stays_as_accurate():
    n = 16
    every, _ = run_register("rotation_zoom", n, model="auto", rechoose=1)
    g, scene = run_register("rotation_zoom", n, model="auto", rechoose=5)
    ages = [g.value("rb.model_age", t) for t in range(n)]
    assert ages == [-1] + [float((t - 1) % 5) for t in range(1, n)], ages
    assert [every.value("rb.model_age", t) for t in range(1, n)] == [0.0] * (n - 1)
    models = [g.value("rb.transform", t)["model"] for t in range(n)]
    for t in range(1, n):  # between two choices, the model chosen last
        assert models[t] == models[t - int(ages[t])], models
    kept, each = np.mean(corner_errors(g, scene, n)), np.mean(corner_errors(every, scene, n))
    assert kept < 0.15 and kept < each + 0.02, (kept, each)


def test_holes_under_the_figure_are_filled_from_earlier_frames():
    g, scene = run_register("astaire", 25, model="translation")
    t = 24
    bg = g.value("rb.background", t).pixels
    r = scene.render(t)
    under = r["alpha"] > 0.5
    filled = under & (bg[..., 3] > 0.999)
    assert filled.sum() > 0.5 * under.sum()  # the dancer moved: most of what she hides was seen before
    truth = r["background"]
    psnr = metrics.psnr(np.clip(bg[..., :3][filled], 0, 1), np.clip(truth[filled], 0, 1))
    assert psnr > 28, psnr
    # Away from the figure (its mask grown by mask_grow = 3 px) the background is this frame's own, except
    # where the frame contradicts what was seen before (the moving occluder): held until it persists.
    grown = cv2.dilate(under.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))) > 0
    own = ~grown
    taken = own & (bg[..., :3] == r["image"]).all(axis=-1) & (bg[..., 3] == 1)
    assert taken.sum() > 0.95 * own.sum()
    held = own & ~taken
    prior = g.value("rb.prior_background", t).pixels
    seen = prior[..., 3:4]
    change = np.abs(r["image"] - prior[..., :3] / np.maximum(seen, 1e-6)).max(axis=-1)
    assert (change[held] > 0.05).all() and (seen[..., 0][held] > 0.999).all()
    unsettled = g.value("rb.unsettled", t)
    assert (unsettled.full()[..., 0][held] >= 1).all()
    inside = unsettled.pixels[..., 0]  # over the data window: the box of the nonzero counts, each edge touched
    assert (inside[[0, -1], :] != 0).any(axis=1).all() and (inside[:, [0, -1]] != 0).any(axis=0).all()


def bilinear_zero_outside(image, xs, ys):
    """image (h, w, c) sampled at float pixel positions xs, ys (pixel centres at integers), exact weights in
    float64, taps outside the image 0."""
    h, w = image.shape[:2]
    x0, y0 = np.floor(xs).astype(int), np.floor(ys).astype(int)
    ax, ay = (xs - x0)[..., None], (ys - y0)[..., None]
    out = np.zeros(xs.shape + image.shape[2:])
    for dx, dy, weight in ((0, 0, (1 - ax) * (1 - ay)), (1, 0, ax * (1 - ay)), (0, 1, (1 - ax) * ay), (1, 1, ax * ay)):
        x, y = x0 + dx, y0 + dy
        inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
        out += np.where(inside[..., None], weight * image[np.clip(y, 0, h - 1), np.clip(x, 0, w - 1)], 0.0)
    return out


@pytest.mark.parametrize("preset,model", [("astaire", "translation"), ("rotation_zoom", "affine")])
def test_the_prior_is_the_previous_background_moved_by_the_transform(preset, model):
    # Bilinear, zero where the previous frame did not reach (its edge blended with zero), each position
    # rounded to 1/32 px as OpenCV's warpAffine does (the translation model's own warp does the same, and
    # is bit-identical to it on the coupled astaire frames' digests).
    g, _ = run_register(preset, 4, model=model)
    t = 3
    H = np.asarray(g.value("rb.transform", t)["matrix"], dtype=np.float64)
    assert np.any(H[:2, 2] % 1 != 0)  # a fractional motion: the weights matter
    previous = g.value("rb.background", t - 1).pixels
    prior = g.value("rb.prior_background", t).pixels
    h, w = prior.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    u, v = H[0, 0] * xs + H[0, 1] * ys + H[0, 2], H[1, 0] * xs + H[1, 1] * ys + H[1, 2]
    exact = bilinear_zero_outside(previous.astype(np.float64), u, v)
    rounded = bilinear_zero_outside(previous.astype(np.float64), np.floor(u * 32 + 0.5) / 32, np.floor(v * 32 + 0.5) / 32)
    gradient = np.abs(np.diff(previous, axis=1)).max() + np.abs(np.diff(previous, axis=0)).max()
    assert np.abs(prior - exact).max() <= gradient / 64 + 1e-5  # at most half a 32nd of a pixel off
    if model == "translation":  # (under a rotation OpenCV rounds each pixel's position in its own fixed point)
        assert np.abs(prior - rounded).max() < 1e-5, np.abs(prior - rounded).max()
    opencv = cv2.warpAffine(previous, H[:2], (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    assert np.abs(prior - opencv).max() < 1e-5


def test_nothing_to_register_on_is_a_sensible_answer_not_nan(tmp_path):
    g = swgraph.Graph(frames="0-3")
    s = g.node("Synth", "s", preset="astaire")
    full = g.node("CheckerBoard", "full", width=854, height=480, color0=[1, 1, 1, 1], color1=[1, 1, 1, 1])
    g.node("RegisterBG", "rb", image=s.image, mask=full.image)  # the whole frame is "figure"
    g.run(nodes=["rb"])
    for t in range(4):
        m = np.array(g.value("rb.transform", t)["matrix"])
        assert np.isfinite(m).all() and np.allclose(m, np.eye(3))
    assert g.value("rb.confidence", 3) == 0.0
    assert g.value("rb.background", 3).pixels[..., 3].max() == 0.0  # nothing was ever seen


@pytest.mark.parametrize("preset", ["textureless", "fast", "illumination"])
def test_hard_presets_give_finite_transforms(preset):
    g, scene = run_register(preset, 6, model="auto")
    for t in range(6):
        assert np.isfinite(np.array(g.value("rb.to_frame0", t)["matrix"])).all()
    if preset == "illumination":  # exposure drift is absorbed, not mistaken for motion
        assert np.mean(corner_errors(g, scene, 6)) < 0.3


def test_flat_image_and_no_mask():
    g = swgraph.Graph(frames="0-2")
    flat = g.node("CheckerBoard", "flat", width=200, height=100, color0=[0.3, 0.3, 0.3, 1], color1=[0.3, 0.3, 0.3, 1])
    g.node("RegisterBG", "rb", image=flat.image, model="auto")
    g.run(nodes=["rb"])
    for t in range(3):
        assert np.isfinite(np.array(g.value("rb.transform", t)["matrix"])).all()


def test_a_figure_the_mask_misses_stays_out_of_the_background_unless_it_stays_put():
    """Nothing masks the sliding square: the background takes a change only once it has lasted
    `persistence` frames, so the square never enters it, and where it stood at frame 0 (taken as seen,
    there being nothing before) it is cleared once the change has persisted."""
    errors = {}
    for persistence in (1, 8):
        g = swgraph.Graph(frames="0-14")
        g.node("TestSlidingSquare", "sq", speed=10.0)
        g.node("RegisterBG", "rb", image="sq.image", model="translation", persistence=persistence)
        t = 14
        bg = g.value("rb.background", t).pixels[..., :3]
        truth = g.value("sq.background", t).pixels
        now = g.value("sq.square", t).pixels[..., 0] > 0.5
        first = g.value("sq.square", 0).pixels[..., 0] > 0.5
        errors[persistence] = (np.abs(bg - truth)[now].max(), np.abs(bg - truth)[first].max())
    assert errors[1][0] > 0.3  # taken as it is: the square is in the background where it is now
    assert errors[8][0] < 1e-6 and errors[8][1] < 1e-6, errors


@swgraph.register_node
class TestPannedPlate:
    doc = ("A smooth random texture panned 3 px a frame (this frame's pixel x shows the previous frame's x + 3); "
           "frame `bad` replaced by `kind`: noise, blank, or the previous frame shifted by half the width")
    outputs = [("image", "Image", "RGBA")]
    params = [("bad", "int", -1, "the frame replaced"), ("kind", "string", "noise", "what replaces it")]
    W, H, STEP = 256, 160, 3

    def compute(self, ctx):
        t = ctx.frame
        rng = np.random.default_rng(7)
        plate = cv2.GaussianBlur(rng.random((self.H, self.W * 3), dtype=np.float32), (0, 0), 2.0)
        plate = (plate - plate.min()) / (plate.max() - plate.min())
        x = self.STEP * t
        if t == ctx.param("bad"):
            kind = ctx.param("kind")
            if kind == "noise":
                grey = np.random.default_rng(t).random((self.H, self.W), dtype=np.float32)
            elif kind == "blank":
                grey = np.full((self.H, self.W), 0.5, np.float32)
            else:  # the previous frame shifted by half the width
                x = self.STEP * (t - 1) + self.W // 2
                grey = plate[:, x:x + self.W]
        else:
            grey = plate[:, x:x + self.W]
        rgba = np.ones((self.H, self.W, 4), np.float32)
        rgba[..., :3] = grey[..., None]
        return {"image": swgraph.Image(np.ascontiguousarray(rgba), ["R", "G", "B", "A"])}


@pytest.mark.parametrize("model", ["auto", "homography"])
@pytest.mark.parametrize("kind", ["noise", "blank", "half_width_shift"])
def test_a_frame_that_cannot_be_registered_falls_back_to_the_previous_motion(kind, model):
    n, bad = 8, 4
    g = swgraph.Graph(frames=f"0-{n - 1}")
    g.node("TestPannedPlate", "plate", bad=bad, kind=kind)
    g.node("RegisterBG", "rb", image="plate.image", model=model)
    g.node("Mosaic", "m", background="rb.background", to_frame0="rb.to_frame0")
    g.run(nodes=["m"])
    fallback = [g.value("rb.fallback", t) for t in range(n)]
    assert fallback[bad] == 2, fallback  # the previous frame's motion
    assert all(f == 0 for t, f in enumerate(fallback) if t != bad), fallback  # the rest fitted as they are
    assert g.value("rb.confidence", bad) == 0.0
    step = TestPannedPlate.STEP
    for t in range(1, n):
        H = np.asarray(g.value("rb.transform", t)["matrix"])
        # The pan carried through the bad frame (its true motion, where there is one, is not believable:
        # half the frame in one step); every other frame's fitted to a fraction of a pixel.
        assert metrics.corner_error(H, np.array([[1, 0, step], [0, 1, 0], [0, 0, 1.0]]), 256, 160) < 0.25, (t, H)
    to0 = np.asarray(g.value("rb.to_frame0", n - 1)["matrix"])
    truth = np.array([[1, 0, step * (n - 1)], [0, 1, 0], [0, 0, 1.0]])
    assert metrics.corner_error(to0, truth, 256, 160) < 1.0, to0
    assert g.value("rb.transform", bad)["model"] == g.value("rb.transform", bad - 1)["model"]
    assert all(g.value("m.skipped", t) == 0 for t in range(n))
    if model == "auto":  # the model kept from frame 1 failed there: the choice was made again
        assert g.value("rb.model_age", bad) == 0.0 and g.value("rb.model_age", bad - 1) == bad - 2


def test_good_frames_are_the_fit_as_chosen():
    g, _ = run_register("rotation_zoom", 8, model="auto")
    assert [g.value("rb.fallback", t) for t in range(8)] == [0] * 8


@swgraph.register_node
class TestPatchOfBackground:
    doc = "A matte that is figure (1) everywhere but a size x size patch at (x, y) of a 256 x 160 frame"
    outputs = [("image", "Image", "A")]
    params = [("x", "int", 10, "left"), ("y", "int", 10, "top"), ("size", "int", 24, "side")]

    def compute(self, ctx):
        m = np.ones((160, 256, 1), np.float32)
        x, y, s = ctx.param("x"), ctx.param("y"), ctx.param("size")
        m[y:y + s, x:x + s] = 0
        return {"image": swgraph.Image(m, ["A"])}


def test_a_homography_that_runs_away_on_little_background_falls_back_to_a_lower_model():
    """The figure covers all but a 24 px patch: a homography fitted there is not constrained and goes far
    outside what a camera does between frames; a lower model's fit on the same patch is used (not exact
    either, extrapolated from 24 px, but within a tenth of the frame's diagonal: 30 px)."""
    n = 6
    g = swgraph.Graph(frames=f"0-{n - 1}")
    g.node("TestPannedPlate", "plate")
    g.node("TestPatchOfBackground", "mask")
    g.node("RegisterBG", "rb", image="plate.image", mask="mask.image", model="homography")
    g.run(nodes=["rb"])
    fallback = [g.value("rb.fallback", t) for t in range(n)]
    assert fallback.count(1) >= 4, fallback
    step = np.array([[1, 0, TestPannedPlate.STEP], [0, 1, 0], [0, 0, 1.0]])
    for t in range(1, n):
        transform = g.value("rb.transform", t)
        if fallback[t] == 1:
            assert transform["model"] != "homography"
        assert metrics.corner_error(np.asarray(transform["matrix"]), step, 256, 160) < 30, (t, transform)
    to0 = np.asarray(g.value("rb.to_frame0", n - 1)["matrix"])
    assert metrics.corner_error(to0, np.linalg.matrix_power(step, n - 1), 256, 160) < 30, to0
    # Translation alone on the same patch is right, and trusted on every frame.
    g.nodes["rb"].set("model", "translation")
    g.run(nodes=["rb"])
    assert [g.value("rb.fallback", t) for t in range(n)] == [0] * n
    to0 = np.asarray(g.value("rb.to_frame0", n - 1)["matrix"])
    assert metrics.corner_error(to0, np.linalg.matrix_power(step, n - 1), 256, 160) < 0.5, to0
