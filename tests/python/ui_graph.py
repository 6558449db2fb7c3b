"""The viewer tests' graph: eight frames of the synthetic astaire clip, Track coupled with RegisterBG from
the demo's frame-0 pose, the coarse matte written."""
import re
import os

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
