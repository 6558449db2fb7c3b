"""Track with detected keypoints (PoseDetect's layout, made here from the true pose): the automatic restart,
size: auto, and a missing keypoint map."""
import os

import numpy as np
import pytest
import yaml

import swgraph
from swgraph.skeleton import SKELETON_DIR


def _map(skeleton):
    with open(os.path.join(SKELETON_DIR, f"{skeleton}.blazepose.yaml")) as f:
        return yaml.safe_load(f)


@swgraph.register_node
class TestKeypointsFromPose:
    doc = "A perfect detection in BlazePose's layout: each mapped landmark where the map's point lies on the pose"
    version = 1
    inputs = [("pose", "Floats", "x0 y0 x1 y1 per link")]
    outputs = [("keypoints", "Floats", "x y confidence per landmark")]
    params = [("skeleton", "string", "upper_body", "the skeleton the pose is of")]

    def compute(self, ctx):
        import swgraph.skeleton as S
        m = _map(ctx.param("skeleton"))
        names = [l.name for l in S.Skeleton.load(ctx.param("skeleton")).links]
        pose = np.asarray(ctx.input("pose")).reshape(-1, 2, 2)
        det = np.zeros((m["landmarks"], 3))
        for p in m["points"]:  # (a point of several landmarks first: its one-landmark points then refine them)
            a, b = pose[names.index(p["link"])]
            x = a + p["at"] * (b - a)
            for k in p["landmarks"]:
                det[k] = [x[0], x[1], 0.9]
        return {"keypoints": det.ravel().tolist()}


def pose_error(g, t):
    return np.linalg.norm((np.asarray(g.value("track.pose", t)) - g.value("fig.pose", t)).reshape(-1, 2), axis=1).mean()


def restart_graph(with_keypoints, restart_confidence=0.7):
    g = swgraph.Graph(frames="0-5")
    f = g.node("TestFigure", "fig", shift=[2.0, 0.0], spin=0.02)
    g.node("TestKeypointsFromPose", "kp", pose="fig.pose")
    wrong = (np.asarray(g.value("fig.pose", 0)).reshape(-1, 2) + [40.0, 0.0]).ravel().tolist()  # a start 40 px off
    extra = {"keypoints": "kp.keypoints", "keypoint_weight": 0.0, "restart_confidence": restart_confidence} if with_keypoints else {}
    g.node("Track", "track", image=f.image, skeleton="upper_body", pose=wrong, size=1.0, **extra)
    return g


def test_a_flagged_frame_restarts_from_confident_keypoints_where_asked():
    # keypoint_weight 0: the fit itself ignores the keypoints, so only the restart can bring the figure back.
    g = restart_graph(True)
    assert g.value("track.keypoint_error", 0) > 3
    restarts = [g.value("track.auto_restart", t) for t in range(6)]
    assert restarts[0] == 0 and restarts[1] == 1, restarts
    assert max(pose_error(g, t) for t in range(2, 6)) < 4.0, [pose_error(g, t) for t in range(6)]
    assert all(g.value("track.flagged", t) == 0 for t in range(1, 6))
    # Without the keypoints the tracker keeps to the wrong place it was started at.
    g0 = restart_graph(False)
    assert min(pose_error(g0, t) for t in range(2, 6)) > 20
    assert all(g0.value("track.auto_restart", t) == 0 for t in range(6))
    # By default (never) the keypoints are not restarted from: the frame stays flagged for the user.
    gn = restart_graph(True, "never")
    assert all(gn.value("track.auto_restart", t) == 0 for t in range(6))
    assert gn.value("track.flagged", 1) == 1


def test_keypoints_in_the_fit_hold_the_figure():
    g = swgraph.Graph(frames="0-7")
    f = g.node("TestFigure", "fig", shift=[3.0, -1.0], spin=0.03, texture="uniform")
    g.node("TestKeypointsFromPose", "kp", pose="fig.pose")
    g.node("Track", "track", image=f.image, skeleton="upper_body", pose=g.value("fig.pose", 0).tolist(),
           keypoints="kp.keypoints", size=1.0)
    assert max(pose_error(g, t) for t in range(8)) < 2.0, [pose_error(g, t) for t in range(8)]
    assert all(0 <= g.value("track.keypoint_error", t) < 1 for t in range(8))


def scaled_skeleton(tmp_path, factor):
    with open(os.path.join(SKELETON_DIR, "upper_body.yaml")) as f:
        data = yaml.safe_load(f)
    for l in data["links"]:
        l["length"] *= factor
        l["width"] *= factor
        l["attach"] = [l["attach"][0], l["attach"][1] * factor]
    path = tmp_path / "big_upper_body.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("factor", [0.8, 1.3])
def test_size_auto_from_keypoints_and_from_the_mask(tmp_path, factor):
    drawn = scaled_skeleton(tmp_path, factor)
    g = swgraph.Graph(frames="0-1")
    f = g.node("TestFigure", "fig", skeleton=drawn, width=400, height=400)
    g.node("TestFigureMask", "mask", image=f.image)
    g.node("FrameHold", "first", image="mask.matte", frame=0)
    g.node("TestKeypointsFromPose", "kp", pose="fig.pose", skeleton="upper_body")
    g.node("Track", "track", image=f.image, skeleton="upper_body", init_mask="first.image", keypoints="kp.keypoints")
    g.node("Track", "track_mask", image=f.image, skeleton="upper_body", init_mask="first.image")
    assert g.value("track.figure_size", 0) == pytest.approx(factor, rel=0.01)
    assert g.value("track.figure_size", 1) == g.value("track.figure_size", 0)  # carried, not estimated again
    # From the mask's area alone (the capsules at rest against the figure's silhouette): coarser.
    assert g.value("track_mask.figure_size", 0) == pytest.approx(factor, rel=0.15)


def test_size_auto_from_a_given_pose_and_a_number_still_works():
    g = swgraph.Graph(frames="0-0")
    f = g.node("TestFigure", "fig")
    g.node("Track", "track", image=f.image, skeleton="upper_body", pose=g.value("fig.pose", 0).tolist())
    assert g.value("track.figure_size", 0) == 1.0
    g.nodes["track"].set("size", 1.25)
    assert g.value("track.figure_size", 0) == 1.25
    g.nodes["track"].set("size", "big")
    with pytest.raises(swgraph.GraphError, match="size.*number or auto"):
        g.run(nodes=["track"])


def test_keypoints_without_a_map_beside_the_skeleton_is_one_clear_error(tmp_path):
    drawn = scaled_skeleton(tmp_path, 1.0)
    g = swgraph.Graph(frames="0-0")
    f = g.node("TestFigure", "fig")
    g.node("TestKeypointsFromPose", "kp", pose="fig.pose")
    g.node("Track", "track", image=f.image, skeleton=drawn, pose=g.value("fig.pose", 0).tolist(), keypoints="kp.keypoints")
    with pytest.raises(swgraph.GraphError, match=r"no keypoint map beside the skeleton file .*big_upper_body\.blazepose\.yaml") as e:
        g.run(nodes=["track"])
    assert e.value.node == "track" and e.value.port == "keypoints"
