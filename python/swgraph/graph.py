"""Graphs: the Python API and the YAML graph file are two spellings of one graph.

A graph holds nodes (a type, parameters with optional per-frame keys, input
connections with optional frame offsets), coupled groups, a frame range and
named outputs. It is data only; ``run`` hands it to the C++ engine.
"""
import hashlib
import os
import re

import yaml

from . import _core
from .errors import GraphError, NotComputed
from .frames import check_range, format_range, parse_frames, parse_range, sequence_frames
from .preview import make_previews

DEFAULT_MEMORY_LIMIT = 2 << 30  # bytes of values kept in memory in front of the disk cache
CACHE_DIR_NAME = ".swgraph-cache"
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_CONNECTION = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\.([A-Za-z_][A-Za-z0-9_]*)(?:@([+-]?\d+))?$")
# Per-frame flags that node types report as a Number output (0: nothing to report), with what each other
# value means: Graph.frame_flags reads them after a run, and `swgraph run` prints a line per flagged frame.
# Outputs that grow with every frame (a mosaic): a Write of one writes, by default, the last frame only.
GROWING = {("Mosaic", "mosaic")}

FRAME_FLAGS = {
    "RegisterBG": ("fallback", {1: "the fit was not trusted: a lower model's used ({model})",
                                2: "no fit could be trusted: the previous frame's motion used",
                                3: "no fit could be trusted: identity used"}),
    "Mosaic": ("skipped", {1: "the frame cannot be placed (to_frame0 folds it or runs away): left out"}),
    "Read": ("flagged", {1: "its file is missing: frame {read_frame}'s read instead",
                         2: "its file cannot be read (damaged, not an image, not the sequence's size): "
                            "frame {read_frame}'s read instead"}),
}


def node_types():
    """Every registered node type's declaration, by type name."""
    return {spec["type"]: spec for spec in _core.node_types()}


class Keyed:
    """A parameter value with per-frame keys: the key at k holds from k until the next key."""

    def __init__(self, base=None, keys=None):
        self.base = base
        self.keys = dict(keys or {})

    def at(self, frame):
        held = [k for k in self.keys if k <= frame]
        return self.keys[max(held)] if held else self.base

    def __eq__(self, other):
        return isinstance(other, Keyed) and (self.base, self.keys) == (other.base, other.keys)

    def __repr__(self):
        return f"Keyed({self.base!r}, {self.keys!r})"


class Connection:
    def __init__(self, node, output, offset=0):
        self.node, self.output, self.offset = node, output, int(offset)

    def __str__(self):
        return f"{self.node}.{self.output}" + (f"@{self.offset:+d}" if self.offset else "")

    def __eq__(self, other):
        return isinstance(other, Connection) and str(self) == str(other)


class PortRef(Connection):
    """``node.port`` from Python: ``comp.B = plate.image`` or ``plate.image.at(-1)``."""

    def at(self, offset):
        return PortRef(self.node, self.output, offset)


class Node:
    """One node of a graph. Attribute access reads ports as PortRefs; ``set`` edits."""

    def __init__(self, graph, name, type_name):
        object.__setattr__(self, "_graph", graph)
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "type", type_name)
        object.__setattr__(self, "params", {})  # name -> value or Keyed
        object.__setattr__(self, "inputs", {})  # name -> Connection

    @property
    def spec(self):
        return self._graph._spec(self.type)

    def set(self, name, value, frame=None):
        """Set a parameter (frame=None: its base value; frame=k: a key at k) or connect an input."""
        if isinstance(value, Connection) or (name in self._input_names() and isinstance(value, str)):
            if frame is not None:
                raise GraphError("connections have no per-frame keys", self.name, name)
            self.inputs[name] = value if isinstance(value, Connection) else _parse_connection(value, self.name, name)
            return self
        if frame is None:
            current = self.params.get(name)
            if isinstance(value, Keyed):
                self.params[name] = value
            elif isinstance(current, Keyed):
                current.base = value
            else:
                self.params[name] = value
        else:
            current = self.params.get(name)
            if not isinstance(current, Keyed):
                current = Keyed(current, {})
                self.params[name] = current
            current.keys[int(frame)] = value
        return self

    def _input_names(self):
        spec = self._graph._types.get(self.type)
        return {p["name"] for p in spec["inputs"]} if spec else set()

    def __getattr__(self, port):
        if port.startswith("_"):
            raise AttributeError(port)
        return PortRef(self.name, port)

    def __setattr__(self, name, value):
        self.set(name, value)


class Graph:
    def __init__(self, frames="1-1", base_dir=None, path=None):
        self.range = parse_range(frames)
        self.auto_range = False  # frames: auto (range_from_disk): saved as such
        self.nodes = {}  # name -> Node, in insertion order
        self.groups = []  # {"members": [...], "iterations": n, "tolerance": x}
        self.outputs = {}  # output name -> node name
        self.path = os.path.abspath(path) if path else None
        self.base_dir = os.path.abspath(base_dir or (os.path.dirname(self.path) if self.path else os.getcwd()))
        self._types = node_types()
        self._lines = {}  # (node, key) -> line, when loaded from a file

    # ---- building -------------------------------------------------------------
    @property
    def frames(self):
        return format_range(*self.range)

    def range_from_disk(self):
        """frames: auto: the range becomes the frames of the first Read node's sequence on disk (from its first
        file to its last; a gap is that Read's error at the missing frame, as with any range)."""
        read, pattern = self._first_read()
        if read is None:
            raise GraphError("frames: auto takes the range from a Read node's files, and the graph has none",
                             port="frames")
        path = os.path.join(self.base_dir, str(pattern))
        found = sequence_frames(path)
        if not found and _core.is_movie(path) and os.path.isfile(path):
            # A movie: its frames, 0-based, less the Read's frame_offset (file frame = graph frame + offset).
            n = _core.movie_frames(path)
            offset = read.params.get("frame_offset", 0)
            offset = int(offset.base if isinstance(offset, Keyed) else offset)
            if n > 0:
                found = [-offset, n - 1 - offset]
        if not found:
            raise GraphError(f"frames: auto: no files of node '{read.name}''s sequence {pattern}", read.name, "path")
        self.range = (min(found), max(found))
        self.auto_range = True
        self._range_from = (read.name, pattern)
        return self.range

    def _first_read(self):
        """The first Read node and its path pattern (its base value where keyed), or (None, "")."""
        reads = [n for n in self.nodes.values() if n.type == "Read"]
        if not reads:
            return None, ""
        pattern = reads[0].params.get("path", "")
        return reads[0], str(pattern.base if isinstance(pattern, Keyed) else pattern)

    def resolve_range(self):
        """frames: auto: the range taken again from the first Read node's files wherever its path has changed
        since it was taken (or it could not be), so setting the path runs the new sequence's frames."""
        if not self.auto_range:
            return
        read, pattern = self._first_read()
        if read is not None and getattr(self, "_range_from", None) == (read.name, pattern):
            return
        try:
            self.range_from_disk()
        except GraphError as e:
            raise self._located(GraphError(e.message, port="frames")) from None

    def widen(self, frames):
        """Grow the range to take in `frames` (a spec or list): the command line's --frames beyond a graph's range."""
        listed = parse_frames(frames) if isinstance(frames, (str, int)) else [int(f) for f in frames]
        first, last = min(self.range[0], min(listed)), max(self.range[1], max(listed))
        changed = (first, last) != tuple(self.range)
        self.range = (first, last)
        return changed

    def node(self, type_name, name=None, **settings):
        """Add a node; keyword arguments set parameters or connect inputs."""
        if name is None:
            i = 1
            while f"{type_name.lower()}{i}" in self.nodes:
                i += 1
            name = f"{type_name.lower()}{i}"
        if not _NAME.match(name):
            raise GraphError(f"'{name}' is not a valid node name (letters, digits and _)", name)
        if name in self.nodes:
            raise GraphError("a node of this name already exists", name)
        n = Node(self, name, type_name)
        self.nodes[name] = n
        for k, v in settings.items():
            n.set(k, v)
        return n

    def __getitem__(self, name):
        return self.nodes[name]

    def connect(self, target, source, offset=0):
        """connect('comp.A', 'plate.image')"""
        node, port = target.split(".", 1)
        c = _parse_connection(source, node, port)
        c.offset += offset
        self.nodes[node].inputs[port] = c

    def couple(self, members, iterations=3, tolerance=0.0):
        self.groups.append({"members": list(members), "iterations": int(iterations), "tolerance": float(tolerance)})

    def _spec(self, type_name):
        return self._types.get(type_name) or node_types().get(type_name)

    # ---- the engine's view -----------------------------------------------------
    def _engine_graph(self):
        nodes = []
        for n in self.nodes.values():
            params = {}
            for k, v in n.params.items():
                keyed = v if isinstance(v, Keyed) else Keyed(v)
                base = keyed.base
                if base is None:
                    spec = self._spec(n.type)
                    match = [p for p in spec["params"] if p["name"] == k] if spec else []
                    base = match[0]["default"] if match else 0
                for value in [base, *keyed.keys.values()]:
                    for x in value if isinstance(value, (list, tuple)) else [value]:
                        # (the core holds 64 bits; a wider Python int would be a cast error, not this line)
                        if isinstance(x, int) and not isinstance(x, bool) and not -2**63 <= x < 2**63:
                            raise self._located(GraphError(
                                f"{x} is beyond the integers a parameter takes (-2147483648 to 2147483647)",
                                node=n.name, port=k))
                params[k] = {"base": base, "keys": keyed.keys}
            inputs = {k: (c.node, c.output, c.offset) for k, c in n.inputs.items()}
            nodes.append({"name": n.name, "type": n.type, "params": params, "inputs": inputs})
        return {"range": self.range, "base_dir": self.base_dir, "nodes": nodes, "groups": self.groups}

    def _located(self, err):
        """Add the graph file and line to an engine error."""
        if not isinstance(err, GraphError):
            return err
        line = None
        if err.node is not None:
            line = self._lines.get((err.node, err.port)) or self._lines.get((err.node, None))
        elif err.port in ("frames", "outputs", "coupled"):
            line = self._lines.get((None, err.port))
        node_type = self.nodes[err.node].type if err.node in self.nodes else None
        return err.located(self.path and shown_path(self.path), line, node_type,
                           self._port_kind(node_type, err.port, self.nodes.get(err.node)))

    def _port_kind(self, node_type, port, node=None):
        spec = self._spec(node_type) if node_type else None
        if not spec or not port:
            return None
        # A name both an output and a parameter (MattePrior's noise) is what the node's entry sets.
        if node is not None and port in node.params:
            return "parameter"
        if node is not None and port in node.inputs:
            return "input"
        for kind, key in (("input", "inputs"), ("output", "outputs"), ("parameter", "params")):
            if any(p["name"] == port for p in spec[key]):
                return kind
        return None

    def engine(self, cache=None):
        try:
            return _core.Engine(self._engine_graph(), cache or open_cache(None))
        except GraphError as e:
            raise self._located(e) from None

    def default_cache_dir(self):
        return os.path.join(os.path.dirname(self.path), CACHE_DIR_NAME) if self.path else None

    def output_nodes(self):
        return list(dict.fromkeys(self.outputs.values())) if self.outputs else [
            n.name for n in self.nodes.values() if self._spec(n.type) and self._spec(n.type)["sink"]]

    def run(self, frames=None, nodes=None, jobs=0, cache=None, explain=False, progress=None, dask=None):
        """Evaluate the outputs (or `nodes`) at `frames` (a spec or list; default: the whole range).

        dask: run on a Dask cluster ('local:N' worker processes, a scheduler's 'tcp://host:port', or a
        distributed.Client), over `cache` (a directory every worker reaches); swgraph/cluster.py.

        cache: a directory, a Cache, or None (the default directory beside the graph
        file; memory only for a graph that has no file). Returns the run report:
        {"seconds", "nodes": {name: {"computed", "cached", "seconds", "input_seconds"}}, "explanations"}
        (a node's seconds are its own compute; input_seconds the time it waited for its inputs).
        """
        self.resolve_range()
        frame_list = self._frames(frames)
        targets = nodes or self.output_nodes()
        if not targets:
            raise GraphError("the graph has no outputs: name some under 'outputs'", port="outputs")
        self._check_sequence_paths(targets, frame_list)
        self._remove_stale_temporaries()
        if dask is not None:
            from . import cluster
            directory = cache.directory if isinstance(cache, _core.Cache) else (cache or self.default_cache_dir())
            try:
                report = cluster.run(self, dask, frame_list, targets, directory, jobs or 1, progress,
                                     explain=explain, history=self.history_file(directory))
            except GraphError as e:
                raise self._located(e) from None
            report["previews"] = make_previews(self, targets, frame_list, report)
            return report
        cache_obj = cache if isinstance(cache, _core.Cache) else open_cache(cache or self.default_cache_dir())
        history = self.history_file(cache_obj.directory) if cache_obj.directory else ""
        engine = self.engine(cache_obj)
        try:
            report = engine.run([(t, self.write_frames(t, frame_list)) for t in targets], jobs, explain, history,
                                progress)
        except GraphError as e:
            raise self._located(e) from None
        report["previews"] = make_previews(self, targets, frame_list, report)
        return report

    def history_file(self, cache_directory):
        """Where --explain keeps what each (node, frame) was last computed from, for this graph file."""
        ident = hashlib.sha1((self.path or "python:" + self.base_dir).encode()).hexdigest()[:16]
        return os.path.join(cache_directory, "history", ident + ".txt")

    def write_frames(self, name, frames):
        """The frames of `frames` node `name` runs at: a Write's `every` (N: every Nth frame from the first, and
        the last; 0: the last only; -1, auto: 0 for an image that grows, a Mosaic's, else 1), else all of them."""
        node = self.nodes.get(name)
        if node is None or node.type != "Write" or not frames:
            return list(frames)
        every = node.params.get("every", -1)
        if isinstance(every, Keyed):
            every = every.base
        if every == -1:
            source = node.inputs.get("image")
            grows = source is not None and self.nodes.get(source.node) is not None and \
                (self.nodes[source.node].type, source.output) in GROWING
            every = 0 if grows else 1
        if not isinstance(every, int) or every < 0:
            raise GraphError(f"every must be -1 (auto), 0 (the last frame only) or a number of frames, not {every!r}",
                             name, "every")
        frames = sorted(frames)
        chosen = set(frames[::every]) if every else set()
        chosen.add(frames[-1])
        return sorted(chosen)

    def frame_flags(self, report, frames=None, cache=None):
        """The frames flagged (FRAME_FLAGS) by the nodes a run evaluated, from the values it left in
        `cache`: [{"node", "frame", "output", "value", "message"}], by node and frame."""
        # Only what the run evaluated: reading a left-out node's flag would compute it (a Mosaic, say).
        flagging = sorted(n for n, s in report["nodes"].items() if (s["computed"] or s["cached"])
                          and n in self.nodes and self.nodes[n].type in FRAME_FLAGS)
        if not flagging:
            return []
        cache_obj = cache if isinstance(cache, _core.Cache) else open_cache(cache or self.default_cache_dir())
        engine = self.engine(cache_obj)
        flags = []
        asked = set(self._frames(frames))
        for name in flagging:
            output, meanings = FRAME_FLAGS[self.nodes[name].type]
            # (and only at the frames it evaluated: a Read of one frame's mask has no file at the others)
            evaluated = set(report["nodes"][name]["frames_computed"]) | set(report["nodes"][name]["frames_cached"])
            frame_list = sorted(evaluated & asked)
            for t, value in zip(frame_list, engine.values(name, output, frame_list, 0)):
                if value:
                    message = meanings.get(int(value), f"{output} = {value}")
                    if "{model}" in message:
                        message = message.format(model=engine.value(name, "transform", t, 0)["model"])
                    if "{read_frame}" in message:
                        message = message.format(read_frame=int(engine.value(name, "read_frame", t, 0)))
                    flags.append({"node": name, "frame": t, "output": output, "value": value, "message": message})
        return flags

    def value(self, port, frame, cache=None, jobs=0, cached_only=False):
        """The value of 'node.output' at a frame: an Image (its .pixels is a numpy array), a float, ...
        cached_only: raise NotComputed, computing nothing, where the cache lacks a value it needs."""
        node, output = port.split(".", 1)
        cache_obj = cache if isinstance(cache, _core.Cache) else open_cache(cache or self.default_cache_dir())
        self._frames([frame])
        try:
            return self.engine(cache_obj).value(node, output, int(frame), jobs, cached_only)
        except NotComputed:
            raise
        except GraphError as e:
            raise self._located(e) from None

    def write_paths(self, names=None):
        """(node name, path pattern as given) of each Write node among `names` (default: every node)."""
        for name in (self.nodes if names is None else names):
            n = self.nodes.get(name)
            pattern = n.params.get("path") if n is not None and n.type == "Write" else None
            pattern = pattern.base if isinstance(pattern, Keyed) else pattern
            if isinstance(pattern, str) and pattern:
                yield name, pattern

    def _check_sequence_paths(self, targets, frame_list):
        """A Write of several frames to a path without a frame number would leave only the last."""
        for name, pattern in self.write_paths(targets):
            try:
                written = len(self.write_frames(name, frame_list))
            except GraphError as e:
                raise self._located(e) from None
            problem = _core.image_format_problem(re.sub(r"%0?\d*d", "0", pattern.replace("#", "0")))
            if problem:
                raise self._located(GraphError(problem, node=name, port="path"))
            if written > 1 and not re.search(r"#|%0?\d*d", pattern):
                raise self._located(GraphError(
                    f"'{pattern}' has no frame number (#### or %04d), and this run writes {written} frames: "
                    "each would replace the one before", node=name, port="path"))

    def _remove_stale_temporaries(self):
        """A killed run's temporary outputs, removed from the Write nodes' folders before this run starts (a
        run that writes nothing would otherwise leave them)."""
        for _, pattern in self.write_paths():
            folder = os.path.dirname(os.path.join(self.base_dir, pattern))
            if "#" not in folder and "%" not in folder and os.path.isdir(folder):
                _core.remove_stale_temporaries(folder)

    def _frames(self, frames):
        if frames is None:
            try:
                check_range(self.range[0], self.range[1], f"frames {self.frames}")
            except GraphError as e:
                raise self._located(e) from None
        frame_list = list(range(self.range[0], self.range[1] + 1)) if frames is None else (
            parse_frames(frames) if isinstance(frames, (str, int)) else [int(f) for f in frames])
        for f in frame_list:
            if not self.range[0] <= f <= self.range[1]:
                raise self._located(GraphError(
                    f"frame {f} is outside the graph's range {self.frames}", port="frames", frame=f))
        return frame_list

    # ---- files -----------------------------------------------------------------
    def to_dict(self, base_dir=None):
        """The graph-file form. Path parameters are rewritten relative to base_dir."""
        base_dir = os.path.abspath(base_dir or self.base_dir)
        nodes = {}
        for n in self.nodes.values():
            spec = self._spec(n.type)
            path_params = {p["name"] for p in spec["params"] if p["type"] == "path"} if spec else set()
            entry = {"type": n.type}
            for k, v in n.params.items():
                if k in path_params:
                    v = _rebase(v, self.base_dir, base_dir)
                entry[k] = _param_to_yaml(v)
            for k, c in n.inputs.items():
                entry[k] = str(c)
            nodes[n.name] = entry
        d = {"frames": "auto" if self.auto_range else self.frames, "nodes": nodes}
        if self.groups:
            d["coupled"] = [dict(g) for g in self.groups]
        if self.outputs:
            d["outputs"] = dict(self.outputs)
        return d

    def save(self, path):
        path = os.path.abspath(path)
        text = yaml.safe_dump(self.to_dict(os.path.dirname(path)), sort_keys=False, default_flow_style=None)
        tmp = path + ".tmp"
        with open(tmp, "w") as f:
            f.write(text)
        os.replace(tmp, path)  # the user's graph file is never left half-written


def shown_path(path):
    """A path as a person would type it here: relative when under the current folder."""
    rel = os.path.relpath(path)
    return path if rel.startswith("..") else rel


def _rebase(value, old, new):
    def one(p):
        if not isinstance(p, str) or not p or os.path.isabs(p):
            return p
        return os.path.relpath(os.path.join(old, p), new)
    if isinstance(value, Keyed):
        return Keyed(one(value.base), {k: one(v) for k, v in value.keys.items()})
    return one(value)


def _param_to_yaml(v):
    if isinstance(v, Keyed):
        d = {} if v.base is None else {"default": v.base}
        d.update({int(k): val for k, val in sorted(v.keys.items())})
        return d
    return list(v) if isinstance(v, tuple) else v


def _parse_connection(text, node, port):
    m = _CONNECTION.match(str(text).strip())
    if not m:
        raise GraphError(f"'{text}' is not a connection (write node.output, or node.output@-1 for a frame offset)",
                         node, port)
    return Connection(m.group(1), m.group(2), int(m.group(3) or 0))


_caches = {}  # directory -> (Cache, settings), in the order they were last opened
KEPT_CACHES = 2


def open_cache(directory, memory_limit=DEFAULT_MEMORY_LIMIT, compression=None):
    """One Cache per directory per process, so values stay in memory between runs.
    memory_limit: bytes of values kept in memory; compression: how images are stored on disk (rle, the
    default, zip, zips, piz or none: lossless all; any of them reads back). A new limit or compression
    replaces the cache object."""
    key = os.path.abspath(directory) if directory else ""
    settings = (int(memory_limit), compression or _core.DEFAULT_CACHE_COMPRESSION)
    if key not in _caches or _caches[key][1] != settings:
        _caches[key] = (_core.Cache(key, *settings), settings)
    _caches[key] = _caches.pop(key)  # the most recently opened last
    # Each keeps up to its memory limit of values: a process that runs into many folders (a benchmark, a
    # cluster's worker, a script over shots) keeps the last few, not one limit's worth per folder it ever used.
    while len(_caches) > KEPT_CACHES:
        del _caches[next(iter(_caches))]
    return _caches[key][0]
