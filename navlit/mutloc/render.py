"""Synthetic images for §3.5: a small vectorised ray caster (textured rectangles and shaded
balls) and marker detection by hue thresholding.

The thesis rendered its simulation in Blender; here every pixel's ray is intersected with the
scene in numpy — rectangles (floor, walls, robot bodies, an ArUco board) textured through
``cv2.remap``, balls shaded Lambertian (scaling a colour keeps its hue, so hue thresholding
sees one hue per ball). Balls are intersected only inside their projected bounding box, so a
frame of balls alone costs about a millisecond.

Coordinates: a :class:`Camera` holds its pose in a *world* frame as ``R_wc`` (columns = the
camera's x, y, z axes in world coordinates) and centre ``c``; camera frames are x right, y down,
z forward, as in the thesis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .geometry import check_intrinsics

__all__ = ["Camera", "Quad", "Ball", "render", "texture", "aruco_texture", "HUES", "ball_bgr", "detect_balls",
           "world_to_camera"]

#: OpenCV hues (0–179) of the marker balls: red, yellow, green, blue, magenta
HUES = {"red": 0, "yellow": 30, "green": 60, "blue": 115, "magenta": 150}


def ball_bgr(hue: int, value: int = 255) -> tuple[int, int, int]:
    """A fully saturated BGR colour of OpenCV ``hue``."""
    hsv = np.uint8([[[hue, 255, value]]])
    return tuple(int(v) for v in cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0])


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: intrinsics ``K``, image ``size`` = (width, height), pose in the world."""

    K: np.ndarray
    R_wc: np.ndarray
    c: np.ndarray
    size: tuple = (960, 540)

    def __post_init__(self):
        object.__setattr__(self, "K", check_intrinsics(self.K))
        R = np.asarray(self.R_wc, float)
        if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9):
            raise ValueError("R_wc must be a 3x3 rotation")
        object.__setattr__(self, "R_wc", R)
        object.__setattr__(self, "c", np.asarray(self.c, float).reshape(3))

    def to_camera(self, X):
        """World points (..., 3) in this camera's frame."""
        return (np.asarray(X, float) - self.c) @ self.R_wc

    def project(self, X):
        """Pixels (..., 2) and depths (...) of world points."""
        Xc = self.to_camera(X)
        h = Xc @ self.K.T
        with np.errstate(divide="ignore", invalid="ignore"):
            return h[..., :2] / h[..., 2:], Xc[..., 2]

    def rays(self):
        """Unit ray directions (H, W, 3) in world coordinates through pixel centres."""
        w, h = self.size
        u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        Ki = np.linalg.inv(self.K)
        d = np.stack([u, v, np.ones_like(u)], -1) @ Ki.T
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return d @ self.R_wc.T


def world_to_camera(cam_a: Camera, cam_b: Camera):
    """(R, t) with X_b = R X_a + t for points in the frames of cameras a and b — i.e. eq (3.3)
    with {p} = a, {q} = b."""
    R = cam_b.R_wc.T @ cam_a.R_wc
    t = cam_b.R_wc.T @ (cam_a.c - cam_b.c)
    return R, t


@dataclass(frozen=True)
class Quad:
    """A textured rectangle ``origin + s·u + r·v`` (s, r ∈ [0, 1], u ⟂ v); texture column runs
    along u, row along v."""

    origin: np.ndarray
    u: np.ndarray
    v: np.ndarray
    texture: np.ndarray   # (h, w, 3) uint8 BGR
    name: str = ""

    def __post_init__(self):
        for k in ("origin", "u", "v"):
            object.__setattr__(self, k, np.asarray(getattr(self, k), float).reshape(3))
        if abs(self.u @ self.v) > 1e-9 * np.linalg.norm(self.u) * np.linalg.norm(self.v):
            raise ValueError("Quad: u and v must be perpendicular")

    def corners(self):
        return np.array([self.origin, self.origin + self.u, self.origin + self.u + self.v, self.origin + self.v])


@dataclass(frozen=True)
class Ball:
    """A sphere of ``radius`` at ``center`` with BGR ``color``."""

    center: np.ndarray
    radius: float
    color: tuple
    name: str = ""

    def __post_init__(self):
        object.__setattr__(self, "center", np.asarray(self.center, float).reshape(3))


_PYRAMIDS: dict = {}


def _pyramid(tex, levels: int = 6):
    key = id(tex)
    if key not in _PYRAMIDS or _PYRAMIDS[key][0] is not tex:
        if len(_PYRAMIDS) > 64:
            _PYRAMIDS.clear()
        pyr = [tex]
        while len(pyr) < levels and min(pyr[-1].shape[:2]) > 8:
            pyr.append(cv2.pyrDown(pyr[-1]))
        _PYRAMIDS[key] = (tex, pyr)
    return _PYRAMIDS[key][1]


def _sample_mipmapped(tex, s, r):
    """Trilinear (mipmapped) texture lookup at texture coordinates s, r ∈ [0, 1] (H, W): the
    pyramid level follows the texels-per-pixel footprint, so distant floor does not alias."""
    th, tw = tex.shape[:2]
    S, R = s * (tw - 1), r * (th - 1)
    gx = np.maximum(np.abs(np.diff(S, axis=1, append=S[:, -1:])), np.abs(np.diff(R, axis=1, append=R[:, -1:])))
    gy = np.maximum(np.abs(np.diff(S, axis=0, append=S[-1:])), np.abs(np.diff(R, axis=0, append=R[-1:])))
    lod = np.log2(np.maximum(np.maximum(gx, gy), 1.0))
    pyr = _pyramid(tex)
    lod = np.minimum(lod, len(pyr) - 1)
    lo = np.floor(lod).astype(int)
    frac = (lod - lo)[..., None]
    out = np.zeros(s.shape + (3,), np.float32)
    for k in range(int(lo.max()) + 2 if lo.size else 1):
        if k >= len(pyr):
            break
        wk = np.where(lo == k, 1.0 - frac[..., 0], 0.0) + np.where(lo == k - 1, frac[..., 0], 0.0)
        if not wk.any():
            continue
        f = 2.0 ** -k
        mx = (S * f).astype(np.float32)
        my = (R * f).astype(np.float32)
        out += wk[..., None] * cv2.remap(pyr[k], mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def _clip_near(poly, near):
    """Sutherland–Hodgman: the part of a convex polygon (m, 3) with z >= near."""
    out = []
    m = len(poly)
    for i in range(m):
        a, b = poly[i], poly[(i + 1) % m]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            f = (near - a[2]) / (b[2] - a[2])
            out.append(a + f * (b - a))
    return np.array(out).reshape(-1, 3)


_RAYS_CACHE: dict = {}


def _camera_rays(cam: Camera):
    """Camera-frame ray directions (H, W, 3), cached per (K, size)."""
    key = (cam.K.tobytes(), cam.size)
    if key not in _RAYS_CACHE:
        if len(_RAYS_CACHE) > 8:
            _RAYS_CACHE.clear()
        w, h = cam.size
        u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        Ki = np.linalg.inv(cam.K).astype(np.float32)
        d = np.stack([u, v, np.ones_like(u)], -1) @ Ki.T
        _RAYS_CACHE[key] = (d / np.linalg.norm(d, axis=-1, keepdims=True)).astype(np.float32)
    return _RAYS_CACHE[key]


def render(cam: Camera, quads=(), balls=(), *, background=(60, 60, 60), light=(0.3, -1.0, -0.4),
           noise: float = 0.0, rng=None):
    """Render ``quads`` and ``balls`` seen by ``cam``. Returns (BGR uint8 image (H, W, 3), depth
    (H, W) along the optical axis, inf where nothing was hit). ``noise``: std of Gaussian
    intensity noise added to every channel."""
    w, h = cam.size
    img = np.empty((h, w, 3), np.uint8)
    img[..., 0], img[..., 1], img[..., 2] = background
    depth = np.full((h, w), np.inf, np.float32)
    if quads:
        rays = _camera_rays(cam)                       # camera frame
        for q in quads:
            Xc = cam.to_camera(q.corners())
            vis = _clip_near(Xc, 1e-3)                 # the part in front of the camera
            if len(vis) < 3:
                continue
            uv = vis[:, :2] / vis[:, 2:] @ cam.K[:2, :2].T + cam.K[:2, 2]
            x0, y0 = np.clip(np.floor(uv.min(0)).astype(int) - 1, 0, [w, h])
            x1, y1 = np.clip(np.ceil(uv.max(0)).astype(int) + 2, 0, [w, h])
            if x0 >= x1 or y0 >= y1:
                continue
            dc = rays[y0:y1, x0:x1]
            o = Xc[0].astype(np.float32)
            u = (q.u @ cam.R_wc).astype(np.float32)
            v = (q.v @ cam.R_wc).astype(np.float32)
            n = np.cross(u, v)
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                lam = (o @ n) / (dc @ n)                 # ray length to the plane
                P = dc * lam[..., None] - o
                s = (P @ u) / (u @ u)
                r = (P @ v) / (v @ v)
                z = lam * dc[..., 2]
                hit = (lam > 1e-6) & (s >= 0) & (s <= 1) & (r >= 0) & (r <= 1) & (z < depth[y0:y1, x0:x1])
            if not hit.any():
                continue
            tex = _sample_mipmapped(q.texture, np.where(hit, s, 0), np.where(hit, r, 0))
            img[y0:y1, x0:x1][hit] = tex[hit]
            depth[y0:y1, x0:x1][hit] = z[hit]
    L = np.asarray(light, float)
    L /= np.linalg.norm(L)
    Lc = L @ cam.R_wc
    Ki = np.linalg.inv(cam.K)
    for b in balls:
        C = cam.to_camera(b.center)
        if C[2] <= b.radius:
            continue
        # bounding box of the projected sphere (conservative)
        rr = b.radius / np.sqrt(max(C @ C - b.radius**2, 1e-12)) * np.linalg.norm(C)
        ctr = cam.K @ (C / C[2])
        half = 1.5 * cam.K[0, 0] * rr / C[2] + 2
        x0, x1 = int(max(ctr[0] - half, 0)), int(min(ctr[0] + half + 1, w))
        y0, y1 = int(max(ctr[1] - half, 0)), int(min(ctr[1] + half + 1, h))
        if x0 >= x1 or y0 >= y1:
            continue
        uu, vv = np.meshgrid(np.arange(x0, x1, dtype=float), np.arange(y0, y1, dtype=float))
        d = np.stack([uu, vv, np.ones_like(uu)], -1) @ Ki.T
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        bq = d @ C
        disc = bq**2 - (C @ C - b.radius**2)
        hit = disc > 0
        lam = bq - np.sqrt(np.where(hit, disc, 0))
        z = lam * d[..., 2]
        hit &= (lam > 0) & (z < depth[y0:y1, x0:x1])
        if not hit.any():
            continue
        N = (d * lam[..., None] - C) / b.radius
        shade = 0.45 + 0.55 * np.clip(-(N @ Lc), 0, 1)
        patch = img[y0:y1, x0:x1]
        patch[hit] = np.clip(np.asarray(b.color, np.float32) * shade[hit, None] + 0.5, 0, 255).astype(np.uint8)
        depth[y0:y1, x0:x1][hit] = z[hit]
    if noise > 0:   # a random window of a fixed bank of N(0, 1) samples, scaled: 4x cheaper than drawing
        rng = np.random.default_rng() if rng is None else rng
        bank = _noise_bank(h, w)
        oy, ox = rng.integers(0, _BANK_PAD, 2)
        f = img.astype(np.float32)
        f += float(noise) * bank[oy:oy + h, ox:ox + w]
        img = np.clip(f, 0, 255, out=f).astype(np.uint8)
    return img, depth


_BANK_PAD = 64
_BANKS: dict = {}


def _noise_bank(h, w):
    if (h, w) not in _BANKS:
        _BANKS[(h, w)] = np.random.default_rng(12345).standard_normal((h + _BANK_PAD, w + _BANK_PAD, 3), np.float32)
    return _BANKS[(h, w)]


def texture(rng, size=(512, 512), *, scales=(2, 6, 18, 48), gray: bool = True, base=(150, 150, 150),
            discs: bool = True):
    """A procedural texture rich in corners and blobs for feature matching: sums of smoothed
    noise at several scales plus random dark and light discs and bars; low saturation by default
    (so it never looks like a marker to hue thresholding)."""
    h, w = size
    t = np.zeros((h, w), np.float32)
    for s in scales:
        n = rng.normal(size=(max(h // s, 2), max(w // s, 2))).astype(np.float32)
        t += cv2.resize(n, (w, h), interpolation=cv2.INTER_CUBIC) * (s ** 0.5)
    t = (t - t.mean()) / (t.std() + 1e-9)
    img = np.clip(base[0] + 35 * t, 0, 255).astype(np.uint8)
    img = np.repeat(img[..., None], 3, axis=2)
    for _ in range(int(h * w / 2500) if discs else 0):
        c = (int(rng.integers(w)), int(rng.integers(h)))
        g = int(rng.choice([25, 230]))
        if rng.uniform() < 0.5:
            cv2.circle(img, c, int(rng.integers(3, 14)), (g, g, g), -1, lineType=cv2.LINE_AA)
        else:
            d = rng.integers(4, 24, 2)
            cv2.rectangle(img, c, (c[0] + int(d[0]), c[1] + int(d[1])), (g, g, g), -1)
    if not gray:
        tint = rng.uniform(0.85, 1.15, 3)
        img = np.clip(img * tint, 0, 255).astype(np.uint8)
    return img


def aruco_texture(marker_id: int = 0, pixels: int = 200, border_bits: int = 1,
                  dictionary=cv2.aruco.DICT_4X4_50):
    """An ArUco marker image (black on white, with a white quiet zone) as a BGR texture; the
    marker proper spans the central ``pixels - 2·pad`` pixels (returned as the second value, the
    fraction of the texture the black square covers)."""
    d = cv2.aruco.getPredefinedDictionary(dictionary)
    inner = cv2.aruco.generateImageMarker(d, marker_id, pixels, borderBits=border_bits)
    pad = pixels // 6
    img = np.full((pixels + 2 * pad, pixels + 2 * pad), 255, np.uint8)
    img[pad:pad + pixels, pad:pad + pixels] = inner
    return np.repeat(img[..., None], 3, axis=2), pixels / (pixels + 2 * pad)


def detect_balls(img, hues, *, hue_tol: int = 10, min_sat: int = 120, min_val: int = 50, min_area: int = 4,
                 reject_border: bool = True):
    """Centroids (n, 2) of the largest blob of each hue in ``hues`` (OpenCV hue units) by hue
    thresholding in HSV; rows of undetected balls are NaN, and so are blobs touching the image
    border when ``reject_border`` (a ball cut by the border has a biased centroid). Returns
    (uv, area)."""
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    uv = np.full((len(hues), 2), np.nan)
    area = np.zeros(len(hues), int)
    for k, hue in enumerate(hues):
        lo, hi = int(hue) - hue_tol, int(hue) + hue_tol
        mask = cv2.inRange(hsv, (max(lo, 0), min_sat, min_val), (min(hi, 179), 255, 255))
        if lo < 0:      # hue is circular: red wraps at 0/180
            mask |= cv2.inRange(hsv, (180 + lo, min_sat, min_val), (179, 255, 255))
        if hi > 179:
            mask |= cv2.inRange(hsv, (0, min_sat, min_val), (hi - 180, 255, 255))
        n, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n <= 1:
            continue
        j = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        if stats[j, cv2.CC_STAT_AREA] < min_area:
            continue
        x, y, bw, bh = stats[j, :4]
        if reject_border and (x == 0 or y == 0 or x + bw >= img.shape[1] or y + bh >= img.shape[0]):
            continue
        uv[k] = cents[j]
        area[k] = stats[j, cv2.CC_STAT_AREA]
    return uv, area
