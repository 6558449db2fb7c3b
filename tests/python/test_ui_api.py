"""`swgraph ui`'s JSON API driven by an HTTP client: every endpoint, the token, and every bad request a
one-line 4xx that touches nothing outside the graph's own files."""
import json
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

import swgraph
from conftest import run_cli, tree_snapshot
from swgraph import srgb
from swgraph.corrections import pose_keys
from ui_graph import ui_graph

pytest.importorskip("aiohttp", reason="swgraph ui needs aiohttp (make setup installs it)")
from swgraph.ui.server import Server  # noqa: E402


@pytest.fixture
def served(tmp_path):
    path = ui_graph(tmp_path / "shot")
    server = Server(str(path), port=0)
    server.start()
    yield server, path
    server.stop()


def call(server, method, path, body=None, token=True, headers=None):
    sep = "&" if "?" in path else "?"
    url = server.base + path + (f"{sep}token={server.token}" if token is True else f"{sep}token={token}" if token else "")
    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    req = urllib.request.Request(url, data=data, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=120) as r:
            return r.status, r.headers.get("Content-Type"), r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers.get("Content-Type"), e.read()


def reason(raw):
    text = json.loads(raw)["error"]
    assert "\n" not in text and text
    return text


def run_and_wait(server):
    status, _, raw = call(server, "POST", "/api/run")
    assert status == 200
    assert server.session.wait_idle(300)
    last = server.session.state()["last"]
    assert last["ok"], last
    return last


def test_requests_without_the_token_are_refused(served):
    server, _ = served
    for path in ("/", "/api/graph", "/api/image/plate/image/0.png", "/api/events", "/static/app.js"):
        assert call(server, "GET", path, token=None)[0] == 403
        assert call(server, "GET", path, token="not-the-token")[0] == 403
    assert call(server, "PUT", "/api/pose/track/3", body={}, token=None)[0] == 403
    assert call(server, "POST", "/api/run", token=None)[0] == 403
    # The token in a header does as well as in the URL; the page gets it as a cookie.
    assert call(server, "GET", "/api/graph", token=None, headers={"X-Swgraph-Token": server.token})[0] == 200
    status, kind, raw = call(server, "GET", "/")
    assert status == 200 and kind.startswith("text/html") and b"app.js" in raw
    assert server.host == "127.0.0.1"


def test_graph_images_poses_flags_and_the_run(served):
    server, path = served
    status, _, raw = call(server, "GET", "/api/graph")
    g = json.loads(raw)
    assert status == 200 and g["range"] == [0, 7] and g["outputs"] == ["write_matte"]
    assert "plate.image" in g["images"] and "track.matte" in g["images"]
    assert g["tracks"]["track"]["keys"] == [] and len(g["tracks"]["track"]["skeleton"]["links"]) == 10
    assert g["defaults"] == {"base": "plate.image", "overlays": ["track.matte"]}

    # Nothing computed yet: the flags say so; a frame asked for is computed (no run is on it).
    status, _, raw = call(server, "GET", "/api/flags/track")
    assert json.loads(raw)["flagged"] == [None] * 8
    status, kind, raw = call(server, "GET", "/api/image/plate/image/3.png")
    assert status == 200 and kind == "image/png"
    png = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED)
    assert png.shape == (480, 854, 3) and png.dtype == np.uint8
    plate = swgraph.load(str(path)).value("plate.image", 3).full()[..., :3]
    expect = (np.clip(srgb.encode(plate), 0, 1) * 255)[..., ::-1]
    assert np.abs(png.astype(float) - expect).max() <= 1.5  # the sRGB encoding, to within a table step
    status, _, raw = call(server, "GET", "/api/image/track/matte/3.png?channel=A")
    matte = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED)
    assert status == 200 and matte.ndim == 2 and matte.max() == 255 and matte.min() == 0

    last = run_and_wait(server)
    assert last["nodes"]["write_matte"]["computed"] == 8
    status, _, raw = call(server, "GET", "/api/flags/track")
    assert json.loads(raw)["flagged"] == [0.0] * 8

    status, _, raw = call(server, "GET", "/api/pose/track/5")
    doc = json.loads(raw)
    assert status == 200 and doc["frame"] == 5 and doc["keyed"] is False and len(doc["links"]) == 10

    # Key a pose at 5 (the tracked one, moved 3 px): in the file, and the run recomputes frames 5-7 only.
    for link in doc["links"].values():
        for end in link:
            end[0] += 3.0
    before = path.read_text()
    status, _, raw = call(server, "PUT", "/api/pose/track/5", body={"links": doc["links"]})
    assert status == 200 and json.loads(raw)["keyed"] == 5
    assert server.session.wait_idle(300)
    last = server.session.state()["last"]
    outputs = len(swgraph.node_types()["Track"]["outputs"])
    assert last["ok"] and last["nodes"]["track"]["computed"] == 3 * outputs
    assert last["nodes"]["track"]["cached"] == 5 * outputs
    assert pose_keys(swgraph.load(str(path)), "track") == [5]
    assert json.loads(call(server, "GET", "/api/pose/track/5")[2])["keyed"] is True
    # Removed again: the file is byte for byte the user's.
    status, _, raw = call(server, "DELETE", "/api/pose/track/5")
    assert status == 200 and json.loads(raw)["removed"] == 5
    assert server.session.wait_idle(300)
    assert path.read_text() == before
    assert call(server, "GET", "/api/run")[0] == 200


def test_bad_requests_are_one_line_4xx_and_change_nothing(served, tmp_path):
    server, path = served
    run_and_wait(server)
    snapshot = tree_snapshot(str(tmp_path))
    pose = json.loads(call(server, "GET", "/api/pose/track/2")[2])
    cases = [
        ("GET", "/api/image/nosuch/image/0.png", None, 404, "no node 'nosuch'"),
        ("GET", "/api/image/plate/nosuch/0.png", None, 404, "no output 'nosuch'"),
        ("GET", "/api/image/plate/camera/0.png", None, 400, "not an image"),
        ("GET", "/api/image/plate/image/8.png", None, 400, "outside the graph's frames 0-7"),
        ("GET", "/api/image/plate/image/-1.png", None, 400, "outside the graph's frames"),
        ("GET", "/api/image/plate/image/x.png", None, 400, "not a frame number"),
        ("GET", "/api/image/plate/image/0.png?channel=Q", None, 400, "no channel 'Q'"),
        ("GET", "/api/image/..%2F..%2Fetc/image/0.png", None, 400, "not a node name"),
        ("GET", "/api/image/pl.ate/image/0.png", None, 400, "not a node name"),
        ("GET", "/api/pose/plate/0", None, 400, "not a Track node"),
        ("GET", "/api/pose/track/99", None, 400, "outside"),
        ("PUT", "/api/pose/track/3", b"{not json", 400, "not JSON"),
        ("PUT", "/api/pose/track/3", {"pose": [1, 2, 3]}, 400, "takes 40 numbers"),
        ("PUT", "/api/pose/track/3", {"links": {"wing": [[0, 0], [1, 1]]}}, 400, "has links missing"),
        ("PUT", "/api/pose/track/3", {"links": dict(pose["links"], wing=[[0, 0], [1, 1]])}, 400, "has no links wing"),
        ("PUT", "/api/pose/track/3", {"pose": [float("nan")] * 40}, 400, "not finite"),
        ("PUT", "/api/pose/track/3", {"links": dict(pose["links"], torso="up")}, 400, "link 'torso'"),
        ("DELETE", "/api/pose/track/3", None, 404, "no pose key"),
        ("GET", "/static/../g.yaml", None, 404, None),
        ("GET", "/static/g.yaml", None, 404, "no file"),
    ]
    for method, url, body, code, text in cases:
        status, kind, raw = call(server, method, url, body=body)
        assert status == code, (method, url, status, raw)
        if text:
            assert text in reason(raw), (url, raw)
    assert tree_snapshot(str(tmp_path)) == snapshot  # the graph file, its cache and outputs untouched


def test_the_event_stream_reports_a_run_with_its_progress(served):
    server, _ = served
    url = f"{server.base}/api/events?token={server.token}"
    stream = urllib.request.urlopen(url, timeout=120)
    assert stream.headers["Content-Type"] == "text/event-stream"
    call(server, "POST", "/api/run")
    events, progress = [], []
    while True:
        line = stream.readline().decode()
        if line.startswith("event:"):
            events.append(line.split(":", 1)[1].strip())
        elif line.startswith("data:") and events[-1] == "progress":
            progress.append(json.loads(line[5:]))
        elif line.startswith("data:") and events[-1] == "done":
            done = json.loads(line[5:])
            break
    stream.close()
    assert events[0] == "state" and "progress" in events and done["ok"]
    p = progress[-1]
    assert p["done"] == p["total"] and {"node", "frame", "rate", "eta"} <= set(p)


def test_swgraph_ui_refuses_a_graph_that_does_not_load(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("frames: 0-3\nnodes:\n  a: {type: Nope}\n")
    r = run_cli("ui", bad, "--no-browser", "--port", "0")
    assert r.returncode == 2 and "bad.yaml" in r.stderr and "Nope" in r.stderr and "Traceback" not in r.stderr


def test_a_paint_script_edited_through_the_api_changes_only_the_ops_asked_and_reruns(tmp_path):
    from ui_graph import serving_paint
    with serving_paint(tmp_path / "room") as (server, path, script):
        original = script.read_bytes()
        status, _, raw = call(server, "GET", "/api/graph")
        assert json.loads(raw)["paints"] == ["depth"]
        status, _, raw = call(server, "GET", "/api/paint/depth")
        doc = json.loads(raw)
        assert status == 200 and doc["base"] == 8 and len(doc["ops"]) == 12 and doc["image"] == "scene.view"
        assert doc["ops"][0] == {"op": "region", "name": "floor",
                                 "polygon": [[0, 354], [854, 354], [854, 480], [0, 480]]}
        run_and_wait(server)
        z_before = swgraph.load(str(path)).value("depth.layer", 0, cache=server.session.cache).full()[..., 4]

        # The floor's plane 10% farther: that op's line changes, every other line of the script as it was.
        ops = doc["ops"]
        ops[1]["points"] = [[x, y, round(z * 1.1, 4)] for x, y, z in ops[1]["points"]]
        status, _, raw = call(server, "PUT", "/api/paint/depth", body={"ops": ops, "base": 8})
        assert status == 200, raw
        assert server.session.wait_idle(300) and server.session.state()["last"]["ok"]
        before, after = original.decode().splitlines(), script.read_text().splitlines()
        changed = [i for i, (a, b) in enumerate(zip(before, after)) if a != b]
        assert len(before) == len(after) and len(changed) == 1 and "floor" in after[changed[0]]
        z = swgraph.load(str(path)).value("depth.layer", 0, cache=server.session.cache).full()[..., 4]
        np.testing.assert_allclose(z[470, 100], z_before[470, 100] * 1.1, rtol=1e-3)  # on the floor
        assert z[200, 400] == z_before[200, 400]  # the back wall is as it was
        assert server.session.state()["last"]["nodes"]["write_sides"]["computed"] == 2

        # A depth the node refuses, a changed op count, an op turned into another: 400, the file untouched.
        kept = script.read_bytes()
        bad = [dict(o) for o in ops]
        bad[3] = {"op": "plane", "region": "box_left", "points": [[0, 0, -1], [10, 0, 1], [0, 10, 1]]}
        for body, text in [({"ops": bad}, "room.yaml"), ({"ops": ops[:-1]}, "has 12 ops"),
                           ({"ops": [{"op": "set", "depth": 2}] + ops[1:]}, "must stay a region op"),
                           ({"ops": ops, "base": -3}, "positive"), ({"base": 3}, "the body is")]:
            status, _, raw = call(server, "PUT", "/api/paint/depth", body=body)
            assert status == 400 and text in reason(raw), (body, raw)
        assert script.read_bytes() == kept
        assert call(server, "GET", "/api/paint/scene")[0] == 400
