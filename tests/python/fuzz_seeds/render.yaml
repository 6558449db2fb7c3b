# The compute fuzz's second seed: a small synthetic room, its layers merged, rendered from a moving camera.
frames: 0-2
nodes:
  scene: {type: Scene3D, preset: room, width: 64, height: 48}
  merge: {type: LayerMerge, back: scene.layer0, front: scene.layer1}
  render:
    type: TrifocalTransfer
    layer: merge.layer
    hidden: merge.hidden
    camera_path: [0, -0.2, 0, 0, 0, 0, 0, 2, 0.2, 0, 0, 0, 0, 0]
  fill: {type: HoleFill, image: render.image, exposed: render.exposed, reference: merge.layer}
  w: {type: Write, image: fill.image, path: out/v.####.png}
outputs: [w]
