# The upper body of full19: torso, head and arms (6 links, 13 degrees of
# freedom), for a figure framed from the waist up.
name: upper_body
links:
  - {name: torso,     parent: null,      attach: [0, 0],     length: 118, width: 50, angle: -90, scalable: true}
  - {name: head,      parent: torso,     attach: [1.0, 0],   length: 40,  width: 32, angle: 0,   scalable: false}
  - {name: l_upper_arm, parent: torso,   attach: [0.92, -24], length: 62, width: 20, angle: 165, scalable: true}
  - {name: l_forearm, parent: l_upper_arm, attach: [1.0, 0], length: 58,  width: 16, angle: 10,  scalable: true}
  - {name: r_upper_arm, parent: torso,   attach: [0.92, 24], length: 62,  width: 20, angle: -165, scalable: true}
  - {name: r_forearm, parent: r_upper_arm, attach: [1.0, 0], length: 58,  width: 16, angle: -10, scalable: true}
