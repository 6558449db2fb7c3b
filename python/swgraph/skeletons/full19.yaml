# The paper's 2-D scaled-prismatic figure: 10 links, 19 degrees of freedom
# (root position 2 + one angle per link 10 + a length scale for the 7 links
# that foreshorten most). A link rotates about its joint in the image plane
# and changes length along its axis; its template is width x length.
#   attach: [along, across]  where the joint sits in the parent's frame:
#           along in units of the parent's (scaled) length, across in px
#   angle:  rest angle in degrees relative to the parent (the root's is absolute;
#           image y points down, so -90 points up)
name: full19
links:
  - {name: torso,     parent: null,      attach: [0, 0],     length: 118, width: 50, angle: -90, scalable: true}
  - {name: head,      parent: torso,     attach: [1.0, 0],   length: 40,  width: 32, angle: 0,   scalable: false}
  - {name: l_upper_arm, parent: torso,   attach: [0.92, -24], length: 62, width: 20, angle: 165, scalable: true}
  - {name: l_forearm, parent: l_upper_arm, attach: [1.0, 0], length: 58,  width: 16, angle: 10,  scalable: true}
  - {name: r_upper_arm, parent: torso,   attach: [0.92, 24], length: 62,  width: 20, angle: -165, scalable: true}
  - {name: r_forearm, parent: r_upper_arm, attach: [1.0, 0], length: 58,  width: 16, angle: -10, scalable: true}
  - {name: l_thigh,   parent: torso,     attach: [0.0, -14], length: 82,  width: 26, angle: 172, scalable: true}
  - {name: l_shin,    parent: l_thigh,   attach: [1.0, 0],   length: 80,  width: 20, angle: 0,   scalable: false}
  - {name: r_thigh,   parent: torso,     attach: [0.0, 14],  length: 82,  width: 26, angle: -172, scalable: true}
  - {name: r_shin,    parent: r_thigh,   attach: [1.0, 0],   length: 80,  width: 20, angle: 0,   scalable: false}
