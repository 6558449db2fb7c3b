"""Classic baselines a matting benchmark runs side by side with swgraph's own nodes.

mog2_stabilised     OpenCV's BackgroundSubtractorMOG2 on frames stabilised into frame 0's coordinates.
grabcut_from_prior  cv2.grabCut seeded from a foreground probability map.
info_flow           cv::alphamat::infoFlow (Aksoy et al., CVPR 2017, information-flow matting).

Frames follow the project's convention: H x W x 3 float32 linear RGB in [0, 1].  OpenCV's classic
algorithms expect 8-bit images, so they get a plain gamma 1/2.2 encoding (an approximation of sRGB that is
close enough for colour models; the exact sRGB curve would change nothing that matters here).

numpy and OpenCV only, except info_flow, which falls back to swgraph's core where cv2 lacks alphamat.
"""
import cv2
import numpy as np

__all__ = ["to_u8", "mog2_stabilised", "grabcut_from_prior", "info_flow", "alphamat_available"]

_GAMMA = 1.0 / 2.2


def to_u8(rgb, bgr=False):
    """H x W x 3 float linear RGB in [0, 1] -> uint8, gamma 1/2.2 (sRGB-ish); uint8 input is returned as is.

    bgr=True swaps the channels to OpenCV's BGR order (uint8 input is then assumed to be RGB as well).
    """
    a = np.asarray(rgb)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"expected an H x W x 3 image, got shape {a.shape}")
    if a.dtype != np.uint8:
        a = np.nan_to_num(a.astype(np.float32), nan=0.0)
        a = (np.power(np.clip(a, 0.0, 1.0), _GAMMA) * 255.0 + 0.5).astype(np.uint8)
    if bgr:
        a = a[..., ::-1]
    return np.ascontiguousarray(a)


# ---------------------------------------------------------------------------------------------- MOG2

def _canvas(shapes, to_frame0, max_side):
    """Translation T (3x3) and canvas size (w, h) holding every frame warped into frame 0's coordinates.

    The box of all warped corners is clipped to frame 0's box grown so that no side exceeds max_side: a
    near-degenerate homography (corners thrown far away) cannot make a huge canvas; what falls outside is
    simply never modelled and counts as background.
    """
    pts = []
    for (h, w), H in zip(shapes, to_frame0):
        c = np.array([[[0, 0]], [[w - 1, 0]], [[w - 1, h - 1]], [[0, h - 1]]], np.float64)
        pts.append(cv2.perspectiveTransform(c, H).reshape(-1, 2))
    pts = np.concatenate(pts)
    pts = pts[np.isfinite(pts).all(axis=1)]
    h0, w0 = shapes[0]
    lo = np.floor(pts.min(axis=0)) if len(pts) else np.zeros(2)
    hi = np.ceil(pts.max(axis=0)) if len(pts) else np.array([w0 - 1.0, h0 - 1.0])
    for k, size in ((0, w0), (1, h0)):
        extra = max(0.0, (max_side - size) / 2.0)      # room on each side of frame 0's extent
        lo[k] = max(lo[k], -np.floor(extra))
        hi[k] = min(hi[k], size - 1 + np.floor(extra))
    T = np.array([[1, 0, -lo[0]], [0, 1, -lo[1]], [0, 0, 1]], np.float64)
    return T, (int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1)


def mog2_stabilised(frames, to_frame0, history=200, var_threshold=16.0, warmup=0, max_canvas_side=None):
    """Foreground masks from OpenCV's MOG2 background subtractor run on a stabilised (frame-0) canvas.

    frames: list of H x W x 3 float32 linear RGB in [0, 1].  to_frame0: list of 3 x 3 homographies, one
    per frame, mapping that frame's pixel coordinates to frame 0's (to_frame0[0] is normally identity).
    history, var_threshold: MOG2's parameters (OpenCV defaults 500 and 16; var_threshold is the squared
    Mahalanobis distance on 8-bit values).  warmup: before the real pass, MOG2 first learns from the
    first `warmup` stabilised frames (0 = pure online).  max_canvas_side: largest canvas side in pixels
    (default 4 x the largest frame side).  Returns a list of H x W bool masks, True = foreground.

    How: every frame is warped (bilinear) into a canvas holding the bounding box of all warped frames,
    encoded to 8 bits with gamma 1/2.2 and fed to MOG2 (detectShadows=False) in order; each canvas mask is
    warped back into its frame (nearest).  Frame pixels that land outside the canvas are background.

    Canvas pixels a frame does not cover are filled with MOG2's current background image, so they confirm
    the model rather than teach it black.  Before any frame, the model is seeded once with a mosaic of
    each canvas pixel's first observation (frame order), so a pixel revealed by the pan starts as
    background instead of staying foreground for ~history/10 frames.  This looks ahead at later frames,
    as any panorama-based background subtraction does; a foreground object sitting where a pixel is first
    seen is then learnt as background and unlearnt only gradually.

    Honest limits: MOG2 learns online, so the first frames are poor (frame 0 is entirely background by
    construction, and the object's first positions ghost for a while); anything that stops moving fades
    into the background after roughly history/10 frames; no morphology or other clean-up is applied.
    """
    frames = list(frames)
    to_frame0 = [np.asarray(H, np.float64) for H in to_frame0]
    if not frames:
        return []
    if len(frames) != len(to_frame0):
        raise ValueError(f"mog2_stabilised: {len(frames)} frames but {len(to_frame0)} homographies")
    for H in to_frame0:
        if H.shape != (3, 3):
            raise ValueError(f"mog2_stabilised: a homography is 3 x 3, got shape {H.shape}")
    imgs = [to_u8(f) for f in frames]
    shapes = [im.shape[:2] for im in imgs]
    if max_canvas_side is None:
        max_canvas_side = 4 * max(max(s) for s in shapes)
    T, size = _canvas(shapes, to_frame0, max_canvas_side)
    Ms = [T @ H for H in to_frame0]

    def stabilise(i):
        im = cv2.warpPerspective(imgs[i], Ms[i], size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        valid = cv2.warpPerspective(np.full(shapes[i], 255, np.uint8), Ms[i], size, flags=cv2.INTER_NEAREST,
                                    borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0
        return im, valid

    # Seed: each canvas pixel's first observation (frames in order).
    seed = np.zeros((size[1], size[0], 3), np.uint8)
    seen = np.zeros((size[1], size[0]), bool)
    for i in range(len(imgs)):
        im, valid = stabilise(i)
        new = valid & ~seen
        seed[new] = im[new]
        seen |= new
        if seen.all():
            break

    mog = cv2.createBackgroundSubtractorMOG2(history=int(history), varThreshold=float(var_threshold),
                                             detectShadows=False)
    mog.apply(seed)

    def feed(i):
        im, valid = stabilise(i)
        bg = mog.getBackgroundImage()
        im[~valid] = bg[~valid]
        return mog.apply(im) == 255, valid     # 255 = foreground (127 would be a shadow: background)

    for i in range(min(int(warmup), len(imgs))):
        feed(i)
    masks = []
    for i in range(len(imgs)):
        fg, valid = feed(i)
        fg = (fg & valid).astype(np.uint8) * 255
        h, w = shapes[i]
        back = cv2.warpPerspective(fg, Ms[i], (w, h), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                                   borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        masks.append(back > 0)
    return masks


# ------------------------------------------------------------------------------------------- GrabCut

_MIN_SAMPLES = 10   # grabCut fits 5-component GMMs per class; fewer samples than that cannot work


def grabcut_from_prior(frame, prior, iterations=5, sure=0.9, margin=None):
    """Binary foreground mask from cv2.grabCut (GC_INIT_WITH_MASK) seeded from a probability map.

    frame: H x W x 3 float linear RGB in [0, 1] (or uint8 RGB); encoded to 8-bit BGR with gamma 1/2.2.
    prior: H x W foreground probability in [0, 1] (NaN counts as 0).  Seeds: prior >= sure -> GC_FGD,
    prior <= 1 - sure -> GC_BGD, otherwise prior >= 0.5 -> GC_PR_FGD, else GC_PR_BGD.  iterations: grabCut
    iterations.  For speed grabCut runs only on the bounding box of pixels with prior > 1 - sure, grown by
    `margin` pixels (default max(20, 10% of the box's larger side)); everything outside is background.
    Returns H x W bool, True = foreground.

    Degenerate priors: no pixel above 1 - sure -> all False.  Fewer than 10 foreground or 10 background
    seeds inside the box (e.g. an all-one prior: no background samples), or grabCut raising -> the
    prior thresholded at 0.5.
    """
    img = to_u8(frame, bgr=True)
    p = np.nan_to_num(np.asarray(prior, np.float32), nan=0.0)
    if p.shape != img.shape[:2]:
        raise ValueError(f"grabcut_from_prior: prior shape {p.shape} does not fit frame shape {img.shape}")
    if not 0.5 < sure <= 1.0:
        raise ValueError(f"grabcut_from_prior: sure must be in (0.5, 1], got {sure}")
    h, w = p.shape
    out = np.zeros((h, w), bool)
    ys, xs = np.nonzero(p > 1.0 - sure)
    if len(ys) == 0:
        return out
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    m = int(margin) if margin is not None else max(20, int(round(0.1 * max(y1 - y0, x1 - x0))))
    y0, y1, x0, x1 = max(0, y0 - m), min(h, y1 + m), max(0, x0 - m), min(w, x1 + m)

    pc = p[y0:y1, x0:x1]
    mask = np.where(pc >= 0.5, cv2.GC_PR_FGD, cv2.GC_PR_BGD).astype(np.uint8)
    mask[pc >= sure] = cv2.GC_FGD
    mask[pc <= 1.0 - sure] = cv2.GC_BGD
    fallback = p >= 0.5
    n_fg = np.count_nonzero((mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD))
    if n_fg < _MIN_SAMPLES or mask.size - n_fg < _MIN_SAMPLES:
        return fallback
    bgd = np.zeros((1, 65), np.float64)
    fgd = np.zeros((1, 65), np.float64)
    try:
        cv2.grabCut(np.ascontiguousarray(img[y0:y1, x0:x1]), mask, None, bgd, fgd, int(iterations),
                    cv2.GC_INIT_WITH_MASK)
    except cv2.error:
        return fallback
    out[y0:y1, x0:x1] = (mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)
    return out


# ---------------------------------------------------------------------------------- information flow

def _info_flow_impl():
    """cv2.alphamat.infoFlow, or the same C++ function through swgraph's core (built against the system
    OpenCV, whose contrib has alphamat), or None."""
    if hasattr(getattr(cv2, "alphamat", None), "infoFlow"):
        return cv2.alphamat.infoFlow
    try:
        from . import _core
    except ImportError:
        return None
    return getattr(_core, "info_flow", None)


def alphamat_available():
    """True if cv::alphamat::infoFlow can be called (from cv2, or from swgraph's core)."""
    return _info_flow_impl() is not None


def info_flow(image, trimap):
    """Alpha matte by cv::alphamat::infoFlow (Aksoy, Aydin & Pollefeys, CVPR 2017).

    image: H x W x 3, uint8 BGR (as cv2.imread gives) used as is, or float linear RGB in [0, 1] (encoded to
    8-bit BGR with gamma 1/2.2).  trimap: H x W uint8, 0 background, 255 foreground, 128 unknown.
    Returns H x W float32 alpha in [0, 1].  Slow: minutes on ~800 px images with a large unknown region.

    Needs an OpenCV built with opencv_contrib's alphamat module, which needs Eigen at build time.  The PyPI
    wheels (opencv-python[-headless] and opencv-contrib-python[-headless], 4.10.0.84 checked) are built
    without Eigen, so their cv2 has no alphamat ('Unavailable' in cv2.getBuildInformation()); without it
    the call goes to swgraph's core, which wraps the same C++ function from the system's OpenCV (Debian's
    libopencv-contrib has alphamat); with neither this raises RuntimeError.
    """
    if not alphamat_available():
        raise RuntimeError(
            f"info_flow needs cv2.alphamat (opencv_contrib's alphamat module), which this cv2 {cv2.__version__} "
            "lacks: the PyPI wheels, opencv-contrib-python-headless included, are built without Eigen, so "
            "alphamat is 'Unavailable' in cv2.getBuildInformation().  Use a cv2 built from source with "
            "opencv_contrib and Eigen.")
    im = np.asarray(image)
    if im.dtype != np.uint8:
        im = to_u8(im, bgr=True)
    if im.ndim != 3 or im.shape[2] != 3:
        raise ValueError(f"info_flow: expected an H x W x 3 image, got shape {im.shape}")
    tm = np.asarray(trimap)
    if tm.shape != im.shape[:2]:
        raise ValueError(f"info_flow: trimap shape {tm.shape} does not fit image shape {im.shape}")
    if tm.dtype != np.uint8:
        raise ValueError(f"info_flow: trimap must be uint8 (0, 128, 255), got {tm.dtype}")
    res = _info_flow_impl()(np.ascontiguousarray(im), np.ascontiguousarray(tm))
    res = np.asarray(res)
    if res.ndim == 3:
        res = res[..., 0]
    alpha = res.astype(np.float32)
    if res.dtype == np.uint8:
        alpha /= 255.0
    return np.clip(alpha, 0.0, 1.0)
