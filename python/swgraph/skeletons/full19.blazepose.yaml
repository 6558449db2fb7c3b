# BlazePose's landmarks (PoseDetect.keypoints, python/swgraph/posedetect.py: LANDMARKS) on full19's points,
# for Track's keypoint term. A point is the mean of its landmarks, at `at` along its link (0: the link's
# joint, 1: its end). full19's l_ links are on the image's left when the figure faces the camera, so they
# take the person's right side's landmarks; each mirrored pair trades places where the person turns round
# (a group's points swap together).
model: blazepose
landmarks: 33
points:
  - {name: pelvis,     link: torso,       at: 0,   landmarks: [23, 24]}
  - {name: neck,       link: torso,       at: 0.92, landmarks: [11, 12]}  # between the shoulders
  - {name: head,       link: head,        at: 0.6, landmarks: [7, 8]}
  - {name: l_shoulder, link: l_upper_arm, at: 0,   landmarks: [12], mirror: r_shoulder, group: arms}
  - {name: l_elbow,    link: l_upper_arm, at: 1,   landmarks: [14], mirror: r_elbow,    group: arms}
  - {name: l_wrist,    link: l_forearm,   at: 1,   landmarks: [16], mirror: r_wrist,    group: arms}
  - {name: r_shoulder, link: r_upper_arm, at: 0,   landmarks: [11], mirror: l_shoulder, group: arms}
  - {name: r_elbow,    link: r_upper_arm, at: 1,   landmarks: [13], mirror: l_elbow,    group: arms}
  - {name: r_wrist,    link: r_forearm,   at: 1,   landmarks: [15], mirror: l_wrist,    group: arms}
  - {name: l_hip,      link: l_thigh,     at: 0,   landmarks: [24], mirror: r_hip,      group: legs}
  - {name: l_knee,     link: l_thigh,     at: 1,   landmarks: [26], mirror: r_knee,     group: legs}
  - {name: l_ankle,    link: l_shin,      at: 1,   landmarks: [28], mirror: r_ankle,    group: legs}
  - {name: r_hip,      link: r_thigh,     at: 0,   landmarks: [23], mirror: l_hip,      group: legs}
  - {name: r_knee,     link: r_thigh,     at: 1,   landmarks: [25], mirror: l_knee,     group: legs}
  - {name: r_ankle,    link: r_shin,      at: 1,   landmarks: [27], mirror: l_ankle,    group: legs}
