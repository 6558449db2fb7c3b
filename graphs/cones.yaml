# Middlebury cones (../shared/data/middlebury-cones): one real view (im2) and its ground-truth disparity to
# im6 as the pair; TrifocalTransfer measures the pair's geometry from the disparity (F, the second camera
# one baseline to the right) and renders the scene from the positions of all nine views, frame k at
# (k - 2) / 4 of the baseline (frames 3-6 lie between the pair, 0-1 and 7-8 beyond it); HoleFill fills
# the holes. Any rectified stereo pair runs the same by --set of the two paths.
frames: 0-8
nodes:
  view2:
    type: Read
    path: ../../shared/data/middlebury-cones/im2.ppm
  disparity:
    type: Read
    path: ../../shared/data/middlebury-cones/disp2.pgm
    colorspace: raw              # disparity x 4 in 8 bits (0: unknown), not colour
  render:
    type: TrifocalTransfer
    layer: view2.image
    correspondence: disparity.image
    correspondence_kind: disparity
    disparity_scale: 63.75       # 255 / 4: px per unit of the 8-bit map read as 0..1
    camera_path: [0, -0.5, 0, 0, 0, 0, 0,
                  8, 1.5, 0, 0, 0, 0, 0]
  fill:
    type: HoleFill
    image: render.image
    reference: view2.image
  write:
    type: Write
    image: fill.image
    path: out/cones/view.#.png
outputs: [write]
