"""Node types written in Python. Declare the signature as class attributes and
implement compute(ctx); the engine caches, schedules and keys them like C++ nodes.

    @swgraph.register_node
    class Gain:
        doc = "Multiplies a number"
        inputs = [("value", "Number")]
        outputs = [("value", "Number")]
        params = [("gain", "float", 1.0, "the factor")]
        def compute(self, ctx):
            return {"value": ctx.input("value") * ctx.param("gain")}
"""
from . import _core


def _port(p):
    if isinstance(p, dict):
        return p
    name, type_name, *rest = p
    return {"name": name, "type": type_name, "doc": rest[0] if rest else "",
            "optional": bool(rest[1]) if len(rest) > 1 else False}


def _param(p):
    if isinstance(p, dict):
        return p
    name, type_name, default, *rest = p
    d = {"name": name, "type": type_name, "default": default, "doc": rest[0] if rest else ""}
    if len(rest) > 1:
        d["choices"] = list(rest[1])
    return d


def register_node(cls):
    """Register a class as a node type (usable as a decorator); returns the class."""
    spec = {
        "type": getattr(cls, "type", cls.__name__),
        "doc": getattr(cls, "doc", (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""),
        "version": getattr(cls, "version", 1),
        "sequential": getattr(cls, "sequential", False),
        "sink": getattr(cls, "sink", False),
        "disk_cache": getattr(cls, "disk_cache", True),
        "checkpoint_every": getattr(cls, "checkpoint_every", 0),
        "frame_free": getattr(cls, "frame_free", False),
        "inputs": [_port(p) for p in getattr(cls, "inputs", [])],
        "outputs": [_port(p) for p in getattr(cls, "outputs", [])],
        "params": [_param(p) for p in getattr(cls, "params", [])],
    }
    _core.register_node(spec, cls())
    return cls
