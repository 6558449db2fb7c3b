"""MattePrior and SplineRefine on exact synthetic frames, and their hard cases."""
import itertools

import numpy as np
import pytest

import swgraph
import testnodes
from swgraph import contour, metrics
from swgraph.effort import full_alpha
from swgraph.errors import GraphError

H, W = 120, 160
_keys = itertools.count()


def scene(figure=None, noise=0.01, seed=0):
    """A textured background, a figure (a disc unless given) of another colour, the frame with noise."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    bg = np.stack([0.3 + 0.1 * np.sin(x / 7), 0.35 + 0.1 * np.cos(y / 5), 0.25 + 0.05 * np.sin((x + y) / 9)], -1)
    if figure is None:
        figure = np.clip(30.5 - np.hypot(x - 80, y - 60), 0, 1)  # a disc of radius 30 with an antialiased edge
    colour = np.array([0.7, 0.15, 0.1], np.float32)
    image = figure[..., None] * colour + (1 - figure[..., None]) * bg
    image = image + rng.normal(0, noise, image.shape).astype(np.float32)
    return image.astype(np.float32), bg.astype(np.float32), figure.astype(np.float32)


def graph(image, background, coarse, truth=None, prior=None, refine=None, background_alpha=None):
    key = f"matte-{next(_keys)}"
    bga = np.ones((H, W), np.float32) if background_alpha is None else background_alpha
    testnodes.PLANES[key] = {
        "image": (image, ["R", "G", "B"]),
        "background": (np.dstack([background * bga[..., None], bga]), ["R", "G", "B", "A"]),
        "matte": (coarse[..., None], ["A"]),
        "truth": ((coarse if truth is None else truth)[..., None], ["A"])}
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=key)
    g.node("MattePrior", "prior", image="src.image", coarse="src.matte", background="src.background", **(prior or {}))
    g.node("SplineRefine", "refine", matte="prior.matte", coarse="src.matte", likelihood="prior.likelihood",
           **(refine or {}))
    return g


def alpha(g, port):
    a = full_alpha(g.value(port, 0))
    assert np.isfinite(a).all() and a.min() >= 0 and a.max() <= 1, port
    return a


def disc(radius, cx=80, cy=60):
    y, x = np.mgrid[0:H, 0:W]
    return (np.hypot(x - cx, y - cy) <= radius).astype(np.float32)


def test_the_prior_and_the_background_difference_find_the_figure():
    image, bg, truth = scene()
    coarse = disc(24, cx=84)  # the tracker's shape: too small and shifted
    g = graph(image, bg, coarse)
    j_coarse = metrics.jaccard(coarse > 0.5, truth > 0.5)
    j = metrics.jaccard(alpha(g, "prior.matte") > 0.5, truth > 0.5)
    assert j_coarse < 0.7 and j > 0.95, (j_coarse, j)
    # The noise level is estimated (1.4826 x MAD over the background), not assumed.
    assert g.value("prior.noise", 0) == pytest.approx(0.01, rel=0.15)


def test_the_boundary_fitted_to_the_prior_is_smooth_and_accurate():
    image, bg, truth = scene()
    g = graph(image, bg, disc(24, cx=84))
    binary = alpha(g, "refine.binary") > 0.5
    assert metrics.jaccard(binary, truth > 0.5) > 0.96
    assert metrics.boundary_f(binary, truth > 0.5) > 0.95
    soft = alpha(g, "refine.matte")
    assert metrics.jaccard(soft > 0.5, truth > 0.5) > 0.97
    # A circle needs few control points: the description length stops insertion.
    curves = contour.decode(g.value("refine.contour", 0))
    assert len(curves) == 1 and not curves[0]["hole"]
    assert g.value("refine.controls", 0) < 80
    for e in curves[0]["edges"]:
        assert len(e["knots"]) == len(e["controls"]) + 4


def test_control_points_go_where_the_boundary_is_complex():
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    r = np.hypot(x - 80, y - 60)
    wavy = np.clip(28 + 3 * np.sin(16 * np.arctan2(y - 60, x - 80)) - r + 0.5, 0, 1)  # more waves than vertices
    counts = {}
    for name, shape in (("disc", disc(28)), ("wavy", wavy)):
        image, bg, truth = scene(figure=shape)
        g = graph(image, bg, disc(28))  # the same initial outline for both
        counts[name] = g.value("refine.controls", 0)
        assert metrics.jaccard(alpha(g, "refine.binary") > 0.5, truth > 0.5) > 0.9, name
    assert counts["wavy"] > counts["disc"] + 5, counts
    # A higher description-length weight buys a smoother, simpler boundary.
    image, bg, truth = scene(figure=wavy)
    assert graph(image, bg, disc(28), refine={"mdl": 50.0}).value("refine.controls", 0) < counts["wavy"]


def test_an_all_zero_and_an_all_one_prior():
    image, bg, _ = scene()
    g = graph(image, bg, np.zeros((H, W), np.float32))
    assert alpha(g, "prior.matte").max() == 0 and alpha(g, "refine.matte").max() == 0
    assert g.value("refine.contour", 0)[0] == 0
    g = graph(image, bg, np.ones((H, W), np.float32))
    # A prior of exactly 1 is certain: no evidence moves it (log space: logit = +inf stays +inf).
    assert alpha(g, "prior.matte").min() == 1
    assert alpha(g, "refine.binary").mean() > 0.97


def test_saturated_and_never_seen_pixels_leave_the_prior_alone():
    image, bg, truth = scene()
    coarse = disc(24, cx=84)
    image[:, :40] = 1.0  # clipped highlights: no evidence
    seen = np.ones((H, W), np.float32)
    seen[:, 120:] = 0  # the background was never seen here
    g = graph(image, bg, coarse, background_alpha=seen, prior={"blur": 2.0, "max_blur": 2.0})
    a, p = alpha(g, "prior.matte"), alpha(g, "prior.prior")
    np.testing.assert_array_equal(a[:, :40], p[:, :40])
    np.testing.assert_array_equal(a[:, 120:], p[:, 120:])
    assert np.abs(a[:, 50:110] - p[:, 50:110]).max() > 0.5  # elsewhere the frame does speak
    # A frame clipped everywhere: the prior alone, and a boundary fitted to it.
    g = graph(np.ones_like(image), bg, coarse, prior={"blur": 2.0, "max_blur": 2.0})
    np.testing.assert_array_equal(alpha(g, "prior.matte"), alpha(g, "prior.prior"))
    assert metrics.jaccard(alpha(g, "refine.binary") > 0.5, coarse > 0.5) > 0.9


def test_a_noise_free_frame_and_a_near_zero_sharpness_stay_finite():
    image, bg, truth = scene(noise=0.0)
    g = graph(image, bg, disc(24, cx=84), refine={"sharpness": 0.0})
    assert g.value("prior.noise", 0) == pytest.approx(0.002)  # the floor, not 0
    a = alpha(g, "prior.matte")
    assert metrics.jaccard(a > 0.5, truth > 0.5) > 0.95
    soft = alpha(g, "refine.matte")
    assert metrics.jaccard(soft > 0.5, truth > 0.5) > 0.95


def test_low_confidence_widens_the_prior():
    image, bg, _ = scene()
    key_graph = graph(image, bg, disc(24))
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=key_graph.nodes["src"].params["key"])
    g.node("TestNumber", "conf", scale=0.0, bias=0.0)
    g.node("MattePrior", "sure", image="src.image", coarse="src.matte")
    g.node("MattePrior", "unsure", image="src.image", coarse="src.matte", confidence="conf.value")
    sure, unsure = alpha(g, "sure.prior"), alpha(g, "unsure.prior")
    assert unsure[60, 80 + 34] > sure[60, 80 + 34] + 0.05  # 10 px outside the shape


def test_colour_models_decide_without_a_background():
    image, _, truth = scene()
    key = f"matte-{next(_keys)}"
    testnodes.PLANES[key] = {"image": (image, ["R", "G", "B"]), "background": (np.zeros((H, W, 4), np.float32), list("RGBA")),
                             "matte": (disc(25, cx=82)[..., None], ["A"]), "truth": (truth[..., None], ["A"])}
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=key)
    g.node("MattePrior", "constant", image="src.image", coarse="src.matte", blur=4.0)
    g.node("MattePrior", "colour", image="src.image", coarse="src.matte", blur=4.0, figure_model="colour")
    constant = alpha(g, "constant.matte")
    np.testing.assert_array_equal(constant, alpha(g, "constant.prior"))  # nothing to compare with: the prior
    shape_only = metrics.jaccard(alpha(g, "colour.prior") > 0.5, truth > 0.5)
    assert shape_only < 0.8 and metrics.jaccard(alpha(g, "colour.matte") > 0.5, truth > 0.5) > 0.95, shape_only


def test_a_contour_of_a_few_pixels():
    image, bg, _ = scene(figure=disc(2.5))
    g = graph(image, bg, disc(2.5), refine={"min_area": 4.0})
    b = alpha(g, "refine.binary")
    assert 4 <= b.sum() <= 60
    g = graph(image, bg, disc(1.0))  # 5 px: below the default min_area, dropped
    assert alpha(g, "refine.binary").max() == 0


def test_two_lobes_that_nearly_touch():
    """(That the boundary never crosses itself is checked directly in tests/cpp/test_contour.cpp.)"""
    shape = np.zeros((H, W), np.float32)
    shape[30:90, 40:75] = 1
    shape[30:90, 77:112] = 1  # a 2 px gap the blurred prior closes
    shape[84:90, 40:112] = 1
    image, bg, truth = scene(figure=shape)
    g = graph(image, bg, shape, prior={"blur": 3.0}, refine={"search": 6, "vertex_radius": 6})
    b = alpha(g, "refine.binary") > 0.5
    assert metrics.jaccard(b, truth > 0.5) > 0.9


def test_bad_parameters_and_inputs_name_the_port():
    image, bg, _ = scene()
    g = graph(image, bg, disc(24), prior={"min_noise": 0.0})
    with pytest.raises(GraphError, match="min_noise"):
        g.value("prior.matte", 0)
    g = graph(image, bg, disc(24), refine={"sharpness": -1.0})
    with pytest.raises(GraphError, match="sharpness"):
        g.value("refine.matte", 0)
    key = f"matte-{next(_keys)}"
    testnodes.PLANES[key] = {"image": (image, ["R", "G", "B"]), "background": (np.zeros((H, W, 4), np.float32), list("RGBA")),
                             "matte": (np.ones((10, 10, 1), np.float32), ["A"]), "truth": (np.ones((10, 10, 1), np.float32), ["A"])}
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=key)
    g.node("MattePrior", "prior", image="src.image", coarse="src.matte")
    with pytest.raises(GraphError, match="coarse.*format"):
        g.value("prior.matte", 0)


def test_warp_moves_an_image_by_its_transform_and_back():
    image, _, _ = scene()
    key = f"matte-{next(_keys)}"
    testnodes.PLANES[key] = {"image": (image, ["R", "G", "B"]), "background": (np.zeros((H, W, 4), np.float32), list("RGBA")),
                             "matte": (np.zeros((H, W, 1), np.float32), ["A"]), "truth": (np.zeros((40, 60, 1), np.float32), ["A"])}
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=key)
    g.node("TestTransform", "shift", dx=7.0, dy=-3.0)
    g.node("Warp", "moved", image="src.image", transform="shift.transform")
    g.node("Warp", "back", image="moved.image", transform="shift.transform", invert=True)
    g.node("Warp", "small", image="src.image", transform="shift.transform", format="src.truth", filter="nearest")
    moved = g.value("moved.image", 0).pixels
    np.testing.assert_allclose(moved[:-3, 7:], image[3:, :-7], atol=1e-6)  # image pixel (x, y) -> (x + 7, y - 3)
    assert np.abs(moved[:, :7]).max() == 0  # nothing came from outside
    back = g.value("back.image", 0).pixels
    np.testing.assert_allclose(back[3:, :-7], image[3:, :-7], atol=1e-6)
    assert g.value("small.image", 0).pixels.shape == (40, 60, 3)


def test_shift_forgives_a_background_registered_a_pixel_off():
    y, x = np.mgrid[0:H, 0:W]
    stripes = np.where((x // 6) % 2 == 0, 0.2, 0.6).astype(np.float32)  # sharp edges every 6 px
    bg = np.dstack([stripes, stripes, stripes])
    image, _, truth = scene()
    image = np.where(truth[..., None] > 0.5, image, bg).astype(np.float32)
    misregistered = np.roll(bg, 1, axis=1)  # the plate one pixel off
    prior = {"blur": 8.0, "max_blur": 8.0}
    outside = (truth < 0.01) & (disc(45) > 0)  # near the figure, where the blurred prior is not 0
    false = {}
    for shift in (0, 1):
        g = graph(image, misregistered, disc(30), prior=dict(prior, shift=shift))
        false[shift] = (alpha(g, "prior.matte")[outside] > 0.5).mean()
    assert false[0] > 0.05 and false[1] < 0.01, false


@swgraph.register_node
class TestSpeckedMatte:
    doc = "a 160-line frame scaled by `scale`: a disc figure and a 3 px square speck beside it (both x scale)"
    outputs = [("image", "Image", "the matte (A)")]
    params = [("scale", "int", 1, "the frame's size in multiples of 160 lines")]

    def compute(self, ctx):
        s = ctx.param("scale")
        h, w = 160 * s, 240 * s
        y, x = np.mgrid[0:h, 0:w]
        m = (((x - 100 * s) ** 2 + (y - 80 * s) ** 2) <= (40 * s) ** 2).astype(np.float32)
        m[20 * s:23 * s, 200 * s:203 * s] = 1.0  # the speck
        return {"image": swgraph.Image(m[..., None], ["A"])}


def test_open_and_close_scale_with_the_footage_given_a_reference_height():
    def speck_left(scale, reference_height):
        g = swgraph.Graph(frames="0")
        g.node("TestSpeckedMatte", "m", scale=scale)
        g.node("SplineRefine", "refine", matte="m.image", open=4, close=0, reference_height=reference_height)
        region = full_alpha(g.value("refine.region", 0))
        return region[20 * scale:23 * scale, 200 * scale:203 * scale].mean(), region[80 * scale, 100 * scale]
    assert speck_left(1, 160) == (0.0, 1.0)  # a 3 px speck is opened away at 160 lines
    assert speck_left(3, 0)[0] > 0.5         # 9 px at 480 lines: px as given keep it (corners rounded)
    assert speck_left(3, 160) == (0.0, 1.0)  # scaled with the footage: the same matte
