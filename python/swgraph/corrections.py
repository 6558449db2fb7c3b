"""User corrections of the tracker: a pose key on a Track node at frame k.

    swgraph pose GRAPH --node track --frame 37 --out pose37.json   # the tracked pose, to edit
    swgraph correct GRAPH --node track --frame 37 --pose pose37.json  # key it: Track restarts at 37

A pose file is JSON or YAML: {"links": {"torso": [[x0, y0], [x1, y1]], ...}} (every link's
start and end point in pixels, by name) or {"pose": [x0, y0, x1, y1, ...]} in the skeleton's
link order. `correct` (and the viewer's Apply, `swgraph ui`) changes the node's `pose` entry and
no other byte of the graph file, and replaces it atomically; the next `swgraph run` recomputes
only frames >= k of the tracker and what depends on them.
"""
import json
import math
import os

import yaml

from .errors import GraphError
from .graph import Keyed, shown_path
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
    return parse_pose(data, skeleton, f"pose file {path}", "--pose")


def parse_pose(data, skeleton, where="pose", port=None):
    """A pose document ({links: {name: [[x0, y0], [x1, y1]]}}, {pose: [...]} or a list) as the flat list Track
    takes; a GraphError naming `where` if it is not one of this skeleton's poses."""
    names = [l.name for l in skeleton.links]
    if isinstance(data, dict) and "links" in data:
        links = data["links"]
        if not isinstance(links, dict):
            raise GraphError(f"{where}: links is a mapping of link names to [[x0, y0], [x1, y1]]", port=port)
        missing = [n for n in names if n not in links]
        unknown = [str(n) for n in links if n not in names]
        if missing or unknown:
            raise GraphError(f"{where}: skeleton '{skeleton.name}' " +
                             (f"has links missing here: {', '.join(missing)}" if missing else
                              f"has no links {', '.join(unknown)}"), port=port)
        pose = []
        for n in names:
            try:
                (x0, y0), (x1, y1) = links[n]
            except (TypeError, ValueError):
                raise GraphError(f"{where}: link '{n}' is not [[x0, y0], [x1, y1]]", port=port) from None
            pose += [x0, y0, x1, y1]
    elif isinstance(data, dict) and "pose" in data:
        pose = data["pose"]
    elif isinstance(data, list):
        pose = data
    else:
        raise GraphError(f"{where}: expected {{links: {{name: [[x0, y0], [x1, y1]]}}}} or {{pose: [...]}}", port=port)
    try:
        pose = [float(v) for v in pose]
    except (TypeError, ValueError):
        raise GraphError(f"{where}: the pose holds numbers only", port=port) from None
    if len(pose) != 4 * len(names):
        raise GraphError(f"{where}: skeleton '{skeleton.name}' takes {4 * len(names)} numbers "
                         f"(x0 y0 x1 y1 for each of its {len(names)} links), not {len(pose)}", port=port)
    if not all(math.isfinite(v) for v in pose):
        raise GraphError(f"{where}: the pose holds a number that is not finite (NaN or infinity)", port=port)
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
    """Key the pose of Track `node` at `frame` in the graph file (`swgraph correct`)."""
    graph = load(graph_path)
    _check_track(graph, node, frame)
    key_pose(graph_path, node, frame, read_pose(pose_path, skeleton_of(graph, node)))
    return f"{shown_path(graph_path)}: {node}.pose keyed at frame {frame}"


def key_pose(graph_path, node, frame, pose):
    """Key `pose` (the flat list) on Track `node` at `frame` in the graph file: only the node's `pose` entry
    changes, every other line stays byte for byte as it was, and the file is replaced atomically."""
    graph = load(graph_path)
    _check_track(graph, node, frame)
    value = [round(float(v), 3) for v in pose]

    def put(base, keys, keyed):
        if frame == graph.range[0] and not keyed:  # the first frame's pose, where it is not keyed, is the pose
            return value, keys
        keys[frame] = value
        return base, keys
    _edit_pose(graph_path, node, put)


def unkey_pose(graph_path, node, frame):
    """Remove the pose key of Track `node` at `frame` from the graph file (undo a correction); an error if there
    is none there. The first frame's pose, where it is the only pose, is not a key and stays."""
    graph = load(graph_path)
    _check_track(graph, node, frame)

    def drop(base, keys, keyed):
        if frame not in keys:
            raise GraphError(f"no pose key at frame {frame}", node, "pose", frame)
        del keys[frame]
        return base, keys
    _edit_pose(graph_path, node, drop)


def pose_keys(graph, node):
    """The frames where Track `node`'s pose is keyed in the graph (a correction at each), sorted."""
    current = graph.nodes[node].params.get("pose")
    return sorted(current.keys) if isinstance(current, Keyed) else []


def _edit_pose(graph_path, node, change):
    """Rewrite the `pose` entry of `node` in the graph file as (base, keys) = change(base, keys, keyed) says:
    base the plain pose or the default (None: none), keys {frame: pose}, keyed whether the entry is a mapping."""
    with open(graph_path, "rb") as f:
        text = f.read().decode("utf-8")
    newline = "\r\n" if "\r\n" in text else "\n"
    before = yaml.safe_load(text)
    current = before["nodes"][node].get("pose")
    if isinstance(current, dict):
        base, keys = current.get("default"), {int(k): v for k, v in current.items() if k != "default"}
    else:
        base, keys = current if current else None, {}
    base, keys = change(base, keys, isinstance(current, dict))
    if keys:
        after = ({"default": base} if base is not None else {}) | {k: keys[k] for k in sorted(keys)}
    else:
        after = base  # no key left: the plain pose (or none)

    root = yaml.compose(text, Loader=yaml.SafeLoader)
    entry = _mapping_value(_mapping_value(root, "nodes"), node)
    pair = next(((k, v) for k, v in entry.value if k.value == "pose"), None)
    indent = " " * entry.value[0][0].start_mark.column
    inner = indent + "  "

    def block(mapping):
        return "".join(f"{newline}{inner}{k}: {_flow(v)}" for k, v in mapping.items())

    if pair is None:
        if after is None:
            return
        at = _after_line(text, yaml_end(entry.value[-1][1]))
        new = f"{indent}pose:" + (block(after) if isinstance(after, dict) else " " + _flow(after)) + newline
        edited = text[:at] + new + text[at:]
    else:
        k, v = pair
        if after is None:  # the whole entry goes: from its line's start to its value's line end
            edited = text[:_line_start(text, k.start_mark.index)] + text[_after_line(text, yaml_end(v)):]
        elif isinstance(after, dict) and isinstance(v, yaml.MappingNode) and not v.flow_style and \
                current.get("default") == after.get("default"):  # only frame keys come and go: in place
            edited = _edit_block_mapping(text, v, current, after, inner, newline)
        else:
            new = block(after) if isinstance(after, dict) else " " + _flow(after)
            edited = text[:k.end_mark.index] + ":" + new + text[yaml_end(v):]
    # The edit changed the pose entry and nothing else: checked on what the file says, before it replaces it.
    expected = before
    if after is None:
        expected["nodes"][node].pop("pose", None)
    else:
        expected["nodes"][node]["pose"] = after
    try:
        got = yaml.safe_load(edited)
    except yaml.YAMLError:
        got = None
    if got != expected:
        raise GraphError("internal error: the pose edit would change more than the pose entry; the graph file "
                         "is left as it was", node, "pose")
    write_text_atomic(graph_path, edited, check=load)


def write_text_atomic(path, text, check=None):
    """Replace the file at `path` by `text`: a temporary file beside it, flushed to disk, with the file's mode,
    `check(temporary path)` (raising leaves the file as it was), then renamed over it."""
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "wb") as f:
        f.write(text.encode("utf-8"))
        f.flush()
        os.fsync(f.fileno())
    try:
        os.chmod(tmp, os.stat(path).st_mode & 0o7777)
        if check:
            check(tmp)
    except (GraphError, OSError):
        os.remove(tmp)
        raise
    os.replace(tmp, path)


def _mapping_value(mapping, key):
    for k, v in mapping.value:
        if k.value == key:
            return v
    raise GraphError(f"no '{key}' in the graph file")


def yaml_end(node):
    """Where a node's own text ends (a block collection's end mark is the next token, past comments)."""
    if isinstance(node, yaml.MappingNode) and not node.flow_style and node.value:
        return yaml_end(node.value[-1][1])
    if isinstance(node, yaml.SequenceNode) and not node.flow_style and node.value:
        return yaml_end(node.value[-1])
    return node.end_mark.index


def _line_start(text, i):
    return text.rfind("\n", 0, i) + 1


def _after_line(text, i):
    """Just past the line break of the line holding position i (the end of the text on the last line)."""
    nl = text.find("\n", i)
    return len(text) if nl < 0 else nl + 1


def _flow(pose):
    return "[" + ", ".join(repr(float(v)) if isinstance(v, (int, float)) else str(v) for v in pose) + "]"


def _edit_block_mapping(text, node, current, after, inner, newline):
    """The keys of a block mapping changed in place: a changed key's value replaced, a removed key's lines
    removed, a new key's line added after the last key before it; every other line as it was."""
    spans = {}  # frame -> (key node, value node)
    for k, v in node.value:
        if k.value != "default":
            spans[int(k.value)] = (k, v)
    edits = []  # (start, end, new text)
    for frame, (k, v) in spans.items():
        if frame not in after:
            edits.append((_line_start(text, k.start_mark.index), _after_line(text, yaml_end(v)), ""))
        elif after[frame] != current.get(frame):
            edits.append((v.start_mark.index, yaml_end(v), _flow(after[frame])))
    for frame in after:
        if frame == "default" or frame in spans:
            continue
        earlier = [f for f in spans if f < frame]
        if earlier:
            at = _after_line(text, yaml_end(spans[max(earlier)][1]))
        else:  # before the first frame key: after the default's line, else at the mapping's first line
            first = node.value[0]
            at = _after_line(text, yaml_end(first[1])) if first[0].value == "default" else \
                _line_start(text, first[0].start_mark.index)
        line = f"{inner}{frame}: {_flow(after[frame])}{newline}"
        edits.append((at, at, line))
    for a, b, new in sorted(edits, key=lambda e: (e[0], e[1]), reverse=True):
        text = text[:a] + new + text[b:]
    return text
