"""User corrections of the tracker: a pose key on a Track node at frame k.

    swgraph pose GRAPH --node track --frame 37 --out pose37.json   # the tracked pose, to edit
    swgraph correct GRAPH --node track --frame 37 --pose pose37.json  # key it: Track restarts at 37

A pose file is JSON or YAML: {"links": {"torso": [[x0, y0], [x1, y1]], ...}} (every link's
start and end point in pixels, by name) or {"pose": [x0, y0, x1, y1, ...]} in the skeleton's
link order. `correct` edits the graph file in place, keeping its comments and layout, and
writes it atomically; the next `swgraph run` recomputes only frames >= k of the tracker and
what depends on them.
"""
import io
import json
import os

import yaml

from .errors import GraphError
from .graph import shown_path
from .graphfile import load
from .skeleton import Skeleton


def skeleton_of(graph, node):
    n = graph.nodes[node]
    name = n.params.get("skeleton", "full19")
    path = name if os.path.isabs(name) else os.path.join(graph.base_dir, name)
    return Skeleton.load(path if os.path.exists(path) else name)


def read_pose(path, skeleton):
    """A pose file as the flat list Track takes (x0 y0 x1 y1 per link)."""
    try:
        with open(path) as f:
            data = yaml.safe_load(f)  # JSON is YAML
    except OSError as e:
        raise GraphError(f"cannot read pose file {path}: {e.strerror}", port="--pose") from None
    except yaml.YAMLError as e:
        raise GraphError(f"pose file {path}: not JSON or YAML ({e})", port="--pose") from None
    names = [l.name for l in skeleton.links]
    if isinstance(data, dict) and "links" in data:
        links = data["links"]
        missing = [n for n in names if n not in links]
        unknown = [n for n in links if n not in names]
        if missing or unknown:
            raise GraphError(f"pose file {path}: skeleton '{skeleton.name}' " +
                             (f"has links missing here: {', '.join(missing)}" if missing else
                              f"has no links {', '.join(unknown)}"), port="--pose")
        pose = []
        for n in names:
            (x0, y0), (x1, y1) = links[n]
            pose += [x0, y0, x1, y1]
    elif isinstance(data, dict) and "pose" in data:
        pose = data["pose"]
    elif isinstance(data, list):
        pose = data
    else:
        raise GraphError(f"pose file {path}: expected {{links: {{name: [[x0, y0], [x1, y1]]}}}} or {{pose: [...]}}",
                         port="--pose")
    try:
        pose = [float(v) for v in pose]
    except (TypeError, ValueError):
        raise GraphError(f"pose file {path}: the pose holds numbers only", port="--pose") from None
    if len(pose) != 4 * len(names):
        raise GraphError(f"pose file {path}: skeleton '{skeleton.name}' takes {4 * len(names)} numbers "
                         f"(x0 y0 x1 y1 for each of its {len(names)} links), not {len(pose)}", port="--pose")
    return pose


def pose_document(pose, skeleton, frame):
    p = [float(v) for v in pose]
    return {"skeleton": skeleton.name, "frame": frame,
            "links": {l.name: [[round(p[4 * i], 3), round(p[4 * i + 1], 3)], [round(p[4 * i + 2], 3), round(p[4 * i + 3], 3)]]
                      for i, l in enumerate(skeleton.links)}}


def _check_track(graph, node, frame):
    if node not in graph.nodes:
        raise GraphError(f"the graph has no node '{node}'", port="--node")
    if graph.nodes[node].type != "Track":
        raise GraphError(f"'{node}' is a {graph.nodes[node].type}, not a Track node", node, "--node")
    first, last = graph.range
    if not first <= frame <= last:
        raise GraphError(f"frame {frame} is outside the graph's frames {first}-{last}", node, "--frame", frame)


def export_pose(graph_path, node, frame, out=None, cache=None):
    """The pose Track found at a frame, as a pose file (to edit and give back to `correct`)."""
    graph = load(graph_path)
    _check_track(graph, node, frame)
    doc = pose_document(graph.value(f"{node}.pose", frame, cache=cache), skeleton_of(graph, node), frame)
    text = json.dumps(doc, indent=1)
    if out:
        with open(out, "w") as f:
            f.write(text + "\n")
    return text


def correct(graph_path, node, frame, pose_path):
    """Key the pose of Track `node` at `frame` in the graph file, keeping its comments."""
    from ruamel.yaml import YAML
    from ruamel.yaml.comments import CommentedMap, CommentedSeq

    graph = load(graph_path)
    _check_track(graph, node, frame)
    pose = read_pose(pose_path, skeleton_of(graph, node))
    ry = YAML()
    ry.preserve_quotes = True
    ry.width = 100000  # a pose stays on one line
    with open(graph_path) as f:
        doc = ry.load(f)
    entry = doc["nodes"][node]
    value = CommentedSeq([round(v, 3) for v in pose])
    value.fa.set_flow_style()
    current = entry.get("pose")
    if isinstance(current, dict):
        current[frame] = value
    elif current is None or (isinstance(current, list) and not current):
        entry["pose"] = CommentedMap([(frame, value)]) if frame != graph.range[0] else value
    else:  # the first frame's pose becomes the default, the correction a key
        keyed = CommentedMap([("default", current), (frame, value)])
        entry["pose"] = keyed
    if isinstance(entry["pose"], CommentedMap):
        entry["pose"].fa.set_block_style()
    buf = io.StringIO()
    ry.dump(doc, buf)
    tmp = graph_path + ".tmp"
    with open(tmp, "w") as f:
        f.write(buf.getvalue())
    try:
        load(tmp)  # the edited file must still be a valid graph before it replaces the user's
    except GraphError:
        os.remove(tmp)
        raise
    os.replace(tmp, graph_path)
    return f"{shown_path(graph_path)}: {node}.pose keyed at frame {frame}"
