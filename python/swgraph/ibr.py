"""Decoding TrifocalTransfer's `geometry` output (its layout is declared once, in nodes/trifocal_transfer.cpp)."""
import numpy as np

MODELS = {0: "depth", 1: "fundamental", 2: "homography"}
FOCAL_SOURCES = {0: "given", 1: "estimated", 2: "default"}


def decode_geometry(values):
    """The pair a TrifocalTransfer used, as a dict: model, focal (px) and where it came from, the GRIC of F
    and H (-1: not fitted), the residual noise, samples and inliers, F (3x3), the second view's R (3x3),
    t and centre, and the plane (normal, distance; 0: at infinity) of the homography model."""
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (33,):
        raise ValueError(f"a TrifocalTransfer geometry is 33 numbers, got {v.size}")
    R, t = v[17:26].reshape(3, 3), v[26:29]
    return {"model": MODELS[int(v[0])], "focal": float(v[1]), "focal_source": FOCAL_SOURCES[int(v[2])],
            "gric_f": float(v[3]), "gric_h": float(v[4]), "sigma": float(v[5]), "samples": int(v[6]),
            "inliers": int(v[7]), "F": v[8:17].reshape(3, 3), "R": R, "t": t, "centre": -R.T @ t,
            "plane_normal": v[29:32], "plane_distance": float(v[32])}
