# DAVIS breakdance, the semi-supervised protocol: only the first frame's mask is
# given. Track fits the skeleton to it and then tracks the figure, coupled
# with RegisterBG (paper 2.1): the tracked figure masks the background
# registration, the registered background helps the tracker. The background is
# reconstructed and accumulated into a mosaic. Any DAVIS-format clip runs the
# same by --set of the two paths, the frame range and track.size (the figure's
# height over the skeleton's, about 320 px).
frames: 0-83
nodes:
  plate:
    type: Read
    path: ../../shared/data/davis2016/JPEGImages/480p/breakdance/#####.jpg
  masks:
    type: Read
    path: ../../shared/data/davis2016/Annotations/480p/breakdance/#####.png
    colorspace: raw              # 0 / 255 labels, not colour
  first_mask:
    type: FrameHold              # the protocol gives the first frame's mask only
    image: masks.image
    frame: first
  track:
    type: Track
    image: plate.image
    background: register.prior_background
    init_mask: first_mask.image
    skeleton: full19
    size: 1.3
  register:
    type: RegisterBG
    image: plate.image
    mask: track.matte
    model: auto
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
    figure_model: colour
  refine:                      # the B-spline boundary and the final matte
    type: SplineRefine
    matte: matte_prior.matte   # its outline starts the boundary (measured better than track.matte's: docs/matte.md)
    likelihood: matte_prior.likelihood
  write_matte:
    type: Write
    image: refine.matte
    path: out/breakdance/matte.####.png
  write_coarse_matte:
    type: Write
    image: track.matte
    path: out/breakdance/coarse_matte.####.png
  write_background:
    type: Write
    image: register.background
    path: out/breakdance/background.####.exr
  write_mosaic:
    type: Write
    image: mosaic.mosaic
    path: out/breakdance/mosaic.####.exr
coupled:
  - {nodes: [track, register], iterations: 2}
outputs: [write_matte, write_coarse_matte, write_background, write_mosaic]
