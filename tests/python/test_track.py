"""Track: the scaled-prismatic tracker on exact synthetic motion and on its hard cases."""
import os

import numpy as np
import pytest

import swgraph
from swgraph import _core
from swgraph.skeleton import SKELETON_DIR, Skeleton
from swgraph.synth import Scene


def skeleton_path(name):
    return os.path.join(SKELETON_DIR, name + ".yaml")


@pytest.mark.parametrize("name", ["full19", "upper_body"])
def test_the_tracker_and_the_scenes_share_one_kinematics(name):
    sk = Skeleton.load(name)
    rng = np.random.default_rng(1)
    for _ in range(20):
        state = sk.rest_state(200, 300)
        state[2:2 + len(sk.links)] += rng.normal(0, 1.0, len(sk.links))
        state[2 + len(sk.links):] = rng.uniform(0.3, 1.5, len(sk.scalable))
        pose = np.asarray(_core.skeleton_endpoints(skeleton_path(name), state.tolist()))
        np.testing.assert_allclose(pose, sk.joint_positions(state).reshape(-1), atol=1e-9)
        back = np.asarray(_core.skeleton_state(skeleton_path(name), pose.tolist()))
        np.testing.assert_allclose(_core.skeleton_endpoints(skeleton_path(name), back.tolist()), pose, atol=1e-9)


def test_an_edited_skeleton_file_is_read_again(tmp_path):
    # Skeletons are parsed once per file text and size: an edit of the file must still be seen.
    path = tmp_path / "arm.yaml"
    text = "links:\n  - {name: upper, length: 40, width: 10}\n  - {name: lower, parent: upper, attach: [1, 0], length: 30, width: 8}\n"
    path.write_text(text)
    state = [10.0, 20.0, 0.0, 0.0]
    assert _core.skeleton_endpoints(str(path), state) == pytest.approx([10, 20, 50, 20, 50, 20, 80, 20])
    assert _core.skeleton_endpoints(str(path), state, size=2.0) == pytest.approx([10, 20, 90, 20, 90, 20, 150, 20])
    path.write_text(text.replace("length: 30", "length: 35"))
    assert _core.skeleton_endpoints(str(path), state) == pytest.approx([10, 20, 50, 20, 50, 20, 85, 20])
    with pytest.raises(Exception, match="figure size must be positive"):
        _core.skeleton_endpoints(str(path), state, size=float("nan"))
    with pytest.raises(Exception, match="cannot be read"):
        _core.skeleton_endpoints(str(tmp_path / "missing.yaml"), state)


def figure_graph(frames, track=None, **figure):
    g = swgraph.Graph(frames=f"0-{frames - 1}")
    f = g.node("TestFigure", "fig", **figure)
    pose0 = g.value("fig.pose", 0).tolist()
    g.node("Track", "track", image=f.image, skeleton="upper_body", pose=pose0, **(track or {}))
    return g


def joint_errors(g, frames):
    """Per frame: the mean distance of every link's two end points to the truth (px)."""
    return np.array([np.linalg.norm((np.asarray(g.value("track.pose", t)) - g.value("fig.pose", t)).reshape(-1, 2),
                                    axis=1).mean() for t in range(frames)])


def test_a_textured_figure_is_followed_to_a_fraction_of_a_pixel():
    g = figure_graph(12, shift=[3.0, -1.0], spin=0.03, grow=-0.01)
    errs = joint_errors(g, 12)
    assert errs[0] < 1e-9
    assert errs.max() < 0.6, errs
    # A figure that did not move would be 40+ px off by the end: the tracker did follow.
    frozen = np.linalg.norm((g.value("fig.pose", 11) - g.value("fig.pose", 0)).reshape(-1, 2), axis=1).mean()
    assert frozen > 30
    assert all(g.value("track.flagged", t) == 0 for t in range(12))


def test_large_motion_between_two_frames_is_caught_by_the_coarse_levels():
    g = figure_graph(4, jump=2, spin=0.0)  # 25 px in one frame, against a zero-velocity prediction
    assert joint_errors(g, 4).max() < 0.6
    g = figure_graph(4, jump=2, spin=0.0, track={"levels": 1, "search": 0.0})
    assert joint_errors(g, 4)[2] > 5  # without the search and the blur levels it is lost


def test_a_uniform_colour_figure_stays_finite_bounded_and_on_the_figure():
    # Inside a uniform link the image says nothing (only its blurred edges do), and where two
    # uniform links meet nothing says where the joint is: lengths may trade, within their bounds.
    g = figure_graph(8, texture="uniform", shift=[2.0, 0.0], spin=0.0)
    poses = np.array([g.value("track.pose", t) for t in range(8)]).reshape(8, -1, 2, 2)
    assert np.isfinite(poses).all()
    lengths = np.linalg.norm(poses[:, :, 1] - poses[:, :, 0], axis=-1)
    ratio = lengths / lengths[0]
    assert (ratio >= 0.25 - 1e-9).all() and (ratio <= 1.6 + 1e-9).all()
    assert np.abs(ratio[:, :2] - 1).max() < 0.05  # torso and head: their ends show
    errs = joint_errors(g, 8)
    frozen = np.linalg.norm((g.value("fig.pose", 7) - g.value("fig.pose", 0)).reshape(-1, 2), axis=1).mean()
    assert errs[-1] < 0.6 * frozen, (errs, frozen)  # it follows, if loosely


def test_a_textureless_frame_gives_the_prediction_and_a_flag_not_nan():
    g = figure_graph(5, texture="none", background="flat")
    poses = np.array([g.value("track.pose", t) for t in range(5)])
    assert np.isfinite(poses).all()
    assert np.abs(poses[1:] - poses[0]).max() < 1.0  # nothing pulls it anywhere
    assert all(g.value("track.flagged", t) == 1 for t in range(1, 5))


def test_saturated_pixels_are_left_out_of_the_templates():
    g = figure_graph(8, gain=1.6, shift=[2.0, 1.0], spin=0.02)  # much of the figure clips at 1
    w = g.value("track.templates", 0).pixels[..., -1]
    assert 0.05 < (w == 0).mean() < 0.95
    errs = joint_errors(g, 8)
    assert np.isfinite(errs).all() and errs.max() < 2.0, errs


def test_a_link_of_zero_length_is_bounded_not_singular():
    g = swgraph.Graph(frames="0-5")
    f = g.node("TestFigure", "fig", shift=[2.0, 0.0])
    pose = np.asarray(g.value("fig.pose", 0)).reshape(-1, 2, 2).copy()
    pose[3, 1] = pose[3, 0]  # l_forearm collapsed to a point
    g.node("Track", "track", image=f.image, skeleton="upper_body", pose=pose.reshape(-1).tolist())
    for t in range(6):
        p = np.asarray(g.value("track.pose", t)).reshape(-1, 2, 2)
        assert np.isfinite(p).all()
        length = np.linalg.norm(p[3, 1] - p[3, 0])
        assert length >= 0.25 * 58 - 1e-6  # min_scale keeps the Jacobian's rank


def test_a_figure_leaving_the_frame_is_flagged_not_lost_in_nan():
    g = figure_graph(8, shift=[40.0, 0.0], spin=0.0)
    poses = np.array([g.value("track.pose", t) for t in range(8)])
    assert np.isfinite(poses).all()
    assert g.value("track.flagged", 7) == 1


def test_a_missing_pose_names_the_node_port_and_frame():
    g = swgraph.Graph(frames="0-2")
    f = g.node("TestFigure", "fig")
    g.node("Track", "track", image=f.image, skeleton="upper_body")
    with pytest.raises(swgraph.GraphError) as e:
        g.run(nodes=["track"])
    msg = str(e.value)
    assert "track" in msg and "pose" in msg and "frame 0" in msg


def test_a_wrong_sized_pose_and_an_unknown_skeleton_are_clear_errors():
    g = swgraph.Graph(frames="0-1")
    f = g.node("TestFigure", "fig")
    g.node("Track", "track", image=f.image, skeleton="upper_body", pose=[1.0, 2.0, 3.0])
    with pytest.raises(swgraph.GraphError, match="24 numbers"):
        g.run(nodes=["track"])
    g = swgraph.Graph(frames="0-1")
    f = g.node("TestFigure", "fig")
    g.node("Track", "track", image=f.image, skeleton="no_such_figure", pose=[1.0] * 24)
    with pytest.raises(swgraph.GraphError, match="no_such_figure"):
        g.run(nodes=["track"])


def test_the_dancer_is_followed_through_the_first_frames():
    """Synthetic astaire, the pose given at frame 0: torso, head and upper arms stay locked on."""
    scene = Scene("astaire")
    g = swgraph.Graph(frames="0-7")
    s = g.node("Synth", "plate", preset="astaire")
    g.node("Track", "track", image=s.image, pose=scene.truth(0).joints.reshape(-1).tolist())
    for t in range(8):
        err = np.linalg.norm(np.asarray(g.value("track.pose", t)).reshape(-1, 2, 2) - scene.truth(t).joints, axis=2)
        assert err[:3].mean() < 2.0, (t, err.mean(axis=1))


def test_fitted_to_a_mask_the_skeleton_covers_it():
    """DAVIS protocol: no pose, only the first frame's mask; the skeleton is fitted to it."""
    g = swgraph.Graph(frames="0-3")
    f = g.node("TestFigure", "fig", shift=[2.0, 0.0])
    g.node("TestFigureMask", "mask", image=f.image)
    g.node("FrameHold", "first", image="mask.matte", frame=0)
    # The figure's size given: size auto from a mask alone is coarser (test_track_keypoints.py).
    g.node("Track", "track", image=f.image, skeleton="upper_body", init_mask="first.image", size=1.0)
    truth = g.value("mask.matte", 0).pixels[..., 0] > 0.5
    from swgraph.effort import full_alpha
    from swgraph import metrics
    j = metrics.jaccard(full_alpha(g.value("track.matte", 0)) > 0.5, truth)
    assert j > 0.75, j
    # A silhouette fixes the limbs, not exactly where along them the joints are;
    # the tracker then holds that fit: its error does not grow.
    errs = joint_errors(g, 4)
    assert np.isfinite(errs).all() and errs[0] < 20 and errs.max() < errs[0] + 2, errs


def test_an_empty_first_mask_is_a_clear_error():
    g = swgraph.Graph(frames="0-1")
    f = g.node("TestFigure", "fig", texture="none")
    g.node("TestFigureMask", "mask", image=f.image)
    g.node("Track", "track", image=f.image, skeleton="upper_body", init_mask="mask.matte")
    with pytest.raises(swgraph.GraphError, match="init_mask.*empty|empty.*init_mask"):
        g.run(nodes=["track"])


def test_a_label_image_as_the_first_mask_is_an_error_that_says_so(tmp_path):
    # A mask saved as labels (0 and 1 in 8 bits, as datasets save them) is under one half everywhere.
    import cv2
    g = swgraph.Graph(frames="0-1", base_dir=str(tmp_path))
    f = g.node("TestFigure", "fig")
    g.node("TestFigureMask", "mask", image=f.image)
    labels = (g.value("mask.matte", 0).full()[..., 0] > 0.5).astype(np.uint8)
    assert labels.any()
    for t in (0, 1):
        cv2.imwrite(str(tmp_path / f"label.{t:04d}.png"), labels)
    g.node("Read", "labels", path="label.####.png", colorspace="raw")
    g.node("Track", "track", image=f.image, skeleton="upper_body", init_mask="labels.image")
    with pytest.raises(swgraph.GraphError, match="init_mask.*empty.*1 of 255: a label image"):
        g.run(nodes=["track"])
