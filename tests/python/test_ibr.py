"""Multi-layer image-based rendering through the engine: LayerMerge, VideoLayer, TrifocalTransfer, HoleFill."""
import itertools

import cv2
import numpy as np
import pytest

import swgraph
import testnodes
from swgraph import _core, metrics, synth3d
from swgraph.errors import GraphError
from swgraph.loaders import shared_data_path

H, W = 120, 160
CH = ["R", "G", "B", "A", "Z", "L"]
_keys = itertools.count()


def planes(**arrays):
    """TestPlanes outputs from (array, channels) pairs: image, background, matte, truth."""
    key = f"ibr-{next(_keys)}"
    unused = (np.zeros((1, 1, 1), np.float32), ["A"])  # TestPlanes makes every output
    testnodes.PLANES[key] = {port: arrays.get(port, unused) for port in ("image", "background", "matte", "truth")}
    return key


def layer(depth, layer_id=0, colour=None, alpha=None):
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    rgb = np.stack([0.2 + 0.6 * x / W, 0.3 + 0.5 * y / H, 0.4 + 0.2 * np.sin(x / 5)], -1) if colour is None else \
        np.broadcast_to(np.asarray(colour, np.float32), (H, W, 3))
    a = np.ones((H, W), np.float32) if alpha is None else alpha.astype(np.float32)
    z = np.broadcast_to(np.asarray(depth, np.float32), (H, W)) * (a > 0)
    return np.dstack([rgb * a[..., None], a, z, np.full((H, W), layer_id, np.float32)]).astype(np.float32)


def test_the_reference_camera_reproduces_the_layer_exactly():
    src = layer(4.0)
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=planes(image=(src, CH)))
    g.node("TrifocalTransfer", "render", layer="src.image")
    out = g.value("render.image", 0).pixels
    np.testing.assert_array_equal(out[..., :6], src)
    y, x = np.mgrid[0:H, 0:W]
    np.testing.assert_array_equal(out[..., 6], x + 0.5)  # each pixel came from itself
    np.testing.assert_array_equal(out[..., 7], y + 0.5)


def test_correspondences_and_depth_give_the_same_view_along_the_baseline():
    """The pair from dense correspondences (F, pose, triangulated depth) against the same scene given by depth."""
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    depth = (5 + 2 * np.sin(x / 20) * np.cos(y / 25)).astype(np.float32)
    f = 0.5 * W / np.tan(np.radians(25))
    src = layer(depth)
    flow = np.dstack([-f / depth, np.zeros_like(depth)]).astype(np.float32)  # the second view 1 unit right
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=planes(image=(src, CH), background=(src[..., :4], list("RGBA")),
                                           matte=(flow, ["u", "v"])))
    g.node("TrifocalTransfer", "by_depth", layer="src.image", camera=[0.4, 0, 0, 0, 0, 0])
    g.node("TrifocalTransfer", "by_pair", layer="src.background", correspondence="src.matte", focal=float(f),
           camera=[0.4, 0, 0, 0, 0, 0])
    from swgraph.ibr import decode_geometry
    geometry = decode_geometry(g.value("by_pair.geometry", 0))
    assert geometry["model"] == "fundamental" and geometry["focal_source"] == "given"
    np.testing.assert_allclose(geometry["centre"], [1, 0, 0], atol=1e-3)  # the second view, one unit right
    assert decode_geometry(g.value("by_depth.geometry", 0))["model"] == "depth"
    a, b = g.value("by_depth.image", 0).pixels, g.value("by_pair.image", 0).pixels
    both = (a[..., 3] > 0) & (b[..., 3] > 0)
    assert both.mean() > 0.8
    same = np.all(np.abs(a[..., 6:8] - b[..., 6:8]) < 1e-3, axis=-1) & both
    assert same.sum() > 0.99 * both.sum()  # the same source pixel lands at the same place
    # The triangulated depth is in baselines, the painted one in scene units with a unit baseline: equal.
    np.testing.assert_allclose(b[..., 4][same], a[..., 4][same], rtol=2e-3)


def test_layer_merge_orders_by_depth_per_pixel_and_keeps_what_it_hides():
    back = layer(8.0, 0)
    alpha = np.zeros((H, W), np.float32)
    alpha[40:80, 60:100] = 1
    front = layer(2.0, 1, colour=(1, 0, 0), alpha=alpha)
    farther = layer(12.0, 2, colour=(0, 0, 1), alpha=alpha)  # also under the square, behind the back
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=planes(image=(back, CH), background=(front, CH), truth=(farther, CH)))
    g.node("LayerMerge", "m1", back="src.image", front="src.background")
    g.node("LayerMerge", "m2", back="m1.layer", front="src.truth", hidden="m1.hidden")
    comp, hidden = g.value("m2.layer", 0).pixels, g.value("m2.hidden", 0).full()
    np.testing.assert_array_equal(comp[50, 70], front[50, 70])  # the near square
    np.testing.assert_array_equal(comp[10, 10], back[10, 10])
    np.testing.assert_array_equal(hidden[50, 70], back[50, 70])  # the nearest hidden surface, not the farthest
    assert np.all(hidden[10, 10] == 0)


def test_video_layer_bump_is_nearer_in_the_middle_and_follows_the_placement():
    matte = np.zeros((H, W), np.float32)
    matte[30:90, 50:110] = 1
    fig = np.dstack([np.full((H, W, 3), 0.5, np.float32) * matte[..., None], matte])
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=planes(background=(fig, list("RGBA"))))
    g.node("VideoLayer", "fig", image="src.background", depth=6.0, bump=0.5, bump_width=10.0)
    g.node("VideoLayer", "moved", image="src.background", translate=[10.0, -5.0], scale=0.5)
    z = g.value("fig.layer", 0).pixels[..., 4]
    assert z[60, 80] < z[60, 55] < 6.0  # the middle nearer than near the edge, and both nearer than 6
    assert z[60, 80] > 5.5 - 1e-4
    assert z[10, 10] == 0  # no surface outside the matte
    moved = g.value("moved.layer", 0).pixels[..., 3]
    ys, xs = np.nonzero(moved > 0.5)
    # Half size about the centre (80, 60), then (10, -5): the square 50..110 x 30..90 -> 75..105 x 40..70.
    assert abs(xs.min() - 75) <= 1 and abs(xs.max() - 104) <= 1
    assert abs(ys.min() - 40) <= 1 and abs(ys.max() - 69) <= 1
    g.node("VideoLayer", "bad", image="src.background", depth=1.0, bump=2.0)
    with pytest.raises(GraphError, match="bump"):
        g.value("bad.layer", 0)


def test_bad_inputs_name_the_port_or_parameter():
    src = layer(4.0)
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=planes(image=(src, CH), background=(src[..., :4], list("RGBA")),
                                           matte=(np.ones((H, W, 1), np.float32), ["A"]),
                                           truth=(np.ones((10, 10, 6), np.float32), CH)))
    g.node("TrifocalTransfer", "no_depth", layer="src.background")
    with pytest.raises(GraphError, match="layer.*no Z|no Z.*correspondences"):
        g.value("no_depth.image", 0)
    g.node("TrifocalTransfer", "no_uv", layer="src.background", correspondence="src.matte")
    with pytest.raises(GraphError, match="u and v"):
        g.value("no_uv.image", 0)
    g.node("TrifocalTransfer", "bad_hidden", layer="src.image", hidden="src.truth")
    with pytest.raises(GraphError, match="hidden"):
        g.value("bad_hidden.image", 0)
    g.node("TrifocalTransfer", "ok", layer="src.image")
    g.node("HoleFill", "bad_radius", image="ok.image", reference="src.image", max_radius=0.1)
    with pytest.raises(GraphError, match="parameter 'max_radius': 0.1 is outside 0.5 to 256"):
        g.value("bad_radius.image", 0)  # the graph's error, before anything runs
    g.nodes["bad_radius"].set("max_radius", 8.0)
    g.node("HoleFill", "bad_view", image="src.image", reference="src.image")
    with pytest.raises(GraphError, match="image.*sx sy"):
        g.value("bad_view.image", 0)
    g.node("HoleFill", "bad_exposed", image="ok.image", reference="src.image", exposed="src.image")
    with pytest.raises(GraphError, match="exposed.*sx sy"):  # the port the kernel names, not the first it finds
        g.value("bad_exposed.image", 0)
    g2 = swgraph.Graph(frames="0")
    g2.node("TestPlanes", "src", key=planes(image=(src, CH)))
    g2.node("TrifocalTransfer", "bad_camera", layer="src.image", camera=[1.0, 2.0])
    with pytest.raises(GraphError, match="camera.*6 numbers"):
        g2.value("bad_camera.image", 0)


def _room(path, width=320, height=180):
    g = swgraph.Graph(frames=f"0-{len(path) - 1}")
    g.node("Scene3D", "scene", preset="room", width=width, height=height)
    g.node("LayerMerge", "m1", back="scene.layer0", front="scene.layer1")
    g.node("LayerMerge", "m2", back="m1.layer", front="scene.layer2", hidden="m1.hidden")
    g.node("TrifocalTransfer", "render", layer="m2.layer", hidden="m2.hidden",
           camera=swgraph.Keyed(list(path[0]), {t: list(c) for t, c in enumerate(path)}))
    g.node("HoleFill", "fill", image="render.image", reference="m2.layer", exposed="render.exposed")
    return g


def test_novel_views_of_the_room_beat_inpainting_the_same_holes():
    path = [(0.3, 0, 0, 0, 0, 0), (0.15, -0.1, 0.3, 1, -2, 1)]
    g = _room(path)
    scene = synth3d.scene("room", width=320, height=180)
    for t, cam in enumerate(path):
        truth = scene.render(cam)["rgb"]
        view = g.value("render.image", t).pixels
        filled = g.value("fill.image", t).pixels[..., :3]
        kinds = g.value("fill.holes", t).pixels[..., 0]
        holes = view[..., 3] <= 0
        assert 0.02 < holes.mean() < 0.5
        covered = metrics.psnr(np.clip(view[..., :3], 0, 1), truth, mask=~holes)
        print(t, "covered", covered)
        assert covered > 23, covered  # nearest-pixel transfer of textures that alias at this size
        u8 = np.clip(view[..., :3] * 255 + 0.5, 0, 255).astype(np.uint8)
        telea = np.where(holes[..., None], cv2.inpaint(u8, holes.astype(np.uint8) * 255, 3, cv2.INPAINT_TELEA)
                         .astype(np.float32) / 255, view[..., :3])
        for region in (kinds == 1, kinds == 2):  # within a layer (EWA), disocclusions (exposed pixels)
            if region.sum() < 50:
                continue
            ours = metrics.psnr(np.clip(filled, 0, 1), truth, mask=region)
            theirs = metrics.psnr(np.clip(telea, 0, 1), truth, mask=region)
            assert ours > theirs, (t, ours, theirs)
        assert metrics.psnr(np.clip(filled, 0, 1), truth) > metrics.psnr(np.clip(telea, 0, 1), truth)


def test_hole_fill_is_deterministic_across_jobs():
    g = _room([(0.2, -0.05, 0.2, 0, 2, 0)])
    digests = {jobs: g.value("fill.image", 0, jobs=jobs).digest() for jobs in (1, 2)}
    assert digests[1] == digests[2]
    before = g.value("fill.image", 0).pixels
    assert np.all(np.isfinite(before))


def test_an_empty_layer_renders_an_empty_view():
    src = np.zeros((H, W, 6), np.float32)
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=planes(image=(src, CH)))
    g.node("TrifocalTransfer", "render", layer="src.image", camera=[0.1, 0, 0, 0, 0, 0])
    g.node("HoleFill", "fill", image="render.image", reference="src.image")
    assert np.all(g.value("fill.image", 0).pixels == 0)
    assert np.all(g.value("fill.holes", 0).pixels == 3)  # left open: nothing to fill from


@pytest.mark.skipif(shared_data_path() is None, reason="../shared/data (Middlebury cones) not present")
def test_cones_transfer_to_the_middle_view():
    from swgraph.loaders import load_middlebury
    import os
    data = load_middlebury(os.path.join(shared_data_path(), "middlebury-cones"))
    im2, d = data.views[2], data.disp[2]
    flow = np.dstack([-d, np.where(np.isfinite(d), 0.0, np.nan)]).astype(np.float32)
    pair = _core.ibr_pair(flow)
    assert pair["model"] == "fundamental"
    centre = np.array(pair["centre"])
    assert abs(abs(centre[0]) - 1) < 1e-2 and abs(centre[1]) < 1e-2  # rectified: along x
    view = _core.ibr_render_pair(np.dstack([im2, np.ones(im2.shape[:2], np.float32)]), list("RGBA"), flow, 0.0,
                                 [*(0.5 * centre), 0, 0, 0])
    covered = view[..., 3] > 0
    assert metrics.psnr(view[..., :3], data.views[4], mask=covered) > 26


def test_camera_path_interpolates_its_keyframes():
    src = layer(4.0)
    g = swgraph.Graph(frames="0-10")
    g.node("TestPlanes", "src", key=planes(image=(src, CH)))
    g.node("TrifocalTransfer", "path", layer="src.image",
           camera_path=[0, 0, 0, 0, 0, 0, 0, 10, 0.4, -0.2, 0, 0, 4, 0])
    g.node("TrifocalTransfer", "half", layer="src.image", camera=[0.2, -0.1, 0, 0, 2, 0])
    g.node("TrifocalTransfer", "start", layer="src.image")
    assert g.value("path.image", 5).digest() == g.value("half.image", 5).digest()
    assert g.value("path.image", 0).digest() == g.value("start.image", 0).digest()
    g.node("TrifocalTransfer", "bad", layer="src.image", camera_path=[0, 1, 2])
    with pytest.raises(GraphError, match="camera_path.*7 numbers"):
        g.value("bad.image", 0)


def test_the_room_paint_script_reproduces_the_scenes_depth():
    """graphs/paint/room.yaml, traced on the room's still, against the exact depth of the render."""
    import os
    from conftest import ROOT
    g = swgraph.Graph(frames="0")
    g.node("Scene3D", "room", preset="room")
    g.node("DepthPaint", "paint", image="room.view", script=os.path.join(ROOT, "graphs", "paint", "room.yaml"))
    painted = g.value("paint.layer", 0).pixels[..., 4]
    truth = g.value("room.view", 0).pixels[..., 4]
    rel = np.abs(painted - truth) / truth
    assert np.median(rel) < 1e-5
    assert (rel < 0.01).mean() > 0.995  # all but the traced outlines' pixels


def test_the_ibr_chain_is_deterministic_whatever_the_jobs_order_or_cache(tmp_path):
    """Scene3D -> LayerMerge x2 (with a VideoLayer) -> TrifocalTransfer -> HoleFill: same digests."""
    path = [(0.1 * t, -0.05 * t, 0.1 * t, 0, t, 0) for t in range(4)]

    def build():
        g = _room(path, width=200, height=120)
        matte = np.zeros((120, 200), np.float32)
        matte[30:100, 60:110] = 1
        fig = np.dstack([np.full((120, 200, 3), 0.6, np.float32) * matte[..., None], matte])
        g.node("TestPlanes", "fig", key=planes(background=(fig, list("RGBA"))))
        g.node("VideoLayer", "figure", image="fig.background", depth=3.5, bump=0.2, id=3)
        g.node("LayerMerge", "m3", back="m2.layer", front="figure.layer", hidden="m2.hidden")
        g.node("TrifocalTransfer", "render2", layer="m3.layer", hidden="m3.hidden",
               camera_path=[v for t, c in enumerate(path) for v in (t, *c)])
        g.node("HoleFill", "fill2", image="render2.image", reference="m3.layer", exposed="render2.exposed")
        return g

    ports = ["m3.layer", "m3.hidden", "figure.layer", "render2.image", "render2.exposed", "fill2.image",
             "fill2.holes"]
    cold = {(p, t): build().value(p, t, cache=str(tmp_path / "a"), jobs=1).digest() for p in ports for t in range(4)}
    g = build()
    warm = {}
    for t in reversed(range(4)):  # another order, more jobs, one cache for all
        for p in ports:
            warm[(p, t)] = g.value(p, t, cache=str(tmp_path / "b"), jobs=2).digest()
    assert cold == warm
    again = {(p, t): g.value(p, t, cache=str(tmp_path / "b"), jobs=2).digest() for p in ports for t in range(4)}
    assert again == cold  # from the cache


def test_write_keeps_the_channels_a_format_can_hold(tmp_path):
    src = layer(4.0)
    g = swgraph.Graph(frames="0")
    g.node("TestPlanes", "src", key=planes(image=(src, CH)))
    g.node("Write", "png", image="src.image", path=str(tmp_path / "a.png"))  # 6 channels: R G B A by default
    g.node("Write", "exr", image="src.image", path=str(tmp_path / "a.exr"))  # all six
    g.node("Write", "depth", image="src.image", path=str(tmp_path / "z.exr"), channels="Z")
    for w in ("png", "exr", "depth"):
        g.value(f"{w}.file", 0)
    g.node("Read", "png_back", path=str(tmp_path / "a.png"))
    g.node("Read", "exr_back", path=str(tmp_path / "a.exr"))
    g.node("Read", "z_back", path=str(tmp_path / "z.exr"))
    assert g.value("png_back.image", 0).channels == ["R", "G", "B", "A"]
    assert g.value("exr_back.image", 0).channels == CH
    z = g.value("z_back.image", 0)
    assert z.channels == ["Z"] and np.allclose(z.pixels[..., 0], 4.0)
    g.node("Write", "bad", image="src.image", path=str(tmp_path / "b.exr"), channels="R Q")
    with pytest.raises(GraphError, match="channels.*'Q'|'Q'.*channels"):
        g.value("bad.file", 0)


def test_disocclusions_beside_planes_are_filled_from_the_wall_behind_them():
    """Issue 24: one layer of fronto-parallel textured planes before a textured wall (synth3d 'planes'), seen
    from either side. The disocclusion a plane opens is filled from the wall, never from the plane's own
    texels (by identity: the same transfer of a layer whose colour says plane or wall), and inside the holes
    better than cv2.inpaint (Telea); with the reference's Z and without it (an image whose view was
    transferred by depth: HoleFill then takes the depths from the view, as for graphs/cones.yaml)."""
    scene = synth3d.scene("planes", width=320, height=180)
    ref = scene.render()
    z, a = ref["z"], ref["alpha"]
    zero = np.zeros_like(z)
    colour = np.dstack([ref["rgb"], a, z, zero]).astype(np.float32)
    plane = (ref["prim"] > 0).astype(np.float32)  # quad 0 is the wall
    identity = np.dstack([plane, 1 - plane, zero, a, z, zero]).astype(np.float32)
    for cam in ([-0.3, 0, 0, 0, 0, 0], [0.3, 0, 0, 0, 0, 0]):
        truth = scene.render(tuple(cam))
        for with_z in (False, True):
            g = swgraph.Graph(frames="0")
            g.node("TestPlanes", "src", key=planes(image=(colour, CH), background=(colour[..., :4], list("RGBA")),
                                                   matte=(identity, CH), truth=(identity[..., :4], list("RGBA"))))
            g.node("TrifocalTransfer", "render", layer="src.image", camera=cam)
            g.node("TrifocalTransfer", "render_id", layer="src.matte", camera=cam)
            g.node("HoleFill", "fill", image="render.image", reference="src.image" if with_z else "src.background")
            g.node("HoleFill", "fill_id", image="render_id.image", reference="src.matte" if with_z else "src.truth")
            view = g.value("render.image", 0).pixels
            holes = view[..., 3] <= 0
            disocclusion = holes & (truth["prim"] == 0)  # the wall is seen there
            assert disocclusion.sum() > 3000
            from_a_plane = disocclusion & (g.value("fill_id.image", 0).pixels[..., 0] > 0.5)
            # (0-1.6% here: corners of the widest disocclusions, beyond `search` from the wall, are pull-pushed)
            assert from_a_plane.sum() < 0.02 * disocclusion.sum(), (cam, with_z, from_a_plane.sum())
            filled = np.clip(g.value("fill.image", 0).pixels[..., :3], 0, 1)
            u8 = np.clip(view[..., :3] * 255 + 0.5, 0, 255).astype(np.uint8)
            telea = np.where(holes[..., None], cv2.inpaint(u8, holes.astype(np.uint8) * 255, 3, cv2.INPAINT_TELEA)
                             .astype(np.float32) / 255, view[..., :3])
            ours, theirs = (metrics.psnr(p, truth["rgb"], mask=holes) for p in (filled, telea))
            assert ours > theirs + 1, (cam, with_z, ours, theirs)


def test_a_silhouettes_mixed_pixels_are_not_drawn_into_the_gap_beside_it():
    """Issue 24, the real views' ghosts: in a real image the wall's pixels beside a plane's silhouette hold some
    of the plane's colour (the lens blurs the edge) while their depth or correspondence is the wall's. Forward
    mapped, they stand at the far edge of the gap the plane opens, and filled from the farther side they were
    spread across it as a second outline of the plane. Modelled on synth3d's planes: the wall's pixels beside
    a plane made half the plane's colour, at the wall's depth; the same by identity (a channel saying how much
    of a pixel is plane). HoleFill (edge_margin 1) fills the gap from the wall, with the reference's Z and
    with the depths taken from the view; edge_margin 0 (the mixed pixels kept) does not."""
    scene = synth3d.scene("planes", width=320, height=180)
    ref = scene.render()
    z, a = ref["z"], ref["alpha"]
    zero = np.zeros_like(z)
    plane = ref["prim"] > 0
    mixed = (cv2.dilate(plane.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0) & ~plane
    beside = cv2.dilate((ref["rgb"] * plane[..., None]).astype(np.float32), np.ones((3, 3), np.uint8))
    rgb = np.where(mixed[..., None], 0.5 * ref["rgb"] + 0.5 * beside, ref["rgb"])
    share = np.where(plane, 1.0, np.where(mixed, 0.5, 0.0)).astype(np.float32)
    colour = np.dstack([rgb, a, z, zero]).astype(np.float32)
    identity = np.dstack([share, 1 - share, zero, a, z, zero]).astype(np.float32)
    for cam in ([-0.3, 0, 0, 0, 0, 0], [0.3, 0, 0, 0, 0, 0]):
        truth = scene.render(tuple(cam))
        for with_z in (False, True):
            drawn = {}
            for margin in (0, 1):
                g = swgraph.Graph(frames="0")
                g.node("TestPlanes", "src", key=planes(image=(colour, CH), background=(colour[..., :4], list("RGBA")),
                                                       matte=(identity, CH), truth=(identity[..., :4], list("RGBA"))))
                g.node("TrifocalTransfer", "render", layer="src.image", camera=cam)
                g.node("TrifocalTransfer", "render_id", layer="src.matte", camera=cam)
                g.node("HoleFill", "fill_id", image="render_id.image", reference="src.matte" if with_z else "src.truth",
                       edge_margin=margin)
                holes = g.value("render.image", 0).pixels[..., 3] <= 0
                gap = holes & (truth["prim"] == 0)  # the wall is seen there
                drawn[margin] = (gap & (g.value("fill_id.image", 0).pixels[..., 0] > 0.25)).sum() / gap.sum()
            assert drawn[0] > 0.15, (cam, with_z, drawn)  # the ghost this test is for
            # (without Z, 1.8-9.7% here: the widest gap's middle, beyond `search` of the wall, pull-pushed)
            assert drawn[1] < (0.01 if with_z else 0.5 * drawn[0]), (cam, with_z, drawn)
