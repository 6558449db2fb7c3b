"""The viewer tests' graph: eight frames of the synthetic astaire clip, Track coupled with RegisterBG from
the demo's frame-0 pose, the coarse matte written."""
import contextlib
import os
import re

HERE = os.path.dirname(os.path.abspath(__file__))
ASTAIRE = os.path.join(HERE, "..", "..", "graphs", "astaire.yaml")


def ui_graph(folder, frames="0-7"):
    with open(ASTAIRE) as f:
        pose = re.search(r"^    pose: (\[.*\])$", f.read(), re.M).group(1)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "g.yaml"
    path.write_text(f"""\
# The viewer's test graph: the synthetic astaire clip, tracked.
frames: {frames}
nodes:
  plate:
    type: Synth
    preset: astaire
  track:
    type: Track
    image: plate.image
    background: register.prior_background
    skeleton: full19
    pose: {pose}   # frame 0's
  register:
    type: RegisterBG
    image: plate.image
    mask: track.matte
    model: translation
  write_matte:
    type: Write
    image: track.matte
    path: out/matte.####.png
coupled:
  - {{nodes: [track, register], iterations: 2}}
outputs: [write_matte]
""")
    return path


def paint_graph(folder):
    """The room's still (Scene3D) depth-painted by a copy of graphs/paint/room.yaml, its side views written."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "paint").mkdir(exist_ok=True)
    with open(os.path.join(HERE, "..", "..", "graphs", "paint", "room.yaml"), "rb") as f:
        (folder / "paint" / "room.yaml").write_bytes(f.read())
    path = folder / "g.yaml"
    path.write_text("""\
frames: 0-1
nodes:
  scene: {type: Scene3D, preset: room}
  depth: {type: DepthPaint, image: scene.view, script: paint/room.yaml}
  write_sides: {type: Write, image: depth.sides, path: out/sides.####.png}
outputs: [write_sides]
""")
    return path


@contextlib.contextmanager
def serving_paint(folder):
    """`swgraph ui` over paint_graph(folder): (the server, the graph file, its script)."""
    from swgraph.ui.server import Server
    path = paint_graph(folder)
    server = Server(str(path), port=0)
    server.start()
    try:
        yield server, path, path.parent / "paint" / "room.yaml"
    finally:
        server.stop()
