"""Accuracy metrics for the protocols used with the real test data (see ../shared/data/README.md).

Segmentation (DAVIS): jaccard, boundary_f, j_and_f.  Matting: sad, mse.  Registration: corner_error.
Pose: joint_error, pck.  Images: psnr, ssim.  Transfer: transfer_error, dense_transfer_psnr.

numpy and OpenCV only; every function is vectorised and works on float64 internally.
"""
import math

import cv2
import numpy as np

__all__ = ["jaccard", "seg2bmap", "boundary_f", "j_and_f", "sad", "mse", "corner_error", "joint_error", "pck",
           "psnr", "ssim", "transfer_error", "dense_transfer_psnr"]


def _same_shape(a, b, what):
    if a.shape != b.shape:
        raise ValueError(f"{what}: shapes differ, {a.shape} vs {b.shape}")


def _masks(pred, gt, what):
    pred, gt = np.asarray(pred), np.asarray(gt)
    _same_shape(pred, gt, what)
    if pred.ndim != 2:
        raise ValueError(f"{what}: masks are H x W, got shape {pred.shape}")
    return pred.astype(bool), gt.astype(bool)


def _region(region, shape, what):
    """A bool mask of `shape` (H x W masks also select every channel of H x W x C data)."""
    if region is None:
        return np.ones(shape, dtype=bool)
    region = np.asarray(region).astype(bool)
    if region.shape == shape:
        return region
    if region.shape == shape[:2] and len(shape) == 3:
        return np.broadcast_to(region[..., None], shape)
    raise ValueError(f"{what}: mask shape {region.shape} does not fit data of shape {shape}")


def jaccard(pred, gt):
    """Region similarity J = |pred & gt| / |pred | gt| of two H x W masks; 1.0 when both are empty (DAVIS)."""
    pred, gt = _masks(pred, gt, "jaccard")
    union = np.count_nonzero(pred | gt)
    if union == 0:
        return 1.0
    return np.count_nonzero(pred & gt) / union


def seg2bmap(mask):
    """DAVIS boundary map: a pixel is boundary if it differs from its right, bottom or bottom-right neighbour.

    As in DAVIS's seg2bmap (masks of the same size, no resize): outside the image counts as background, but
    the last column compares only with the pixel below, the last row only with the pixel to the right, and
    the bottom-right pixel is never boundary.  So a full mask (or any 1 x 1 mask) has no boundary.
    """
    seg = np.asarray(mask).astype(bool)
    if seg.ndim != 2:
        raise ValueError(f"seg2bmap: masks are H x W, got shape {seg.shape}")
    e = np.zeros_like(seg)
    s = np.zeros_like(seg)
    se = np.zeros_like(seg)
    e[:, :-1] = seg[:, 1:]
    s[:-1, :] = seg[1:, :]
    se[:-1, :-1] = seg[1:, 1:]
    b = (seg ^ e) | (seg ^ s) | (seg ^ se)
    b[-1, :] = seg[-1, :] ^ e[-1, :]
    b[:, -1] = seg[:, -1] ^ s[:, -1]
    b[-1, -1] = False
    return b


def _default_tolerance(shape):
    return int(math.ceil(0.008 * math.hypot(shape[0], shape[1])))


def _disk(radius):
    """skimage.morphology.disk(radius): offsets with dy^2 + dx^2 <= radius^2."""
    y, x = np.ogrid[-radius:radius + 1, -radius:radius + 1]
    return (x * x + y * y <= radius * radius).astype(np.uint8)


def boundary_f(pred, gt, tolerance=None):
    """DAVIS boundary F-measure F = 2PR / (P + R) of two H x W masks (0 when P + R == 0).

    Boundaries are seg2bmap's.  A boundary pixel of one mask matches if a boundary pixel of the other lies
    within `tolerance` px (Euclidean, a disk-shaped dilation); default ceil(0.008 * image diagonal), 8 px at
    854 x 480.  P = matched pred boundary / pred boundary, R = matched gt boundary / gt boundary.
    Both boundaries empty -> 1.0 (so a full mask against an empty one scores F = 1, as in DAVIS);
    exactly one empty -> 0.0.
    """
    pred, gt = _masks(pred, gt, "boundary_f")
    r = _default_tolerance(pred.shape) if tolerance is None else int(tolerance)
    if r < 0 or (tolerance is not None and r != tolerance):
        raise ValueError(f"boundary_f: tolerance is a whole number of pixels >= 0, got {tolerance}")
    pb, gb = seg2bmap(pred), seg2bmap(gt)
    n_p, n_g = np.count_nonzero(pb), np.count_nonzero(gb)
    if n_p == 0 and n_g == 0:
        return 1.0
    if n_p == 0 or n_g == 0:
        return 0.0
    disk = _disk(r)
    pb_dil = cv2.dilate(pb.view(np.uint8), disk).astype(bool)
    gb_dil = cv2.dilate(gb.view(np.uint8), disk).astype(bool)
    precision = np.count_nonzero(pb & gb_dil) / n_p
    recall = np.count_nonzero(gb & pb_dil) / n_g
    if precision + recall == 0:
        return 0.0
    return 2.0 * precision * recall / (precision + recall)


def j_and_f(preds, gts, skip_first=True):
    """Per-frame J and F of two equally long mask sequences, and their means (DAVIS semi-supervised protocol).

    Returns {"J": [...], "F": [...], "J_mean", "F_mean", "JF_mean"}; the per-frame lists hold every frame,
    the means leave out the first frame (its mask is given) when skip_first.  JF_mean = (J_mean + F_mean) / 2.
    Raises ValueError if the lengths differ or no frame is left to average.
    """
    preds, gts = list(preds), list(gts)
    if len(preds) != len(gts):
        raise ValueError(f"j_and_f: {len(preds)} predicted masks but {len(gts)} ground-truth masks")
    first = 1 if skip_first else 0
    if len(gts) <= first:
        raise ValueError(f"j_and_f: {len(gts)} frame(s), none left to average"
                         + (" after skipping the first" if skip_first else ""))
    J = [jaccard(p, g) for p, g in zip(preds, gts)]
    F = [boundary_f(p, g) for p, g in zip(preds, gts)]
    j_mean, f_mean = float(np.mean(J[first:])), float(np.mean(F[first:]))
    return {"J": J, "F": F, "J_mean": j_mean, "F_mean": f_mean, "JF_mean": (j_mean + f_mean) / 2.0}


def _alphas(alpha, gt, what):
    alpha, gt = np.asarray(alpha, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    _same_shape(alpha, gt, what)
    for name, a in (("alpha", alpha), ("gt", gt)):
        if a.size and (np.nanmin(a) < 0.0 or np.nanmax(a) > 1.0):
            raise ValueError(f"{what}: {name} has values outside [0, 1] (alpha is in [0, 1], not 0..255)")
    return alpha, gt


def sad(alpha, gt, region=None):
    """Sum of absolute differences over the region (default: everywhere) / 1000, alpha in [0, 1].

    The convention of the deep-matting papers (e.g. Xu et al. 2017) for the alphamatting.com data: alpha
    in [0, 1] (not 0..255), sum divided by 1000.  Use the trimap's unknown region for the benchmark.
    An empty region sums nothing: 0.0.
    """
    alpha, gt = _alphas(alpha, gt, "sad")
    m = _region(region, alpha.shape, "sad")
    return float(np.abs(alpha[m] - gt[m]).sum() / 1000.0)


def mse(alpha, gt, region=None):
    """Mean squared error of alpha in [0, 1] over the region (default: everywhere); ValueError if it is empty."""
    alpha, gt = _alphas(alpha, gt, "mse")
    m = _region(region, alpha.shape, "mse")
    if not m.any():
        raise ValueError("mse: the region is empty, there is nothing to average")
    d = alpha[m] - gt[m]
    return float(np.mean(d * d))


def _homography(H, what):
    H = np.asarray(H, dtype=np.float64)
    if H.shape != (3, 3):
        raise ValueError(f"{what}: a homography is 3 x 3, got shape {H.shape}")
    return H


def corner_error(H_est, H_gt, width, height):
    """Mean Euclidean distance (px) between the corners (0,0), (w,0), (w,h), (0,h) mapped by H_est and by H_gt."""
    H_est, H_gt = _homography(H_est, "corner_error"), _homography(H_gt, "corner_error")
    corners = np.array([[0, 0, 1], [width, 0, 1], [width, height, 1], [0, height, 1]], dtype=np.float64).T
    a, b = H_est @ corners, H_gt @ corners
    a, b = a[:2] / a[2], b[:2] / b[2]
    return float(np.mean(np.hypot(*(a - b))))


def _distances(pred, gt, what):
    pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    _same_shape(pred, gt, what)
    if pred.ndim != 2 or pred.shape[1] != 2:
        raise ValueError(f"{what}: points are N x 2 arrays, got shape {pred.shape}")
    if pred.shape[0] == 0:
        raise ValueError(f"{what}: no points")
    return np.hypot(*(pred - gt).T)


def joint_error(pred, gt):
    """Mean Euclidean distance (px) between corresponding joints (N x 2 arrays); ValueError if N == 0."""
    return float(np.mean(_distances(pred, gt, "joint_error")))


def pck(pred, gt, threshold):
    """Fraction of joints (N x 2 arrays) whose distance to the ground truth is <= threshold px."""
    return float(np.mean(_distances(pred, gt, "pck") <= threshold))


def psnr(a, b, mask=None, peak=1.0):
    """10 log10(peak^2 / MSE) in dB over the (masked) pixels, all channels; inf when they are identical.

    Images are H x W or H x W x C with values in [0, peak]; an H x W mask selects every channel.
    ValueError if the mask is empty.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    _same_shape(a, b, "psnr")
    m = _region(mask, a.shape, "psnr")
    if not m.any():
        raise ValueError("psnr: the mask is empty, there are no pixels to compare")
    d = a[m] - b[m]
    err = float(np.mean(d * d))
    if err == 0.0:
        return float("inf")
    return 10.0 * math.log10(peak * peak / err)


def _ssim_map(x, y, peak):
    """SSIM map of two H x W float64 images (Gaussian 11 x 11 window, sigma 1.5, reflected borders)."""
    c1, c2 = (0.01 * peak) ** 2, (0.03 * peak) ** 2

    def blur(img):
        return cv2.GaussianBlur(img, (11, 11), 1.5, borderType=cv2.BORDER_REFLECT)

    mx, my = blur(x), blur(y)
    sxx = blur(x * x) - mx * mx
    syy = blur(y * y) - my * my
    sxy = blur(x * y) - mx * my
    num = (2.0 * mx * my + c1) * (2.0 * sxy + c2)
    den = (mx * mx + my * my + c1) * (sxx + syy + c2)
    return num / den


def ssim(a, b, mask=None, peak=1.0):
    """Mean SSIM (Wang et al. 2004): Gaussian window 11 x 11, sigma 1.5, K1 = 0.01, K2 = 0.03, L = peak.

    Computed per channel and averaged; with a mask (H x W), the mean of the map over the mask's pixels.
    The local statistics use cv2.GaussianBlur with reflected borders (BORDER_REFLECT), so the map covers
    the whole image, border pixels included (the 2004 reference crops 5 px instead), and any size works,
    1 x 1 included.  Identical images give exactly 1.0.  ValueError if the mask is empty.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    _same_shape(a, b, "ssim")
    if a.ndim not in (2, 3) or a.size == 0:
        raise ValueError(f"ssim: images are non-empty H x W or H x W x C, got shape {a.shape}")
    if a.ndim == 2:
        a, b = a[..., None], b[..., None]
    smap = np.mean([_ssim_map(np.ascontiguousarray(a[..., c]), np.ascontiguousarray(b[..., c]), peak)
                    for c in range(a.shape[2])], axis=0)
    m = _region(mask, smap.shape, "ssim")
    if not m.any():
        raise ValueError("ssim: the mask is empty, there are no pixels to compare")
    return float(np.mean(smap[m]))


def transfer_error(pred_pts, gt_pts):
    """Mean Euclidean distance (px) between transferred points and their ground truth (N x 2 arrays)."""
    return float(np.mean(_distances(pred_pts, gt_pts, "transfer_error")))


def dense_transfer_psnr(pred, gt, valid, peak=1.0):
    """PSNR (dB) of a transferred image against the real view over the valid pixels (H x W bool) only."""
    if valid is None:
        raise ValueError("dense_transfer_psnr: give the valid mask (pixels with known, visible ground truth)")
    return psnr(pred, gt, mask=valid, peak=peak)
