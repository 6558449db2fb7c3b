"""Graph files: YAML, data only. Loading keeps the line of every node and key so
that errors name where they are."""
import difflib
import os

import yaml

from .errors import GraphError
from .graph import Graph, Keyed, _parse_connection, shown_path

TOP_LEVEL = ("frames", "nodes", "coupled", "outputs")


def load(path):
    """Read a graph file; raises GraphError (with file and line) if anything is wrong with it."""
    shown = shown_path(os.path.abspath(path))
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise GraphError(f"cannot read graph file: {e.strerror}", file=shown) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise GraphError(f"not UTF-8 text: byte 0x{raw[e.start]:02x} (save the file as UTF-8)", file=shown,
                         line=raw.count(b"\n", 0, e.start) + 1) from None
    loader = None
    try:
        loader = yaml.SafeLoader(text)
        root = loader.get_single_node()
        _no_repeated_keys(root, shown)
        data = loader.construct_document(root) if root is not None else None
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        raise GraphError(f"YAML syntax error: {e.problem or e.context}", file=shown,
                         line=mark.line + 1 if mark else None) from None
    except yaml.YAMLError as e:  # the reader's: a control character, say
        mark = getattr(e, "position", None)
        line = text.count("\n", 0, mark) + 1 if isinstance(mark, int) else None
        reason = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise GraphError(f"YAML error: {reason}", file=shown, line=line) from None
    except RecursionError:
        raise GraphError("YAML nested too deeply to read", file=shown) from None
    finally:
        if loader is not None:
            loader.dispose()
    lines = _lines(root)

    def fail(message, node=None, key=None, frame=None):
        err = GraphError(message, node, key, frame)
        line = lines.get((node, key)) or lines.get((node, None)) or 1
        node_type = graph.nodes[node].type if graph is not None and node in graph.nodes else None
        kind = graph._port_kind(node_type, key, graph.nodes.get(node)) if graph is not None else None
        raise err.located(shown, line, node_type, kind) from None

    graph = None

    if not isinstance(data, dict):
        fail("a graph file is a mapping with frames, nodes and outputs")
    for key in data:
        if key not in TOP_LEVEL:
            near = difflib.get_close_matches(str(key), TOP_LEVEL, 1)
            fail(f"unknown top-level key '{key}'" + (f" (did you mean '{near[0]}'?)" if near else ""), key=str(key))
    if "frames" not in data:
        fail("the graph file names no frame range (frames: 1-170)")
    auto_range = str(data["frames"]).strip() == "auto"
    try:
        graph = Graph(frames="0" if auto_range else str(data["frames"]), path=path)
    except GraphError as e:
        fail(e.message, key="frames")
    graph._lines = lines
    types = graph._types
    nodes = data.get("nodes") or {}
    if not isinstance(nodes, dict):
        fail("'nodes' is a mapping of node names to their settings", key="nodes")
    for name, entry in nodes.items():
        name = str(name)
        if not isinstance(entry, dict):
            fail("a node is a mapping with a type and its settings", name)
        if "type" not in entry:
            fail("the node has no type", name)
        try:
            node = graph.node(str(entry["type"]), name)
        except GraphError as e:
            fail(e.message, name)
        spec = types.get(node.type)
        inputs = {p["name"] for p in spec["inputs"]} if spec else set()
        for key, value in entry.items():
            if key == "type":
                continue
            key = str(key)
            if key in inputs:
                if isinstance(value, dict):
                    unknown = set(value) - {"from", "offset"}
                    if "from" not in value or unknown:
                        fail("a connection is node.output, or {from: node.output, offset: -1}", name, key)
                    try:
                        c = _parse_connection(value["from"], name, key)
                        c.offset += int(value.get("offset", 0))
                    except (GraphError, ValueError, TypeError) as e:
                        fail(getattr(e, "message", str(e)), name, key)
                else:
                    try:
                        c = _parse_connection(value, name, key)
                    except GraphError as e:
                        fail(e.message, name, key)
                node.inputs[key] = c
            elif isinstance(value, dict):
                keyed = Keyed()
                for frame, v in value.items():
                    if frame == "default":
                        keyed.base = v
                    elif isinstance(frame, int) and not isinstance(frame, bool):
                        keyed.keys[frame] = v
                    else:
                        fail(f"per-frame keys are frame: value (or default: value), not '{frame}'", name, key)
                node.params[key] = keyed
            else:
                node.params[key] = value
    coupled = data.get("coupled") or []
    if not isinstance(coupled, list):
        fail("coupled is a list of groups, each {nodes: [a, b], iterations: 3, tolerance: 0}", key="coupled")
    for i, group in enumerate(coupled):
        if not isinstance(group, dict) or not isinstance(group.get("nodes"), list):
            fail("each coupled group is {nodes: [a, b], iterations: 3, tolerance: 0}", key="coupled")
        try:
            graph.couple([str(n) for n in group["nodes"]], group.get("iterations", 3), group.get("tolerance", 0.0))
        except (TypeError, ValueError) as e:
            fail(f"coupled group {i + 1}: {e}", key="coupled")
    outputs = data.get("outputs") or {}
    if isinstance(outputs, list):
        outputs = {str(n): str(n) for n in outputs}
    if not isinstance(outputs, dict):
        fail("'outputs' lists node names, or maps output names to nodes", key="outputs")
    for out_name, target in outputs.items():
        node_name = str(target).split(".", 1)[0]
        if node_name not in graph.nodes:
            near = difflib.get_close_matches(node_name, list(graph.nodes), 1)
            fail(f"output '{out_name}' names no node '{node_name}'" + (f" (did you mean '{near[0]}'?)" if near else ""),
                 key="outputs")
        graph.outputs[str(out_name)] = node_name
    if auto_range:
        graph.auto_range = True
        try:
            graph.range_from_disk()
        except GraphError:
            pass  # taken again when it runs, from the paths then (a --set may name the user's own footage)
    graph.engine()  # validates types, parameters, connections and cycles, with lines
    return graph


def _no_repeated_keys(root, shown):
    """GraphError at the second of two equal keys in one mapping (YAML would keep the last silently), and at
    an alias that holds itself (`&a [*a]`: a value without end)."""
    stack = [(root, False)] if root is not None else []
    open_nodes, done = set(), set()  # ids on the path from the root; walked already (an alias's second use)
    while stack:
        node, leaving = stack.pop()
        if leaving:
            open_nodes.discard(id(node))
            done.add(id(node))
            continue
        if id(node) in open_nodes:
            raise GraphError("a YAML alias holds itself (an anchor used inside its own value)", file=shown,
                             line=node.start_mark.line + 1)
        if id(node) in done:
            continue
        if isinstance(node, (yaml.MappingNode, yaml.SequenceNode)):
            open_nodes.add(id(node))
            stack.append((node, True))
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for k, v in node.value:
                key = k.value if isinstance(k, yaml.ScalarNode) else None
                if key is not None and key in seen:
                    raise GraphError(f"'{key}' is given twice in one mapping (first at line {seen[key]}); "
                                     "the second would silently replace the first", file=shown,
                                     line=k.start_mark.line + 1)
                if key is not None:
                    seen[key] = k.start_mark.line + 1
                stack.append((v, False))
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((v, False) for v in node.value)


def _lines(root):
    """(node name, key) -> 1-based line; (None, top-level key) too."""
    lines = {}
    if not isinstance(root, yaml.MappingNode):
        return lines
    for k, v in root.value:
        lines[(None, k.value)] = k.start_mark.line + 1
        if k.value == "nodes" and isinstance(v, yaml.MappingNode):
            for nk, nv in v.value:
                lines[(nk.value, None)] = nk.start_mark.line + 1
                if isinstance(nv, yaml.MappingNode):
                    for pk, _ in nv.value:
                        lines[(nk.value, pk.value)] = pk.start_mark.line + 1
    return lines
