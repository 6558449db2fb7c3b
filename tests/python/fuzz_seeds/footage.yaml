# The compute fuzz's third seed: a user's footage (PNG frames and mattes, one matte missing, that fuzz_run.py
# writes beside the mutants), a still painted with depth, the figure as a layer in front of it, written out.
frames: 0-3
nodes:
  plate: {type: Read, path: ../footage/plate.####.png}
  matte: {type: Read, path: ../footage/matte.####.png, colorspace: raw, missing: black}
  still: {type: FrameHold, image: plate.image, frame: 0}
  depth:
    type: DepthPaint
    image: still.image
    script_text: |
      base: 8
      ops:
        - {op: region, name: floor, polygon: [[0, 30], [64, 30], [64, 48], [0, 48]]}
        - {op: plane, region: floor, points: [[0.5, 30.5, 8], [63.5, 30.5, 8], [63.5, 47.5, 4]]}
  figure: {type: Premult, image: plate.image, matte: matte.image}
  layer: {type: VideoLayer, image: figure.image, depth: 3, bump: 0.2, bump_width: 4}
  merge: {type: LayerMerge, back: depth.layer, front: layer.layer}
  w: {type: Write, image: merge.layer, path: out/merge.####.exr}
  w_plate: {type: Write, image: plate.image, path: out/plate.####.jpg}
  w_sides: {type: Write, image: depth.sides, path: out/sides.####.png}
outputs: [w, w_plate, w_sides]
