"""The 2-D scaled-prismatic figure model (paper 2.1): links rotate about their
joints in the image plane and change length along their axis. Shared by the
synthetic scenes and the tracker."""
import math
import os
from dataclasses import dataclass

import numpy as np
import yaml

SKELETON_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "skeletons")


@dataclass
class Link:
    name: str
    parent: int  # index, -1 for the root
    attach: tuple  # (along in parent lengths, across in px)
    length: float
    width: float
    angle: float  # rest angle, radians, relative to the parent
    scalable: bool


class Skeleton:
    """Links in parent-before-child order. The state vector is
    [root x, root y, one angle per link (radians, relative), one length scale per scalable link]."""

    def __init__(self, name, links):
        self.name = name
        self.links = links
        self.scalable = [i for i, l in enumerate(links) if l.scalable]

    @classmethod
    def load(cls, path_or_name="full19"):
        path = path_or_name if os.path.exists(str(path_or_name)) else os.path.join(SKELETON_DIR, f"{path_or_name}.yaml")
        with open(path) as f:
            data = yaml.safe_load(f)
        names = [l["name"] for l in data["links"]]
        links = []
        for i, l in enumerate(data["links"]):
            parent = -1 if l.get("parent") is None else names.index(l["parent"])
            if parent >= i:
                raise ValueError(f"{path}: link '{l['name']}' comes before its parent '{l['parent']}'")
            links.append(Link(l["name"], parent, tuple(l.get("attach", (0, 0))), float(l["length"]),
                              float(l["width"]), math.radians(float(l.get("angle", 0))), bool(l.get("scalable"))))
        return cls(data.get("name", os.path.basename(path)), links)

    @property
    def dof(self):
        return 2 + len(self.links) + len(self.scalable)

    def rest_state(self, x=0.0, y=0.0):
        return np.concatenate([[x, y], [l.angle for l in self.links], np.ones(len(self.scalable))])

    def unpack(self, state):
        state = np.asarray(state, dtype=np.float64)
        angles = state[2:2 + len(self.links)]
        scales = np.ones(len(self.links))
        scales[self.scalable] = state[2 + len(self.links):]
        return state[:2], angles, scales

    def forward(self, state):
        """Per link: joint position (2,), absolute direction (radians), scaled length."""
        root, angles, scales = self.unpack(state)
        joints = np.zeros((len(self.links), 2))
        directions = np.zeros(len(self.links))
        lengths = np.array([l.length for l in self.links]) * scales
        for i, l in enumerate(self.links):
            if l.parent < 0:
                joints[i] = root
                directions[i] = angles[i]
            else:
                p = l.parent
                d = np.array([math.cos(directions[p]), math.sin(directions[p])])
                n = np.array([-d[1], d[0]])
                joints[i] = joints[p] + d * lengths[p] * l.attach[0] + n * l.attach[1]
                directions[i] = directions[p] + angles[i]
        return joints, directions, lengths

    def joint_positions(self, state):
        """Every link's start and end point, (links, 2, 2): the points a pose is scored on."""
        joints, directions, lengths = self.forward(state)
        ends = joints + lengths[:, None] * np.stack([np.cos(directions), np.sin(directions)], axis=1)
        return np.stack([joints, ends], axis=1)
