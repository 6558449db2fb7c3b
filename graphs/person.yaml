# A figure matte for any clip of a person, the DAVIS semi-supervised protocol: the first frame's mask is
# all that is given. Run it on your own clip by setting the two paths (the range is the plate's files):
#   swgraph run graphs/person.yaml --set plate.path=/shots/a/####.jpg --set masks.path=/shots/a/mask.####.png
# PoseDetect finds the person on the figure (BlazePose, never a bystander); Track fits the paper's skeleton
# to the first mask and tracks it with the detected keypoints as one more term, coupled with RegisterBG
# (paper 2.1); MattePrior and SplineRefine make the final matte from the capsules, the person's
# segmentation, the previous frame's matte carried by optical flow, the registered background and each
# pixel's motion unlike the background's (paper 2.2). Method and numbers: docs/person.md.
frames: auto
nodes:
  plate:
    type: Read
    path: ../../shared/data/davis2016/JPEGImages/480p/dance-twirl/#####.jpg
    missing: nearest             # a hole in the sequence is the nearest frame, flagged (a damaged file: the one before)
  masks:
    type: Read
    path: ../../shared/data/davis2016/Annotations/480p/dance-twirl/#####.png
    colorspace: raw              # 0 / 255 labels, not colour
  keys:                          # mattes the user painted (keys/person/00042.png: frame 42), where any
    type: Read
    path: keys/person/#####.png
    colorspace: raw
    missing: black               # a frame without a key file has none
  first_frame:                   # the frame the mask belongs to: the figure's colours there
    type: FrameHold
    image: plate.image
    frame: first
  first_mask:
    type: FrameHold              # the protocol gives the first frame's mask only
    image: masks.image
    frame: first
  pose:
    type: PoseDetect
    image: plate.image
    init_mask: first_mask.image  # the person on this mask is the one followed
    figure: carry.matte          # searched where the final matte, carried by the flow, puts the figure
  track:
    type: Track
    image: plate.image
    background: register.prior_background
    init_mask: first_mask.image
    keypoints: pose.keypoints
    skeleton: full19             # size: auto (from the keypoints, else the mask)
  register:
    type: RegisterBG
    image: plate.image
    mask: figure.image           # kept out of the background: what any figure estimate says is the figure
    model: auto
  figure_now:                    # the capsules and the person's segmentation at this frame
    type: Over
    A: pose.segmentation
    B: track.matte
  figure:                        # and the final matte of the frame before, carried into this one
    type: Over
    A: carry.matte
    B: figure_now.image
  mosaic:
    type: Mosaic
    background: register.background
    to_frame0: register.to_frame0
  carry:                         # the previous frame's final matte carried into this frame by optical flow
    type: Propagate
    image: plate.image
    previous_image: {from: plate.image, offset: -1}
    matte: {from: refine.region, offset: -1}
    init: first_mask.image
    preset: medium               # fast: J 0.720 against 0.779 on breakdance (docs/person.md)
  motion:                        # how far each pixel moved unlike the background
    type: Motion
    image: plate.image
    previous_image: {from: plate.image, offset: -1}
    background_motion: register.transform
    flow: carry.flow             # the flow the matte was carried along, not a second one
    region: carry.matte
  matte_prior:                   # paper 2.2, equation 1, with the segmentation and the carried matte as priors
    type: MattePrior
    image: plate.image
    coarse: track.matte
    background: register.prior_background
    confidence: track.confidence
    segmentation: pose.segmentation
    segmentation_confidence: pose.confidence
    carried: carry.matte
    motion: motion.residual
    reference: first_frame.image
    reference_matte: first_mask.image
    figure_model: colour
    space: encoded
    noise_model: length
  refine:                        # the B-spline boundary and the final matte
    type: SplineRefine
    matte: matte_prior.matte
    likelihood: matte_prior.likelihood
    key: keys.image              # a painted key is the matte at its frame, carried on from there
    carried: carry.matte
    support: figure_now.image    # a region carried on that neither the capsules nor the segmentation touch: a leak
    image: plate.image
    background: register.prior_background
    open: 2                      # px of a 480-line frame: specks and slivers of the pixel-wise matte removed
    close: 4                     # px of a 480-line frame: its cracks filled
    edge: 2                      # px of a 480-line frame: the edge where the figure covers half a pixel
    reference_height: 480        # open, close and edge scale with the footage (docs/person.md)
  write_matte:                   # the cleaned matte: ahead of the spline's inside in J and F (docs/person-bench.md)
    type: Write
    image: refine.region
    path: out/person/matte.####.png
  write_coarse_matte:
    type: Write
    image: track.matte
    path: out/person/coarse_matte.####.png
  write_segmentation:
    type: Write
    image: pose.segmentation
    path: out/person/segmentation.####.png
  write_background:              # not in outputs: add it there to write each frame's background (EXR)
    type: Write
    image: register.background
    path: out/person/background.####.exr
  write_mosaic:                  # not in outputs: add it to write the mosaic at the run's last frame
    type: Write
    image: mosaic.mosaic
    path: out/person/mosaic.####.exr
coupled:
  - {nodes: [track, figure_now, figure, register], iterations: 2}   # run in this order each pass
outputs: [write_matte, write_coarse_matte, write_segmentation]
