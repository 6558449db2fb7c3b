# DAVIS car-shadow (40 frames, a panning camera over a static street): the
# background registered with the annotations as masks (no Track: the car is not
# a figure), reconstructed, and accumulated into a mosaic. Any DAVIS-format clip
# runs the same by --set of the two paths and the frame range.
frames: 0-39
nodes:
  plate:
    type: Read
    path: ../../shared/data/davis2016/JPEGImages/480p/car-shadow/#####.jpg
  masks:
    type: Read
    path: ../../shared/data/davis2016/Annotations/480p/car-shadow/#####.png
    colorspace: raw              # 0 / 255 labels, not colour
  register:
    type: RegisterBG
    image: plate.image
    mask: masks.image
    model: auto
  mosaic:
    type: Mosaic
    background: register.background
    to_frame0: register.to_frame0
  write_background:
    type: Write
    image: register.background
    path: out/car-shadow/background.####.exr
  write_mosaic:
    type: Write
    image: mosaic.mosaic
    path: out/car-shadow/mosaic.####.exr
outputs: [write_background, write_mosaic]
