"""A DepthPaint script edited from the viewer: the ops it has, changed in place (each changed op's text replaced by
the new op, every other byte of the file as it was), checked by the node before the file is replaced."""
import math
import os

import yaml

from ..corrections import write_text_atomic, yaml_end
from ..errors import GraphError


def script_path(graph, node):
    """The paint script file of DepthPaint `node` (an error for an inline script_text)."""
    n = graph.nodes[node]
    name = n.params.get("script")
    if not isinstance(name, str) or not name:
        raise GraphError("this DepthPaint's script is inline (script_text): edit it in the graph file", node, "script")
    return os.path.join(graph.base_dir, name)


def read_script(path):
    """(base or None, the ops) as the file says."""
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except OSError as e:
        raise GraphError(f"cannot read the paint script {path}: {e.strerror}") from None
    except yaml.YAMLError as e:
        raise GraphError(f"the paint script {path} is not YAML ({str(e).splitlines()[0]})") from None
    if isinstance(data, dict):
        return data.get("base"), list(data.get("ops") or [])
    return None, list(data or [])


def edited_text(path, base, ops):
    """The script's text with `base` and the ops changed; the number of ops and each op's kind stay (ops are
    added, removed or reordered in the file)."""
    with open(path, "rb") as f:
        text = f.read().decode("utf-8")
    old_base, old_ops = read_script(path)
    if not isinstance(ops, list) or len(ops) != len(old_ops):
        raise GraphError(f"the script has {len(old_ops)} ops: the viewer changes them, adding or removing ops is "
                         "done in the file")
    for i, (new, old) in enumerate(zip(ops, old_ops)):
        if not isinstance(new, dict) or new.get("op") != old.get("op"):
            raise GraphError(f"ops[{i}] must stay a {old.get('op')} op")
        if not _finite(new):
            raise GraphError(f"ops[{i}] ({old.get('op')}): a number is not finite")
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    seq, base_node = root, None
    if isinstance(root, yaml.MappingNode):
        seq = next((v for k, v in root.value if k.value == "ops"), None)
        base_node = next((v for k, v in root.value if k.value == "base"), None)
    edits = []
    if base is not None and base != old_base:
        if base_node is None:
            raise GraphError("the script names no base depth: add `base:` in the file to change it here")
        if not (isinstance(base, (int, float)) and math.isfinite(base) and base > 0):
            raise GraphError("base must be a positive depth")
        edits.append((base_node.start_mark.index, base_node.end_mark.index, repr(float(base))))
    for item, new, old in zip(seq.value if seq is not None else [], ops, old_ops):
        if new != old:
            edits.append((item.start_mark.index, yaml_end(item), _flow(new)))
    for a, b, new in sorted(edits, reverse=True):
        text = text[:a] + new + text[b:]
    got = yaml.safe_load(text)
    got_base, got_ops = (got.get("base"), got.get("ops")) if isinstance(got, dict) else (None, got)
    if got_ops != ops or (base is not None and got_base != base):
        raise GraphError("internal error: the script edit would change more than the ops asked; the file is left as it was")
    return text


def _flow(op):
    return yaml.safe_dump(op, default_flow_style=True, sort_keys=False, width=1 << 30).strip()


def _finite(v):
    if isinstance(v, bool):
        return True
    if isinstance(v, (int, float)):
        return math.isfinite(v)
    if isinstance(v, dict):
        return all(_finite(x) for x in v.values())
    if isinstance(v, list):
        return all(_finite(x) for x in v)
    return True
