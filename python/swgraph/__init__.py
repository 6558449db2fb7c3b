"""swgraph: layered video editing as a node graph (SpliceWorld re-created).

    import swgraph
    g = swgraph.Graph(frames="1-24")
    bg = g.node("CheckerBoard", "bg", velocity=[2, 0])
    out = g.node("Write", "out", image=bg.image, path="out/bg.####.png")
    g.run()
    g.value("bg.image", 12).pixels   # numpy, H x W x C
"""
import os as _os

from . import _core
from ._core import Image
from .errors import GraphError
from .frames import parse_frames
from .graph import Graph, Keyed, node_types, open_cache
from .graphfile import load
from .pynode import register_node
from . import synthnode  # registers the Synth source node
from . import posedetect  # registers PoseDetect (mediapipe is imported at its first compute)

__all__ = ["Graph", "GraphError", "Image", "Keyed", "load", "node_types", "open_cache", "parse_frames",
           "register_node"]

from .plugins import load_plugins as _load_plugins

_core.set_skeleton_dir(_os.path.join(_os.path.dirname(_os.path.abspath(__file__)), "skeletons"))

_load_plugins()
