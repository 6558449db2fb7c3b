"""User corrections: a pose key on Track restarts it there, `swgraph correct` writes the key into
the graph file (keeping the user's comments), and only what the key affects is recomputed."""
import json

import numpy as np
import pytest

import swgraph
from conftest import run_cli
from swgraph.corrections import pose_document, read_pose
from swgraph.skeleton import Skeleton

GRAPH = """\
# A figure that jumps 25 px at frame 4, tracked with the search and the blur levels off,
# so that the tracker loses it there.
frames: 0-9
nodes:
  fig:
    type: TestFigure
    jump: 4
    spin: 0.0
  track:            # the tracker under test
    type: Track
    image: fig.image
    skeleton: upper_body
    levels: 1
    search: 0
    pose: POSE0
  comp:
    type: Premult
    image: fig.image
    matte: track.matte
  out:
    type: Write
    image: comp.image
    path: out/comp.####.exr
outputs: [out]
"""


def truth(frame):
    g = swgraph.Graph(frames=f"0-{frame}")
    g.node("TestFigure", "fig", jump=4, spin=0.0)
    return np.asarray(g.value("fig.pose", frame))


def graph_file(folder):
    folder.mkdir(exist_ok=True)
    p = folder / "g.yaml"
    p.write_text(GRAPH.replace("POSE0", json.dumps([round(v, 3) for v in truth(0).tolist()])))
    return p


def run(path, *extra):
    stats = path.parent / "stats.json"
    r = run_cli("run", path, "--quiet", "--stats", stats, *extra)
    assert r.returncode == 0, r.stderr
    return json.loads(stats.read_text())["nodes"]


def error(graph, frame, cache):
    pose = np.asarray(graph.value("track.pose", frame, cache=cache)).reshape(-1, 2, 2)
    return np.linalg.norm(pose - truth(frame).reshape(-1, 2, 2), axis=2).mean()


def test_correct_then_run_recomputes_only_frames_from_the_key_and_matches_a_cold_run(tmp_path):
    path = graph_file(tmp_path / "edit")
    run(path)
    g = swgraph.load(str(path))
    cache = str(path.parent / ".swgraph-cache")
    assert error(g, 3, cache) < 0.5 and error(g, 6, cache) > 5  # lost at the jump

    # Look at frame 4, export the pose, fix it (here: the true pose), key it.
    r = run_cli("pose", path, "--node", "track", "--frame", "4", "--out", tmp_path / "pose4.json")
    assert r.returncode == 0, r.stderr
    exported = json.loads((tmp_path / "pose4.json").read_text())
    assert set(exported["links"]) == {l.name for l in Skeleton.load("upper_body").links}
    doc = pose_document(truth(4), Skeleton.load("upper_body"), 4)
    (tmp_path / "pose4.json").write_text(json.dumps(doc))
    r = run_cli("correct", path, "--node", "track", "--frame", "4", "--pose", tmp_path / "pose4.json")
    assert r.returncode == 0, r.stderr
    text = path.read_text()
    assert "# the tracker under test" in text and "so that the tracker loses it there" in text

    s = run(path)
    outputs = len(swgraph.node_types()["Track"]["outputs"])
    assert s["track"]["computed"] == 6 * outputs and s["track"]["cached"] == 4 * outputs  # frames 4-9 only
    assert s["out"]["computed"] == 6
    g = swgraph.load(str(path))
    assert all(error(g, t, cache) < 0.5 for t in range(10))

    # Bit-identical to a cold run of the corrected graph.
    cold = tmp_path / "cold"
    cold.mkdir()
    (cold / "g.yaml").write_text(text)
    run(cold / "g.yaml")
    for t in range(10):
        for name in ("comp.####.exr",):
            f = name.replace("####", f"{t:04d}")
            assert (path.parent / "out" / f).read_bytes() == (cold / "out" / f).read_bytes()
    gc = swgraph.load(str(cold / "g.yaml"))
    for t in range(10):
        assert np.array_equal(g.value("track.pose", t, cache=cache),
                              gc.value("track.pose", t, cache=str(cold / ".swgraph-cache")))


def test_a_pose_key_from_python_restarts_the_tracker_at_its_frame():
    g = swgraph.Graph(frames="0-7")
    g.node("TestFigure", "fig", jump=4, spin=0.0)
    g.node("Track", "track", image="fig.image", skeleton="upper_body", levels=1, search=0.0,
           pose=truth(0).tolist())
    g.nodes["track"].set("pose", truth(4).tolist(), frame=4)
    np.testing.assert_allclose(g.value("track.pose", 4), truth(4), atol=1e-9)  # taken as given
    assert g.value("track.flagged", 4) == 0
    for t in range(5, 8):
        assert np.linalg.norm((np.asarray(g.value("track.pose", t)) - truth(t)).reshape(-1, 2), axis=1).mean() < 0.5


def test_bad_corrections_are_clear_errors_and_leave_the_graph_file_alone(tmp_path):
    path = graph_file(tmp_path / "g")
    before = path.read_text()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"pose": [1, 2, 3]}))
    r = run_cli("correct", path, "--node", "track", "--frame", "4", "--pose", bad)
    assert r.returncode == 2 and "24 numbers" in r.stderr and "bad.json" in r.stderr
    r = run_cli("correct", path, "--node", "fig", "--frame", "4", "--pose", bad)
    assert r.returncode == 2 and "not a Track node" in r.stderr
    r = run_cli("correct", path, "--node", "track", "--frame", "40", "--pose", bad)
    assert r.returncode == 2 and "outside the graph's frames" in r.stderr
    r = run_cli("correct", path, "--node", "track", "--frame", "4", "--pose", tmp_path / "missing.json")
    assert r.returncode == 2 and "missing.json" in r.stderr
    assert path.read_text() == before


def test_a_pose_file_by_link_names_must_name_every_link(tmp_path):
    sk = Skeleton.load("upper_body")
    doc = pose_document(truth(0), sk, 0)
    f = tmp_path / "p.yaml"
    f.write_text(json.dumps(doc))
    np.testing.assert_allclose(read_pose(str(f), sk), truth(0), atol=1e-3)
    del doc["links"]["head"]
    f.write_text(json.dumps(doc))
    with pytest.raises(swgraph.GraphError, match="head"):
        read_pose(str(f), sk)


LAYOUT = """\
# Comments, a multi-line list, a flow mapping and an indented coupled entry: a correction leaves them alone.
frames: 0-9
nodes:
  fig:
    type: TestFigure     # the figure
    jump: 4
    spin: 0.0
  track:
    type: Track
    image: fig.image
    skeleton: upper_body
    levels: 1
    search: 0
    pose: POSE0   # frame 0's pose
    # the last line of track
  comp:
    type: Premult
    image: fig.image
    matte: {from: track.matte, offset: 0}
  out:
    type: Write
    image: comp.image
    path: out/comp.####.exr
coupled:
    - nodes: [track,
              comp]
      iterations: 1
outputs:   [out]
"""


def test_keying_and_removing_poses_changes_only_the_pose_entry_byte_for_byte(tmp_path):
    from swgraph.corrections import key_pose, pose_keys, unkey_pose
    path = tmp_path / "g.yaml"
    original = LAYOUT.replace("POSE0", json.dumps([round(v, 3) for v in truth(0).tolist()]))
    path.write_bytes(original.encode())
    others = [l for l in original.splitlines() if "pose:" not in l]

    key_pose(str(path), "track", 6, truth(6).tolist())
    key_pose(str(path), "track", 4, truth(4).tolist())
    key_pose(str(path), "track", 6, truth(5).tolist())  # replaced, not added
    text = path.read_text()
    g = swgraph.load(str(path))
    assert pose_keys(g, "track") == [4, 6]
    np.testing.assert_allclose(g.nodes["track"].params["pose"].keys[6], truth(5), atol=1e-3)
    np.testing.assert_allclose(g.nodes["track"].params["pose"].base, truth(0), atol=1e-3)
    # Every line that is not the pose entry's is there, in order, as it was.
    kept = [l for l in text.splitlines() if "pose:" not in l and not l.lstrip().startswith(("default:", "4:", "6:"))]
    assert kept == others
    assert text.count("\n") == original.count("\n") + 3  # pose:, default, 4 and 6 for the one line

    unkey_pose(str(path), "track", 4)
    unkey_pose(str(path), "track", 6)
    assert path.read_bytes() == original.encode()  # undone: the file is the user's again
    with pytest.raises(swgraph.GraphError, match="no pose key at frame 6"):
        unkey_pose(str(path), "track", 6)
    assert path.read_bytes() == original.encode()


def test_a_pose_key_on_a_graph_without_a_pose_is_added_after_the_node_and_removed_again(tmp_path):
    from swgraph.corrections import key_pose, unkey_pose
    path = tmp_path / "g.yaml"
    original = LAYOUT.replace("    pose: POSE0   # frame 0's pose\n", "").replace("\r", "")
    path.write_bytes(original.replace("\n", "\r\n").encode())  # a file with Windows line breaks keeps them
    key_pose(str(path), "track", 3, truth(3).tolist())
    raw = path.read_bytes()
    assert b"\n" not in raw.replace(b"\r\n", b"")
    g = swgraph.load(str(path))
    assert sorted(g.nodes["track"].params["pose"].keys) == [3]
    unkey_pose(str(path), "track", 3)
    assert path.read_bytes() == original.replace("\n", "\r\n").encode()


def test_a_pose_that_is_not_finite_is_refused(tmp_path):
    from swgraph.corrections import parse_pose
    sk = Skeleton.load("upper_body")
    pose = truth(0).tolist()
    pose[3] = float("nan")
    with pytest.raises(swgraph.GraphError, match="not finite"):
        parse_pose({"pose": pose}, sk)
