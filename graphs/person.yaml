# A figure matte for any clip of a person, the DAVIS semi-supervised protocol: the first frame's mask is
# all that is given. Run it on your own clip by setting the two paths (the range is the plate's files):
#   swgraph run graphs/person.yaml --set plate.path=/shots/a/####.jpg --set masks.path=/shots/a/mask.####.png
# PoseDetect finds the person on the figure (BlazePose, never a bystander); Track fits the paper's skeleton
# to the first mask and tracks it with the detected keypoints as one more term, coupled with RegisterBG
# (paper 2.1); MattePrior and SplineRefine make the final matte from the capsules, the person's
# segmentation and the registered background (paper 2.2). Method and numbers: docs/person.md.
frames: auto
nodes:
  plate:
    type: Read
    path: ../../shared/data/davis2016/JPEGImages/480p/dance-twirl/#####.jpg
  masks:
    type: Read
    path: ../../shared/data/davis2016/Annotations/480p/dance-twirl/#####.png
    colorspace: raw              # 0 / 255 labels, not colour
  first_mask:
    type: FrameHold              # the protocol gives frame 0's mask only
    image: masks.image
    frame: 0
  pose:
    type: PoseDetect
    image: plate.image
    init_mask: first_mask.image  # the person on this mask is the one followed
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
    mask: track.matte
    model: auto
  mosaic:
    type: Mosaic
    background: register.background
    to_frame0: register.to_frame0
  matte_prior:                   # paper 2.2, equation 1, with the person's segmentation as a second prior
    type: MattePrior
    image: plate.image
    coarse: track.matte
    background: register.prior_background
    confidence: track.confidence
    segmentation: pose.segmentation
    segmentation_confidence: pose.confidence
    figure_model: colour
  refine:                        # the B-spline boundary and the final matte
    type: SplineRefine
    matte: matte_prior.matte
    likelihood: matte_prior.likelihood
  write_matte:                   # the inside of the boundary (measured ahead of the soft matte: docs/person.md)
    type: Write
    image: refine.binary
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
  write_mosaic:                  # not in outputs: a growing mosaic each frame is slow to write
    type: Write
    image: mosaic.mosaic
    path: out/person/mosaic.####.exr
coupled:
  - {nodes: [track, register], iterations: 2}
outputs: [write_matte, write_coarse_matte, write_segmentation]
