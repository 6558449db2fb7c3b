"""PoseDetect: a learned figure prior. BlazePose (MediaPipe's wheel ships the model) run on the figure's
region of each frame gives 33 keypoints with a confidence each and a soft segmentation of that person.

The person kept is the one on the figure: the detector runs on a crop around where the figure is (the
init mask at the first frame; after it the `figure` input, the graph's matte of the frame before carried
into this one by the flow, or without it the person found at the frame before), and a detection counts only
if it overlaps that region and its colours are nearer the figure's than the background's (both as the init
mask saw them), so a crowd's most prominent person is not taken for the dancer. A
frame without such a detection has confidence 0 and an empty segmentation; the region carries on."""
import contextlib
import os
import threading

import numpy as np

from . import srgb
from .errors import GraphError
from .pynode import register_node

# BlazePose's 33 landmarks, in the model's order (mediapipe.solutions.pose.PoseLandmark).
LANDMARKS = ["nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
             "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder",
             "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_pinky",
             "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb", "left_hip", "right_hip",
             "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel", "right_heel",
             "left_foot_index", "right_foot_index"]
# The landmarks of the limbs and the torso: what a detection's confidence is judged by (a face alone is no figure).
BODY = [11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28]
MODEL_FILES = ("pose_detection/pose_detection.tflite", "pose_landmark/pose_landmark_full.tflite")


def bundled_model_dir():
    """The mediapipe package's modules folder, or "" where mediapipe is not installed."""
    import importlib.util
    spec = importlib.util.find_spec("mediapipe")
    if spec is None or not spec.submodule_search_locations:
        return ""
    return os.path.join(list(spec.submodule_search_locations)[0], "modules")


# Attempts run at once in PoseDetect's search (the inference releases the GIL): the two upright looks, which
# every search judges together, in one round; a search that misses takes three rounds instead of five.
PARALLEL_ATTEMPTS = min(2, os.cpu_count() or 1)


class _Detector:
    """MediaPipe Pose graphs, one per thread and setting (a graph is not thread-safe), on a pool of
    PARALLEL_ATTEMPTS threads. static_image_mode: every call stands alone, so any graph gives any image the
    same answer, whichever thread runs it."""
    _start_lock = threading.Lock()
    _local = threading.local()
    _pool = None

    @classmethod
    def process(cls, rgb8, min_confidence):
        graphs = cls._local.__dict__.setdefault("graphs", {})
        g = graphs.get(min_confidence)
        if g is None:
            with cls._start_lock:  # one at a time: stderr is held process-wide while MediaPipe starts
                # MediaPipe's and TensorFlow Lite's start-up chatter (INFO and WARNING lines on stderr) is not a
                # swgraph message: a run with --quiet prints nothing. Errors still show.
                import warnings
                warnings.filterwarnings("ignore", message="SymbolDatabase.GetPrototype", category=UserWarning)
                with _start_up_chatter_held():
                    import mediapipe as mp
                    # the frames this process saw before never matter (the cache keys a frame by its inputs
                    # only). model_complexity 1 is the model the wheel ships; the others would be downloaded.
                    g = mp.solutions.pose.Pose(static_image_mode=True, model_complexity=1, enable_segmentation=True,
                                               min_detection_confidence=min_confidence)
                    r = g.process(rgb8)  # the first call logs too
                graphs[min_confidence] = g
        else:
            r = g.process(rgb8)
        kp = None
        if r.pose_landmarks is not None:
            kp = np.array([[l.x, l.y, l.visibility] for l in r.pose_landmarks.landmark], np.float64)
        seg = None if r.segmentation_mask is None else np.array(r.segmentation_mask, np.float32)
        return kp, seg

    @classmethod
    def in_order(cls, images, min_confidence):
        """process() over an iterable of images, yielding each result in order: PARALLEL_ATTEMPTS at a time,
        the next round started only once the caller has judged this one's results and asks for more."""
        with cls._start_lock:
            if cls._pool is None:
                from concurrent.futures import ThreadPoolExecutor
                cls._pool = ThreadPoolExecutor(PARALLEL_ATTEMPTS, thread_name_prefix="swgraph-pose")
        from collections import deque
        images = iter(images)
        pending = deque()
        def start_round():
            while len(pending) < PARALLEL_ATTEMPTS:
                im = next(images, None)
                if im is None:
                    break
                pending.append(cls._pool.submit(cls.process, im, min_confidence))
        try:
            start_round()
            while pending:
                result = pending.popleft().result()
                yield result
                if not pending:
                    start_round()
        finally:
            for f in pending:
                f.cancel()  # the caller has its answer: what has not started never will


class _start_up_chatter_held:
    """stderr (the file descriptor, where MediaPipe's C++ logs) held in a temporary file while MediaPipe starts:
    its INFO and WARNING lines are dropped, and everything it said is shown if starting fails."""

    def __enter__(self):
        import sys
        import tempfile
        sys.stderr.flush()
        self.held = tempfile.TemporaryFile()
        self.saved = os.dup(2)
        os.dup2(self.held.fileno(), 2)
        return self

    def __exit__(self, kind, value, tb):
        import sys
        sys.stderr.flush()
        os.dup2(self.saved, 2)
        os.close(self.saved)
        if kind is not None:
            self.held.seek(0)
            sys.stderr.write(self.held.read().decode(errors="replace"))
        self.held.close()
        return False


def alpha_of(image, name, frame):
    """The full-frame matte of an image value, in the channel every node takes for one (its A, its only one, or
    R of a grey mask saved as colour)."""
    from ._core import matte_channel
    c = matte_channel(image)
    if c < 0:
        raise GraphError(f"needs a matte (an A channel, a single channel or a grey R G B), got channels "
                         f"{''.join(image.channels)}", port=name, frame=frame)
    return image.full()[..., c]


def box_of(mask):
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    return [float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)]


def crop_around(box, margin, width, height):
    """The square around a box grown by margin x its larger side on each side, clipped to the frame."""
    x0, y0, x1, y1 = box
    side = max(x1 - x0, y1 - y0) * (1 + 2 * margin)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    X0, Y0 = int(max(0, np.floor(cx - side / 2))), int(max(0, np.floor(cy - side / 2)))
    X1, Y1 = int(min(width, np.ceil(cx + side / 2))), int(min(height, np.ceil(cy + side / 2)))
    return X0, Y0, X1, Y1


def grow(mask, px):
    import cv2
    r = max(1, int(round(px)))
    # A square's dilation costs the same at any size (an ellipse's grows with it).
    return cv2.dilate(mask.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1))) > 0


HISTOGRAM_BINS = 8  # per sRGB channel: 512 bins, coarse enough for a figure's few hundred pixels per bin


def histogram(rgb8, mask):
    """The normalised joint colour histogram of the 8-bit pixels under a bool mask."""
    import cv2
    h = cv2.calcHist([rgb8], [0, 1, 2], mask.astype(np.uint8), [HISTOGRAM_BINS] * 3, [0, 256] * 3).ravel()
    return h / max(float(h.sum()), 1.0)


def appearance_of(rgb, mask, margin):
    """The figure's colours and those of the background around it (the rest of the crop PoseDetect would
    search), as one list: what a detection is judged by at later frames."""
    box = box_of(mask)
    height, width = mask.shape
    X0, Y0, X1, Y1 = crop_around(box, margin, width, height)
    crop = srgb.encode8(rgb[Y0:Y1, X0:X1, :3])
    m = mask[Y0:Y1, X0:X1]
    ring = ~grow(m, 0.05 * max(box[2] - box[0], box[3] - box[1]))
    return np.concatenate([histogram(crop, m), histogram(crop, ring)])


def looks_like_the_figure(crop, person, appearance):
    """Whether a detected person's colours are nearer the figure's than the background's (Bhattacharyya
    distance): a bystander the figure passes is made of the background's colours."""
    import cv2
    n = HISTOGRAM_BINS ** 3
    h = histogram(crop, person).astype(np.float32)
    figure, background = appearance[:n].astype(np.float32), appearance[n:].astype(np.float32)
    return cv2.compareHist(h, figure, cv2.HISTCMP_BHATTACHARYYA) < cv2.compareHist(h, background, cv2.HISTCMP_BHATTACHARYYA)


def detect(rgb, region, margin, min_confidence, min_overlap, appearance=None):
    """The person on `region` (a bool mask of where the figure is expected, or None: anywhere) in a linear
    RGB frame, and if `appearance` (appearance_of) is given, one whose colours are the figure's. Returns
    (keypoints 33 x 3 in px with confidences, segmentation H x W, confidence) or None."""
    height, width = rgb.shape[:2]
    box = [0, 0, width, height] if region is None else box_of(region)
    if box is None:
        return None
    X0, Y0, X1, Y1 = crop_around(box, margin if region is not None else 0.0, width, height)
    crop = srgb.encode8(rgb[Y0:Y1, X0:X1, :3])
    # With everything beyond the figure's reach (its region grown by a fifth of its size) greyed out, so that the
    # detector's most prominent person has to be on it (beside a crowd, the crop as it is shows a bystander
    # first); then the crop as it is (a reach that cut the person short); then the greyed crop turned upside
    # down and on either side (the detector finds upright people best; a dancer on his head is one too).
    attempts = [(0, True), (0, False), (180, True), (90, True), (270, True)] if region is not None else [(0, False)]
    hidden = []

    def images():
        for rotation, grey in attempts:
            im = crop
            if grey:
                if not hidden:
                    reach = grow(region[Y0:Y1, X0:X1], 0.2 * max(box[2] - box[0], box[3] - box[1]))
                    hidden.append(crop.copy())
                    hidden[0][~reach] = 128
                im = hidden[0]
            if rotation:
                im = np.ascontiguousarray(np.rot90(im, k=rotation // 90))
            yield im

    # Of the two upright looks, the person that overlaps the region most; else the first turned one whose person
    # is the figure, in this order, whatever ran beside it.
    best = None
    with contextlib.closing(_Detector.in_order(images(), min_confidence)) as results:
        for i, ((rotation, grey), (kp, seg)) in enumerate(zip(attempts, results)):
            if i == 2 and best is not None:
                break
            if kp is None or seg is None:
                continue
            if rotation:
                # Back into the crop's frame: the mask turned back, the points' normalised coordinates with it.
                seg = np.ascontiguousarray(np.rot90(seg, k=-(rotation // 90)))
                for _ in range(rotation // 90):
                    kp = np.stack([1 - kp[:, 1], kp[:, 0], kp[:, 2]], axis=1)
            person = seg > 0.5
            area = int(person.sum())
            if area == 0:
                continue
            iou = 1.0
            if region is not None:
                inter = int((person & region[Y0:Y1, X0:X1]).sum())
                iou = inter / (area + int(region.sum()) - inter)
                if iou < min_overlap:
                    continue  # somebody else
            if appearance is not None and not looks_like_the_figure(crop, person, appearance):
                continue  # somebody else, where the figure was
            if best is None or iou > best[0]:
                best = (iou, kp, seg, person)
            if i >= 1:
                break
    if best is None:
        return None
    _, kp, seg, person = best
    # The person's segmentation only: the model's faint values over the rest of the crop are no figure (a
    # likelihood downstream would lift them), so it is cut to the person's mask grown by a twentieth of its size.
    pbox = box_of(person)
    seg = seg * grow(person, 0.05 * max(pbox[2] - pbox[0], pbox[3] - pbox[1]))
    full = np.zeros((height, width), np.float32)
    full[Y0:Y1, X0:X1] = seg
    pts = np.empty((33, 3))
    pts[:, 0] = X0 + kp[:, 0] * (X1 - X0)
    pts[:, 1] = Y0 + kp[:, 1] * (Y1 - Y0)
    pts[:, 2] = np.clip(kp[:, 2], 0, 1)
    return pts, full, float(np.median(pts[BODY, 2]))


@register_node
class PoseDetect:
    doc = ("A learned figure prior: BlazePose (MediaPipe) on the figure's region of each frame, 33 keypoints "
           "with a confidence each and a soft segmentation of the person on the figure, not the crowd's most "
           "prominent")
    version = 5
    sequential = True  # the region searched follows the figure from frame to frame
    inputs = [("image", "Image", "the frame (linear RGB)"),
              ("init_mask", "Image", "the figure where the detector starts (A or its only channel; FrameHold of the "
               "first frame's mask): the person kept is the one on it. Without it, the most prominent person", True),
              ("figure", "Image", "where the figure is at this frame before the detection (A or its only channel: "
               "the previous frame's final matte carried by the flow, Propagate.matte): searched instead of the "
               "region carried from the frame before", True)]
    outputs = [("keypoints", "Floats", "x y confidence per BlazePose landmark (33, python/swgraph/posedetect.py: "
                "LANDMARKS), px; all 0 where no person was found"),
               ("segmentation", "Image", "p(person) of the person kept (A); 0 where none was found"),
               ("confidence", "Number", "how far to trust the detection, 0..1: the median confidence of the "
                "limbs' and torso's keypoints; 0 where no person was found on the figure"),
               ("region", "Image", "where the figure is expected at the next frame: this frame's person, or the "
                "region carried from the frame before where none was found (A)"),
               ("appearance", "Floats", "the figure's colour histogram and its surroundings', from init_mask where "
                "the detector starts: a detection must look more like the first than the second (empty without "
                "init_mask)")]
    params = [("margin", "float", 0.5, "the crop searched: the region's box grown by this fraction of its larger "
               "side on each side"),
              ("min_confidence", "float", 0.5, "the person detector's score below which nobody is found"),
              ("min_overlap", "float", 0.3, "the least intersection over union of a detected person with the "
               "figure's region (where it was at the frame before) for it to be the figure (true person masks "
               "overlap the frame before's by 0.5 and more on the DAVIS clips, docs/person.md)")]

    def compute(self, ctx):
        t = ctx.frame
        folder = bundled_model_dir()
        if not folder:
            raise GraphError("needs the mediapipe package (make setup installs it)", frame=t)
        for f in MODEL_FILES:
            if not os.path.isfile(os.path.join(folder, f)):
                raise GraphError(f"missing model file {os.path.join(folder, f)} (make setup installs it)", frame=t)
        margin = ctx.param("margin")
        if not 0 <= margin <= 4:
            raise GraphError("margin must be 0 to 4", port="margin", frame=t)
        min_overlap = ctx.param("min_overlap")
        if not 0 <= min_overlap <= 1:
            raise GraphError("min_overlap must be 0 to 1", port="min_overlap", frame=t)
        min_confidence = ctx.param("min_confidence")
        if not 0 < min_confidence < 1:
            raise GraphError("min_confidence must be between 0 and 1", port="min_confidence", frame=t)

        image = ctx.input("image")
        if not {"R", "G", "B"} <= set(image.channels):
            raise GraphError("needs an RGB image", port="image", frame=t)
        if image.width == 0 or image.height == 0:
            raise GraphError("needs a frame and got an image of no size (a Read's missing frame, as black?)",
                             port="image", frame=t)
        px = image.full()
        rgb = np.stack([px[..., image.channels.index(c)] for c in "RGB"], axis=-1)
        height, width = rgb.shape[:2]
        previous = ctx.previous("region")
        appearance = []
        figure = ctx.input("figure")
        if figure is not None and (figure.width, figure.height) != (width, height):
            raise GraphError("the figure's format differs from the image's", port="figure", frame=t)
        where = alpha_of(figure, "figure", t) > 0.5 if figure is not None and previous is not None else None
        if where is not None and where.any():
            region = where
            appearance = ctx.previous("appearance")
        elif previous is not None:
            region = alpha_of(previous, "region", t) > 0.5
            appearance = ctx.previous("appearance")
        elif ctx.input("init_mask") is not None:
            m = ctx.input("init_mask")
            if (m.width, m.height) != (width, height):
                raise GraphError("the mask's format differs from the image's", port="init_mask", frame=t)
            region = alpha_of(m, "init_mask", t) > 0.5
            if region.any():
                appearance = appearance_of(rgb, region, margin).tolist()
        else:
            region = None
        if region is not None and not region.any():
            region = None  # an empty mask says nothing of where the figure is
        found = detect(rgb, region, margin, min_confidence, min_overlap,
                       np.asarray(appearance) if len(appearance) else None)
        if found is None:
            keypoints, seg, confidence = np.zeros((33, 3)), None, 0.0
            carried = region
        else:
            keypoints, seg, confidence = found
            carried = seg > 0.5
        from ._core import Image
        return {"keypoints": [float(v) for v in keypoints.ravel()],
                "segmentation": _window(seg, width, height, Image),
                "confidence": confidence,
                "region": _window(None if carried is None else carried.astype(np.float32), width, height, Image),
                "appearance": [float(v) for v in appearance]}


def _window(alpha, width, height, Image):
    """An A image holding only the box where alpha is nonzero (an empty one where alpha is None or 0)."""
    if alpha is None or not (alpha > 0).any():
        return Image(np.zeros((0, 0, 1), np.float32), ["A"], width, height, 0, 0)
    ys, xs = np.nonzero(alpha > 0)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    return Image(np.ascontiguousarray(alpha[y0:y1, x0:x1, None]), ["A"], width, height, int(x0), int(y0))
