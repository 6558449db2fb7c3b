"""`swgraph nodes --markdown DIR`: one page per node type, its ports and parameters tabled from the declaration
itself (so the page cannot disagree with the node), and an index."""
import json
import os

# Where each node type's method is written up (docs/, relative to the node pages' folder).
METHOD = {
    "Read": "engine.md", "Write": "engine.md", "Over": "engine.md", "Premult": "engine.md",
    "CheckerBoard": "engine.md", "FrameHold": "engine.md", "Warp": "register.md",
    "RegisterBG": "register.md", "Mosaic": "register.md", "Track": "track.md",
    "MattePrior": "matte.md", "SplineRefine": "matte.md",
    "PoseDetect": "person.md", "Propagate": "person.md", "Motion": "person.md",
    "DepthPaint": "depth_paint.md", "VideoLayer": "rendering.md", "LayerMerge": "rendering.md",
    "TrifocalTransfer": "rendering.md", "HoleFill": "rendering.md",
    "Synth": "synthetic.md", "Scene3D": "synthetic.md",
}
NOTE = "<!-- made by `swgraph nodes --markdown docs/nodes` from the node's declaration: change that, not this page -->"


def _cell(text):
    return str(text).replace("|", "\\|").replace("\n", " ")


def _kind(p):
    kind = p["type"] + (f" of {p['size']}" if p["size"] else "")
    return kind


def _range(p):
    if p["choices"]:
        return ", ".join(f"`{c}`" for c in p["choices"])
    lo, hi = p.get("min"), p.get("max")
    if lo is None and hi is None:
        return ""
    if not p.get("min_open") and not p.get("max_open"):
        if hi is None:
            return f"at least {lo:g}"
        return f"at most {hi:g}" if lo is None else f"{lo:g} to {hi:g}"
    parts = []
    if lo is not None:
        parts.append(("more than " if p.get("min_open") else "at least ") + f"{lo:g}")
    if hi is not None:
        parts.append(("less than " if p.get("max_open") else "at most ") + f"{hi:g}")
    return ", ".join(parts)


def page(spec):
    name = spec["type"]
    lines = [f"# {name}", "", spec["doc"], ""]
    facts = [f"Version {spec['version']}."]
    if spec["sequential"]:
        facts.append("Sequential: frame t reads its own result at t - 1, so its frames run in order.")
    if spec["sink"]:
        facts.append("A sink: it writes files, and runs wherever an output names it.")
    if spec.get("frame_free"):
        facts.append("Frame-free: its result depends on the frame only through its inputs and parameters, so a "
                     "frame with another frame's ingredients shares its cache entry (a held still is computed once).")
    if spec.get("checkpoint_every"):
        facts.append(f"Its images are kept on disk at every {spec['checkpoint_every']}th frame and the range's last: a "
                     "frame between is made again from the one before it kept.")
    if not spec["disk_cache"]:
        facts.append("Its values are kept in memory only (made again rather than read from the disk cache).")
    if name in METHOD:
        facts.append(f"Method: [{METHOD[name]}](../{METHOD[name]}).")
    lines += [" ".join(facts), ""]
    if spec["inputs"]:
        lines += ["## Inputs", "", "| input | type | | what |", "|---|---|---|---|"]
        lines += [f"| `{p['name']}` | {p['type']} | {'optional' if p['optional'] else ''} | {_cell(p['doc'])} |"
                  for p in spec["inputs"]]
        lines.append("")
    lines += ["## Outputs", "", "| output | type | what |", "|---|---|---|"]
    lines += [f"| `{p['name']}` | {p['type']} | {_cell(p['doc'])} |" for p in spec["outputs"]]
    lines.append("")
    if spec["params"]:
        lines += ["## Parameters", "", "| parameter | type | default | allowed | what |", "|---|---|---|---|---|"]
        lines += [f"| `{p['name']}` | {_kind(p)} | `{_cell(json.dumps(p['default']))}` | {_range(p)} | {_cell(p['doc'])} |"
                  for p in spec["params"]]
        lines.append("")
    lines.append(NOTE)
    return "\n".join(lines) + "\n"


def index(types):
    lines = ["# Node types", "", "Each page tables a node's inputs, outputs and parameters from its declaration "
             "(`swgraph nodes TYPE` prints the same).", "", "| type | what it does |", "|---|---|"]
    for name in sorted(types):
        first = types[name]["doc"].split(": ")[0].split(". ")[0].rstrip(".")
        lines.append(f"| [{name}]({name}.md) | {_cell(first)} |")
    lines += ["", NOTE]
    return "\n".join(lines) + "\n"


def write_pages(types, folder):
    """Write every page and the index into folder; returns the files written (names)."""
    os.makedirs(folder, exist_ok=True)
    pages = {f"{name}.md": page(spec) for name, spec in types.items()}
    pages["README.md"] = index(types)
    for fname, text in pages.items():
        with open(os.path.join(folder, fname), "w") as f:
            f.write(text)
    return sorted(pages)
