"""swgraph.loaders on small folders made here in the formats of ../shared/data, and on the real data."""
import os
import xml.etree.ElementTree as ET

import cv2
import numpy as np
import pytest

from conftest import SHARED_DATA as CONFTEST_SHARED_DATA
from swgraph import loaders as L
from swgraph import metrics as M

DATA = L.shared_data_path()
NEEDS_DATA = pytest.mark.skipif(DATA is None, reason="../shared/data is absent (a user's checkout has no ../shared)")


def write_ppm(path, rgb):
    h, w, _ = rgb.shape
    path.write_bytes(b"P6\n%d %d\n255\n" % (w, h) + rgb.astype(np.uint8).tobytes())


def write_pgm(path, grey):
    h, w = grey.shape
    path.write_bytes(b"P5\n%d %d\n255\n" % (w, h) + grey.astype(np.uint8).tobytes())


def read_pnm(path):
    """P5 / P6 with an 8-bit maxval, parsed by hand (PPM stores RGB)."""
    data = open(path, "rb").read()
    tokens, pos = [], 0
    while len(tokens) < 4:
        while data[pos:pos + 1].isspace():
            pos += 1
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        tokens.append(data[pos:end])
        pos = end
    magic, w, h, maxval = tokens[0], int(tokens[1]), int(tokens[2]), int(tokens[3])
    assert maxval == 255
    c = 3 if magic == b"P6" else 1
    px = np.frombuffer(data[pos + 1:pos + 1 + w * h * c], np.uint8)
    return px.reshape(h, w, c) if c == 3 else px.reshape(h, w)


# ------------------------------------------------------------------------------------ shared_data_path

def test_shared_data_path(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    assert L.shared_data_path(repo) is None
    (tmp_path / "shared" / "data").mkdir(parents=True)
    assert L.shared_data_path(repo) == str(tmp_path / "shared" / "data")
    found = L.shared_data_path()
    if os.path.isdir(CONFTEST_SHARED_DATA):
        assert found == os.path.normpath(os.path.abspath(CONFTEST_SHARED_DATA))
    else:
        assert found is None
    assert L.SHARED_DATA == found


def test_the_data_folder_is_a_setting(tmp_path, monkeypatch):
    monkeypatch.setenv("SWGRAPH_DATA", str(tmp_path))
    assert L.shared_data_path() == str(tmp_path)
    monkeypatch.setenv("SWGRAPH_DATA", str(tmp_path / "absent"))
    assert L.shared_data_path() is None  # tests that need it skip, as without ../shared


# ----------------------------------------------------------------------------------------------- DAVIS

def make_davis(root, seq, n=3, size=(6, 8)):
    fdir = root / "JPEGImages" / "480p" / seq
    adir = root / "Annotations" / "480p" / seq
    fdir.mkdir(parents=True)
    adir.mkdir(parents=True)
    masks = []
    for i in reversed(range(n)):          # written out of order on purpose
        cv2.imwrite(str(fdir / f"{i:05d}.jpg"), np.full(size + (3,), 40 * i, np.uint8))
        m = np.zeros(size, np.uint8)
        m[i:i + 2, 1:4] = 255
        cv2.imwrite(str(adir / f"{i:05d}.png"), m)
        masks.insert(0, m > 0)
    return masks


def test_load_davis_synthetic(tmp_path):
    masks = make_davis(tmp_path, "toy", n=3)
    seq = L.load_davis(str(tmp_path), "toy")
    assert len(seq) == 3 and seq.name == "toy"
    assert [os.path.basename(p) for p in seq.frames] == ["00000.jpg", "00001.jpg", "00002.jpg"]
    assert [os.path.basename(p) for p in seq.annotations] == ["00000.png", "00001.png", "00002.png"]
    for i, m in enumerate(seq.masks()):
        assert m.dtype == bool and np.array_equal(m, masks[i])
    img = seq.image(2)
    assert img.shape == (6, 8, 3) and img.dtype == np.float32
    assert abs(float(img.mean()) - 80 / 255) < 0.02          # JPEG of a flat grey 80


def test_load_davis_missing_paths(tmp_path):
    make_davis(tmp_path, "toy")
    with pytest.raises(FileNotFoundError, match=os.path.join("480p", "nope")):
        L.load_davis(str(tmp_path), "nope")
    os.remove(tmp_path / "Annotations" / "480p" / "toy" / "00001.png")
    with pytest.raises(ValueError, match="pair up"):
        L.load_davis(str(tmp_path), "toy")


@NEEDS_DATA
@pytest.mark.parametrize("name,n", [("dance-twirl", 90), ("breakdance", 84), ("car-shadow", 40)])
def test_load_davis_real(name, n):
    seq = L.load_davis(os.path.join(DATA, "davis2016"), name)
    assert len(seq) == n and len(seq.annotations) == n
    assert seq.frames == sorted(seq.frames)
    for i in (0, n - 1):
        m = seq.mask(i)
        raw = cv2.imread(seq.annotations[i], cv2.IMREAD_UNCHANGED)
        assert set(np.unique(raw)) == {0, 255}
        assert m.shape == (480, 854) and m.dtype == bool
        assert np.array_equal(m, raw == 255)
        assert 0.005 < m.mean() < 0.5                    # one object, neither empty nor the whole frame
    img = seq.image(0)
    assert img.shape == (480, 854, 3) and 0.0 <= img.min() and img.max() <= 1.0


# ------------------------------------------------------------------------------------------ Middlebury

def test_load_middlebury_synthetic(tmp_path):
    rng = np.random.default_rng(0)
    views = [rng.integers(0, 256, (4, 5, 3)) for _ in range(9)]
    for k, v in enumerate(views):
        write_ppm(tmp_path / f"im{k}.ppm", v)
    raw = np.array([[0, 4, 8, 255, 1]] * 4)
    write_pgm(tmp_path / "disp2.pgm", raw)
    write_pgm(tmp_path / "disp6.pgm", raw[:, ::-1])
    mb = L.load_middlebury(str(tmp_path))
    assert len(mb.views) == 9
    for k in range(9):
        assert mb.views[k].dtype == np.float32
        assert np.allclose(mb.views[k], views[k] / 255.0)   # PPM bytes are RGB: order kept
    assert np.array_equal(mb.valid[2][0], [False, True, True, True, True])
    assert np.isnan(mb.disp[2][0, 0])
    assert np.array_equal(mb.disp[2][0, 1:], [1.0, 2.0, 63.75, 0.25])
    assert np.array_equal(mb.valid[6][0], [True, True, True, True, False])
    assert np.array_equal(mb.disparity_to(4)[0, 1:], [0.5, 1.0, 31.875, 0.125])   # (4 - 2) / 4 of disp2
    os.remove(tmp_path / "im5.ppm")
    with pytest.raises(FileNotFoundError, match="im5.ppm"):
        L.load_middlebury(str(tmp_path))
    with pytest.raises(FileNotFoundError, match="nowhere"):
        L.load_middlebury(str(tmp_path / "nowhere"))


@NEEDS_DATA
def test_load_middlebury_real():
    root = os.path.join(DATA, "middlebury-cones")
    mb = L.load_middlebury(root)
    for k in (0, 2, 8):
        assert mb.views[k].shape == (375, 450, 3)
        assert np.allclose(mb.views[k], read_pnm(os.path.join(root, f"im{k}.ppm")) / 255.0)
    raw = read_pnm(os.path.join(root, "disp2.pgm"))
    assert np.array_equal(mb.valid[2], raw > 0)
    assert 0.9 < mb.valid[2].mean() < 1.0
    assert np.array_equal(mb.disp[2][mb.valid[2]], raw[raw > 0] / 4.0)
    # the GT disparity really transfers im6 onto im2: sample im6 at x - disp2 and compare over known pixels
    d = mb.disparity_to(6)
    h, w = d.shape
    xs = (np.arange(w)[None, :] - np.nan_to_num(d)).astype(np.float32)
    ys = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
    warped = cv2.remap(mb.views[6], xs, ys, cv2.INTER_LINEAR)
    valid = mb.valid[2] & (xs >= 0)
    warped_psnr, plain_psnr = M.psnr(warped, mb.views[2], valid), M.psnr(mb.views[6], mb.views[2], valid)
    assert warped_psnr > 20.0 and warped_psnr > plain_psnr + 8.0


# ----------------------------------------------------------------------------------------------- graf

GRAF_XML = """<?xml version="1.0"?>
<opencv_storage>
<H13 type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    1.5 0. 2.
    0. 1. -3.
    0. 0. 1.</data></H13>
</opencv_storage>
"""


def test_load_graf_synthetic(tmp_path):
    (tmp_path / "H1to3p.xml").write_text(GRAF_XML)
    bgr = np.zeros((4, 6, 3), np.uint8)
    bgr[..., 0] = 255                                    # blue in OpenCV's BGR
    cv2.imwrite(str(tmp_path / "graf1.png"), bgr)
    cv2.imwrite(str(tmp_path / "graf3.png"), np.ascontiguousarray(bgr[:, ::-1]))
    img1, img3, H = L.load_graf(str(tmp_path))
    assert np.array_equal(H, [[1.5, 0, 2], [0, 1, -3], [0, 0, 1]]) and H.dtype == np.float64
    assert np.array_equal(img1[0, 0], [0.0, 0.0, 1.0])   # RGB: blue is the last channel
    assert img3.shape == (4, 6, 3)
    os.remove(tmp_path / "graf3.png")
    with pytest.raises(FileNotFoundError, match="graf3.png"):
        L.load_graf(str(tmp_path))


@NEEDS_DATA
def test_load_graf_real():
    root = os.path.join(DATA, "graf")
    g = L.load_graf(root)
    assert g.img1.shape == (640, 800, 3) and g.img3.shape == (640, 800, 3)
    text = ET.parse(os.path.join(root, "H1to3p.xml")).getroot().find("H13").find("data").text
    assert np.allclose(g.H13, np.array(text.split(), float).reshape(3, 3), rtol=0, atol=0)
    # H13 takes graf1 to graf3: warping graf1 with it lines up with graf3, its inverse does not
    h, w = g.img3.shape[:2]
    cover = cv2.warpPerspective(np.ones((h, w), np.float32), g.H13, (w, h)) > 0.999
    fwd = M.psnr(cv2.warpPerspective(g.img1, g.H13, (w, h)), g.img3, cover)
    inv = M.psnr(cv2.warpPerspective(g.img1, np.linalg.inv(g.H13), (w, h)), g.img3, cover)
    assert fwd > 16.0 and fwd > inv + 5.0
    assert M.corner_error(g.H13, g.H13, w, h) == 0.0
    assert M.corner_error(np.eye(3), g.H13, w, h) > 50.0


# --------------------------------------------------------------------------------------- alphamatting

def make_alphamatting(root, index, tri_values):
    for d in ("input_training_lowres", "gt_training_lowres", "trimap_training_lowres/Trimap1",
              "trimap_training_lowres/Trimap2"):
        (root / d).mkdir(parents=True, exist_ok=True)
    name = f"GT{index:02d}.png"
    cv2.imwrite(str(root / "input_training_lowres" / name), np.full((2, 3, 3), 255, np.uint8))
    alpha = np.array([[0, 51, 255], [0, 102, 255]], np.uint8)
    cv2.imwrite(str(root / "gt_training_lowres" / name), np.dstack([alpha] * 3))   # RGB, equal channels
    tri = np.array(tri_values, np.uint8)
    cv2.imwrite(str(root / "trimap_training_lowres" / "Trimap1" / name), np.dstack([tri] * 3))
    cv2.imwrite(str(root / "trimap_training_lowres" / "Trimap2" / name), tri)


def test_load_alphamatting_synthetic(tmp_path):
    make_alphamatting(tmp_path, 7, [[0, 128, 255], [0, 128, 255]])
    make_alphamatting(tmp_path, 12, [[0, 100, 255], [0, 128, 255]])     # 100 is not a trimap value
    assert L.alphamatting_indices(str(tmp_path)) == [7, 12]
    for t in (1, 2):
        a = L.load_alphamatting(str(tmp_path), 7, trimap=t)
        image, alpha, trimap = a
        assert image.shape == (2, 3, 3) and np.all(image == 1.0)
        assert np.allclose(alpha, [[0, 0.2, 1], [0, 0.4, 1]]) and alpha.dtype == np.float32
        assert np.array_equal(trimap, [[0, 0.5, 1], [0, 0.5, 1]])
        assert np.array_equal(a.unknown, [[False, True, False], [False, True, False]])
    with pytest.raises(ValueError, match="0, 128, 255"):
        L.load_alphamatting(str(tmp_path), 12)
    with pytest.raises(ValueError, match="1 or 2"):
        L.load_alphamatting(str(tmp_path), 7, trimap=3)
    with pytest.raises(FileNotFoundError, match="GT09.png"):
        L.load_alphamatting(str(tmp_path), 9)


@NEEDS_DATA
def test_load_alphamatting_real():
    root = os.path.join(DATA, "alphamatting")
    assert L.alphamatting_indices(root) == [1, 2, 3, 4, 5, 8, 13, 19]
    a1, a2 = L.load_alphamatting(root, 1, 1), L.load_alphamatting(root, 1, 2)
    assert a1.image.shape == (497, 800, 3) and a1.alpha.shape == (497, 800)
    assert np.array_equal(a1.alpha, a2.alpha)
    assert set(np.unique(a1.trimap)) == {0.0, 0.5, 1.0}
    # the trimaps agree with the GT: alpha 0 in the background, 1 in the foreground (exact for image 1)
    assert np.all(a1.alpha[a1.trimap == 0] == 0) and np.all(a1.alpha[a1.trimap == 1] == 1)
    assert a2.unknown.sum() > a1.unknown.sum() > 0              # Trimap2 is the coarser one
    # matting metrics in the unknown region: the GT scores 0; the trimap itself as a guess does not
    assert M.sad(a1.alpha, a1.alpha, a1.unknown) == 0.0
    assert M.sad(a1.trimap, a1.alpha, a1.unknown) > 1.0
    assert 0.0 < M.mse(a1.trimap, a1.alpha, a1.unknown) < 0.25
