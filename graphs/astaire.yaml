# The paper's experiment, growing node by node. For now: a moving checker
# "figure" composited over a panning checker background and written out.
# (The synthetic dancer clip, segmentation and 3-D compositing replace these
# sources as they land.)
frames: 0-169
nodes:
  background:
    type: CheckerBoard
    size: 40
    color0: [0.04, 0.05, 0.06, 1]
    color1: [0.30, 0.28, 0.25, 1]
    velocity: [-3, 0]            # the camera pans
  figure:
    type: CheckerBoard
    size: 12
    color0: [0.6, 0.1, 0.08, 1]
    color1: [0.9, 0.7, 0.2, 1]
    box: [300, 120, 420, 400]
    velocity: [1.5, 0]
  comp:
    type: Over
    A: figure.image
    B: background.image
  write_exr:
    type: Write
    image: comp.image
    path: out/astaire/comp.####.exr
  write_png:
    type: Write
    image: comp.image
    path: out/astaire/comp.####.png
    preview: out/astaire/comp.mp4
outputs: [write_exr, write_png]
