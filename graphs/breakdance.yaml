# DAVIS breakdance: the background registered with the annotations standing in for
# the figure's matte until Track lands, reconstructed, and accumulated into a
# mosaic. Any DAVIS-format clip runs the same by --set of the two paths and
# the frame range.
frames: 0-83
nodes:
  plate:
    type: Read
    path: ../../shared/data/davis2016/JPEGImages/480p/breakdance/#####.jpg
  masks:
    type: Read
    path: ../../shared/data/davis2016/Annotations/480p/breakdance/#####.png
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
    path: out/breakdance/background.####.exr
  write_mosaic:
    type: Write
    image: mosaic.mosaic
    path: out/breakdance/mosaic.####.exr
outputs: [write_background, write_mosaic]
