# The paper's experiment on the synthetic dancer clip, growing as nodes land.
# Now: the generated `astaire` clip (170 frames, 854x480, a 19-DOF dancer, a
# panning camera); its background registered and reconstructed by RegisterBG
# (masked by the ground-truth matte until Track lands and is coupled with it)
# and accumulated into a mosaic in frame 0's coordinates;
# and the dancer spliced onto a new stage with that matte. The segmentation
# nodes (Track, MattePrior, SplineRefine) will replace the ground-truth matte,
# and the 3-D compositing nodes the flat stage.
frames: 0-169
nodes:
  plate:
    type: Synth
    preset: astaire
  register:
    type: RegisterBG
    image: plate.image
    mask: plate.alpha
    model: auto                # picks translation here, frame by frame, by GRIC
  mosaic:
    type: Mosaic
    background: register.background
    to_frame0: register.to_frame0
  figure:                      # ground-truth matte for now
    type: Premult
    image: plate.image
    matte: plate.alpha
  stage:
    type: CheckerBoard
    size: 60
    color0: [0.05, 0.06, 0.09, 1]
    color1: [0.16, 0.14, 0.12, 1]
    velocity: [-1.6, 0]        # moves with the plate's camera pan
  comp:
    type: Over
    A: figure.image
    B: stage.image
  write_plate:
    type: Write
    image: plate.image
    path: out/astaire/plate.####.png
  write_background:
    type: Write
    image: register.background
    path: out/astaire/background.####.exr
  write_mosaic:
    type: Write
    image: mosaic.mosaic
    path: out/astaire/mosaic.####.exr
  write_comp:
    type: Write
    image: comp.image
    path: out/astaire/comp.####.exr
  write_preview:
    type: Write
    image: comp.image
    path: out/astaire/comp.####.jpg
    preview: out/astaire/comp.mp4
outputs: [write_plate, write_background, write_mosaic, write_comp, write_preview]
