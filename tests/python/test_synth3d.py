"""Synthetic static 3-D scenes (swgraph.synth3d): the camera convention of nodes/common/ibr.h, exact
geometry, layers and determinism of the ground truth used to measure image-based rendering."""
import importlib.util
import math
import os

import numpy as np
import pytest

try:
    from swgraph import synth3d
except ImportError:  # not installed yet: the source file (it needs numpy only)
    _path = os.path.join(os.path.dirname(__file__), "..", "..", "python", "swgraph", "synth3d.py")
    _spec = importlib.util.spec_from_file_location("synth3d", _path)
    synth3d = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(synth3d)

MOVES = [(0.2, 0, 0, 0, 3, 0), (-0.15, 0.1, 0.3, 2, -4, 3)]


@pytest.fixture(scope="module")
def room():
    return synth3d.scene("room")


@pytest.fixture(scope="module")
def room_ref(room):
    return room.render()


def test_camera_for_gives_a_50_degree_field_of_view_about_the_centre():
    f, cx, cy = synth3d.camera_for(854, 480)
    assert (cx, cy) == (427.0, 240.0)
    assert math.isclose(2 * math.degrees(math.atan(427 / f)), 50.0)
    assert synth3d.camera_for(640, 360, 700) == (700.0, 320.0, 180.0)


def test_pose_of_translation_and_rotations():
    R, t = synth3d.pose_of((1, -2, 3, 0, 0, 0))
    np.testing.assert_allclose(R, np.eye(3))
    np.testing.assert_allclose(t, [-1, 2, -3])
    # A 90-degree pan turns the optical axis to reference +x: a point 5 units along +x is dead ahead.
    R, t = synth3d.pose_of((0, 0, 0, 0, 90, 0))
    np.testing.assert_allclose(R @ [5, 0, 0] + t, [0, 0, 5], atol=1e-12)
    # A positive tilt looks up (-y, y is down); a positive roll turns the image axes about the optical axis.
    R, t = synth3d.pose_of((0, 0, 0, 90, 0, 0))
    np.testing.assert_allclose(R @ [0, -5, 0], [0, 0, 5], atol=1e-12)
    R, t = synth3d.pose_of((0, 0, 0, 0, 0, 90))
    np.testing.assert_allclose(R.T @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # the view's x is reference +y
    # General case: orthonormal, the centre maps to the origin, R_cw = Ry Rx Rz.
    cam = (0.3, -0.2, 0.5, 7, -12, 25)
    R, t = synth3d.pose_of(cam)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert math.isclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(R @ [0.3, -0.2, 0.5] + t, 0, atol=1e-12)
    np.testing.assert_allclose(synth3d.centre_of(cam), [0.3, -0.2, 0.5], atol=1e-12)
    with pytest.raises(ValueError, match="6 numbers"):
        synth3d.pose_of((0, 0, 1))
    rcw = lambda c: synth3d.pose_of(c)[0].T  # noqa: E731
    np.testing.assert_allclose(rcw(cam), rcw((0, 0, 0, 0, -12, 0)) @ rcw((0, 0, 0, 7, 0, 0)) @ rcw((0, 0, 0, 0, 0, 25)),
                               atol=1e-12)


def test_project_inverts_backproject():
    K = synth3d.camera_for(64, 48)
    z = np.random.default_rng(1).uniform(1, 9, (48, 64)).astype(np.float32)
    cam = MOVES[1]
    X = synth3d.backproject(z, K, cam)
    x, y, zz = synth3d.project(X, K, cam)
    np.testing.assert_allclose(x, np.arange(64)[None, :] + 0.5 + 0 * y, atol=1e-9)
    np.testing.assert_allclose(y, np.arange(48)[:, None] + 0.5 + 0 * x, atol=1e-9)
    np.testing.assert_allclose(zz, z, rtol=1e-12)


@pytest.mark.parametrize("name", synth3d.PRESETS)
def test_presets_fill_the_frame_of_the_reference_and_of_moved_views(name):
    s = synth3d.scene(name, 214, 120)
    for cam in [synth3d.ZERO] + MOVES:
        r = s.render(cam)
        assert r["alpha"].min() == 1 and r["z"].min() > 0, (name, cam)
        assert r["rgb"].dtype == np.float32 and r["rgb"].shape == (120, 214, 3)
        assert 0 <= r["rgb"].min() and r["rgb"].max() <= 1
        assert r["rgb"].std() > 0.1  # textured, not flat


@pytest.mark.parametrize("cam", MOVES)
def test_reference_depth_transfers_into_a_moved_view(room, room_ref, cam):
    """Back-project the reference view's pixel centres with their depth, project them into a moved view by
    the convention of ibr.h: where the moved view sees the point (exact visibility), its render at the
    nearest pixel shows the same layer at the same depth; the surface colour there is view-independent."""
    K = room.intrinsics
    X = synth3d.backproject(room_ref["z"], K)
    x, y, z = synth3d.project(X, K, cam)
    view = room.render(cam)
    ix, iy = np.floor(x).astype(int), np.floor(y).astype(int)
    inside = (ix >= 0) & (ix < room.width) & (iy >= 0) & (iy < room.height) & (z > 0)
    vis = room.visible(X, cam)
    sel = inside & vis
    assert sel.sum() > 0.7 * sel.size
    zs, ls = view["z"][iy[sel], ix[sel]], view["layer"][iy[sel], ix[sel]]
    good = (ls == room_ref["layer"][sel]) & (np.abs(zs - z[sel]) <= 0.01 * z[sel])
    assert good.mean() > 0.99, good.mean()
    # The points the moved view does not see are behind something nearer there (occlusions exist: the
    # pillar moves against the background).
    hid = inside & ~vis
    assert hid.sum() > 1000
    nearer = view["z"][iy[hid], ix[hid]] < z[hid] * 0.99
    assert nearer.mean() > 0.95, nearer.mean()
    # The moved camera's ray to a visible point hits that very point, and its colour is the reference's.
    c = synth3d.centre_of(cam)
    pts = X[sel]
    s, prim, u, v = room.cast(c, pts - c)
    np.testing.assert_allclose(s, 1.0, atol=1e-9)
    np.testing.assert_array_equal(prim, room_ref["prim"][sel])
    same = np.all(np.abs(room.shade(prim, u, v) - room_ref["rgb"][sel]) < 2e-5, axis=1)
    assert same.mean() > 0.9999, same.mean()  # but for points within float32 depth error of a sharp edge


def test_fronto_parallel_plane_has_its_distance_as_depth():
    s = synth3d.Scene([synth3d.Quad([-1.0, -0.5, 3.0], [2.0, 0, 0], [0, 1.0, 0], material="bricks")],
                      200, 100)
    r = s.render()
    f, cx, cy = s.intrinsics
    xc = (np.arange(200) + 0.5 - cx) * 3.0 / f
    yc = (np.arange(100) + 0.5 - cy) * 3.0 / f
    expect = (np.abs(xc)[None, :] <= 1.0) & (np.abs(yc)[:, None] <= 0.5)
    np.testing.assert_array_equal(r["alpha"] > 0, expect)
    assert np.all(r["z"][expect] == np.float32(3.0)) and np.all(r["z"][~expect] == 0)
    assert np.all(r["layer"][~expect] == -1) and np.all(r["rgb"][~expect] == 0)
    # The room's back wall (z = 8) likewise.
    room = synth3d.scene("room", 214, 120)
    wall = room.render()
    on = wall["prim"] == 0
    assert on.mean() > 0.3
    np.testing.assert_allclose(wall["z"][on], 8.0, rtol=1e-6)


def test_planar_preset_depth_is_an_exact_plane():
    s = synth3d.scene("planar")
    r = s.render()
    h, w = r["z"].shape
    y, x = np.mgrid[0:h, 0:w] + 0.5
    A = np.stack([x.ravel(), y.ravel(), np.ones(x.size)], axis=1)
    inv = 1.0 / r["z"].astype(np.float64).ravel()
    coef, *_ = np.linalg.lstsq(A, inv, rcond=None)
    resid = A @ coef - inv
    assert np.abs(resid).max() < 1e-6 * inv.max()  # float32 depth
    assert abs(coef[0]) * w > 0.02 * inv.mean() and abs(coef[1]) * h > 0.02 * inv.mean()  # tilted
    q = s.quads[0]
    X = synth3d.backproject(r["z"], s.intrinsics)
    np.testing.assert_allclose((X - q.origin) @ q.normal, 0, atol=1e-5)


def test_single_layers_composite_to_the_full_render(room, room_ref):
    full = room_ref
    assert set(np.unique(full["layer"])) <= set(room.layers) and room.layers == [0, 1, 2]
    assert set(np.unique(full["layer"])) == {0, 1, 2}
    best_z = np.full(full["z"].shape, np.inf)
    comp_rgb = np.zeros_like(full["rgb"])
    for layer in room.layers:
        one = room.render(layers=[layer])
        assert set(np.unique(one["layer"])) <= {layer, -1}
        mine = full["layer"] == layer
        np.testing.assert_array_equal(one["rgb"][mine], full["rgb"][mine])
        np.testing.assert_array_equal(one["z"][mine], full["z"][mine])
        hit = one["alpha"] > 0
        assert np.all(one["z"][~hit] == 0) and np.all(one["layer"][~hit] == -1)
        assert np.all(one["z"][hit & ~mine] > full["z"][hit & ~mine])  # where it shows, others are nearer
        if layer != 0:
            assert not hit.all()  # alpha 0 where only other layers were
        nearer = hit & (one["z"] < best_z)
        best_z[nearer] = one["z"][nearer]
        comp_rgb[nearer] = one["rgb"][nearer]
    np.testing.assert_array_equal(best_z, full["z"])
    np.testing.assert_array_equal(comp_rgb, full["rgb"])
    # The pillar alone: empty where the others were and nothing of it is hidden (it is nearest).
    pillar = room.render(layers=2)
    np.testing.assert_array_equal(pillar["alpha"] > 0, full["layer"] == 2)
    # The background alone fills the frame, behind the pillar too: what a disocclusion must expose.
    bg = room.layer_image([0])
    assert bg.shape == (room.height, room.width, 5) and bg.dtype == np.float32
    assert np.all(bg[..., 3] == 1) and np.all(bg[..., 4] > 0)


def test_layer_image_channels(room, room_ref):
    img = room.layer_image(with_id=True)
    assert img.shape == (room.height, room.width, 6) and img.dtype == np.float32
    np.testing.assert_array_equal(img[..., :3], room_ref["rgb"])
    np.testing.assert_array_equal(img[..., 3], room_ref["alpha"])
    np.testing.assert_array_equal(img[..., 4], room_ref["z"])
    np.testing.assert_array_equal(img[..., 5], room_ref["layer"])


def test_box_preset_has_depth_discontinuities_inside_one_layer():
    r = synth3d.scene("box", 214, 120).render()
    assert set(np.unique(r["layer"])) == {0}
    jump = np.abs(np.diff(r["z"], axis=1)) > 1.0
    assert jump.sum() > 20  # the box's silhouette against the wall, within layer 0


def test_deterministic_and_seeded():
    a = synth3d.scene("room", 214, 120, seed=3).render(MOVES[0])
    b = synth3d.scene("room", 214, 120, seed=3).render(MOVES[0])
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    c = synth3d.scene("room", 214, 120, seed=4).render(MOVES[0])
    np.testing.assert_array_equal(a["z"], c["z"])  # the seed changes the textures, not the geometry
    assert np.abs(a["rgb"] - c["rgb"]).mean() > 0.02
    with pytest.raises(ValueError, match="presets"):
        synth3d.scene("nope")
