# BlazePose's landmarks (PoseDetect.keypoints) on upper_body's points, for Track's keypoint term; the same
# points as full19.blazepose.yaml (which says how a map reads) without the legs and the pelvis.
model: blazepose
landmarks: 33
points:
  - {name: neck,       link: torso,       at: 0.92, landmarks: [11, 12]}  # between the shoulders
  - {name: head,       link: head,        at: 0.6, landmarks: [7, 8]}
  - {name: l_shoulder, link: l_upper_arm, at: 0,   landmarks: [12], mirror: r_shoulder, group: arms}
  - {name: l_elbow,    link: l_upper_arm, at: 1,   landmarks: [14], mirror: r_elbow,    group: arms}
  - {name: l_wrist,    link: l_forearm,   at: 1,   landmarks: [16], mirror: r_wrist,    group: arms}
  - {name: r_shoulder, link: r_upper_arm, at: 0,   landmarks: [11], mirror: l_shoulder, group: arms}
  - {name: r_elbow,    link: r_upper_arm, at: 1,   landmarks: [13], mirror: l_elbow,    group: arms}
  - {name: r_wrist,    link: r_forearm,   at: 1,   landmarks: [15], mirror: l_wrist,    group: arms}
