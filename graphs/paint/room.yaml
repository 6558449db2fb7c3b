# Depth painting of the synthetic room's still (Scene3D preset room, 854 x 480), as a user would paint it:
# the back wall, the floor as a plane, the box's two faces, the poster panel and the pillar, each a
# polygon traced on the image with a plane through three points of known depth (inverse depth is linear
# on a plane, so three points are exact). Depth in the room's units (the wall is 8 away).
base: 8
ops:
  - {op: region, name: floor, polygon: [[0, 354], [854, 354], [854, 480], [0, 480]]}
  - {op: plane, region: floor, points: [[0.5, 354.5, 7.9974], [853.5, 354.5, 7.9974], [853.5, 479.5, 3.8234]]}
  - {op: region, name: box_left, polygon: [[227, 220], [54, 222], [55, 416], [227, 441]]}
  - {op: plane, region: box_left, points: [[54.5, 222.5, 5.1913], [227.5, 220.5, 4.5436], [227.5, 441.5, 4.5436]]}
  - {op: region, name: box_right, polygon: [[228, 220], [228, 440], [343, 409], [344, 223]]}
  - {op: plane, region: box_right, points: [[228.5, 220.5, 4.5451], [344.5, 223.5, 5.4078], [344.5, 408.5, 5.4078]]}
  - {op: region, name: panel, polygon: [[691, 124], [692, 432], [750, 410], [750, 138]]}
  - {op: plane, region: panel, points: [[691.5, 124.5, 4.7399], [749.5, 137.5, 5.3565], [750.5, 410.5, 5.3685]]}
  - {op: region, name: pillar_front, polygon: [[544, 0], [544, 480], [681, 480], [681, 0]]}
  - {op: plane, region: pillar_front, points: [[544.5, 0.5, 2.4922], [680.5, 0.5, 2.3698], [680.5, 479.5, 2.3698]]}
  - {op: region, name: pillar_side, polygon: [[681, 0], [681, 480], [691, 480], [691, 0]]}
  - {op: plane, region: pillar_side, points: [[681.5, 0.5, 2.3799], [690.5, 0.5, 2.6868], [690.5, 479.5, 2.6868]]}
