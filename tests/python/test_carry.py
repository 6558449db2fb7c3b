"""Propagate (a matte carried by optical flow), and what MattePrior and SplineRefine do with a carried matte,
a reference frame's colours and the sRGB-encoded space, on synthetic frames with exact ground truth."""
import itertools

import numpy as np
import pytest

import swgraph
import testnodes
from swgraph import metrics
from swgraph.effort import full_alpha
from swgraph.errors import GraphError

H, W = 120, 160
_keys = itertools.count()


def texture(seed=0, shift=(0, 0)):
    """Smooth random texture (a flow can lock onto it), moved by shift = (dx, dy) px."""
    rng = np.random.default_rng(seed)
    base = rng.random((H // 4 + 8, W // 4 + 8, 3)).astype(np.float32)
    big = np.kron(base, np.ones((4, 4, 1), np.float32))
    import cv2
    big = cv2.GaussianBlur(big, (0, 0), 2.0)
    dx, dy = shift
    return np.ascontiguousarray(big[16 - dy:16 - dy + H, 16 - dx:16 - dx + W]) * 0.8 + 0.1


def disc(radius, cx=80, cy=60):
    y, x = np.mgrid[0:H, 0:W]
    return (np.hypot(x - cx, y - cy) <= radius).astype(np.float32)


def planes(**arrays):
    key = f"carry-{next(_keys)}"
    channels = {"image": ["R", "G", "B"], "background": list("RGBA"), "matte": ["A"], "truth": ["A"]}
    blank = {k: np.zeros((H, W, len(c)), np.float32) for k, c in channels.items()}
    blank.update({k: v if v.ndim == 3 else v[..., None] for k, v in arrays.items()})
    testnodes.PLANES[key] = {k: (v, channels[k]) for k, v in blank.items()}
    return key


def alpha(g, port):
    a = full_alpha(g.value(port, 0))
    assert np.isfinite(a).all() and a.min() >= 0 and a.max() <= 1, port
    return a


def carry_graph(now, before, matte, init=None, **params):
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "now", key=planes(image=now))
    g.node("TestPlanes", "before", key=planes(image=before, matte=matte))
    inputs = {"image": "now.image", "previous_image": "before.image", "matte": "before.matte"}
    if init is not None:
        g.node("TestPlanes", "key", key=planes(matte=init))
        inputs["init"] = "key.matte"
    g.node("Propagate", "carry", **inputs, **params)
    return g


def test_a_matte_is_carried_along_the_motion():
    before, now = texture(), texture(shift=(6, 4))
    g = carry_graph(now, before, disc(20))
    carried = alpha(g, "carry.matte") > 0.5
    moved = disc(20, cx=86, cy=64) > 0.5
    assert metrics.jaccard(carried, moved) > 0.9, metrics.jaccard(carried, moved)
    assert metrics.jaccard(carried, disc(20) > 0.5) < 0.75  # it did move
    assert g.value("carry.motion", 0) == pytest.approx(np.hypot(6, 4), abs=1.0)


def test_the_users_mask_is_the_matte_at_its_frame_and_is_what_is_carried_next():
    before, now = texture(), texture(shift=(6, 4))
    wrong = disc(10, cx=30, cy=30)  # the matte computed at the key frame: not the user's
    at_key = carry_graph(now, before, wrong, init=disc(20), init_frame=0)
    np.testing.assert_array_equal(alpha(at_key, "carry.matte"), disc(20))
    after_key = carry_graph(now, before, wrong, init=disc(20), init_frame=-1)
    carried = alpha(after_key, "carry.matte") > 0.5
    assert metrics.jaccard(carried, disc(20, cx=86, cy=64) > 0.5) > 0.9
    later = carry_graph(now, before, wrong, init=disc(20), init_frame=-5)
    assert metrics.jaccard(alpha(later, "carry.matte") > 0.5, disc(10, cx=36, cy=34) > 0.5) > 0.8


def test_an_empty_previous_matte_carries_nothing():
    g = carry_graph(texture(shift=(2, 0)), texture(), np.zeros((H, W), np.float32))
    assert alpha(g, "carry.matte").max() == 0


def two_colour_scene(noise=0.01, seed=1):
    """A disc, red above and blue below, on a grey-green textured background."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    bg = np.stack([0.25 + 0.05 * np.sin(x / 7), 0.4 + 0.05 * np.cos(y / 5), 0.3 + 0.0 * x], -1)
    figure = disc(30)
    colour = np.where((y < 60)[..., None], np.float32([0.7, 0.1, 0.1]), np.float32([0.1, 0.15, 0.7]))
    image = figure[..., None] * colour + (1 - figure[..., None]) * bg
    return (image + rng.normal(0, noise, image.shape)).astype(np.float32), figure


def test_a_reference_frame_teaches_the_figure_colours_the_prior_misses():
    """Only the red half is sure figure this frame; the key frame's mask shows the blue half is figure too."""
    image, truth = two_colour_scene()
    top = truth * (np.mgrid[0:H, 0:W][0] < 60)
    key = planes(image=image, matte=top, truth=truth)
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=key)
    g.node("TestPlanes", "unsure", key=planes(matte=0.5 * truth))  # a segmentation of 0.5 over the figure
    common = dict(image="src.image", coarse="src.matte", segmentation="unsure.matte", figure_model="colour", blur=2.0)
    g.node("MattePrior", "alone", **common)
    g.node("MattePrior", "keyed", **common, reference="src.image", reference_matte="src.truth")
    bottom = (truth > 0.5) & (np.mgrid[0:H, 0:W][0] >= 62)
    alone, keyed = alpha(g, "alone.matte"), alpha(g, "keyed.matte")
    assert (keyed[bottom] > 0.5).mean() > 0.9 > (alone[bottom] > 0.5).mean() + 0.3, \
        ((keyed[bottom] > 0.5).mean(), (alone[bottom] > 0.5).mean())
    assert metrics.jaccard(keyed > 0.5, truth > 0.5) > 0.9


def test_beside_a_carried_matte_a_flagged_trackers_capsules_do_not_make_the_prior():
    """The capsules lie on the left disc where the tracker slipped (confidence 0); the carried matte holds the
    figure on the right. The prior is the carried matte's, not the capsules', unless shape_weight is one."""
    left, right = disc(15, cx=40), disc(15, cx=120)
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=planes(image=texture(), matte=left))
    g.node("TestPlanes", "carried", key=planes(matte=right))
    g.node("TestNumber", "flagged")  # 0 at frame 0
    common = dict(image="src.image", coarse="src.matte", confidence="flagged.value", carried="carried.matte", blur=2.0,
                  max_blur=2.0)
    g.node("MattePrior", "weighed", **common)
    g.node("MattePrior", "one", **common, shape_weight="one")
    weighed, one = alpha(g, "weighed.prior"), alpha(g, "one.prior")
    assert weighed[left > 0].max() < 0.05 and one[left > 0].mean() > 0.5, (weighed[left > 0].max(), one[left > 0].mean())
    assert weighed[right > 0].mean() > 0.5 and np.allclose(weighed[right > 0], one[right > 0], atol=1e-6)


def srgb_encode(v):
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(np.maximum(v, 0), 1 / 2.4) - 0.055)


def srgb_decode(v):
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def test_noise_is_measured_even_in_the_encoded_space():
    """A camera's noise, even in the encoding: in linear light it would be small in the shadows, large in
    the highlights, and one linear sigma fits neither."""
    rng = np.random.default_rng(2)
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    encoded_bg = np.stack([0.1 + 0.8 * x / W] * 3, -1).astype(np.float32)  # shadow to highlight
    encoded_frame = encoded_bg + rng.normal(0, 0.02, encoded_bg.shape)
    bg, image = srgb_decode(encoded_bg).astype(np.float32), srgb_decode(encoded_frame).astype(np.float32)
    key = planes(image=image, background=np.dstack([bg, np.ones((H, W), np.float32)]),
                 matte=disc(10), truth=disc(10))
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=key)
    g.node("MattePrior", "enc", image="src.image", coarse="src.matte", background="src.background",
           space="encoded", noise_model="length")
    # The length of a 3-channel Gaussian difference has median about 1.538 sigma.
    assert g.value("enc.noise", 0) == pytest.approx(0.02 * 1.4826 * 1.538, rel=0.1)
    # In that space the background is background from shadow to highlight: no false figure.
    assert (alpha(g, "enc.matte") > 0.5)[disc(30) == 0].mean() < 0.01


def test_a_region_away_from_the_carried_matte_is_dropped():
    truth = disc(25)
    speck = disc(7, cx=140, cy=20)  # a patch of a bystander the matte took
    m = np.clip(truth + speck, 0, 1)
    key = planes(matte=m, truth=disc(24, cx=82))  # truth: here the carried matte, a little off
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=key)
    g.node("SplineRefine", "filtered", matte="src.matte", carried="src.truth", open=2, close=4)
    g.node("SplineRefine", "plain", matte="src.matte", open=2, close=4)
    assert metrics.jaccard(alpha(g, "filtered.region") > 0.5, truth > 0.5) > 0.97
    assert metrics.jaccard(alpha(g, "filtered.binary") > 0.5, truth > 0.5) > 0.95
    assert (alpha(g, "plain.region")[speck > 0] > 0.5).mean() > 0.9  # without it the speck stays


def test_a_leak_the_carried_matte_carries_on_is_dropped_where_no_evidence_of_the_figure_touches_it():
    figure = disc(35, cx=70)
    cut_off = disc(6, cx=115)  # a hand cut off by a 4 px gap in the matte: near the rest of the figure
    leak = disc(8, cx=145, cy=15)  # a bystander's patch taken in at an earlier frame, carried on since
    m = np.clip(figure + cut_off + leak, 0, 1)
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=planes(matte=m, truth=disc(30, cx=70)))  # truth: the capsules, on the figure
    g.node("TestPlanes", "was", key=planes(matte=m))  # what the frame before's matte carried here: all three
    g.node("SplineRefine", "supported", matte="src.matte", carried="was.matte", support="src.truth")
    g.node("SplineRefine", "carried_only", matte="src.matte", carried="was.matte")
    region = alpha(g, "supported.region") > 0.5
    assert region[figure > 0].all() and region[cut_off > 0].all()
    assert not region[leak > 0].any()
    assert (alpha(g, "carried_only.region") > 0.5)[leak > 0].all()  # the carried matte alone keeps the leak
    # Evidence only of the leak: the figure, which the carried matte overlaps most, stays.
    g.node("TestPlanes", "lost", key=planes(matte=disc(6, cx=145, cy=15)))
    g.node("SplineRefine", "tracker_lost", matte="src.matte", carried="was.matte", support="lost.matte")
    assert (alpha(g, "tracker_lost.region") > 0.5)[figure > 0].all()


def test_a_reference_without_its_matte_names_the_port():
    image, truth = two_colour_scene()
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=planes(image=image, matte=truth))
    g.node("MattePrior", "prior", image="src.image", coarse="src.matte", reference="src.image")
    with pytest.raises(GraphError, match="reference_matte"):
        g.value("prior.matte", 0)
    g = carry_graph(texture(), texture(), disc(10), init=disc(10)[:50, :50])
    with pytest.raises(GraphError, match="init"):
        g.value("carry.matte", 0)


def test_a_key_the_user_painted_is_the_region_and_what_the_boundary_fits(tmp_path):
    computed = disc(25)
    painted = disc(18, cx=70, cy=55)
    g = swgraph.Graph(frames="0", base_dir=str(tmp_path))
    g.node("TestPlanes", "src", key=planes(matte=computed, truth=painted))
    g.node("SplineRefine", "keyed", matte="src.matte", key="src.truth", open=2, close=4)
    g.node("Read", "no_key", path="keys/#####.png", colorspace="raw", missing="black")  # no file: no key here
    g.node("SplineRefine", "unkeyed", matte="src.matte", key="no_key.image", open=2, close=4)
    g.node("SplineRefine", "plain", matte="src.matte", open=2, close=4)
    np.testing.assert_array_equal(alpha(g, "keyed.region"), painted)
    assert metrics.jaccard(alpha(g, "keyed.binary") > 0.5, painted > 0.5) > 0.95
    np.testing.assert_array_equal(alpha(g, "unkeyed.region"), alpha(g, "plain.region"))
    np.testing.assert_array_equal(alpha(g, "unkeyed.binary"), alpha(g, "plain.binary"))


def test_a_matte_file_missing_at_a_frame_is_no_figure_there(tmp_path):
    # Mattes for frames 0 and 2 only, read with missing: black: frame 1's is nothing (0 x 0), and every node
    # that takes a matte takes it as no figure in the image's format, not as a format that differs.
    import cv2
    for t in (0, 2):
        cv2.imwrite(str(tmp_path / f"m.{t:04d}.png"), (disc(20) * 255).astype(np.uint8))
    g = swgraph.Graph(frames="0-2", base_dir=str(tmp_path))
    g.node("TestPlanes", "src", key=planes(image=texture(0)))
    g.node("Read", "mattes", path="m.####.png", colorspace="raw", missing="black")
    g.node("Premult", "figure", image="src.image", matte="mattes.image")
    g.node("MattePrior", "prior", image="src.image", coarse="mattes.image", carried="mattes.image",
           segmentation="mattes.image")
    g.node("SplineRefine", "refine", matte="prior.matte", coarse="mattes.image", carried="mattes.image",
           support="mattes.image")
    g.node("Propagate", "carry", image="src.image", previous_image="src.image@-1",
           matte="mattes.image@-1", init="mattes.image")
    g.node("Motion", "motion", image="src.image", previous_image="src.image@-1",
           region="mattes.image")
    g.node("RegisterBG", "register", image="src.image", mask="mattes.image")
    v = g.value("mattes.image", 1)
    assert (v.width, v.height) == (0, 0)
    def a_of(v):
        return v.full()[..., v.channels.index("A")]
    assert not np.any(a_of(g.value("figure.image", 1)))
    assert a_of(g.value("figure.image", 2)).sum() == pytest.approx(disc(20).sum())
    assert not np.any(full_alpha(g.value("prior.matte", 1)) > 0.5)
    assert not np.any(full_alpha(g.value("refine.region", 1)))
    assert not np.any(full_alpha(g.value("carry.matte", 2)))  # frame 1's matte carried: nothing
    g.value("motion.residual", 1)
    assert g.value("register.background", 1).full()[..., 3].all()  # no figure kept out: all of it seen


@pytest.mark.parametrize("camera", [(0, 0), (3, 1)])
def test_motion_is_the_flow_less_the_backgrounds(camera):
    # The background moves by `camera` px a frame (a pan; (0, 0): a locked-off camera), a disc of another texture
    # 5 px a frame to the left: the residual is about 0 on the background and about |disc - camera| on the disc.
    cx, cy = camera
    before_disc, now_disc = disc(22, cx=84), disc(22, cx=79)
    before = texture(0) * (1 - before_disc[..., None]) + texture(1) * before_disc[..., None]
    now = texture(0, (cx, cy)) * (1 - now_disc[..., None]) + texture(1, (-5, 0)) * now_disc[..., None]
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "now", key=planes(image=now))
    g.node("TestPlanes", "before", key=planes(image=before))
    g.node("TestTransform", "camera", dx=-cx, dy=-cy)  # this frame's pixels -> the previous frame's
    g.node("Motion", "motion", image="now.image", previous_image="before.image", background_motion="camera.transform",
           preset="medium")
    r = g.value("motion.residual", 0).full()[..., 0]
    still = disc(40, cx=80) == 0  # the background well away from the disc, off the frame's edge
    still[:8], still[-8:], still[:, :8], still[:, -8:] = False, False, False, False
    inside = disc(14, cx=79) > 0
    assert np.median(r[still]) < 0.3, np.median(r[still])
    assert abs(np.median(r[inside]) - np.hypot(-5 - cx, -cy)) < 1.0, (np.median(r[inside]), camera)


def test_motion_takes_the_flow_the_matte_was_carried_along_where_it_covers_the_box_measured():
    # Over one box (Motion's region: the matte Propagate followed, the same margin) and one preset, the flow given
    # is the flow Motion would compute: the residual is the same to the bit, and no second flow is computed.
    before_disc, now_disc = disc(22, cx=84), disc(22, cx=79)
    before = texture(0) * (1 - before_disc[..., None]) + texture(1) * before_disc[..., None]
    now = texture(0, (3, 1)) * (1 - now_disc[..., None]) + texture(1, (-5, 0)) * now_disc[..., None]
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "now", key=planes(image=now))
    g.node("TestPlanes", "before", key=planes(image=before, matte=disc(16, cx=84)))
    g.node("TestTransform", "camera", dx=-3, dy=-1)
    g.node("Propagate", "carry", image="now.image", previous_image="before.image", matte="before.matte", margin=0.5)
    common = dict(image="now.image", previous_image="before.image", background_motion="camera.transform",
                  region="before.matte", margin=0.5, preset="medium")
    g.node("Motion", "own", **common)
    g.node("Motion", "given", flow="carry.flow", **common)
    own, given = g.value("own.residual", 0), g.value("given.residual", 0)
    assert given.data_window == own.data_window == g.value("carry.flow", 0).data_window
    np.testing.assert_array_equal(given.pixels, own.pixels)
    assert g.value("carry.flow", 0).channels == ["backward.u", "backward.v"]
    # A flow of the wrong kind is refused by name.
    g.node("Motion", "wrong", flow="now.image", **common)
    with pytest.raises(swgraph.GraphError, match="node 'wrong'.*input 'flow'.*needs backward.u and backward.v"):
        g.value("wrong.residual", 0)


def test_motion_is_empty_at_the_first_frame():
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "now", key=planes(image=texture(0)))
    g.node("Motion", "motion", image="now.image")
    v = g.value("motion.residual", 0)
    assert v.full().shape[:2] == (H, W) and not np.any(v.full())


def test_a_still_bystander_the_carried_matte_took_in_is_let_go_by_the_motion():
    # The figure (a disc, moving 6 px a frame) and a bystander beside it in the figure's very colours, still as
    # the background: the carried matte holds both, the capsules the figure only. Colours cannot tell them
    # apart; the motion can.
    figure = disc(20, cx=60)
    bystander = np.zeros((H, W), np.float32)
    bystander[40:80, 100:140] = 1
    image = texture(1) * (figure + bystander)[..., None] + texture(0) * (1 - figure - bystander)[..., None]
    motion = np.full((H, W), 0.1, np.float32) + 5.9 * figure
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=planes(image=image, matte=figure, truth=motion))
    g.node("TestPlanes", "carried", key=planes(matte=np.maximum(figure, bystander)))
    common = dict(image="src.image", coarse="src.matte", carried="carried.matte", figure_model="colour", blur=2.0)
    g.node("MattePrior", "without", **common)
    g.node("MattePrior", "with", **common, motion="src.truth")
    without, with_motion = alpha(g, "without.matte"), alpha(g, "with.matte")
    inside = bystander > 0
    assert (without[inside] > 0.5).mean() > 0.9  # the carried matte alone keeps him
    assert (with_motion[inside] > 0.5).mean() < 0.1, (with_motion[inside] > 0.5).mean()
    assert (with_motion[disc(16, cx=60) > 0] > 0.5).mean() > 0.95  # and the figure stays


def test_the_flow_motion_takes_is_kept_in_memory_only_and_made_again_where_asked_for(tmp_path):
    from swgraph import _core
    g = swgraph.Graph(frames="0-1")
    g.node("TestPlanes", "now", key=planes(image=texture(0, (3, 1))))
    g.node("TestPlanes", "before", key=planes(image=texture(0), matte=disc(16)))
    g.node("Propagate", "carry", image="now.image", previous_image="before.image", matte="before.matte")
    g.node("Motion", "motion", image="now.image", previous_image="before.image", flow="carry.flow",
           region="carry.matte")
    cache_dir = str(tmp_path / "c")
    g.run(nodes=["motion"], cache=_core.Cache(cache_dir, 1 << 30))
    # On disk: carry's matte (Motion reads it; the same at both frames, so one value), not the flow Motion reads
    # beside it (a second value).
    stats = _core.Cache(cache_dir, 1 << 30).stats()["by_node"]
    assert stats["carry"][0] == 1, stats
    fresh = _core.Cache(cache_dir, 1 << 30)  # a new process's memory
    flow = g.value("carry.flow", 1, cache=fresh)
    assert flow.channels == ["backward.u", "backward.v"] and flow.pixels.size > 0
    np.testing.assert_array_equal(flow.pixels, g.value("carry.flow", 1, cache=_core.Cache("", 1 << 30)).pixels)
