"""Synthetic dancer scenes with exact ground truth: the measuring stick for every
node and the default footage of `make demo`.

A layered scene seen by a moving camera: a textured background plate (far), the
dancer (a 2-D scaled-prismatic figure with capsule limbs and a swinging skirt),
and an occluding foreground object (near, with parallax). Every frame renders
independently from (preset, seed, frame), so any frame order or thread count
gives the same pixels.
"""
import functools
import math
import threading
from dataclasses import dataclass, field, replace

import numpy as np

from .skeleton import Skeleton

SUPERSAMPLE = 4  # coverage samples per pixel side: soft alpha is exact to 1/16


@dataclass(frozen=True)
class Preset:
    frames: int = 170
    width: int = 854
    height: int = 480
    camera: str = "translation"  # translation | similarity | affine | homography
    pan: tuple = (-1.6, 0.0)  # px per frame of the background
    wobble: float = 2.0  # px of hand-held shake
    rotation: float = 0.0  # degrees over the clip (similarity and up)
    zoom: float = 0.0  # relative scale change over the clip
    perspective: float = 0.0  # homography terms
    speed: float = 1.0  # dance tempo
    swing: float = 1.0  # limb amplitude (self-occlusion grows with it)
    texture: str = "rich"  # rich | flat
    noise: float = 0.006  # sensor noise, linear units
    illumination: float = 0.08  # fraction the light drops over the clip
    blur: int = 0  # motion-blur sub-frames (0: none)
    occluders: int = 1
    still: tuple = ((40, 75), (118, 140))  # frame ranges where the torso holds still
    depths: tuple = (10.0, 6.0, 3.0)  # background, figure, occluder (camera units)
    focal: float = 900.0


PRESETS = {
    "astaire": Preset(),
    "fast": Preset(speed=2.6, swing=1.2, blur=3, pan=(-4.0, 0.5)),
    "textureless": Preset(texture="flat"),
    "rotation_zoom": Preset(camera="similarity", rotation=12.0, zoom=0.25),
    "shear": Preset(camera="affine", rotation=4.0, zoom=0.1),
    "perspective": Preset(camera="homography", rotation=6.0, zoom=0.15, perspective=2e-5),
    "illumination": Preset(illumination=0.45),
    "occlusion": Preset(swing=1.7, occluders=3),
}


@dataclass(frozen=True)
class VirtualCamera:
    """A pinhole camera with the real camera's intrinsics and orientation, its centre moved by
    `translation` (x right, y down, z forward; camera units) from the real camera at the same frame."""
    name: str
    translation: tuple


VIEWS = {v.name: v for v in (VirtualCamera("left", (-0.8, 0.0, 0.0)), VirtualCamera("up", (0.0, -0.5, 0.0)),
                             VirtualCamera("dolly", (0.2, 0.0, 1.8)))}


def preset(name):
    if name not in PRESETS:
        raise KeyError(f"unknown synthetic preset '{name}' (presets: {', '.join(PRESETS)})")
    return PRESETS[name]


# ---------------------------------------------------------------------------
# Textures

def _noise(rng, h, w, octaves=5, base=8):
    """Multi-scale value noise in [0, 1]."""
    import cv2  # here, not at import: `import swgraph` loads no pip OpenCV
    out = np.zeros((h, w), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        cells = base * 2 ** o
        small = rng.random((max(2, h * cells // w + 2), cells + 2)).astype(np.float32)
        out += amp * cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.55
    out /= total
    return np.clip((out - out.min()) / max(1e-6, out.max() - out.min()), 0, 1)


@functools.lru_cache(maxsize=8)
def _background_plate(p: Preset, seed: int):
    """The background as a plate larger than the frame, linear RGB."""
    rng = np.random.default_rng([seed, 1])
    margin = int(abs(p.pan[0]) * p.frames + abs(p.pan[1]) * p.frames + 8 * p.wobble + 0.6 * max(p.width, p.height))
    h, w = p.height + 2 * margin // 2 + 200, p.width + margin + 200
    base = np.array([0.32, 0.26, 0.20], np.float32)
    if p.texture == "flat":
        plate = np.broadcast_to(base, (h, w, 3)).copy()
        plate += 0.015 * _noise(rng, h, w, octaves=2, base=3)[..., None]  # almost nothing to register on
    else:
        n = _noise(rng, h, w)
        fine = _noise(rng, h, w, octaves=3, base=64)
        grain = rng.random((h, w)).astype(np.float32)
        plate = base * (0.45 + 0.9 * n[..., None]) + 0.22 * (fine[..., None] - 0.5) + 0.05 * (grain[..., None] - 0.5)
        # Wallpaper stripes and a few bright panels: strong structure at several scales.
        xs = np.arange(w, dtype=np.float32)
        plate[..., 1] *= 0.9 + 0.1 * np.sin(xs / 23.0)[None, :]
        for _ in range(60):
            x0, y0 = int(rng.integers(0, w - 80)), int(rng.integers(0, h - 80))
            pw, ph = int(rng.integers(30, 160)), int(rng.integers(30, 120))
            plate[y0:y0 + ph, x0:x0 + pw] = rng.random(3).astype(np.float32) * 0.6 + 0.1
        # Flat, textureless regions (a plain wall and a dark floor band).
        plate[: h // 6, w // 3: w // 3 + w // 5] = [0.55, 0.55, 0.52]
        plate[int(h * 0.82):, :] = [0.08, 0.07, 0.06]
    return np.ascontiguousarray(np.clip(plate, 0.0, None).astype(np.float32)), margin


@functools.lru_cache(maxsize=8)
def _link_textures(seed: int, count: int):
    rng = np.random.default_rng([seed, 2])
    tiles = []
    for i in range(count):
        colour = rng.random(3).astype(np.float32) * 0.5 + 0.2
        n = _noise(rng, 64, 64, octaves=3, base=4)
        stripes = 0.5 + 0.5 * np.sin(np.arange(64, dtype=np.float32)[:, None] / (2.0 + i % 3))
        tiles.append(np.ascontiguousarray(colour * (0.6 + 0.3 * n[..., None] + 0.2 * stripes[..., None])))
    skirt = np.ascontiguousarray(np.array([0.6, 0.08, 0.1], np.float32) *
                                 (0.7 + 0.3 * _noise(rng, 64, 64, octaves=2, base=6)[..., None]))
    return tiles, skirt


# ---------------------------------------------------------------------------
# Motion

def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


@dataclass
class FrameTruth:
    state: np.ndarray  # the skeleton's state vector, frame coordinates
    joints: np.ndarray  # (links, 2, 2) start and end of every link
    order: list  # link drawing order, back to front
    to_plate: np.ndarray  # 3x3: frame pixel -> background plate pixel
    to_frame0: np.ndarray  # 3x3: frame pixel -> the same background point in frame 0
    skirt: np.ndarray = field(default=None)  # skirt polygon (frame px)
    still: bool = False


class Scene:
    def __init__(self, name="astaire", seed=0, **overrides):
        self.name = name
        self.seed = int(seed)
        self.p = replace(preset(name), **overrides) if overrides else preset(name)
        self.skeleton = Skeleton.load("full19")
        self.plate, self.margin = _background_plate(self.p, self.seed)
        self.tiles, self.skirt_tile = _link_textures(self.seed, len(self.skeleton.links))
        rng = np.random.default_rng([self.seed, 3])
        n = len(self.skeleton.links)
        self.phases = rng.random((n, 3)) * 2 * math.pi
        self.amps = np.array([0.10, 0.25, 0.9, 0.8, 0.9, 0.8, 0.45, 0.55, 0.45, 0.55]) * self.p.swing
        # Base positions at frame 0, mostly right of the frame: with parallax they sweep across it.
        self._recent, self._recent_lock = {}, threading.Lock()
        self.occluders = [(rng.uniform(0.6, 1.5), rng.uniform(0.0, 1.0)) for _ in range(self.p.occluders)]

    # -- time ---------------------------------------------------------------
    def _stillness(self, t):
        """1 where the torso holds still (the dominant-motion trap of the paper's Figure 2)."""
        s = 0.0
        for a, b in self.p.still:
            s = max(s, _smoothstep((t - a) / 4.0) * _smoothstep((b - t) / 4.0))
        return s

    def _tempo(self, t):
        """Dance time: smooth phases with fast bursts."""
        return self.p.speed * (t * 0.06 + 0.9 * math.sin(t * 0.045) ** 2 * math.sin(t * 0.11))

    # -- camera -------------------------------------------------------------
    def camera(self, t):
        """3x3 mapping frame pixels to background-plate pixels at frame t."""
        p = self.p
        cx, cy = p.width / 2, p.height / 2
        tx = self.margin / 2 + 100 - p.pan[0] * t + p.wobble * math.sin(0.37 * t) * math.sin(0.05 * t + 1)
        ty = self.margin / 4 + 100 - p.pan[1] * t + 0.5 * p.wobble * math.sin(0.29 * t + 2)
        if p.camera == "translation":
            return np.array([[1, 0, tx], [0, 1, ty], [0, 0, 1]], np.float64)
        u = t / max(1, p.frames - 1)
        ang = math.radians(p.rotation) * math.sin(math.pi * u)
        s = 1.0 + p.zoom * math.sin(0.5 * math.pi * u)
        c, sn = math.cos(ang) / s, math.sin(ang) / s
        m = np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1]], np.float64)
        centre = np.array([[1, 0, -cx], [0, 1, -cy], [0, 0, 1]], np.float64)
        back = np.array([[1, 0, cx + tx], [0, 1, cy + ty], [0, 0, 1]], np.float64)
        h = back @ m @ centre
        if p.camera == "affine":
            h[0, 1] += 0.05 * math.sin(math.pi * u)
        if p.camera == "homography":
            h[2, 0] = p.perspective * math.sin(math.pi * u)
            h[2, 1] = 0.5 * p.perspective * math.sin(math.pi * u)
        return h

    # -- the figure -----------------------------------------------------------
    def truth(self, t):
        p, sk = self.p, self.skeleton
        tau = self._tempo(t)
        still = self._stillness(t)
        n = len(sk.links)
        angles = np.array([l.angle for l in sk.links])
        wave = (np.sin(tau * 1.0 + self.phases[:, 0]) + 0.5 * np.sin(tau * 2.3 + self.phases[:, 1]))
        angles = angles + self.amps * wave
        angles[0] = -math.pi / 2 + (1 - still) * 0.12 * math.sin(tau * 0.8)
        scales = 1.0 - 0.28 * (0.5 - 0.5 * np.cos(tau * 1.7 + self.phases[sk.scalable, 2]))
        scales[0] = 1.0 - (1 - still) * 0.08 * (0.5 - 0.5 * math.cos(tau))
        to_plate = self.camera(t)
        # The dancer's hip moves about a spot on the stage (plate coordinates) and stops when still.
        hip_plate = np.array([self.margin / 2 + 100 + p.width * 0.5 + (1 - still) * 60 * math.sin(tau * 0.35),
                              self.margin / 4 + 100 + p.height * 0.58 + (1 - still) * 8 * math.sin(tau * 1.3), 1.0])
        hip = np.linalg.solve(to_plate, hip_plate)
        hip = hip[:2] / hip[2]
        state = np.concatenate([hip, angles, scales])
        joints = sk.joint_positions(state)
        # Depth order: arms and legs swap in front of / behind the torso as they swing.
        z = {i: math.sin(tau * 1.0 + self.phases[i, 0] + 0.6) for i in range(n)}
        z[0], z[1] = 0.0, 0.05
        order = sorted(range(n), key=lambda i: z[i])
        h0 = self.camera(0)
        to_frame0 = np.linalg.solve(h0, to_plate)
        to_frame0 /= to_frame0[2, 2]
        truth = FrameTruth(state, joints, order, to_plate, to_frame0, still=still > 0.5)
        truth.skirt = self._skirt(state, tau)
        return truth

    def _skirt(self, state, tau):
        joints, dirs, lengths = self.skeleton.forward(state)
        hip = joints[0]
        up = np.array([math.cos(dirs[0]), math.sin(dirs[0])])
        across = np.array([-up[1], up[0]])
        waist = hip + up * 0.28 * lengths[0]
        swing = 22 * math.sin(tau * 1.1) + 9 * math.sin(tau * 2.9)
        pts = [waist - 27 * across]
        for k in range(11):  # the hem: flares, swings and ripples
            u = k / 10.0
            offset = (u - 0.5) * 2 * (52 + 10 * math.sin(tau * 1.7))
            ripple = 6 * math.sin(9 * u + tau * 3.0)
            pts.append(hip - up * (58 + ripple) + across * (offset + swing * (0.6 + 0.4 * math.cos(math.pi * u))))
        pts.append(waist + 27 * across)
        return np.array(pts, np.float64)

    # -- rendering ------------------------------------------------------------
    def render(self, t):
        """Layers and composite of frame t (blurred over sub-frames if the preset says so).
        The last few frames are remembered: the real and virtual cameras of a frame share one render."""
        with self._recent_lock:
            if t in self._recent:
                return self._recent[t]
        out = self._render(t)
        with self._recent_lock:
            self._recent[t] = out
            while len(self._recent) > 4:
                self._recent.pop(next(iter(self._recent)))
        return out

    def _render(self, t):
        if self.p.blur > 1:
            subs = [self._render_instant(t + (k + 0.5) / self.p.blur - 0.5) for k in range(self.p.blur)]
            out = {k: np.mean([s[k] for s in subs], axis=0).astype(np.float32) for k in subs[0] if k != "truth"}
            out["truth"] = self.truth(t)
        else:
            out = self._render_instant(t)
        return self._finish(t, out)

    def _finish(self, t, layers):
        p = self.p
        light = self._light(t)
        bg = layers["background"] * light
        fig_a = layers["figure_alpha"][..., None]
        occ_a = layers["occluder_alpha"][..., None]
        comp = layers["figure_rgb"] * light + bg * (1 - fig_a)
        comp = layers["occluder_rgb"] * light + comp * (1 - occ_a)
        rng = np.random.default_rng([self.seed, 4, int(round(t * 1000))])
        image = np.clip(comp + rng.normal(0, p.noise, comp.shape).astype(np.float32), 0.0, None)
        alpha = (layers["figure_alpha"] * (1 - layers["occluder_alpha"])).astype(np.float32)
        z_bg, z_fig, z_occ = p.depths
        depth = np.stack([np.full(alpha.shape, z_bg, np.float32), layers["figure_depth"],
                          np.where(layers["occluder_alpha"] > 0, z_occ, np.inf).astype(np.float32)], axis=-1)
        return {"image": image.astype(np.float32), "alpha": alpha, "background": bg.astype(np.float32),
                "figure_alpha": layers["figure_alpha"], "occluder_alpha": layers["occluder_alpha"],
                "figure_rgb": (layers["figure_rgb"] * light).astype(np.float32),
                "occluder_rgb": (layers["occluder_rgb"] * light).astype(np.float32),
                "light": light, "depth": depth, "truth": layers["truth"]}

    # -- virtual cameras ----------------------------------------------------------
    def intrinsics(self):
        p = self.p
        return np.array([[p.focal, 0, p.width / 2], [0, p.focal, p.height / 2], [0, 0, 1]], np.float64)

    def layer_transfer(self, depth, view):
        """3x3: a pixel of the real camera on the fronto-parallel layer at `depth` -> the virtual view."""
        tx, ty, tz = view.translation
        f, cx, cy = self.p.focal, self.p.width / 2, self.p.height / 2
        s = depth / (depth - tz)
        return np.array([[s, 0, cx - s * cx - f * tx / (depth - tz)],
                         [0, s, cy - s * cy - f * ty / (depth - tz)], [0, 0, 1]], np.float64)

    def render_view(self, t, view, rendered=None):
        """The scene at frame t seen from a virtual camera, exactly: every layer is a plane at its
        depth, the background comes from the whole plate (so nothing is missing), no sensor noise.
        Returns RGB, the figure's visible alpha, and per-layer depth, like render()."""
        import cv2
        if isinstance(view, str):
            view = VIEWS[view]
        p = self.p
        r = rendered or self.render(t)
        size = (p.width, p.height)
        z_bg, z_fig, z_occ = p.depths
        a_bg = self.layer_transfer(z_bg, view)
        warp = dict(flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
        # Virtual pixel -> real pixel -> plate.
        bg = self.background_view(r["truth"].to_plate @ np.linalg.inv(a_bg))
        bg *= cv2.warpPerspective(r["light"], np.linalg.inv(a_bg), size, borderMode=cv2.BORDER_REPLICATE, **warp)

        def layer(rgb, alpha, depth):
            inv = np.linalg.inv(self.layer_transfer(depth, view))
            return (cv2.warpPerspective(rgb, inv, size, borderMode=cv2.BORDER_CONSTANT, **warp),
                    cv2.warpPerspective(alpha, inv, size, borderMode=cv2.BORDER_CONSTANT, **warp))
        fig_rgb, fig_a = layer(r["figure_rgb"], r["figure_alpha"], z_fig)
        occ_rgb, occ_a = layer(r["occluder_rgb"], r["occluder_alpha"], z_occ)
        comp = fig_rgb + bg * (1 - fig_a[..., None])
        comp = occ_rgb + comp * (1 - occ_a[..., None])
        depth = np.stack([np.full(fig_a.shape, z_bg, np.float32), np.where(fig_a > 0, z_fig, 0).astype(np.float32),
                          np.where(occ_a > 0, z_occ, 0).astype(np.float32)], axis=-1)
        return {"image": comp.astype(np.float32), "alpha": (fig_a * (1 - occ_a)).astype(np.float32),
                "depth": depth}

    def _light(self, t):
        """Slow illumination change: the light dims and warms over the clip, brighter on the left."""
        p = self.p
        u = t / max(1, p.frames - 1)
        gain = 1.0 - p.illumination * u
        xs = np.linspace(-1, 1, p.width, dtype=np.float32)
        ramp = 1.0 + 0.5 * p.illumination * u * (-xs)
        tint = np.array([1.0, 1.0 - 0.3 * p.illumination * u, 1.0 - 0.5 * p.illumination * u], np.float32)
        return (gain * ramp[None, :, None] * tint[None, None, :]).astype(np.float32)

    def _render_instant(self, t):
        p = self.p
        tr = self.truth(t)
        bg = self.background_view(tr.to_plate)
        fig_rgb = np.zeros((p.height, p.width, 3), np.float32)
        fig_a = np.zeros((p.height, p.width), np.float32)
        fig_z = np.full((p.height, p.width), np.inf, np.float32)
        joints, dirs, lengths = self.skeleton.forward(tr.state)
        z_fig = p.depths[1]
        elements = [("link", i) for i in tr.order]
        elements.insert(elements.index(("link", 0)) + 1, ("skirt", None))  # the skirt just over the torso
        for kind, i in elements:
            if kind == "link":
                l = self.skeleton.links[i]
                a, d = joints[i], np.array([math.cos(dirs[i]), math.sin(dirs[i])])
                box, cov, u, v = _capsule(a, a + d * lengths[i], l.width / 2, p.width, p.height)
                if box is None:
                    continue
                scale = lengths[i] / l.length
                colour = _sample(self.tiles[i], u / scale, v + l.width / 2)
            else:
                box, cov, u, v = _polygon(tr.skirt, p.width, p.height)
                if box is None:
                    continue
                colour = _sample(self.skirt_tile, u, v)
            x0, y0, x1, y1 = box
            fr, fa = fig_rgb[y0:y1, x0:x1], fig_a[y0:y1, x0:x1]
            fr[:] = colour * cov[..., None] + fr * (1 - cov[..., None])
            fa[:] = cov + fa * (1 - cov)
            fig_z[y0:y1, x0:x1] = np.where(cov > 0, z_fig, fig_z[y0:y1, x0:x1])
        occ_rgb = np.zeros_like(fig_rgb)
        occ_a = np.zeros_like(fig_a)
        for k, (fx, phase) in enumerate(self.occluders):
            self._occluder(tr, fx, phase, k, occ_rgb, occ_a)
        return {"background": bg, "figure_rgb": fig_rgb, "figure_alpha": fig_a, "figure_depth": fig_z,
                "occluder_rgb": occ_rgb, "occluder_alpha": occ_a, "truth": tr}

    def background_view(self, to_plate):
        """The plate seen through a camera (frame pixel -> plate pixel). Cubic, not bilinear: bilinear
        resampling blurs by an amount that depends on the sub-pixel phase, which would bias every
        registration measured on these frames towards whole-pixel shifts."""
        import cv2
        return cv2.warpPerspective(self.plate, to_plate, (self.p.width, self.p.height),
                                   flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REFLECT)

    def _occluder(self, tr, fx, phase, k, rgb, alpha):
        """A pole with leaves, nearer than the dancer: it moves with more parallax than the background."""
        p = self.p
        z_bg, _, z_occ = p.depths
        ratio = z_bg / z_occ
        # Where the plate point under the pole's base is seen, with the camera's travel scaled by parallax.
        origin = self.camera(0)
        shift = (np.linalg.solve(tr.to_plate, origin @ np.array([p.width * fx, p.height, 1.0])))
        shift = shift[:2] / shift[2] - np.array([p.width * fx, p.height])
        base = np.array([p.width * fx, p.height + 10.0]) + shift * ratio
        top = base + np.array([18 * math.sin(phase), -p.height * (0.55 + 0.2 * phase)])
        shapes = [(base, top, 7.0)]
        for j in range(5):
            c = base + (top - base) * (0.55 + 0.09 * j)
            leaf = np.array([math.cos(phase * 6 + j * 2.1), 0.35 * math.sin(phase * 5 + j)]) * 34
            shapes.append((c, c + leaf, 9.0))
        colour_pole = np.array([0.10, 0.07, 0.04], np.float32)
        colour_leaf = np.array([0.06, 0.22, 0.05], np.float32) * (1 + 0.3 * k)
        for s, (a, b, r) in enumerate(shapes):
            box, cov, _, _ = _capsule(a, b, r, p.width, p.height)
            if box is None:
                continue
            x0, y0, x1, y1 = box
            colour = colour_pole if s == 0 else colour_leaf
            rgb[y0:y1, x0:x1] = colour * cov[..., None] + rgb[y0:y1, x0:x1] * (1 - cov[..., None])
            alpha[y0:y1, x0:x1] = cov + alpha[y0:y1, x0:x1] * (1 - cov)

    # -- convenience ------------------------------------------------------------
    @property
    def frames(self):
        return self.p.frames


def _box(points, pad, w, h):
    x0 = int(max(0, math.floor(points[:, 0].min() - pad)))
    y0 = int(max(0, math.floor(points[:, 1].min() - pad)))
    x1 = int(min(w, math.ceil(points[:, 0].max() + pad) + 1))
    y1 = int(min(h, math.ceil(points[:, 1].max() + pad) + 1))
    return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None


def _capsule(a, b, r, w, h):
    """Coverage of a capsule (a segment thickened by r) on its bounding box, supersampled,
    and each pixel centre's coordinates (along, across) in the segment's frame."""
    box = _box(np.array([a, b]), r + 1, w, h)
    if box is None:
        return None, None, None, None
    x0, y0, x1, y1 = box
    s = SUPERSAMPLE
    ys = y0 + (np.arange((y1 - y0) * s) + 0.5) / s
    xs = x0 + (np.arange((x1 - x0) * s) + 0.5) / s
    d = b - a
    length2 = max(float(d @ d), 1e-12)
    px, py = xs[None, :] - a[0], ys[:, None] - a[1]
    along = np.clip((px * d[0] + py * d[1]) / length2, 0.0, 1.0)
    dx, dy = px - along * d[0], py - along * d[1]
    inside = (dx * dx + dy * dy <= r * r).astype(np.float32)
    cov = inside.reshape(y1 - y0, s, x1 - x0, s).mean(axis=(1, 3))
    cx, cy = np.meshgrid(np.arange(x0, x1) + 0.5 - a[0], np.arange(y0, y1) + 0.5 - a[1])
    n = np.sqrt(length2)
    u = (cx * d[0] + cy * d[1]) / n
    v = (-cx * d[1] + cy * d[0]) / n
    return box, cov, u.astype(np.float32), v.astype(np.float32)


def _polygon(pts, w, h):
    import cv2
    box = _box(pts, 1, w, h)
    if box is None:
        return None, None, None, None
    x0, y0, x1, y1 = box
    s = SUPERSAMPLE
    canvas = np.zeros(((y1 - y0) * s, (x1 - x0) * s), np.uint8)
    shift = 4  # sub-sample precision for fillPoly
    q = np.round((pts - [x0, y0]) * s * (1 << shift) - 0.5 * (1 << shift)).astype(np.int32)
    cv2.fillPoly(canvas, [q], 1, lineType=cv2.LINE_8, shift=shift)
    cov = canvas.reshape(y1 - y0, s, x1 - x0, s).mean(axis=(1, 3)).astype(np.float32)
    u, v = np.meshgrid(np.arange(x0, x1, dtype=np.float32), np.arange(y0, y1, dtype=np.float32))
    return box, cov, u, v


def _sample(tile, u, v):
    """Texture lookup with wrap-around, bilinear."""
    import cv2
    th, tw = tile.shape[:2]
    return cv2.remap(tile, np.mod(u, tw).astype(np.float32), np.mod(v, th).astype(np.float32),
                     interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
