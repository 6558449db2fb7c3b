"""Node types from Python files named by SWGRAPH_PLUGINS (paths separated by ':'),
imported when swgraph is, as NUKE_PATH or GAFFER_STARTUP_PATHS do for those
applications. A folder contributes every .py file in it."""
import importlib.util
import os

from .errors import GraphError

_loaded = set()


def load_plugins(spec=None):
    spec = os.environ.get("SWGRAPH_PLUGINS", "") if spec is None else spec
    for entry in filter(None, spec.split(os.pathsep)):
        files = sorted(os.path.join(entry, f) for f in os.listdir(entry) if f.endswith(".py")) \
            if os.path.isdir(entry) else [entry]
        for path in files:
            path = os.path.abspath(path)
            if path in _loaded:
                continue
            if not os.path.exists(path):
                raise GraphError(f"SWGRAPH_PLUGINS names {path}, which does not exist")
            name = "swgraph_plugin_" + os.path.splitext(os.path.basename(path))[0]
            module_spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(module_spec)
            module_spec.loader.exec_module(module)
            _loaded.add(path)
