# The paper's experiment on the synthetic dancer clip, growing as nodes land.
# Now: the generated `astaire` clip (170 frames, 854x480, a 19-DOF dancer, a
# panning camera). The user aligns the stick figure at frame 0 (track.pose);
# Track and RegisterBG then run coupled, frame by frame (paper 2.1, steps 1-7):
# the tracked figure masks the background registration, the registered
# background helps the tracker. The background is reconstructed and
# accumulated into a mosaic in frame 0's coordinates, and the dancer is
# spliced onto a new stage with the refined matte. Correct the tracker where it
# slips (`swgraph pose` / `swgraph correct`, see the README). MattePrior and
# SplineRefine refine the coarse matte (paper 2.2). Then the paper's section 3:
# a still of another scene (the synthetic room) is depth-painted, the refined
# figure is brought into frame 0's view through RegisterBG's recovered motion
# (so it moves as the real camera saw it), placed on the room's floor with a
# bump depth, the layers are merged once, and each frame is rendered from a
# moving virtual camera by trifocal transfer, its holes filled by kind; the
# room's pillar occludes the dancer as she passes behind it.
frames: 0-169
nodes:
  plate:
    type: Synth
    preset: astaire
  track:
    type: Track
    image: plate.image
    background: register.prior_background
    skeleton: full19
    # frame 0's pose: every link's start and end point (x0 y0 x1 y1), link by link
    pose: [427.0, 277.49, 427.0, 159.49, 427.0, 159.49, 440.62, 121.88, 403.0, 168.93, 396.37, 229.88, 396.37, 229.88, 367.63, 260.55, 451.0, 168.93, 443.64, 228.64, 443.64, 228.64, 418.48, 268.21, 413.0, 277.49, 383.36, 350.68, 383.36, 350.68, 408.42, 426.65, 441.0, 277.49, 417.63, 353.05, 417.63, 353.05, 362.09, 410.63]
  register:
    type: RegisterBG
    image: plate.image
    mask: track.matte
    model: auto                # picks translation here, frame by frame, by GRIC
  mosaic:
    type: Mosaic
    background: register.background
    to_frame0: register.to_frame0
  matte_prior:                 # paper 2.2, equation 1: the coarse matte x the background difference
    type: MattePrior
    image: plate.image
    coarse: track.matte
    background: register.prior_background
    confidence: track.confidence
    figure_model: colour       # measured better than the paper's constant (docs/matte.md)
  refine:                      # the B-spline boundary and the final matte
    type: SplineRefine
    matte: matte_prior.matte   # its outline starts the boundary (measured better than track.matte's on the DAVIS clips, a little worse on astaire: docs/matte.md)
    likelihood: matte_prior.likelihood
  figure:
    type: Premult
    image: plate.image
    matte: refine.matte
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
  # ---- paper section 3: the dancer spliced into a new, depth-painted scene, seen by a moving camera ----
  new_scene:                   # the still the dancer goes into (the paper used a shot from another film)
    type: Scene3D
    preset: room
  still:                       # one still for every frame (the synthetic one is rendered once)
    type: FrameHold
    image: new_scene.view
  room_depth:                  # its depth, painted: wall, floor, a box, a panel and a pillar (paint/room.yaml)
    type: DepthPaint
    image: still.image
    script: paint/room.yaml
  figure_in_stage:             # the figure in frame 0's view: it moves as the recovered camera motion says
    type: Warp
    image: figure.image
    transform: register.to_frame0
  figure_layer:                # on the room's floor (depth 4.9 at her feet's row), moved 100 px right so
    type: VideoLayer           # that her reach passes behind the pillar (depth 2.4-2.7)
    image: figure_in_stage.image
    translate: [100, 0]
    depth: 4.9
    bump: 0.25
    bump_width: 15
  layers:
    type: LayerMerge
    back: room_depth.layer
    front: figure_layer.layer
  view:                        # a virtual camera: left, then up and in, then back
    type: TrifocalTransfer
    layer: layers.layer
    hidden: layers.hidden
    camera_path: [0, 0, 0, 0, 0, 0, 0,
                  60, -0.5, 0, 0, 0, 0, 0,
                  120, -0.3, -0.3, 0.8, 0, -2, 0,
                  169, 0, 0, 0, 0, 0, 0]
  render:
    type: HoleFill
    image: view.image
    reference: layers.layer
    exposed: view.exposed
  write_render:
    type: Write
    image: render.image
    path: out/astaire/render.####.exr
  write_render_preview:
    type: Write
    image: render.image
    path: out/astaire/render.####.jpg
    preview: out/astaire/render.mp4
  write_room_sides:
    type: Write
    image: room_depth.sides
    path: out/astaire/room_sides.####.jpg
  write_matte:
    type: Write
    image: refine.matte
    path: out/astaire/matte.####.png
  write_coarse_matte:
    type: Write
    image: track.matte
    path: out/astaire/coarse_matte.####.png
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
coupled:
  - {nodes: [track, register], iterations: 2}
outputs: [write_plate, write_matte, write_coarse_matte, write_background, write_mosaic, write_comp, write_preview,
          write_render, write_render_preview, write_room_sides]
