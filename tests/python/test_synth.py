"""The synthetic scenes: deterministic, and their ground truth consistent with the pixels."""
import json
import math

import cv2
import numpy as np
import pytest

import swgraph
from conftest import run_cli
from swgraph.skeleton import Skeleton
from swgraph.synth import PRESETS, VIEWS, Scene, VirtualCamera


@pytest.fixture(scope="module")
def astaire():
    return Scene("astaire", seed=0)


def test_skeleton_is_the_papers_19_dof_figure():
    sk = Skeleton.load("full19")
    assert len(sk.links) == 10 and sk.dof == 19
    state = sk.rest_state(100, 200)
    joints = sk.joint_positions(state)
    assert np.allclose(joints[0, 0], [100, 200])  # the torso starts at the root
    assert np.allclose(joints[0, 1], [100, 200 - 118])  # and points up its length
    assert np.allclose(joints[1, 0], joints[0, 1])  # the head sits on the torso's end
    # A length scale shortens the link along its axis only.
    shorter = state.copy()
    shorter[2 + 10] = 0.5  # torso scale
    assert np.allclose(sk.joint_positions(shorter)[0, 1], [100, 200 - 59])


def test_frames_are_deterministic_and_independent_of_order():
    a = Scene("astaire", seed=3).render(41)
    Scene("astaire", seed=3).render(7)
    b = Scene("astaire", seed=3).render(41)
    for k in ("image", "alpha", "background", "depth"):
        np.testing.assert_array_equal(a[k], b[k])
    c = Scene("astaire", seed=4).render(41)
    assert not np.array_equal(a["image"], c["image"])


def test_joints_follow_from_the_state(astaire):
    for t in (0, 50, 169):
        tr = astaire.truth(t)
        np.testing.assert_allclose(astaire.skeleton.joint_positions(tr.state), tr.joints)


def segment_distance(px, a, b):
    d = b - a
    u = np.clip(((px - a) @ d) / max(d @ d, 1e-12), 0, 1)
    return np.linalg.norm(px - (a + u[:, None] * d), axis=1)


def test_alpha_is_the_figure_rendered_from_its_ground_truth(astaire):
    p = astaire.p
    ys, xs = np.mgrid[0:p.height, 0:p.width]
    pix = np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], axis=1)
    for t in (10, 60, 120):
        r = astaire.render(t)
        tr = r["truth"]
        inside_any = np.zeros(len(pix), bool)
        near_any = np.zeros(len(pix), bool)
        for i, link in enumerate(astaire.skeleton.links):
            dist = segment_distance(pix, tr.joints[i, 0], tr.joints[i, 1])
            inside_any |= dist < link.width / 2 - 1.0
            near_any |= dist < link.width / 2 + 1.0
        skirt = tr.skirt.astype(np.float32)
        skirt_inside = np.array([cv2.pointPolygonTest(skirt, (float(x), float(y)), True) for x, y in pix[::7]])
        near_any[::7] |= skirt_inside > -1.5
        visible = (1 - r["occluder_alpha"]).ravel()
        alpha = r["alpha"].ravel()
        # Deep inside a link the figure is opaque (unless the occluder is in front);
        np.testing.assert_allclose(alpha[inside_any], visible[inside_any], atol=1e-6)
        # away from every link and the skirt there is no figure at all.
        far = ~near_any
        far[np.arange(len(pix)) % 7 != 0] = False
        assert alpha[far].max() == 0.0
        # The matte is soft at its edges: coverage is supersampled, not a union of hard rectangles.
        frac = (alpha > 0.05) & (alpha < 0.95)
        assert frac.sum() > 200


def test_camera_motion_maps_the_background_onto_frame_0(astaire):
    r0 = astaire.render(0)
    light0 = astaire._light(0)
    for t in (30, 90, 169):
        r = astaire.render(t)
        plate_t = r["background"] / astaire._light(t)
        # The camera maps this frame's background onto the plate...
        direct = cv2.warpPerspective(astaire.plate, r["truth"].to_plate, (astaire.p.width, astaire.p.height),
                                     flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REFLECT)
        np.testing.assert_allclose(plate_t, direct, rtol=1e-5, atol=1e-6)
        # ...and, composed, onto frame 0 where the two overlap.
        to0 = np.array(r["truth"].to_frame0)
        back = cv2.warpPerspective(r0["background"] / light0, to0, (astaire.p.width, astaire.p.height),
                                   flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderValue=-1)
        valid = (back >= 0).all(axis=-1)
        valid[:2], valid[-2:], valid[:, :2], valid[:, -2:] = False, False, False, False
        assert valid.mean() > 0.3
        diff = np.abs(back - plate_t)[valid]
        assert np.median(diff) < 0.01  # bilinear resampling twice, on a textured plate


def test_image_is_the_layers_composited_plus_noise(astaire):
    r = astaire.render(80)
    clear = (r["alpha"] == 0) & (r["occluder_alpha"] == 0)
    resid = (r["image"] - r["background"])[clear]
    assert abs(resid.mean()) < 1e-3
    assert resid.std() == pytest.approx(astaire.p.noise, rel=0.1)


def test_the_torso_holds_still_while_limbs_move(astaire):
    a, b = astaire.p.still[0]
    inside = [astaire.truth(t) for t in range(a + 6, b - 6)]
    plate_hips = [tr.to_plate @ np.array([*tr.state[:2], 1.0]) for tr in inside]
    torso = np.array([tr.state[2] for tr in inside])
    assert np.ptp([h[0] / h[2] for h in plate_hips]) < 1e-6 and np.ptp(torso) < 1e-9
    arms = np.array([tr.state[4] for tr in inside])  # l_upper_arm angle
    assert np.ptp(arms) > 0.3


def test_limbs_cross_the_torso_in_the_self_occlusion_preset():
    s = Scene("occlusion")
    crossings = 0
    for t in range(0, 170, 5):
        tr = s.truth(t)
        torso_mid = tr.joints[0].mean(axis=0)
        for arm in (3, 5):  # forearms' ends near the torso's axis
            if segment_distance(tr.joints[arm, 1][None], tr.joints[0, 0], tr.joints[0, 1])[0] < 20:
                crossings += 1
    assert crossings >= 5


@pytest.mark.parametrize("name", list(PRESETS))
def test_every_preset_renders(name):
    s = Scene(name)
    r = s.render(s.frames // 2)
    assert r["image"].shape == (s.p.height, s.p.width, 3) and np.isfinite(r["image"]).all()
    assert 0 <= r["alpha"].min() and r["alpha"].max() <= 1 and r["alpha"].max() > 0.99
    to0 = r["truth"].to_frame0
    if s.p.camera == "translation":
        np.testing.assert_allclose(to0[:2, :2], np.eye(2))
    else:
        assert not np.allclose(to0[:2, :2], np.eye(2), atol=1e-3)


def test_synth_node_and_command(tmp_path):
    g = swgraph.Graph(frames="0-169")
    g.node("Synth", "synth", preset="astaire")
    cam = g.value("synth.camera", 20)
    np.testing.assert_allclose(cam["matrix"], Scene("astaire").truth(20).to_frame0)
    assert cam["model"] == "translation"
    depth = g.value("synth.depth", 20)
    assert depth.channels == ["background.Z", "figure.Z", "occluder.Z"]
    r = run_cli("synth", "astaire", "--out", tmp_path / "clip", "--frames", "3", "--quiet")
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in (tmp_path / "clip").iterdir() if not p.name.startswith("."))
    kinds = [("image", "png"), ("alpha", "png"), ("background", "exr"), ("depth", "exr")] + \
        [(f"view_{v}", "png") for v in VIEWS]
    assert names == sorted([f"{k}.000{i}.{ext}" for k, ext in kinds for i in range(3)] + ["groundtruth.json"])
    truth = json.loads((tmp_path / "clip" / "groundtruth.json").read_text())
    assert sorted(truth["frames"]) == ["0", "1", "2"] and len(truth["frames"]["1"]["state"]) == 19
    assert len(truth["skeleton"]["state"]) == 19
    assert set(truth["views"]) == set(VIEWS) and len(truth["views"]["left"]["intrinsics"]) == 3


def test_a_virtual_camera_at_the_real_one_sees_the_noise_free_frame(astaire):
    r = astaire.render(33)
    v = astaire.render_view(33, VirtualCamera("same", (0.0, 0.0, 0.0)), r)
    clean = r["figure_rgb"] + r["background"] * (1 - r["figure_alpha"][..., None])
    clean = r["occluder_rgb"] + clean * (1 - r["occluder_alpha"][..., None])
    np.testing.assert_allclose(v["image"], clean, atol=2e-5)
    np.testing.assert_allclose(v["alpha"], r["alpha"], atol=1e-6)


def test_virtual_views_move_each_layer_by_its_parallax(astaire):
    f = astaire.p.focal
    z_bg, z_fig, z_occ = astaire.p.depths
    left = VIEWS["left"]
    tx = left.translation[0]
    for z in (z_bg, z_fig, z_occ):
        a = astaire.layer_transfer(z, left)
        np.testing.assert_allclose(a[:2, :2], np.eye(2))
        assert a[0, 2] == pytest.approx(-f * tx / z)  # nearer layers move more
    r = astaire.render(33)
    v = astaire.render_view(33, left, r)
    fig_ref = r["figure_alpha"] * (1 - r["occluder_alpha"])
    ys, xs = np.nonzero(v["alpha"] > 0.5)
    ys0, xs0 = np.nonzero(fig_ref > 0.5)
    # Where the occluder does not cover it, the figure's pixels sit f * tx / Z to the side.
    assert xs.mean() - xs0.mean() == pytest.approx(-f * tx / z_fig, abs=3.0)
    dolly = astaire.layer_transfer(z_fig, VIEWS["dolly"])
    assert dolly[0, 0] == pytest.approx(z_fig / (z_fig - VIEWS["dolly"].translation[2]))  # moving in magnifies
