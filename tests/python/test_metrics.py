"""swgraph.metrics against answers worked out by hand, and DAVIS masks from ../shared/data."""
import math
import os

import cv2
import numpy as np
import pytest

from swgraph import metrics as M
from swgraph.loaders import load_davis, shared_data_path

NEEDS_DATA = pytest.mark.skipif(shared_data_path() is None,
                                reason="../shared/data is absent (a user's checkout has no ../shared)")


def square(shape, top, left, size):
    m = np.zeros(shape, dtype=bool)
    m[top:top + size, left:left + size] = True
    return m


# ------------------------------------------------------------------------------------------------ J

def test_jaccard_empty_full_and_one_pixel():
    e, f = np.zeros((5, 7), bool), np.ones((5, 7), bool)
    assert M.jaccard(e, e) == 1.0          # DAVIS: both empty
    assert M.jaccard(f, f) == 1.0
    assert M.jaccard(e, f) == 0.0
    assert M.jaccard(f, e) == 0.0
    assert M.jaccard(np.ones((1, 1), bool), np.ones((1, 1), bool)) == 1.0
    assert M.jaccard(np.ones((1, 1), bool), np.zeros((1, 1), bool)) == 0.0


def test_jaccard_shifted_squares():
    gt = square((40, 40), 10, 10, 10)
    # shifted 3 px right: overlap 10 x 7 = 70, union 100 + 100 - 70 = 130
    assert M.jaccard(square((40, 40), 10, 13, 10), gt) == pytest.approx(70 / 130, abs=1e-15)
    # shifted 2 down, 3 right: overlap 8 x 7 = 56, union 200 - 56 = 144
    assert M.jaccard(square((40, 40), 12, 13, 10), gt) == pytest.approx(56 / 144, abs=1e-15)
    # 0/255 masks count as bool
    assert M.jaccard(gt.astype(np.uint8) * 255, gt) == 1.0


def test_jaccard_shape_mismatch_names_shapes():
    with pytest.raises(ValueError, match=r"\(4, 5\).*\(5, 4\)"):
        M.jaccard(np.zeros((4, 5), bool), np.zeros((5, 4), bool))


# ------------------------------------------------------------------------------------------------ F

def test_seg2bmap_square_is_a_ring():
    # a 5 x 5 square at rows/cols 3..7: boundary is the outline of rows 2..7 x cols 2..7 (4 * 5 = 20 px)
    b = M.seg2bmap(square((12, 12), 3, 3, 5))
    ring = np.zeros((12, 12), bool)
    ring[2:8, 2:8] = True
    ring[3:7, 3:7] = False
    assert np.array_equal(b, ring)
    assert b.sum() == 20


def test_seg2bmap_full_and_one_pixel_have_no_boundary():
    assert not M.seg2bmap(np.ones((6, 9), bool)).any()
    assert not M.seg2bmap(np.ones((1, 1), bool)).any()
    assert not M.seg2bmap(np.zeros((6, 9), bool)).any()


def test_boundary_f_edge_cases():
    e, f = np.zeros((30, 30), bool), np.ones((30, 30), bool)
    sq = square((30, 30), 5, 5, 10)
    assert M.boundary_f(sq, sq) == 1.0
    assert M.boundary_f(e, e) == 1.0          # both boundaries empty
    assert M.boundary_f(sq, e) == 0.0         # exactly one empty
    assert M.boundary_f(e, sq) == 0.0
    assert M.boundary_f(f, sq) == 0.0         # a full mask has no boundary
    assert M.boundary_f(f, e) == 1.0          # DAVIS: no boundary on either side -> 1 (J is 0 here)
    assert M.boundary_f(np.ones((1, 1), bool), np.zeros((1, 1), bool)) == 1.0


def test_boundary_f_shift_within_tolerance_is_one():
    # 100 x 100: default tolerance ceil(0.008 * 141.4) = 2 px
    gt = square((100, 100), 30, 30, 20)
    assert M.boundary_f(square((100, 100), 31, 31, 20), gt) == 1.0   # sqrt(2) <= 2
    assert M.boundary_f(square((100, 100), 30, 32, 20), gt) == 1.0   # 2 <= 2
    assert M.boundary_f(square((100, 100), 30, 33, 20), gt) < 1.0    # 3 > 2


def test_boundary_f_default_tolerance_854x480_is_8px():
    gt = np.zeros((480, 854), bool)
    gt[:, :400] = True                        # boundary: column 399, all 480 rows
    within, beyond = np.zeros_like(gt), np.zeros_like(gt)
    within[:, :408] = True                    # boundary 8 px away
    beyond[:, :409] = True                    # 9 px away
    assert M.boundary_f(within, gt) == 1.0
    assert M.boundary_f(beyond, gt) == 0.0
    assert M.boundary_f(beyond, gt, tolerance=9) == 1.0


@pytest.mark.parametrize("tol", [2, 5, 8])
def test_boundary_f_step_beyond_tolerance_by_hand(tol):
    # gt: columns < c, boundary = column c-1 (H px).  pred: the same for rows < k, shifted right by s > tol for
    # rows >= k.  pred boundary: column c-1 rows 0..k-1 (k px, matched), row k-1 cols c..c+s-1 (s px, tol of
    # them within tol), column c+s-1 rows k..H-1 (unmatched): P = (k + tol) / (H + s).  gt boundary rows
    # 0..k-1 match, rows k..k-1+tol match the pred corner: R = (k + tol) / H.  So F = 2 (k + tol) / (2H + s).
    H, W, c, k, s = 100, 100, 40, 50, 20
    gt = np.zeros((H, W), bool)
    gt[:, :c] = True
    pred = gt.copy()
    pred[k:, :c + s] = True
    assert M.seg2bmap(pred).sum() == H + s
    expected = 2 * (k + tol) / (2 * H + s)
    assert M.boundary_f(pred, gt, tolerance=tol) == pytest.approx(expected, abs=1e-12)
    if tol == 2:
        assert M.boundary_f(pred, gt) == pytest.approx(104 / 220, abs=1e-12)   # default tolerance is 2 here


def test_boundary_f_matches_within_a_disk_not_a_square():
    # one-pixel masks: boundary is a 2 x 2 block.  Shifted by (2, 2) with tolerance 2, only the nearest pair
    # (distance sqrt 2) matches; the others are sqrt 5 and sqrt 8 away (a square window would match all).
    gt, pred = np.zeros((100, 100), bool), np.zeros((100, 100), bool)
    gt[50, 50] = True
    pred[52, 52] = True
    assert M.boundary_f(pred, gt, tolerance=2) == pytest.approx(0.25, abs=1e-15)
    assert M.boundary_f(pred, gt, tolerance=3) == 1.0                    # sqrt 5, sqrt 8 <= 3


def test_boundary_f_rejects_bad_tolerance():
    sq = square((20, 20), 5, 5, 5)
    with pytest.raises(ValueError):
        M.boundary_f(sq, sq, tolerance=-1)
    with pytest.raises(ValueError):
        M.boundary_f(sq, sq, tolerance=0.5)


def test_j_and_f_skips_first_frame():
    gt = [square((100, 100), 30, 30, 20)] * 3
    pred = [np.zeros((100, 100), bool), gt[1], gt[2]]
    r = M.j_and_f(pred, gt)
    assert r["J"] == [0.0, 1.0, 1.0] and r["F"] == [0.0, 1.0, 1.0]
    assert r["J_mean"] == 1.0 and r["F_mean"] == 1.0 and r["JF_mean"] == 1.0
    r = M.j_and_f(pred, gt, skip_first=False)
    assert r["J_mean"] == pytest.approx(2 / 3) and r["JF_mean"] == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match="2 predicted.*3 ground-truth"):
        M.j_and_f(pred[:2], gt)
    with pytest.raises(ValueError):
        M.j_and_f(gt[:1], gt[:1])


# ------------------------------------------------------------------------------------------- matting

def test_sad_and_mse():
    gt = np.full((20, 100), 0.5)
    zero = np.zeros((20, 100))
    assert M.sad(zero, gt) == pytest.approx(1.0)           # 2000 px * 0.5 / 1000
    assert M.mse(zero, gt) == pytest.approx(0.25)
    region = np.zeros((20, 100), bool)
    region[0, :10] = True
    assert M.sad(zero, gt, region) == pytest.approx(0.005)  # 10 px * 0.5 / 1000
    assert M.mse(zero, gt, region) == pytest.approx(0.25)
    assert M.sad(gt, gt) == 0.0 and M.mse(gt, gt) == 0.0
    half = zero.copy()
    half[:10] = 0.5                                         # errors only on rows 10..19
    assert M.mse(half, gt) == pytest.approx(0.125)
    assert M.sad(zero, gt, np.zeros((20, 100), bool)) == 0.0


def test_mse_empty_region_and_bad_range():
    a = np.zeros((4, 4))
    with pytest.raises(ValueError, match="empty"):
        M.mse(a, a, np.zeros((4, 4), bool))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        M.sad(a + 255, a)
    with pytest.raises(ValueError, match="shapes differ"):
        M.mse(a, np.zeros((4, 5)))


# ----------------------------------------------------------------------------------- homographies, points

def test_corner_error():
    I = np.eye(3)
    T = np.array([[1, 0, 3], [0, 1, 4], [0, 0, 1]], float)
    assert M.corner_error(I, I, 640, 480) == 0.0
    assert M.corner_error(T, I, 640, 480) == pytest.approx(5.0, abs=1e-12)     # every corner moves (3, 4)
    assert M.corner_error(5 * T, I, 640, 480) == pytest.approx(5.0, abs=1e-12)  # scale of H does not matter
    S = np.diag([2.0, 2.0, 1.0])
    # corners (0,0) (10,0) (10,20) (0,20) move by 0, 10, sqrt(500), 20
    assert M.corner_error(S, I, 10, 20) == pytest.approx((0 + 10 + math.sqrt(500) + 20) / 4, abs=1e-12)
    with pytest.raises(ValueError):
        M.corner_error(np.eye(2), I, 10, 10)


def test_joint_error_and_pck():
    gt = np.array([[10.0, 10.0], [20.0, 5.0], [0.0, 0.0]])
    pred = gt + np.array([[3.0, 4.0], [0.0, 0.0], [6.0, 8.0]])   # distances 5, 0, 10
    assert M.joint_error(pred, gt) == pytest.approx(5.0)
    assert M.pck(pred, gt, 5.0) == pytest.approx(2 / 3)          # within means <= threshold
    assert M.pck(pred, gt, 4.99) == pytest.approx(1 / 3)
    assert M.pck(pred, gt, 10.0) == 1.0
    assert M.transfer_error(pred, gt) == pytest.approx(5.0)
    with pytest.raises(ValueError):
        M.joint_error(np.zeros((0, 2)), np.zeros((0, 2)))
    with pytest.raises(ValueError):
        M.pck(np.zeros((3, 3)), np.zeros((3, 3)), 1.0)


# ------------------------------------------------------------------------------------------ PSNR, SSIM

def test_psnr():
    a, b = np.full((8, 9, 3), 0.5), np.full((8, 9, 3), 0.6)
    assert M.psnr(a, b) == pytest.approx(20.0, abs=1e-9)                 # MSE 0.01
    assert M.psnr(a * 255, b * 255, peak=255.0) == pytest.approx(20.0, abs=1e-9)
    assert M.psnr(a, a) == float("inf")
    assert M.psnr(np.zeros((1, 1)), np.ones((1, 1))) == 0.0               # MSE 1 = peak^2
    c = a.copy()
    c[0, 0] = 1.0                                                       # differs in one pixel only
    mask = np.ones((8, 9), bool)
    mask[0, 0] = False
    assert M.psnr(a, c, mask) == float("inf")
    mask[0, 0] = True
    # MSE over 72 px * 3 channels: 3 * 0.25 / 216
    assert M.psnr(a, c, mask) == pytest.approx(10 * math.log10(216 / 0.75))
    with pytest.raises(ValueError, match="empty"):
        M.psnr(a, b, np.zeros((8, 9), bool))


def test_dense_transfer_psnr():
    gt = np.full((6, 6), 0.5)
    pred = gt.copy()
    pred[:3] = 0.6
    valid = np.zeros((6, 6), bool)
    valid[:3] = True
    assert M.dense_transfer_psnr(pred, gt, valid) == pytest.approx(20.0, abs=1e-9)
    assert M.dense_transfer_psnr(pred, gt, ~valid) == float("inf")


def test_ssim_identical_is_exactly_one():
    rng = np.random.default_rng(1)
    for shape in [(1, 1), (1, 5), (3, 4, 3), (40, 50), (37, 23, 3)]:
        a = rng.random(shape)
        assert M.ssim(a, a) == 1.0
    a = rng.random((30, 30))
    assert M.ssim(a, np.clip(a + 0.1 * rng.standard_normal(a.shape), 0, 1)) < 0.99


def test_ssim_constant_images_by_hand():
    # no variance: SSIM = (2 c d + C1) / (c^2 + d^2 + C1), C1 = (0.01 * peak)^2
    c, d, c1 = 0.3, 0.5, 1e-4
    expected = (2 * c * d + c1) / (c * c + d * d + c1)
    assert M.ssim(np.full((1, 1), c), np.full((1, 1), d)) == pytest.approx(expected, rel=1e-12)
    assert M.ssim(np.full((20, 30), c), np.full((20, 30), d)) == pytest.approx(expected, rel=1e-12)
    # channels are averaged: one identical channel (1.0) and one constant pair
    a = np.stack([np.linspace(0, 1, 64).reshape(8, 8), np.full((8, 8), c)], axis=-1)
    b = np.stack([a[..., 0], np.full((8, 8), d)], axis=-1)
    assert M.ssim(a, b) == pytest.approx((1 + expected) / 2, rel=1e-12)


def test_ssim_centre_pixel_against_explicit_window():
    # 11 x 11 images: the window at the centre covers the image exactly, so no border rule is involved.
    rng = np.random.default_rng(2)
    x, y = rng.random((11, 11)), rng.random((11, 11))
    g = np.exp(-((np.arange(11) - 5.0) ** 2) / (2 * 1.5 ** 2))
    w = np.outer(g, g) / np.outer(g, g).sum()
    mx, my = (w * x).sum(), (w * y).sum()
    sxx, syy, sxy = (w * x * x).sum() - mx * mx, (w * y * y).sum() - my * my, (w * x * y).sum() - mx * my
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    expected = (2 * mx * my + c1) * (2 * sxy + c2) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
    centre = np.zeros((11, 11), bool)
    centre[5, 5] = True
    assert M.ssim(x, y, centre) == pytest.approx(expected, rel=1e-9)
    assert M.ssim(x * 255, y * 255, centre, peak=255.0) == pytest.approx(expected, rel=1e-9)
    with pytest.raises(ValueError, match="empty"):
        M.ssim(x, y, np.zeros((11, 11), bool))


# ------------------------------------------------------------------------------------ DAVIS real masks

@pytest.fixture(scope="module")
def breakdance():
    seq = load_davis(os.path.join(shared_data_path(), "davis2016"), "breakdance")
    return [seq.mask(i) for i in range(0, len(seq), 12)]   # 7 frames, 480 x 854


@NEEDS_DATA
def test_davis_mask_against_itself(breakdance):
    r = M.j_and_f(breakdance, breakdance)
    assert r["J"] == [1.0] * len(breakdance) and r["F"] == [1.0] * len(breakdance)
    assert r["JF_mean"] == 1.0


@NEEDS_DATA
@pytest.mark.parametrize("k", [1, 3, 6])
def test_davis_eroded_mask(breakdance, k):
    kernel = np.ones((2 * k + 1, 2 * k + 1), np.uint8)
    for gt in breakdance:
        eroded = cv2.erode(gt.astype(np.uint8), kernel, borderType=cv2.BORDER_REPLICATE).astype(bool)
        assert not (eroded & ~gt).any()                     # eroded lies inside gt, so J = |eroded| / |gt|
        assert 0 < eroded.sum() < gt.sum()
        assert M.jaccard(eroded, gt) == eroded.sum() / gt.sum()


@NEEDS_DATA
def test_davis_shift_by_one_pixel_is_within_tolerance(breakdance):
    for gt in breakdance:
        assert not gt[:, 0].any() and not gt[:, -1].any()   # no mask touches the left/right border
        shifted = np.zeros_like(gt)
        shifted[:, 1:] = gt[:, :-1]
        assert M.boundary_f(shifted, gt) == 1.0             # 1 px <= ceil(0.008 * 979.6) = 8 px
        assert M.jaccard(shifted, gt) < 1.0


@NEEDS_DATA
def test_davis_shift_beyond_tolerance(breakdance):
    for gt in breakdance:
        assert not gt[:, :1].any() and not gt[:, -21:].any()   # the shifted mask stays off the borders
        shifted = np.zeros_like(gt)
        shifted[:, 20:] = gt[:, :-20]
        assert M.boundary_f(shifted, gt) < 1.0
        assert M.boundary_f(shifted, gt, tolerance=20) == 1.0   # every boundary pixel moved exactly 20 px
