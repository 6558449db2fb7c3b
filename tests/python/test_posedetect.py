"""PoseDetect on images a package ships (matplotlib's sample portrait): the person kept is the one on the
figure's region, and a missing model file is one clear error."""
import os

import numpy as np
import pytest

import swgraph
from swgraph import posedetect

mpl = pytest.importorskip("matplotlib")
PORTRAIT = os.path.join(mpl.get_data_path(), "sample_data", "grace_hopper.jpg")


def two_people():
    """A 640 x 360 frame holding the portrait twice, side by side (linear RGB), and a box over each."""
    import cv2
    im = cv2.imread(PORTRAIT)[:, :, ::-1]
    small = cv2.resize(im, (256, 300), interpolation=cv2.INTER_AREA)
    frame = np.full((360, 640, 3), 90, np.uint8)
    frame[30:330, 30:286] = small
    frame[30:330, 354:610] = small
    linear = ((frame / 255.0) ** 2.2).astype(np.float32)
    left, right = np.zeros((360, 640), bool), np.zeros((360, 640), bool)
    left[60:330, 56:266] = True
    right[60:330, 380:590] = True
    return linear, left, right


@swgraph.register_node
class TestTwoPeople:
    doc = "two_people() as a source: the frame, and a mask over the person on the left or the right"
    version = 1
    disk_cache = False
    outputs = [("image", "Image", "RGB"), ("mask", "Image", "A")]
    params = [("side", "choice", "left", "whose mask", ["left", "right"])]

    def compute(self, ctx):
        from swgraph.synthnode import swimage
        frame, left, right = two_people()
        m = left if ctx.param("side") == "left" else right
        return {"image": swimage(frame, ["R", "G", "B"]), "mask": swimage(m[..., None].astype(np.float32), ["A"])}


@pytest.mark.parametrize("side", ["left", "right"])
def test_of_two_people_the_one_on_the_init_mask_is_kept(side):
    g = swgraph.Graph(frames="0-1")
    src = g.node("TestTwoPeople", "src", side=side)
    g.node("FrameHold", "first", image=src.mask, frame=0)
    g.node("PoseDetect", "pose", image=src.image, init_mask="first.image")
    for t in range(2):  # the first frame from the mask, the next from the person found there
        seg = g.value("pose.segmentation", t).full()[..., 0] > 0.5
        assert g.value("pose.confidence", t) > 0
        cols = np.nonzero(seg.any(axis=0))[0]
        assert len(cols) > 1000 / 360
        if side == "left":
            assert cols.max() < 320, (t, cols.min(), cols.max())
        else:
            assert cols.min() > 320, (t, cols.min(), cols.max())
        kp = np.asarray(g.value("pose.keypoints", t)).reshape(33, 3)
        nose = kp[posedetect.LANDMARKS.index("nose")]
        assert (nose[0] < 320) == (side == "left"), nose


def test_a_person_not_on_the_region_is_not_taken_for_the_figure():
    frame, left, right = two_people()
    nobody = np.zeros_like(left)
    nobody[5:60, 290:350] = True  # between the two: nobody there
    assert posedetect.detect(frame, nobody, 0.5, 0.5, 0.3) is None
    found = posedetect.detect(frame, right, 0.5, 0.5, 0.3)
    assert found is not None and posedetect.box_of(found[1] > 0.5)[0] > 320


def test_a_missing_model_file_is_one_line_naming_the_node(monkeypatch):
    monkeypatch.setattr(posedetect, "MODEL_FILES", ("pose_landmark/no_such_model.tflite",))
    g = swgraph.Graph(frames="0-0")
    src = g.node("TestTwoPeople", "src")
    g.node("PoseDetect", "detector", image=src.image)
    with pytest.raises(swgraph.GraphError, match=r"missing model file .*no_such_model\.tflite") as e:
        g.run(nodes=["detector"])
    assert e.value.node == "detector"
    assert "\n" not in str(e.value)


def test_a_person_where_the_figure_was_but_in_other_colours_is_not_the_figure():
    frame, left, right = two_people()
    recoloured = frame.copy()
    recoloured[:, 320:] *= np.array([0.3, 1.0, 0.3], np.float32)  # the person on the right dressed in green
    # The figure first seen on the left, with the green person among its surroundings (a crop wide enough to
    # hold them: margin 1); later the region lies over the green person, as when a dancer passes a bystander.
    as_left = posedetect.appearance_of(recoloured, left, 1.0)
    assert posedetect.detect(recoloured, right, 1.0, 0.5, 0.3, as_left) is None
    # The same person is found when the figure was first seen in green.
    found = posedetect.detect(recoloured, right, 1.0, 0.5, 0.3, posedetect.appearance_of(recoloured, right, 1.0))
    assert found is not None and posedetect.box_of(found[1] > 0.5)[0] > 320


@swgraph.register_node
class TestFigureMoves:
    doc = "two_people()'s mask over the person on the left at frame 0 and over the one on the right after"
    version = 1
    disk_cache = False
    outputs = [("mask", "Image", "A")]

    def compute(self, ctx):
        from swgraph.synthnode import swimage
        frame, left, right = two_people()
        m = left if ctx.frame == 0 else right
        return {"mask": swimage(m[..., None].astype(np.float32), ["A"])}


def test_the_figure_input_is_where_the_detector_searches():
    # The same portrait twice: at frame 1 the figure (as the graph carried it) is on the right, so the person
    # there is kept, though the person found at frame 0 is on the left.
    for figure in (True, False):
        g = swgraph.Graph(frames="0-1")
        src = g.node("TestTwoPeople", "src", side="left")
        g.node("FrameHold", "first", image=src.mask, frame=0)
        g.node("TestFigureMoves", "moves")
        pose = g.node("PoseDetect", "pose", image=src.image, init_mask="first.image")
        if figure:
            g.connect("pose.figure", "moves.mask")
        cols = [np.nonzero((g.value("pose.segmentation", t).full()[..., 0] > 0.5).any(axis=0))[0] for t in range(2)]
        assert cols[0].max() < 320
        assert (cols[1].min() > 320) if figure else (cols[1].max() < 320), (figure, cols[1].min(), cols[1].max())


@pytest.mark.parametrize("case", ["first attempt", "third attempt", "nobody"])
def test_attempts_run_at_once_find_what_one_at_a_time_finds(monkeypatch, case):
    # The two upright looks (the crop greyed beyond the figure's reach, and as it is) both find the one on the
    # right. For the one on the left, in a crop grown by twice her size that holds both, the detector is made
    # to see nobody in those two: the third attempt (the greyed crop upside down) finds her. Between the two
    # there is nobody (all five attempts). The answer is the same whatever ran beside it.
    frame, left, right = two_people()
    region, margin = {"first attempt": (right, 0.5), "third attempt": (left, 2.0)}.get(case, (None, 0.5))
    if region is None:
        region = np.zeros_like(left)
        region[5:60, 290:350] = True
    process = posedetect._Detector.process.__func__
    calls, seen = [], []

    def detector(cls, im, c):
        calls.append(1)
        if case == "third attempt":
            # (the greyed crop is the first image asked for; the crop as it is has no pixel greyed)
            if not seen:
                seen.append(im.copy())
            if np.array_equal(im, seen[0]) or not (im == 128).all(axis=-1).any():
                return None, None
        return process(cls, im, c)
    monkeypatch.setattr(posedetect._Detector, "process", classmethod(detector))
    answers = []
    for parallel in (1, 2):
        monkeypatch.setattr(posedetect, "PARALLEL_ATTEMPTS", parallel)
        monkeypatch.setattr(posedetect._Detector, "_pool", None)
        calls.clear()
        answers.append(posedetect.detect(frame, region, margin, 0.5, 0.3))
        if parallel == 1:
            assert len(calls) == {"first attempt": 2, "third attempt": 3, "nobody": 5}[case]
    if case == "nobody":
        assert answers == [None, None]
        return
    (kp1, seg1, c1), (kp2, seg2, c2) = answers
    assert np.array_equal(kp1, kp2) and np.array_equal(seg1, seg2) and c1 == c2
    assert (posedetect.box_of(seg1 > 0.5)[0] > 320) == (case == "first attempt")  # the one on the region
