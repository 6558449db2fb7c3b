"""Loaders for the real test data in ../shared/data (layout and terms: ../shared/data/README.md).

Images come back as float32 RGB in [0, 1] (H x W x 3); masks as bool H x W.  Each loader takes the
dataset's own folder (e.g. shared_data_path() + "/davis2016") and raises FileNotFoundError naming the
first missing path.  The data is never copied into the project.
"""
import os
import re
from dataclasses import dataclass, field
from typing import Dict, List, NamedTuple

import cv2
import numpy as np

__all__ = ["SHARED_DATA", "shared_data_path", "DavisSequence", "load_davis", "Middlebury", "load_middlebury",
           "Graf", "load_graf", "AlphaMatting", "alphamatting_indices", "load_alphamatting"]


def _is_repo_root(path):
    return os.path.isdir(os.path.join(path, "python", "swgraph"))


def shared_data_path(repo_root=None):
    """The real test data's folder as an absolute path, or None when it is absent: $SWGRAPH_DATA where it is
    set, else the repository's ../shared/data.

    Without repo_root, the repository root is looked for above this module (the venv lies inside the
    checkout) and then above the current directory: the first folder holding python/swgraph.
    """
    if repo_root is None and os.environ.get("SWGRAPH_DATA"):
        p = os.path.abspath(os.environ["SWGRAPH_DATA"])
        return p if os.path.isdir(p) else None
    if repo_root is not None:
        roots = [repo_root]
    else:
        roots = []
        for start in (os.path.dirname(os.path.abspath(__file__)), os.getcwd()):
            d = start
            while True:
                if _is_repo_root(d):
                    roots.append(d)
                    break
                parent = os.path.dirname(d)
                if parent == d:
                    break
                d = parent
    for root in roots:
        p = os.path.normpath(os.path.join(os.path.abspath(root), "..", "shared", "data"))
        if os.path.isdir(p):
            return p
    return None


SHARED_DATA = shared_data_path()
"""../shared/data from the repository root at import time, or None when absent."""


def _need(path, what=None):
    if not os.path.exists(path):
        raise FileNotFoundError(f"{what or 'data'} not found: {path}")
    return path


def _imread(path, flags=cv2.IMREAD_UNCHANGED):
    _need(path, "image")
    img = cv2.imread(path, flags)
    if img is None:
        raise ValueError(f"cannot decode image {path}")
    return img


def _rgb(path):
    """8-bit colour image as float32 RGB in [0, 1]."""
    img = _imread(path, cv2.IMREAD_COLOR)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0


def _grey8(path):
    """A one-channel 8-bit image, also when stored as RGB with equal channels (alphamatting's GT, trimaps)."""
    img = _imread(path)
    if img.ndim == 3:
        if not all(np.array_equal(img[..., 0], img[..., c]) for c in range(1, img.shape[2])):
            raise ValueError(f"{path}: expected one channel (or equal channels), got {img.shape[2]} differing")
        img = img[..., 0]
    if img.dtype != np.uint8:
        raise ValueError(f"{path}: expected 8-bit values, got {img.dtype}")
    return img


# ----------------------------------------------------------------------------------------------- DAVIS

@dataclass
class DavisSequence:
    """One DAVIS sequence: frame and annotation paths (sorted, one annotation per frame)."""
    name: str
    frames: List[str]
    annotations: List[str]

    def __len__(self):
        return len(self.frames)

    def image(self, i):
        """Frame i as float32 RGB in [0, 1]."""
        return _rgb(self.frames[i])

    def mask(self, i):
        """Annotation i as a bool mask (the PNGs hold 0 / 255; any non-zero pixel is foreground)."""
        return _grey8(self.annotations[i]) > 0

    def masks(self):
        return [self.mask(i) for i in range(len(self))]


def load_davis(root, sequence, resolution="480p"):
    """root/JPEGImages/<res>/<seq>/NNNNN.jpg and root/Annotations/<res>/<seq>/NNNNN.png as a DavisSequence.

    ValueError if the frames and annotations do not pair up by name.
    """
    fdir = _need(os.path.join(root, "JPEGImages", resolution, sequence), "DAVIS frame folder")
    adir = _need(os.path.join(root, "Annotations", resolution, sequence), "DAVIS annotation folder")
    frames = sorted(f for f in os.listdir(fdir) if f.lower().endswith(".jpg"))
    annots = sorted(f for f in os.listdir(adir) if f.lower().endswith(".png"))
    stems = [os.path.splitext(f)[0] for f in frames]
    if not frames:
        raise FileNotFoundError(f"DAVIS frames not found: no .jpg in {fdir}")
    if stems != [os.path.splitext(f)[0] for f in annots]:
        raise ValueError(f"DAVIS {sequence}: {len(frames)} frames in {fdir} and {len(annots)} annotations in "
                         f"{adir} do not pair up by name")
    return DavisSequence(sequence, [os.path.join(fdir, f) for f in frames], [os.path.join(adir, f) for f in annots])


# ------------------------------------------------------------------------------------------ Middlebury

@dataclass
class Middlebury:
    """Middlebury Cones: views[k] is im<k> (float32 RGB in [0, 1]), k = 0..8, equally spaced along x.

    disp[r] (r = 2, 6) is the ground-truth disparity of im<r> in px (stored value / 4) for the im2-im6
    baseline, float32 with NaN where unknown (stored 0); valid[r] is the bool mask of known pixels.
    """
    views: List[np.ndarray]
    disp: Dict[int, np.ndarray] = field(default_factory=dict)
    valid: Dict[int, np.ndarray] = field(default_factory=dict)

    def disparity_to(self, k, ref=2):
        """Disparity from view ref to view k, disp[ref] * (k - ref) / 4 px (NaN where unknown).

        Views run left to right, so the pixel at x in view ref is seen at x - disparity_to(k, ref) in view k.
        """
        return self.disp[ref] * np.float32((k - ref) / 4.0)


def load_middlebury(root):
    """root/im0.ppm .. im8.ppm and root/disp2.pgm, disp6.pgm as a Middlebury."""
    _need(root, "Middlebury folder")
    views = [_rgb(os.path.join(root, f"im{k}.ppm")) for k in range(9)]
    disp, valid = {}, {}
    for r in (2, 6):
        raw = _grey8(os.path.join(root, f"disp{r}.pgm"))
        valid[r] = raw > 0
        d = raw.astype(np.float32) / 4.0
        d[~valid[r]] = np.nan
        disp[r] = d
    return Middlebury(views, disp, valid)


# ----------------------------------------------------------------------------------------------- graf

class Graf(NamedTuple):
    """Oxford Graffiti 1 and 3 (float32 RGB in [0, 1]) and H13, the 3 x 3 homography taking graf1 to graf3."""
    img1: np.ndarray
    img3: np.ndarray
    H13: np.ndarray


def load_graf(root):
    """root/graf1.png, root/graf3.png and H13 (float64) from root/H1to3p.xml (OpenCV FileStorage, key H13)."""
    xml = _need(os.path.join(root, "H1to3p.xml"), "graf homography")
    img1 = _rgb(os.path.join(root, "graf1.png"))
    img3 = _rgb(os.path.join(root, "graf3.png"))
    fs = cv2.FileStorage(xml, cv2.FILE_STORAGE_READ)
    try:
        H = fs.getNode("H13").mat()
    finally:
        fs.release()
    if H is None or H.shape != (3, 3):
        raise ValueError(f"{xml}: no 3 x 3 matrix under key H13")
    return Graf(img1, img3, H.astype(np.float64))


# --------------------------------------------------------------------------------------- alphamatting

class AlphaMatting(NamedTuple):
    """An alphamatting.com training image (float32 RGB in [0, 1]), its GT alpha (float32 in [0, 1]) and
    a trimap as float32 in {0, 0.5, 1}: 0 background, 0.5 unknown, 1 foreground (stored 0 / 128 / 255)."""
    image: np.ndarray
    alpha: np.ndarray
    trimap: np.ndarray

    @property
    def unknown(self):
        """The trimap's unknown region (bool), where SAD and MSE are measured."""
        return self.trimap == 0.5


def alphamatting_indices(root):
    """The image numbers present in root/gt_training_lowres (GTnn.png), sorted."""
    d = _need(os.path.join(root, "gt_training_lowres"), "alphamatting GT folder")
    return sorted(int(m.group(1)) for m in (re.fullmatch(r"GT(\d+)\.png", f) for f in os.listdir(d)) if m)


def load_alphamatting(root, index, trimap=1):
    """Image number `index` (GTnn.png) with trimap 1 or 2 from the low-res training set as an AlphaMatting.

    ValueError if the trimap holds values other than 0, 128, 255 or its size differs from the image's.
    """
    if trimap not in (1, 2):
        raise ValueError(f"alphamatting: trimap is 1 or 2, got {trimap!r}")
    name = f"GT{int(index):02d}.png"
    image = _rgb(os.path.join(root, "input_training_lowres", name))
    alpha = _grey8(os.path.join(root, "gt_training_lowres", name)).astype(np.float32) / 255.0
    tpath = os.path.join(root, "trimap_training_lowres", f"Trimap{trimap}", name)
    raw = _grey8(tpath)
    bad = ~np.isin(raw, (0, 128, 255))
    if bad.any():
        raise ValueError(f"{tpath}: trimap values are 0, 128, 255; found {sorted(np.unique(raw[bad]))[:5]}")
    if raw.shape != image.shape[:2] or alpha.shape != image.shape[:2]:
        raise ValueError(f"alphamatting {name}: image {image.shape[:2]}, alpha {alpha.shape}, trimap {raw.shape} "
                         "differ in size")
    tri = np.select([raw == 255, raw == 128], [1.0, 0.5], 0.0).astype(np.float32)
    return AlphaMatting(image, alpha, tri)
