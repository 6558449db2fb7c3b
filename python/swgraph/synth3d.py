"""Synthetic static 3-D scenes with exact ground truth: the measuring stick for image-based rendering
(novel-view synthesis by pixel transfer, paper section 3).

A scene is a few layers (integer ids) of textured planar quads (parallelograms in 3-D; boxes are 4-6 of
them). `Scene.render(camera)` ray-casts one ray through every pixel centre (no antialiasing: the result is
exactly what a pinhole sees at pixel centres), nearest hit wins, and looks the surface colour up at the
exact hit point in an analytic procedural texture defined on the quad's own (u, v) in scene units, so every
view sees the same surface colours. Only numpy is needed (this module does not touch swgraph._core).

    from swgraph import synth3d
    s = synth3d.scene("room")                       # 854 x 480, 50-degree horizontal field of view
    ref = s.layer_image()                           # H x W x 5 float32, R G B A Z: the reference view
    bg = s.layer_image([0])                         # layer 0 alone, also where nearer layers hide it
    gt = s.render((0.2, 0, 0, 0, 3, 0))             # the exact novel view: rgb alpha z layer prim

Conventions (those of nodes/common/ibr.h): pinhole, square pixels, focal f in pixels, principal point
(cx, cy) = (width / 2, height / 2) unless given, pixel (x, y) has its centre at (x + 0.5, y + 0.5).
Reference camera coordinates: x right, y down, z forward. A view's pose maps reference coordinates to the
view's: X_view = R X_ref + t. A virtual camera [tx ty tz rx ry rz] is the camera's centre in reference
coordinates and its tilt (about x), pan (about y) and roll (about z) in degrees; its rotation in the
reference frame is R_cw = Ry(ry) Rx(rx) Rz(rz), so R = R_cw^T and t = -R_cw^T C (`pose_of`). Depth `z` is
along the view's optical axis. Colours are linear, in [0, 1].

Presets (geometry fixed per preset; the seed changes the textures only):
- "room": layer 0 a back wall (z = 8) and a floor (y = 1, y is down), layer 1 a box turned 30 degrees and a
  panel turned 50 degrees about y (stretching: intralayer holes), layer 2 a near pillar (z ~ 2.6) in
  front of the wall, the floor and the panel (moving the camera disoccludes: interlayer holes).
- "box": one layer (all id 0): the wall, the floor and a box, so depth discontinuities lie inside a layer.
- "planes": one layer (all id 0): a textured back wall (z = 8) and four fronto-parallel textured planes at
  depths 2.2 to 6 in front of it (quads 1-4): the disocclusions a sideways move opens beside them are the
  wall's alone.
- "planar": a single textured plane, tilted about x and y, that fills the view (every pair of views is
  related by a homography: the degenerate case for the fundamental matrix; 1/z is linear in x, y).
"""
import math
import zlib
from dataclasses import dataclass

import numpy as np

ZERO = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
LIGHT = np.array([-0.45, -0.8, -0.4]) / np.linalg.norm([-0.45, -0.8, -0.4])  # fixed, view-independent


# ---------------------------------------------------------------------------------------------- cameras
def camera_for(width, height, focal=0):
    """(f, cx, cy) of a width x height format: the centre as principal point; focal <= 0 gives a
    50-degree horizontal field of view, f = (width / 2) / tan(25 deg)."""
    f = float(focal) if focal and focal > 0 else (width / 2.0) / math.tan(math.radians(25.0))
    return f, width / 2.0, height / 2.0


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float64)


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float64)


def pose_of(camera):
    """(R, t) of a virtual camera [tx ty tz rx ry rz] (degrees): X_view = R X_ref + t, as swg::ibr::pose_of
    (nodes/common/ibr.cpp): R = (Ry Rx Rz)^T, t = -R C."""
    c = [float(v) for v in camera]
    if len(c) != 6:
        raise ValueError("a camera is 6 numbers: tx ty tz rx ry rz")
    centre = np.array(c[:3])
    r_cw = _ry(math.radians(c[4])) @ _rx(math.radians(c[3])) @ _rz(math.radians(c[5]))
    return r_cw.T.copy(), -r_cw.T @ centre


def centre_of(camera):
    """The camera's centre in reference coordinates."""
    R, t = pose_of(camera)
    return -R.T @ t


def backproject(z, intrinsics, camera=ZERO):
    """Reference-coordinate 3-D points (H, W, 3, float64) of the pixel centres of a depth map `z` seen by
    `camera` with intrinsics (f, cx, cy). Pixels with z <= 0 come out as NaN."""
    f, cx, cy = intrinsics
    h, w = z.shape
    x = (np.arange(w) + 0.5 - cx) / f
    y = (np.arange(h) + 0.5 - cy) / f
    zz = np.where(z > 0, z.astype(np.float64), np.nan)
    pv = np.stack([x[None, :] * zz, y[:, None] * zz, zz], axis=-1)
    R, t = pose_of(camera)
    return (pv - t) @ R  # R^T (X_view - t), row form


def project(points, intrinsics, camera=ZERO):
    """Project reference-coordinate points (..., 3) into `camera`: returns (x, y, z) with (x, y) continuous
    pixel coordinates (pixel (i, j) spans [i, i + 1) x [j, j + 1), its centre at + 0.5) and z the depth
    along the view's optical axis."""
    f, cx, cy = intrinsics
    R, t = pose_of(camera)
    pv = np.asarray(points, dtype=np.float64) @ R.T + t
    z = pv[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return f * pv[..., 0] / z + cx, f * pv[..., 1] / z + cy, z


# ---------------------------------------------------------------------------------------------- geometry
@dataclass
class Quad:
    """A textured parallelogram: points origin + u * edge_u + v * edge_v, 0 <= u, v <= 1 (reference
    coordinates, scene units). Two-sided. `material` names a procedural texture (MATERIALS); `key` seeds it."""
    origin: np.ndarray
    edge_u: np.ndarray
    edge_v: np.ndarray
    layer: int = 0
    material: str = "plaster"
    key: int = 0

    def __post_init__(self):
        self.origin = np.asarray(self.origin, dtype=np.float64)
        self.edge_u = np.asarray(self.edge_u, dtype=np.float64)
        self.edge_v = np.asarray(self.edge_v, dtype=np.float64)
        n = np.cross(self.edge_u, self.edge_v)
        if np.linalg.norm(n) == 0:
            raise ValueError("degenerate quad")
        self.normal = n / np.linalg.norm(n)
        a = np.cross(self.edge_v, n)
        b = np.cross(n, self.edge_u)
        self._a = a / (self.edge_u @ a)  # u = (P - origin) . _a
        self._b = b / (self.edge_v @ b)  # v = (P - origin) . _b
        self.shade = 0.45 + 0.55 * abs(float(self.normal @ LIGHT))

    @property
    def size(self):
        return float(np.linalg.norm(self.edge_u)), float(np.linalg.norm(self.edge_v))


def box(bottom_centre, size, yaw=0.0, layer=0, material="wood", key=0, bottom=False):
    """A box standing on its bottom face: bottom_centre (x, y, z) (y down, so the box goes up to
    y - height), size (width along x, height, depth along z) before the turn, yaw degrees about y. Returns
    its quads: four sides and the top (and the bottom if asked: 5 or 6 quads)."""
    w, h, d = size
    R = _ry(math.radians(yaw))
    c = np.asarray(bottom_centre, dtype=np.float64)

    def p(x, y, z):  # local: x in [-w/2, w/2], y in [0, -h], z in [-d/2, d/2]
        return c + R @ np.array([x, y, z], dtype=np.float64)

    ex, ey, ez = R @ np.array([w, 0, 0.0]), R @ np.array([0, -h, 0.0]), R @ np.array([0, 0, d])
    faces = [
        (p(-w / 2, 0, -d / 2), ex, ey),  # front (towards -z)
        (p(w / 2, 0, d / 2), -ex, ey),  # back
        (p(-w / 2, 0, d / 2), ez * -1, ey),  # left
        (p(w / 2, 0, -d / 2), ez, ey),  # right
        (p(-w / 2, -h, -d / 2), ex, ez),  # top
    ]
    if bottom:
        faces.append((p(-w / 2, 0, -d / 2), ex, ez))
    return [Quad(o, u, v, layer, material, key * 16 + i) for i, (o, u, v) in enumerate(faces)]


# ---------------------------------------------------------------------------------------------- textures
_M32 = 0xFFFFFFFF


_H1, _H2 = np.uint32(374761393), np.uint32(668265263)


def _finish(h):
    u = np.uint32
    h ^= h >> u(13)
    h *= u(1274126177)
    h ^= h >> u(16)
    h *= u(2654435761)
    h ^= h >> u(15)
    return h * (1.0 / 4294967296.0)


def _hash(ix, iy, key):
    """Deterministic uniform [0, 1) per integer lattice point (ix, iy) and integer key (uint32 arithmetic,
    wrapping)."""
    u = np.uint32
    return _finish(ix.astype(u) * _H1 + iy.astype(u) * _H2 + u((int(key) * 2246822519) & _M32))


def _vnoise(x, y, key):
    """Smooth value noise, period-free, C1, values in [0, 1), lattice spacing 1."""
    ix, iy = np.floor(x), np.floor(y)
    fx, fy = x - ix, y - iy
    sx, sy = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy)
    hx = ix.astype(np.int64).astype(np.uint32) * _H1 + np.uint32((int(key) * 2246822519) & _M32)
    hy = iy.astype(np.int64).astype(np.uint32) * _H2
    h0 = hx + hy
    h1 = h0 + _H2
    a, b = _finish(h0.copy()), _finish(h0 + _H1)
    c, d = _finish(h1.copy()), _finish(h1 + _H1)
    return (a + (b - a) * sx) * (1 - sy) + (c + (d - c) * sx) * sy


def _fbm(x, y, key, cell, octaves=4):
    """Multi-scale value noise in [0, 1): octaves from `cell` (scene units) down by halves."""
    total, norm, amp = 0.0, 0.0, 1.0
    for o in range(octaves):
        s = cell / (2 ** o)
        total = total + amp * _vnoise(x / s + 17.3 * o, y / s - 5.1 * o, key * 31 + o)
        norm += amp
        amp *= 0.55
    return total / norm


def _mix(c0, c1, t):
    t = np.clip(t, 0, 1)[..., None]
    return np.asarray(c0)[None, :] * (1 - t) + np.asarray(c1)[None, :] * t


def _cells(x, y, w, h, offset=0.0):
    """Running-bond cells of w x h: (column, row, local x, local y) with odd rows shifted by offset * w."""
    row = np.floor(y / h)
    xs = x + offset * w * (row.astype(np.int64) & 1)
    col = np.floor(xs / w)
    return col.astype(np.int64), row.astype(np.int64), xs - col * w, y - row * h


def _edge(lx, ly, w, h, m):
    """1 inside a cell, 0 on its border strips of width m (sharp: a point-sampled mortar line)."""
    return ((lx > m) & (lx < w - m) & (ly > m) & (ly < h - m)).astype(np.float64)


def _bricks(x, y, key):
    w, h, m = 0.5, 0.22, 0.018
    col, row, lx, ly = _cells(x, y, w, h, 0.5)
    r = _hash(col, row, key)
    base = _mix([0.42, 0.12, 0.06], [0.62, 0.30, 0.14], r)
    grain = _fbm(x, y, key + 1, 0.12, 4)
    dirt = _fbm(x, y, key + 2, 1.6, 2)
    rgb = base * (0.65 + 0.6 * grain[:, None]) * (0.7 + 0.5 * dirt[:, None])
    mortar = np.array([0.55, 0.53, 0.48])[None, :] * (0.8 + 0.3 * grain[:, None])
    inside = _edge(lx, ly, w, h, m)[:, None]
    return mortar * (1 - inside) + rgb * inside


def _tiles(x, y, key):
    w, m = 0.5, 0.02
    col, row, lx, ly = _cells(x, y, w, w)
    chk = ((col + row) & 1).astype(np.float64)
    r = _hash(col, row, key)
    base = _mix([0.75, 0.72, 0.66], [0.10, 0.11, 0.14], chk)
    vein = np.abs(np.sin(9.0 * (x + 0.6 * y) + 7.0 * _fbm(x, y, key + 1, 0.4, 4)))
    fine = _fbm(x, y, key + 2, 0.05, 3)
    rgb = base * (0.8 + 0.35 * r[:, None]) * (0.75 + 0.35 * fine[:, None])
    rgb = rgb * (0.7 + 0.3 * vein[:, None] ** 0.3)
    inside = _edge(lx, ly, w, w, m)[:, None]
    return rgb * inside + np.array([0.22, 0.2, 0.18])[None, :] * (1 - inside)


def _wood(x, y, key):
    w, m = 0.16, 0.008
    col = np.floor(x / w).astype(np.int64)
    lx = x - col * w
    r = _hash(col, col * 0 + 7, key)
    base = _mix([0.45, 0.25, 0.10], [0.75, 0.50, 0.25], r)
    warp = _fbm(x, y, key + 1, 0.3, 3)
    ring = 0.5 + 0.5 * np.sin(60.0 * lx + 11.0 * y * (0.5 + r) + 9.0 * warp)
    fine = _fbm(x, y, key + 2, 0.04, 3)
    rgb = base * (0.7 + 0.3 * ring[:, None]) * (0.8 + 0.3 * fine[:, None])
    gap = ((lx > m) & (lx < w - m)).astype(np.float64)[:, None]
    return rgb * gap + np.array([0.08, 0.05, 0.03])[None, :] * (1 - gap)


_PALETTE = np.array([[0.85, 0.20, 0.15], [0.95, 0.75, 0.15], [0.15, 0.45, 0.80], [0.15, 0.65, 0.35],
                     [0.90, 0.90, 0.85], [0.10, 0.10, 0.12], [0.60, 0.25, 0.60], [0.95, 0.50, 0.25]])


def _poster(x, y, key):
    """Coloured patches (a checker of random palette entries), discs, stripes and noise: edges at every
    orientation and detail from 2 cm to a metre."""
    s = 0.14
    col, row = np.floor(x / s).astype(np.int64), np.floor(y / s).astype(np.int64)
    pick = (_hash(col, row, key) * len(_PALETTE)).astype(np.int64)
    rgb = _PALETTE[pick]
    # Discs on a coarser lattice.
    d = 0.45
    dc, dr = np.floor(x / d), np.floor(y / d)
    ox = _hash(dc.astype(np.int64), dr.astype(np.int64), key + 3)
    oy = _hash(dc.astype(np.int64), dr.astype(np.int64), key + 4)
    dist = np.hypot(x - (dc + 0.25 + 0.5 * ox) * d, y - (dr + 0.25 + 0.5 * oy) * d)
    disc = (dist < 0.13 * d + 0.08 * d * ox).astype(np.float64)
    rgb = rgb * (1 - disc[:, None]) + _PALETTE[(ox * 8).astype(np.int64) % 8] * 0.8 * disc[:, None]
    stripe = (np.sin(40.0 * (0.8 * x - 0.6 * y)) > 0.6).astype(np.float64)
    rgb = rgb * (1 - 0.45 * stripe[:, None])
    n = _fbm(x, y, key + 1, 0.5, 5)
    return rgb * (0.6 + 0.6 * n[:, None])


def _stone(x, y, key):
    w, h, m = 0.35, 0.3, 0.012
    col, row, lx, ly = _cells(x, y, w, h, 0.5)
    r = _hash(col, row, key)
    base = _mix([0.35, 0.36, 0.38], [0.62, 0.60, 0.55], r)
    n = _fbm(x, y, key + 1, 0.25, 5)
    speck = (_vnoise(x / 0.015, y / 0.015, key + 2) > 0.82).astype(np.float64)
    rgb = base * (0.6 + 0.7 * n[:, None]) * (1 - 0.35 * speck[:, None])
    inside = _edge(lx, ly, w, h, m)[:, None]
    return rgb * inside + np.array([0.12, 0.12, 0.13])[None, :] * (1 - inside)


def _plaster(x, y, key):
    n = _fbm(x, y, key, 0.8, 6)
    band = (np.abs(((y / 0.6) % 1.0) - 0.5) < 0.04).astype(np.float64)
    rgb = _mix([0.55, 0.52, 0.45], [0.85, 0.80, 0.70], n)
    return rgb * (1 - 0.5 * band[:, None])


MATERIALS = {"bricks": _bricks, "tiles": _tiles, "wood": _wood, "poster": _poster, "stone": _stone,
             "plaster": _plaster}


# ---------------------------------------------------------------------------------------------- scenes
class Scene:
    """A static scene of textured quads seen through pinhole cameras of one format and one focal length.

    quads: list of Quad; width, height: the format; focal: pixels (<= 0: 50-degree horizontal field of
    view). `intrinsics` is (f, cx, cy); `layers` the sorted layer ids."""

    def __init__(self, quads, width=854, height=480, focal=0, name="custom", seed=0):
        self.quads = list(quads)
        self.width, self.height = int(width), int(height)
        self.intrinsics = camera_for(self.width, self.height, focal)
        self.focal = self.intrinsics[0]
        self.name, self.seed = name, seed
        self.layers = sorted({q.layer for q in self.quads})

    def _select(self, layers):
        if layers is None:
            return list(range(len(self.quads)))
        keep = {int(l) for l in ([layers] if np.isscalar(layers) else layers)}
        return [i for i, q in enumerate(self.quads) if q.layer in keep]

    def cast(self, origin, dirs, layers=None):
        """Nearest hits of rays origin + s * dirs (reference coordinates; origin (3,) or (N, 3), dirs
        (N, 3)), s > 0, among the quads of `layers` (None: all). Returns (s, prim, u, v): s inf and prim
        -1 where nothing is hit; ties go to the lower quad index."""
        dirs = np.asarray(dirs, dtype=np.float64)
        origin = np.asarray(origin, dtype=np.float64)
        n = dirs.shape[0]
        best = np.full(n, np.inf)
        prim = np.full(n, -1, dtype=np.int32)
        bu, bv = np.zeros(n), np.zeros(n)
        for i in self._select(layers):
            q = self.quads[i]
            rel = origin - q.origin
            den = dirs @ q.normal
            num = -(rel @ q.normal)
            with np.errstate(divide="ignore", invalid="ignore"):
                s = num / den
            ok = np.isfinite(s) & (s > 1e-9) & (s < best)
            u = rel @ q._a + s * (dirs @ q._a)
            ok &= (u >= 0) & (u <= 1)
            v = rel @ q._b + s * (dirs @ q._b)
            ok &= (v >= 0) & (v <= 1)
            best[ok] = s[ok]
            prim[ok] = i
            bu[ok] = u[ok]
            bv[ok] = v[ok]
        return best, prim, bu, bv

    def rays(self, camera=ZERO):
        """(centre (3,), dirs (H*W, 3)) of the pixel-centre rays of `camera` in reference coordinates,
        scaled so that the ray parameter is the depth along the view's optical axis."""
        f, cx, cy = self.intrinsics
        R, t = pose_of(camera)
        x = (np.arange(self.width) + 0.5 - cx) / f
        y = (np.arange(self.height) + 0.5 - cy) / f
        d = np.empty((self.height, self.width, 3))
        d[..., 0] = x[None, :]
        d[..., 1] = y[:, None]
        d[..., 2] = 1.0
        return -R.T @ t, d.reshape(-1, 3) @ R  # R^T d, row form

    def shade(self, prim, u, v):
        """Linear RGB (N, 3) of surface points given by quad index and (u, v) (prim -1: black)."""
        rgb = np.zeros((prim.shape[0], 3))
        for i in np.flatnonzero(np.bincount(prim + 1, minlength=len(self.quads) + 1)[1:]):
            q = self.quads[i]
            sel = prim == i
            lu, lv = q.size
            c = MATERIALS[q.material](u[sel] * lu, v[sel] * lv, q.key)
            rgb[sel] = c * q.shade
        return np.clip(rgb, 0.0, 1.0)

    def render(self, camera=ZERO, layers=None):
        """Ray-cast the view of `camera` [tx ty tz rx ry rz] (reference coordinates, degrees), one ray per
        pixel centre, among the quads of `layers` (None: all; an id or a list of ids). Returns float32
        arrays rgb (H, W, 3, linear), alpha (H, W: 1 hit, 0 nothing), z (H, W: depth along the view's
        optical axis, 0 where nothing) and int32 arrays layer (H, W: -1 where nothing) and prim (H, W: the
        quad index, -1 where nothing)."""
        centre, dirs = self.rays(camera)
        s, prim, u, v = self.cast(centre, dirs, layers)
        hit = prim >= 0
        h, w = self.height, self.width
        ids = np.array([q.layer for q in self.quads] + [-1], dtype=np.int32)
        return {
            "rgb": self.shade(prim, u, v).reshape(h, w, 3).astype(np.float32),
            "alpha": hit.reshape(h, w).astype(np.float32),
            "z": np.where(hit, s, 0.0).reshape(h, w).astype(np.float32),
            "layer": ids[prim].reshape(h, w),
            "prim": prim.reshape(h, w),
        }

    def layer_image(self, layers=None, camera=ZERO, with_id=False):
        """The view as the C++ IBR nodes take a layer: (H, W, 5) float32 R G B A Z (with_id: (H, W, 6),
        R G B A Z L with L the layer id, 0 where nothing). Defaults: every layer, the reference camera."""
        r = self.render(camera, layers)
        chans = [r["rgb"], r["alpha"][..., None], r["z"][..., None]]
        if with_id:
            chans.append(np.maximum(r["layer"], 0).astype(np.float32)[..., None])
        return np.concatenate(chans, axis=-1)

    def visible(self, points, camera=ZERO, layers=None, rtol=1e-5):
        """Whether reference-coordinate points (..., 3) on the scene's surfaces are seen by `camera`:
        nothing among the quads of `layers` lies strictly between the camera's centre and the point, and
        the point is in front of the camera (exact, by casting a ray to each point; not sampled at pixel
        centres; whether the point falls inside the frame is not checked). NaN points are not visible.
        E.g. the pixels of a novel view that the reference view also sees:
        scene.visible(backproject(view['z'], scene.intrinsics, camera))."""
        p = np.asarray(points, dtype=np.float64)
        shape = p.shape[:-1]
        p = p.reshape(-1, 3)
        c = centre_of(camera)
        finite = np.all(np.isfinite(p), axis=1)
        dirs = np.where(finite[:, None], p - c, 1.0)
        s, _, _, _ = self.cast(c, dirs, layers)
        R, _ = pose_of(camera)
        front = (dirs @ R.T)[:, 2] > 0
        return (finite & front & (s >= 1.0 - rtol)).reshape(shape)


def _key(name, seed, i):
    return zlib.crc32(f"{name}:{int(seed)}:{i}".encode()) & 0x7FFFFFFF


def _room_background(floor_y=1.0, wall_z=8.0):
    return [
        Quad([-7.0, -4.5, wall_z], [14.0, 0, 0], [0, 5.5, 0], 0, "bricks"),  # back wall: x -7..7, y -4.5..1
        Quad([-7.0, floor_y, -3.0], [14.0, 0, 0], [0, 0, wall_z + 3.0], 0, "tiles"),  # floor: z -3..8
    ]


def _slanted_panel(layer):
    # A 1.4 x 1.6 poster panel standing on the floor right of the pillar, turned 50 degrees about y so that
    # it recedes from x = 1.0, z = 4.3 to x = 1.9, z = 5.37 (strongly foreshortened in the reference view).
    R = _ry(math.radians(-50.0))
    return [Quad([1.0, -0.6, 4.3], R @ np.array([1.4, 0, 0]), [0, 1.6, 0], layer, "poster")]


def _fronto_planes():
    # One layer (all id 0): a textured back wall (z = 8) filling the view and four fronto-parallel textured
    # planes at different depths in front of it (z 2.2 to 6), the kind of real scene (objects before a
    # wall) where a camera moved sideways opens a disocclusion beside each plane that only the wall behind
    # it may fill. The wall is quad 0, the planes quads 1-4 (`prim` says which surface a pixel sees).
    def plane(x0, y0, z, width, height, material):
        return Quad([x0, y0, z], [width, 0, 0], [0, height, 0], 0, material)

    # Laid out apart (in the reference view, 320 x 180: x 20-70, 110-150, 190-220, 250-285 px), so that
    # for a sideways move of up to 0.3 each disocclusion is bordered by its plane and the wall only.
    return [plane(-7.0, -4.5, 8.0, 14.0, 9.0, "bricks"),
            plane(-1.23, -0.44, 3.0, 0.45, 0.88, "poster"),
            plane(-0.66, -0.92, 4.5, 0.52, 1.05, "wood"),
            plane(0.52, -0.35, 6.0, 0.53, 1.57, "stone"),
            plane(0.58, -0.39, 2.2, 0.22, 0.58, "tiles")]


def _presets():
    return {
        "room": lambda: _room_background()
        + box([-1.3, 1.0, 5.3], (1.3, 1.1, 1.0), yaw=30.0, layer=1, material="wood")
        + _slanted_panel(1)
        + box([0.55, 1.0, 2.6], (0.36, 4.0, 0.36), yaw=20.0, layer=2, material="stone"),
        "box": lambda: _room_background()
        + box([-0.2, 1.0, 4.2], (1.4, 1.3, 1.1), yaw=35.0, layer=0, material="wood"),
        "planar": lambda: [Quad(_ry(math.radians(30.0)) @ _rx(math.radians(-20.0)) @ np.array([-8.0, -5.0, 0])
                                + [0, 0, 6.0],
                                _ry(math.radians(30.0)) @ _rx(math.radians(-20.0)) @ np.array([16.0, 0, 0]),
                                _ry(math.radians(30.0)) @ _rx(math.radians(-20.0)) @ np.array([0, 10.0, 0]),
                                0, "poster")],
        "planes": _fronto_planes,
    }


PRESETS = tuple(_presets())


def scene(name="room", width=854, height=480, seed=0, focal=0):
    """A preset scene ("room", "box", "planes", "planar"; see the module doc) for a width x height format. The
    geometry is fixed per preset and in scene units (it does not scale with the format); `seed` changes
    the textures. Deterministic from (name, seed)."""
    presets = _presets()
    if name not in presets:
        raise ValueError(f"unknown synth3d scene {name!r}; presets: {', '.join(presets)}")
    quads = presets[name]()
    for i, q in enumerate(quads):
        q.key = _key(name, seed, i)
    return Scene(quads, width, height, focal, name, seed)
