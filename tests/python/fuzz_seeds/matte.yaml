# The compute fuzz's seed: small frames through Track, the registration, mosaic, matte and compositing nodes.
frames: 0-3
nodes:
  bg: {type: CheckerBoard, width: 64, height: 48, size: 8, velocity: [1, 0]}
  fg: {type: CheckerBoard, width: 64, height: 48, size: 4, velocity: [0, 1]}
  hold: {type: FrameHold, image: fg.image, frame: 1}
  comp: {type: Over, A: hold.image, B: bg.image, mix: 0.5}
  register:
    type: RegisterBG
    image: bg.image
    model: auto
    persistence: {default: 8, 2: 1}
  mosaic: {type: Mosaic, background: register.background, to_frame0: register.to_frame0}
  warp: {type: Warp, image: comp.image, transform: register.transform}
  carry:
    type: Propagate
    image: comp.image
    previous_image: {from: comp.image, offset: -1}
    matte: {from: refine.region, offset: -1}
    init: hold.image
  motion:
    type: Motion
    image: comp.image
    previous_image: {from: comp.image, offset: -1}
    background_motion: register.transform
    region: carry.matte
  prior:
    type: MattePrior
    image: comp.image
    coarse: hold.image
    background: register.prior_background
    carried: carry.matte
    motion: motion.residual
  refine: {type: SplineRefine, matte: prior.matte, likelihood: prior.likelihood, carried: carry.matte, open: 1}
  mask: {type: CheckerBoard, width: 64, height: 48, size: 64, box: [24, 8, 40, 44], color0: [0, 0, 0, 1], color1: [0, 0, 0, 1]}
  first_mask: {type: FrameHold, image: mask.image, frame: 0}
  track: {type: Track, image: comp.image, init_mask: first_mask.image, background: register.prior_background}
  w0: {type: Write, image: track.matte, path: out/t.####.png}
  w1: {type: Write, image: warp.image, path: out/w.####.exr}
  w2: {type: Write, image: refine.region, path: out/m.####.png}
  w3: {type: Write, image: mosaic.mosaic, path: out/mos.####.exr}
outputs: [w0, w1, w2, w3]
