"""Occlusion-aware 3D localization, §4.4.2: energies eq (4.15)–(4.19), MH and a gradient optimiser.

Over a window of ``L`` frames with known camera poses, each car ``C_i`` has dimensions ``B^i``
(length, width, height; constant) and, on the ground plane, a position ``m^i(t)`` and a yaw
``ω^i(t)``. Static cars have one position and keep the yaw of their initialisation ("yaw angles
for static objects are not optimized"); moving cars have a position and yaw per frame. The
negative log-likelihood is

``E = λ_track Σ_t E_track + Σ_t Σ_i (λ_detect E_detect + λ_dyn E_dyn + λ_size E_size)``,
``λ = (1, 1, 10, 7)``, with

* ``E_track`` (eq 4.15): the expected reprojection error of the point tracks between frames
  ``t-1`` and ``t`` over the association density ``a^{ij}(λ)`` of eq (4.11) — quadrature on the
  reflection nodes, approximate transmission eq (4.8) through every car. A ray that no car
  reflects (mass ``1 - Σ_i ∫ a^{ij}``) reaches the background, which costs a constant ``ρ_bg``;
  without that term the energy would be lowest with every car moved out of every ray. The
  reprojection error is robustified, ``ρ(E) = τ² ln(1 + E/τ²)``. Unit of the sum over tracks: a
  car's tracks in one frame pair count as at most ``track_cap`` tracks (weights ``min(n, cap)/n``),
  so that a near car with thousands of tracks — whose ellipsoid puts the reflections in front of
  its true faces, and whose track energy is lowest with the car shrunk — does not outweigh the
  size prior by orders of magnitude. *NoOcc*: ``a^{ij}`` without the
  transmission (every car claims every ray it meets);
* ``E_detect`` (eq 4.19): ``1 / S'(B̄^i(t))``, the inverse of the fitted detection-score mixture
  eq (4.16) at the hypothesised box (the image box of the car's projected cuboid), with each
  component's covariance augmented by ``ρ_i ρ_iᵀ``, ``ρ_i`` the occlusion probability eq (4.17) at
  the four edges of that box (eq 4.18), scaled to pixels by ``c_occ`` × the box width/height. Θ of
  an edge is the smallest of its values at ``edge_samples`` points along the edge: the visible box
  a detector reports moves an edge only where all of it is hidden (sampled at the midpoint alone, a
  corner occluder marks three edges, and the rank-one widening then misses the one that moved).
  *NoOcc*: no augmentation;
* ``E_dyn``: constant-velocity smoothness of moving cars (acceleration, yaw rate change, side slip);
* ``E_size``: a Gaussian prior on dimensions around the mean KITTI car, with the spread of the
  synthetic cars (per car and frame).

MH and L-BFGS optimise the same function from the same start: :func:`energy_and_gradient` (float64,
numpy), the numba kernels of :mod:`~navlit.occlusion.frame_kernel` (per-(frame, car) ellipsoids and
conics, E_detect) and :mod:`~navlit.occlusion.track_kernel` (E_track) with their exact gradients, and
the chain rule by hand through the rest. :func:`energy` is the same function in torch (the kernels
wrapped as autograd functions; differentiable with autograd), and ``energy(..., reference=True)`` the
plain torch expressions of every term, the reference the kernels are tested against.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from . import geometry as G
from .detection import fit_score_gmm
from .model import AXIS_SCALE, K_OCC, ZETA_HALF_WIDTH, reflection_constant
from .scenes import MEAN_CAR_DIMS, RoadScene, Tracks, car_labels, detect, frame_pair

__all__ = ["EnergyConfig", "TERMS", "Window", "Layout", "make_window", "initialise", "unpack", "energy",
           "energy_terms", "energy_and_gradient", "edge_occlusion", "metropolis_hastings", "lbfgs", "hessian_diagonal", "point_cloud_fit", "localization_errors",
           "state_to_numpy"]

#: the energy combinations of Table 4.3: (occlusion in E_track, occlusion in E_detect)
TERMS = {"trackNoOcc+detectNoOcc": (False, False), "trackNoOcc+detect": (False, True),
         "track+detectNoOcc": (True, False), "track+detect": (True, True)}


@dataclass(frozen=True)
class EnergyConfig:
    """Weights (the thesis' λ) and the parameters of each energy term."""

    w_track: float = 1.0
    w_detect: float = 1.0
    w_dyn: float = 10.0
    w_size: float = 7.0
    occ_track: bool = True
    occ_detect: bool = True
    tau_px: float = 4.0  # robust scale of the reprojection error
    rho_bg: float = 16.0 * float(np.log(2.0))  # background cost = ρ(E = τ²); chosen on validation windows
    c_occ: float = 1.0  # occlusion covariance: ρ_i = Θ × c_occ × box width / height (px): a hidden edge may lie anywhere in the box
    sigma_acc: float = 0.05  # m per frame², E_dyn
    sigma_yaw_rate: float = 0.02  # rad per frame, E_dyn
    sigma_side: float = 0.05  # m per frame of side slip, E_dyn
    sigma_dims: tuple = (0.25, 0.07, 0.07)  # E_size: s.d. of (l, w, h) of the synthetic cars (scenes.make_road_scene)
    n_depth: int = 16  # reflection nodes per (point, car)
    detect_form: str = "inverse"  # "inverse": 1/S' as eq (4.19); "nll": -ln S' 
    axis_scale: float = 1.24  # ellipsoid semi-axes / half-dimensions here (association: AXIS_SCALE); validation windows
    track_norm: str = "background"  # "background": Σ∫aρ + (1 - Σ∫a)⁺ ρ_bg; "assoc": a normalised over cars + background
    bg_mass: float = 0.05  # weight of the background hypothesis in the "assoc" normalisation
    sigma_track_px: float = float(np.sqrt(0.5))  # E_track in units of 2σ² px²; 1/√2 is the thesis' exp(-E) of eq (4.12)
    edge_samples: tuple = (0.1, 0.3, 0.5, 0.7, 0.9)  # where Θ of eq (4.17) is sampled along each box edge; min over them
    track_weight: str = "per_car"  # "sum": Σ_j as written in eq (4.15); "per_car": a car-frame's tracks count as ≤ track_cap
    track_cap: float = 300.0  # "per_car": each of a car-frame's n candidate tracks weighs min(n, track_cap) / n

    def with_terms(self, name: str) -> "EnergyConfig":
        occ_t, occ_d = TERMS[name]
        return EnergyConfig(**{**self.__dict__, "occ_track": occ_t, "occ_detect": occ_d})


@dataclass
class Window:
    """Everything the energy needs about ``L`` frames: cameras, detections (fitted eq 4.16),
    point tracks between consecutive frames, and the ground truth for scoring."""

    K: np.ndarray
    size: tuple
    frames: np.ndarray  # (L,) scene frame numbers
    cam_R: np.ndarray  # (L, 3, 3) world -> camera
    cam_t: np.ndarray  # (L, 3)
    cam_yaw: np.ndarray  # (L,)
    cars: np.ndarray  # (N,) scene car indices
    dynamic: np.ndarray  # (N,) from the tracker
    det_car: np.ndarray  # (D,) index into cars
    det_frame: np.ndarray  # (D,) index into frames
    det_box: np.ndarray  # (D, 4) NMS box
    gmm_A: np.ndarray  # (D, C) zero-padded
    gmm_mu: np.ndarray  # (D, C, 4)
    gmm_Lam: np.ndarray  # (D, C, 4, 4)
    pair_frame: np.ndarray  # (P,) index t of the pair (t-1, t), 1..L-1
    prev: np.ndarray  # (P, 2)
    cur: np.ndarray  # (P, 2)
    cand: np.ndarray  # (P, N) point may lie on the car (inside its dilated detection box at t-1)
    label: np.ndarray  # (P,) ground truth car index into cars, or -1
    true_pos: np.ndarray  # (L, N, 3) world
    true_yaw: np.ndarray  # (L, N)
    true_dims: np.ndarray  # (N, 3)
    occluded: np.ndarray  # (N,) some frame shows less than 80 % of the car
    seed: int = 0

    @property
    def n_frames(self) -> int:
        return len(self.frames)

    @property
    def n_cars(self) -> int:
        return len(self.cars)


def make_window(scene: RoadScene, tracks: Tracks, t0: int, n_frames: int, renders=None, min_detections: int = 2,
                dilate: float = 0.15, max_components: int = 2) -> Window:
    """The window of frames ``t0 … t0 + n_frames - 1``: cars detected in at least ``min_detections``
    frames, the score mixtures fitted to their detections, and the tracks between frames.
    ``renders`` (optional) is the list of :func:`~navlit.occlusion.scenes.render` outputs per frame."""
    frames = np.arange(t0, t0 + n_frames)
    if t0 < 0 or frames[-1] >= scene.n_frames or n_frames < 2:
        raise ValueError(f"window {t0}..{frames[-1]} does not fit the sequence of {scene.n_frames} frames")
    from .scenes import render

    dets = []
    for t in frames:
        r = renders[t] if renders is not None else render(scene, int(t))
        dets.append((detect(scene, int(t), car_labels(r[1], r[2])), r))
    counts = np.bincount(np.concatenate([d.car for d, _ in dets]).astype(int), minlength=scene.n_cars)
    cars = np.flatnonzero(counts >= min_detections)
    if len(cars) == 0:
        raise ValueError("no car is detected often enough in this window")
    col = {int(c): k for k, c in enumerate(cars)}
    det_car, det_frame, det_box, gA, gmu, gLam = [], [], [], [], [], []
    vis_frac = np.ones(len(cars))
    for f, (d, _) in enumerate(dets):
        for c, box, frac, cb, sc in zip(d.car, d.box, d.visible_fraction, d.candidates, d.scores):
            if int(c) not in col:
                continue
            g = fit_score_gmm(cb, sc, max_components=max_components)
            det_car.append(col[int(c)])
            det_frame.append(f)
            det_box.append(box)
            C = max_components
            A = np.zeros(C)
            mu = np.tile(box, (C, 1))
            Lam = np.tile(np.eye(4), (C, 1, 1))
            A[:len(g.A)], mu[:len(g.A)], Lam[:len(g.A)] = g.A, g.mu, g.Lam
            gA.append(A)
            gmu.append(mu)
            gLam.append(Lam)
            vis_frac[col[int(c)]] = min(vis_frac[col[int(c)]], frac)
    # tracks: points near a detected car at t-1
    pf, prev, cur, cand, lab = [], [], [], [], []
    boxes_by_frame = {}
    for k in range(len(det_car)):
        boxes_by_frame.setdefault(det_frame[k], []).append((det_car[k], det_box[k]))
    for f in range(1, n_frames):
        pair = frame_pair(scene, tracks, int(frames[f]))
        c = np.zeros((len(pair.prev), len(cars)), bool)
        for i, b in boxes_by_frame.get(f - 1, []):
            w, h = b[2] - b[0], b[3] - b[1]
            lo = b[:2] - dilate * np.array([w, h])
            hi = b[2:] + dilate * np.array([w, h])
            c[:, i] = np.all((pair.prev >= lo) & (pair.prev <= hi), axis=1)
        keep = c.any(axis=1)
        pf.append(np.full(keep.sum(), f))
        prev.append(pair.prev[keep])
        cur.append(pair.cur[keep])
        cand.append(c[keep])
        lab.append(np.array([col.get(int(l), -1) for l in pair.label[keep]], np.int64))
    cam_R, cam_t = [], []
    for t in frames:
        Rw = G.yaw_matrix(scene.cam_yaw[t])
        cam_R.append(Rw.T)
        cam_t.append(-Rw.T @ scene.cam_pos[t])
    return Window(K=scene.K, size=scene.size, frames=frames, cam_R=np.array(cam_R), cam_t=np.array(cam_t),
                  cam_yaw=scene.cam_yaw[frames], cars=cars, dynamic=scene.car_dynamic[cars],
                  det_car=np.array(det_car, np.int64), det_frame=np.array(det_frame, np.int64),
                  det_box=np.array(det_box).reshape(-1, 4), gmm_A=np.array(gA), gmm_mu=np.array(gmu),
                  gmm_Lam=np.array(gLam), pair_frame=np.concatenate(pf).astype(np.int64),
                  prev=np.concatenate(prev), cur=np.concatenate(cur), cand=np.concatenate(cand),
                  label=np.concatenate(lab), true_pos=scene.car_pos[frames][:, cars],
                  true_yaw=scene.car_yaw[frames][:, cars], true_dims=scene.car_dims[cars],
                  occluded=vis_frac < 0.8, seed=scene.seed)


# ----------------------------------------------------------------------------- state
@dataclass
class Layout:
    """Where each car's unknowns sit in the flat state vector θ: log-dimensions (3 per car), then a
    ground position (x, z) per static car, or (x, z, ω) per frame per moving car."""

    n_frames: int
    dynamic: np.ndarray
    static_yaw: np.ndarray  # (N,) world yaw of static cars (not optimised)
    offsets: np.ndarray = field(default=None)  # (N,) start of each car's pose block
    size: int = 0

    def __post_init__(self):
        N = len(self.dynamic)
        off = 3 * N
        offsets = []
        for d in self.dynamic:
            offsets.append(off)
            off += 3 * self.n_frames if d else 2
        self.offsets = np.array(offsets, np.int64)
        self.size = off

    def blocks(self) -> list[np.ndarray]:
        """Index sets of each car's unknowns (dimensions and poses), MH's proposal blocks."""
        out = []
        for i, d in enumerate(self.dynamic):
            n = 3 * self.n_frames if d else 2
            out.append(np.r_[3 * i:3 * i + 3, self.offsets[i]:self.offsets[i] + n])
        return out

    def scales(self, pos: float = 0.1, yaw: float = 0.02, logdim: float = 0.02) -> np.ndarray:
        """Per-unknown proposal scales for MH (metres, radians, log-dimensions)."""
        s = np.full(self.size, logdim)
        for i, d in enumerate(self.dynamic):
            o = self.offsets[i]
            if d:
                blk = np.tile([pos, pos, yaw], self.n_frames)
                s[o:o + len(blk)] = blk
            else:
                s[o:o + 2] = pos
        return s


def _unpack_index(layout: Layout):
    """Gather indices of x, z, ω (L, N) into ``[θ, static yaws]`` (cached on the layout)."""
    cache = getattr(layout, "_gather", None)
    if cache is not None and cache[0] == layout.size:
        return cache[1]
    L, N = layout.n_frames, len(layout.dynamic)
    ix, iz, iw = (np.zeros((L, N), np.int64) for _ in range(3))
    for i, d in enumerate(layout.dynamic):
        o = int(layout.offsets[i])
        if d:
            ix[:, i], iz[:, i], iw[:, i] = o + 3 * np.arange(L), o + 1 + 3 * np.arange(L), o + 2 + 3 * np.arange(L)
        else:
            ix[:, i], iz[:, i], iw[:, i] = o, o + 1, layout.size + i
    idx = torch.as_tensor(np.stack([ix, iz, iw]))
    layout._gather = (layout.size, idx)
    return idx


def unpack(theta, layout: Layout):
    """θ → world positions (L, N, 3) (on the road), yaws (L, N), dimensions (N, 3); torch in, torch out."""
    L, N = layout.n_frames, len(layout.dynamic)
    dims = torch.as_tensor(MEAN_CAR_DIMS, dtype=theta.dtype) * torch.exp(theta[:3 * N].reshape(N, 3))
    ext = torch.cat([theta, torch.as_tensor(np.asarray(layout.static_yaw, float), dtype=theta.dtype)])
    x, z, yaw = ext[_unpack_index(layout)]
    y = (G.CAMERA_HEIGHT - dims[:, 2] / 2).expand(L, N)
    return torch.stack([x, y, z], -1), yaw, dims


def state_to_numpy(theta, layout: Layout):
    """:func:`unpack` for a numpy θ: positions (L, N, 3), yaws (L, N), dims (N, 3) as numpy arrays."""
    with torch.no_grad():
        p, w, d = unpack(torch.as_tensor(np.asarray(theta, float)), layout)
    return p.numpy(), w.numpy(), d.numpy()


def _pack_state(pos, yaw, dims, layout: Layout) -> np.ndarray:
    theta = np.zeros(layout.size)
    theta[:3 * len(dims)] = np.log(np.asarray(dims) / MEAN_CAR_DIMS).ravel()
    for i, d in enumerate(layout.dynamic):
        o = layout.offsets[i]
        if d:
            theta[o:o + 3 * layout.n_frames] = np.c_[pos[:, i, 0], pos[:, i, 2], yaw[:, i]].ravel()
        else:
            theta[o:o + 2] = pos[:, i, [0, 2]].mean(axis=0)
    return theta


# ----------------------------------------------------------------------------- initialisation
def _ground_plane_centres(win: Window):
    """Per detection: the car's centre (world) from its box, assuming the box's bottom edge touches the
    road and the car has the mean dimensions and a road-aligned (or heading) yaw — the monocular
    initialisation in the role of [129]."""
    K = win.K
    f, cx, cy = K[0, 0], K[0, 2], K[1, 2]
    out = np.full((len(win.det_car), 3), np.nan)
    for k, (i, t, b) in enumerate(zip(win.det_car, win.det_frame, win.det_box)):
        if b[3] <= cy + 2.0:
            continue
        Z = f * G.CAMERA_HEIGHT / (b[3] - cy)
        X = ((b[0] + b[2]) / 2 - cx) * Z / f
        view = np.array([X, 0.0, Z]) / np.hypot(X, Z)
        l, w, _ = MEAN_CAR_DIMS
        # distance from the nearest bottom edge to the centre along the view, for a road-aligned car
        ang = np.arctan2(X, Z) - 0.0
        reach = w / 2 * abs(np.sin(ang)) + l / 2 * abs(np.cos(ang))
        c_cam = np.array([X, G.CAMERA_HEIGHT - MEAN_CAR_DIMS[2] / 2, Z]) + reach * view
        out[k] = win.cam_R[t].T @ (c_cam - win.cam_t[t])
    return out


def initialise(win: Window):
    """The initial state (in the role of [129]) and its layout: static cars at the median of their
    per-detection ground-plane centres, yaw along the road; moving cars on a straight line fitted to
    those centres over the window, heading along it; mean dimensions."""
    L, N = win.n_frames, win.n_cars
    cen = _ground_plane_centres(win)
    pos = np.zeros((L, N, 3))
    yaw = np.zeros((L, N))
    for i in range(N):
        k = np.flatnonzero((win.det_car == i) & np.isfinite(cen[:, 0]))
        if len(k) == 0:  # no usable box bottom: 20 m ahead
            pos[:, i] = [0.0, 0.0, 20.0]
            continue
        if win.dynamic[i] and len(k) >= 2:
            tt = win.det_frame[k].astype(float)
            A = np.c_[np.ones_like(tt), tt]
            coef, *_ = np.linalg.lstsq(A, cen[k][:, [0, 2]], rcond=None)
            line = np.c_[np.ones(L), np.arange(L)] @ coef
            pos[:, i, 0], pos[:, i, 2] = line[:, 0], line[:, 1]
            v = coef[1]
            yaw[:, i] = np.arctan2(v[0], v[1]) if np.hypot(*v) * 10 > 1.0 else 0.0
        else:
            pos[:, i] = np.median(cen[k], axis=0)
    dims = np.tile(MEAN_CAR_DIMS, (N, 1))
    pos[..., 1] = G.CAMERA_HEIGHT - dims[None, :, 2] / 2
    layout = Layout(n_frames=L, dynamic=np.asarray(win.dynamic, bool), static_yaw=yaw[0].copy())
    return _pack_state(pos, yaw, dims, layout), layout


# ----------------------------------------------------------------------------- the energy (torch)
def _t(x, dtype=torch.float64):
    return torch.as_tensor(np.asarray(x), dtype=dtype)


def _yaw_R(w):
    c, s = torch.cos(w), torch.sin(w)
    z, o = torch.zeros_like(w), torch.ones_like(w)
    return torch.stack([c, z, s, z, o, z, -s, z, c], -1).reshape(w.shape + (3, 3))


def _camera_frame(win_t, pos_w, yaw_w):
    """World poses (L, N, ·) → camera-frame centres (L, N, 3), yaws (L, N)."""
    m = torch.einsum("lij,lnj->lni", win_t["cam_R"], pos_w) + win_t["cam_t"][:, None, :]
    return m, yaw_w - win_t["cam_yaw"][:, None]


def _ellipsoids(m, yaw, dims, scale):
    """Σ⁻¹ (…, 3, 3) of cars with camera-frame yaw and dims (eq 4.1, sigma_from_dimensions)."""
    R = _yaw_R(yaw)
    axes = scale * 0.5 * dims[..., [1, 2, 0]]
    inv = 1.0 / axes ** 2
    return torch.einsum("...ij,...j,...kj->...ik", R, inv.expand(R.shape[:-1]), R), R, axes


def _conics(m, R, axes, K):
    """Projected conics (eq 4.9) of the ellipsoids: μ (…, 2), Γ⁻¹ (…, 2, 2), and a validity mask."""
    S = torch.einsum("...ij,...j,...kj->...ik", R, (axes ** 2).expand(R.shape[:-1]), R)
    zmin = m[..., 2] - torch.sqrt(S[..., 2, 2])
    ok = zmin > 0.3
    mm = torch.where(ok[..., None], m, m + torch.tensor([0.0, 0.0, 100.0], dtype=m.dtype))  # keep algebra finite
    # C = P Q* Pᵀ with P = [K | 0] and Q* = [[S − m mᵀ, −m], [−mᵀ, −1]]: the last row and column of Q*
    # meet P's zero column, so C = K (S − m mᵀ) Kᵀ
    C = torch.einsum("ij,...jk,lk->...il", K, S - mm[..., :, None] * mm[..., None, :], K)
    C = C / -C[..., 2:3, 2:3]
    mu = -C[..., :2, 2]
    Gam = C[..., :2, :2] + mu[..., :, None] * mu[..., None, :]
    return mu, torch.linalg.inv(Gam), ok


def _lu(pix, mu, Ginv, ok, k):
    """L_u of eq (4.9): (M, N) for pixels (M, 2) and N conics; 0 for invalid conics."""
    d = pix[:, None, :] - mu[None]
    u = torch.einsum("mni,nij,mnj->mn", d, Ginv, d)
    return torch.sigmoid(k * (1.0 - u)) * ok[None]


def _bbox_of_cuboids(m, R, dims, K, size):
    """Image boxes [x_min, y_min, x_max, y_max] (…, 4) of projected cuboids, clipped to the image."""
    signs = torch.as_tensor(G._CORNER_SIGNS, dtype=m.dtype)
    half = 0.5 * dims[..., [1, 2, 0]]
    corners = m[..., None, :] + torch.einsum("...ij,...kj->...ki", R, signs * half[..., None, :])
    z = torch.clamp(corners[..., 2], min=0.1)
    u = (K[0, 0] * corners[..., 0] + K[0, 2] * z) / z
    v = (K[1, 1] * corners[..., 1] + K[1, 2] * z) / z
    W, H = size
    box = torch.stack([u.min(-1).values, v.min(-1).values, u.max(-1).values, v.max(-1).values], -1)
    lo = torch.tensor([0.0, 0.0, 0.0, 0.0], dtype=m.dtype)
    hi = torch.tensor([W - 1.0, H - 1.0, W - 1.0, H - 1.0], dtype=m.dtype)
    return torch.maximum(torch.minimum(box, hi), lo)


def _tensors(win: Window) -> dict:
    cache = getattr(win, "_torch", None)
    if cache is not None:
        return cache
    Kinv = np.linalg.inv(win.K)
    r = np.c_[win.prev, np.ones(len(win.prev))] @ Kinv.T
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    pj, pi = np.nonzero(win.cand)
    # candidate tracks per (frame pair, car): n_{f,i}
    N = win.cand.shape[1]
    key = win.pair_frame[pj] * N + pi
    n_fi = np.bincount(key, minlength=(int(win.pair_frame.max(initial=0)) + 1) * N)[key].astype(float)
    cache = {"n_fi": _t(n_fi), "K": _t(win.K), "cam_R": _t(win.cam_R), "cam_t": _t(win.cam_t), "cam_yaw": _t(win.cam_yaw),
             "rays": _t(r), "prev": _t(win.prev), "cur": _t(win.cur), "pair_frame": torch.as_tensor(win.pair_frame),
             "pj": torch.as_tensor(pj), "pi": torch.as_tensor(pi),
             "gA": _t(win.gmm_A), "gmu": _t(win.gmm_mu), "gLam": _t(win.gmm_Lam),
             "det_car": torch.as_tensor(win.det_car), "det_frame": torch.as_tensor(win.det_frame),
             "det_car_np": np.ascontiguousarray(win.det_car, np.int64),
             "det_frame_np": np.ascontiguousarray(win.det_frame, np.int64),
             "gA_np": np.ascontiguousarray(win.gmm_A, np.float64), "gmu_np": np.ascontiguousarray(win.gmm_mu, np.float64),
             "gLamInv": np.ascontiguousarray(np.linalg.inv(win.gmm_Lam).reshape(np.shape(win.gmm_Lam))),
             # per (track, candidate car) row, for the E_track kernel
             "rows": {"f": np.ascontiguousarray(win.pair_frame[pj], np.int64), "pi": np.ascontiguousarray(pi, np.int64),
                      "r": np.ascontiguousarray(r[pj]), "px": np.ascontiguousarray(win.prev[pj], np.float64),
                      "cur": np.ascontiguousarray(win.cur[pj], np.float64), "j": np.ascontiguousarray(pj, np.int64)}}
    win._torch = cache
    return cache


def _track_energy_ref(T_, m_c, yaw_c, dims, Pinv, mu, Ginv, ok, cfg: EnergyConfig):
    """E_track of eq (4.15) summed over the window's frame pairs: the plain torch expression (autograd),
    the reference for the kernel :func:`navlit.occlusion.track_kernel.track_rows` that
    :func:`_track_energy` uses."""
    k = K_OCC
    h = ZETA_HALF_WIDTH / k
    ck = reflection_constant(k)
    n = cfg.n_depth
    pj, pi = T_["pj"], T_["pi"]
    f = T_["pair_frame"][pj]  # pair (f-1, f)
    r = T_["rays"][pj]
    m0 = m_c[f - 1, pi]
    P0 = Pinv[f - 1, pi]
    A = torch.einsum("pi,pij,pj->p", r, P0, r)
    b = torch.einsum("pi,pij,pj->p", r, P0, m0)
    c0 = torch.einsum("pi,pij,pj->p", m0, P0, m0)
    ls = b / A
    zmin = torch.clamp(c0 - b * ls, min=0.0)
    lo = torch.maximum(zmin, torch.full_like(zmin, 1.0 - h))
    width = torch.clamp(1.0 + h - lo, min=0.0)
    zeta = lo[:, None] + (torch.arange(n, dtype=r.dtype) + 0.5)[None] / n * width[:, None]
    dz = torch.clamp(zeta - zmin[:, None], min=1e-12)
    lam = ls[:, None] - torch.sqrt(dz / A[:, None])
    sg = torch.sigmoid(k * (1.0 - zeta))
    w = (2.0 * k * k / ck) * (sg * (1.0 - sg)) ** 2 * torch.sqrt(dz) * (width / n)[:, None]
    w = w * (lam > 0.5)
    if cfg.occ_track:
        # approximate transmission, eq (4.8), through every car at frame f-1
        nu = torch.linalg.norm(m_c, dim=-1)  # (L, N)
        q = m_c / nu[..., None]
        rr = 1.0 / torch.sqrt(torch.einsum("lni,lnij,lnj->ln", q, Pinv, q))
        kd = np.log(49.0) / rr
        d = T_["prev"][pj][:, None, :] - mu[f - 1]  # (P, N, 2)
        Lu = torch.sigmoid(k * (1.0 - torch.einsum("pni,pnij,pnj->pn", d, Ginv[f - 1], d))) * ok[f - 1]
        # only cars whose conic covers the pixel occlude it: factors with L_u < 1e-12 are 1 to 1e-12
        a_p, a_l = torch.nonzero(Lu.detach() > 1e-12, as_tuple=True)
        fa = f[a_p] - 1
        Lg = torch.sigmoid(kd[fa, a_l][:, None] * (lam[a_p] - nu[fa, a_l][:, None]))  # (A, n)
        x = torch.clamp(Lu[a_p, a_l][:, None] * Lg, max=1.0 - 1e-15)
        T = torch.exp(torch.zeros_like(lam).index_add(0, a_p, torch.log1p(-x)))
    else:
        T = torch.ones_like(lam)
    # eq (4.14): the car's motion from camera f-1 to camera f
    R0, R1 = _yaw_R(yaw_c[f - 1, pi]), _yaw_R(yaw_c[f, pi])
    Rm = R1 @ R0.transpose(-1, -2)
    tm = m_c[f, pi] - torch.einsum("pij,pj->pi", Rm, m0)
    X = lam[..., None] * r[:, None, :]
    Y = torch.einsum("pij,psj->psi", Rm, X) + tm[:, None, :]
    Kt = T_["K"]
    z = torch.clamp(Y[..., 2], min=1e-3)
    u = (Kt[0, 0] * Y[..., 0] + Kt[0, 2] * z) / z
    v = (Kt[1, 1] * Y[..., 1] + Kt[1, 2] * z) / z
    cur = T_["cur"][pj]
    E = (u - cur[:, None, 0]) ** 2 + (v - cur[:, None, 1]) ** 2
    rho = cfg.tau_px ** 2 * torch.log1p(E / cfg.tau_px ** 2)
    aw = w * T
    n_pts = T_["prev"].shape[0]
    mass = torch.zeros(n_pts, dtype=r.dtype).index_add(0, pj, aw.sum(-1))
    cost = torch.zeros(n_pts, dtype=r.dtype).index_add(0, pj, (aw * rho).sum(-1))
    unit = 2.0 * cfg.sigma_track_px ** 2
    if cfg.track_weight == "per_car":
        # weight of track j: the mean over its candidate cars i of min(n_fi, cap) / n_fi
        n_fi = T_["n_fi"]
        wp = torch.clamp(n_fi, max=cfg.track_cap) / n_fi
        wsum = torch.zeros(n_pts, dtype=r.dtype).index_add(0, pj, wp)
        cnt = torch.zeros(n_pts, dtype=r.dtype).index_add(0, pj, torch.ones_like(wp))
        wj = wsum / torch.clamp(cnt, min=1.0)
    else:
        wj = torch.ones(n_pts, dtype=r.dtype)
    if cfg.track_norm == "assoc":
        return (wj * (cost + cfg.bg_mass * cfg.rho_bg) / (mass + cfg.bg_mass)).sum() / unit
    return (wj * (cost + torch.relu(1.0 - mass) * cfg.rho_bg)).sum() / unit


def _track_weights(T_, cfg: EnergyConfig):
    """Per-track weights of the sum over tracks (theta-independent; cached per window and config)."""
    key = ("wj", cfg.track_weight, cfg.track_cap)
    if key not in T_:
        pj = T_["pj"]
        n_pts = T_["prev"].shape[0]
        if cfg.track_weight == "per_car":
            # weight of track j: the mean over its candidate cars i of min(n_fi, cap) / n_fi
            n_fi = T_["n_fi"]
            wp = torch.clamp(n_fi, max=cfg.track_cap) / n_fi
            wsum = torch.zeros(n_pts, dtype=torch.float64).index_add(0, pj, wp)
            cnt = torch.zeros(n_pts, dtype=torch.float64).index_add(0, pj, torch.ones_like(wp))
            T_[key] = wsum / torch.clamp(cnt, min=1.0)
        else:
            T_[key] = torch.ones(n_pts, dtype=torch.float64)
    return T_[key]


def _track_energy(T_, m_c, yaw_c, dims, Pinv, mu, Ginv, ok, cfg: EnergyConfig, kdnu=None):
    """E_track of eq (4.15) summed over the window's frame pairs: the per-(track, car) sums over the
    reflection nodes in one numba kernel with its exact gradient (:func:`~navlit.occlusion.track_kernel.track_sum`,
    value and gradient in one pass; ``track_rows`` for the "assoc" form), the same values as
    :func:`_track_energy_ref`."""
    from .track_kernel import track_rows, track_sum

    k = K_OCC
    if cfg.occ_track and kdnu is not None:  # from the geometry kernel
        kd, nu = kdnu
    elif cfg.occ_track:
        nu = torch.linalg.norm(m_c, dim=-1)  # (L, N)
        q = m_c / nu[..., None]
        rr = 1.0 / torch.sqrt(torch.einsum("lni,lnij,lnj->ln", q, Pinv, q))
        kd = np.log(49.0) / rr
    else:
        nu = kd = torch.zeros(m_c.shape[:2], dtype=m_c.dtype)
    unit = 2.0 * cfg.sigma_track_px ** 2
    wj = _track_weights(T_, cfg)
    args = (m_c, yaw_c, Pinv, mu, Ginv, ok, kd, nu, T_["K"], k, ZETA_HALF_WIDTH / k, reflection_constant(k), cfg.n_depth,
            cfg.tau_px, cfg.occ_track)
    if cfg.track_norm != "assoc":
        return track_sum(T_["rows"], wj.numpy(), cfg.rho_bg, *args) / unit
    mass_p, cost_p = track_rows(T_["rows"], *args)
    pj = T_["pj"]
    n_pts = T_["prev"].shape[0]
    mass = torch.zeros(n_pts, dtype=m_c.dtype).index_add(0, pj, mass_p)
    cost = torch.zeros(n_pts, dtype=m_c.dtype).index_add(0, pj, cost_p)
    return (wj * (cost + cfg.bg_mass * cfg.rho_bg) / (mass + cfg.bg_mass)).sum() / unit


def _edge_occlusion_ref(box, m_c, Pinv, mu, Ginv, ok, di, dt, samples=(0.1, 0.3, 0.5, 0.7, 0.9)):
    """Θ_i of eq (4.17) on the four edges (left, top, right, bottom) of the hypothesised boxes ``box``
    (D, 4) of cars ``di`` at frames ``dt``: one minus the approximate transmission (eq 4.8) through
    the *other* cars at the car's mean depth ν_i, at the points ``samples`` (fractions) along each
    edge, the smallest over them. Returns (D, 4) in [0, 1] (torch). The plain torch expression, the
    reference for :func:`edge_occlusion`."""
    fr = torch.as_tensor(samples, dtype=box.dtype)
    x0, y0, x1, y1 = (box[:, k, None].expand(-1, len(fr)) for k in range(4))
    xs = x0 + fr * (x1 - x0)
    ys = y0 + fr * (y1 - y0)
    edges = torch.stack([torch.stack([x0, ys], -1), torch.stack([xs, y0], -1),
                         torch.stack([x1, ys], -1), torch.stack([xs, y1], -1)], 1)  # (D, 4, S, 2)
    nu = torch.linalg.norm(m_c, dim=-1)
    q = m_c / nu[..., None]
    kd = np.log(49.0) * torch.sqrt(torch.einsum("lni,lnij,lnj->ln", q, Pinv, q))
    N = m_c.shape[1]
    d = edges[:, :, :, None, :] - mu[dt][:, None, None]  # (D, 4, S, N, 2)
    Gd = Ginv[dt][:, None, None]  # (D, 1, 1, N, 2, 2)
    d0, d1 = d[..., 0], d[..., 1]
    quad = Gd[..., 0, 0] * d0 * d0 + (Gd[..., 0, 1] + Gd[..., 1, 0]) * d0 * d1 + Gd[..., 1, 1] * d1 * d1
    Lu = torch.sigmoid(K_OCC * (1.0 - quad)) * ok[dt][:, None, None]
    Lg = torch.sigmoid(kd[dt] * (nu[dt, di][:, None] - nu[dt]))  # (D, N): occluders in front of ν_i
    others = (torch.arange(N)[None] != di[:, None])[:, None, None, :]
    T = torch.prod(torch.where(others, 1.0 - Lu * Lg[:, None, None, :], torch.ones_like(Lu)), dim=-1)
    return (1.0 - T).min(dim=-1).values


def edge_occlusion(box, m_c, Pinv, mu, Ginv, ok, di, dt, samples=(0.1, 0.3, 0.5, 0.7, 0.9)):
    """Θ_i of eq (4.17) on the four edges (left, top, right, bottom) of the hypothesised boxes ``box``
    (D, 4) of cars ``di`` at frames ``dt``: one minus the approximate transmission (eq 4.8) through
    the *other* cars at the car's mean depth ν_i, at the points ``samples`` (fractions) along each
    edge, the smallest over them. Returns (D, 4) in [0, 1] (torch; the products over cars in a numba
    kernel with its exact gradient, :func:`~navlit.occlusion.track_kernel.edge_theta`; the same values
    as :func:`_edge_occlusion_ref`)."""
    from .track_kernel import edge_theta

    nu = torch.linalg.norm(m_c, dim=-1)
    q = m_c / nu[..., None]
    kd = np.log(49.0) * torch.sqrt(torch.einsum("lni,lnij,lnj->ln", q, Pinv, q))
    Lg = torch.sigmoid(kd[dt] * (nu[dt, di][:, None] - nu[dt]))  # (D, N): occluders in front of ν_i
    return edge_theta(box, mu, Ginv, ok, Lg, di, dt, samples, K_OCC)


def _detect_energy(T_, m_c, yaw_c, dims, mu, Ginv, ok, kd, nu, win: Window, cfg: EnergyConfig):
    """Σ E_detect of eq (4.19) over the detections, with the occlusion term of eq (4.17)–(4.18): one numba
    kernel, value and exact gradient in one pass (:func:`~navlit.occlusion.frame_kernel.detect_energy`;
    the same values as :func:`_detect_energy_ref`)."""
    from .frame_kernel import detect_energy

    return detect_energy(m_c, yaw_c, dims, mu, Ginv, ok, kd, nu, T_["det_car_np"], T_["det_frame_np"], T_["K"],
                         win.size, T_["gA_np"], T_["gmu_np"], T_["gLamInv"], cfg.edge_samples, K_OCC, cfg.occ_detect,
                         cfg.c_occ, cfg.detect_form)


def _detect_energy_ref(T_, m_c, yaw_c, dims, Pinv, mu, Ginv, ok, win: Window, cfg: EnergyConfig):
    """Σ E_detect of eq (4.19) over the detections, with the occlusion term of eq (4.17)–(4.18): the plain
    torch expression (autograd), the reference for :func:`_detect_energy`."""
    di, dt = T_["det_car"], T_["det_frame"]
    R = _yaw_R(yaw_c[dt, di])
    box = _bbox_of_cuboids(m_c[dt, di], R, dims[di], T_["K"], win.size)  # (D, 4)
    Lam = T_["gLam"]
    if cfg.occ_detect:
        theta = edge_occlusion(box, m_c, Pinv, mu, Ginv, ok, di, dt, cfg.edge_samples)  # eq (4.17), (D, 4)
        wh = torch.stack([box[:, 2] - box[:, 0], box[:, 3] - box[:, 1]], -1)[:, [0, 1, 0, 1]]
        rho = cfg.c_occ * theta * wh
        Lam = Lam + (rho[:, :, None] * rho[:, None, :])[:, None]
    eps = box[:, None, :] - T_["gmu"]
    qf = torch.einsum("dki,dki->dk", eps, torch.linalg.solve(Lam, eps[..., None])[..., 0])
    logA = torch.log(torch.clamp(T_["gA"], min=1e-300))
    logS = torch.logsumexp(logA - qf, dim=-1)
    if cfg.detect_form == "nll":
        return (-logS).sum()
    return torch.exp(torch.clamp(-logS, max=700.0)).sum()


def energy_terms(theta, win: Window, layout: Layout, cfg: EnergyConfig = EnergyConfig(),
                 reference: bool = False) -> dict:
    """The four (unweighted) energies at state ``theta`` (torch, float64). The per-(frame, car) set-up,
    E_track and E_detect run as numba kernels with exact gradients; ``reference=True`` evaluates the
    plain torch expressions instead (autograd; the same values to rounding, slower)."""
    T_ = _tensors(win)
    pos_w, yaw_w, dims = unpack(theta, layout)
    m_c, yaw_c = _camera_frame(T_, pos_w, yaw_w)
    zero = torch.zeros((), dtype=theta.dtype)
    if reference:
        Pinv, R, axes = _ellipsoids(m_c, yaw_c, dims[None], cfg.axis_scale)
        mu, Ginv, ok = _conics(m_c, R, axes, T_["K"])
        out = {"track": _track_energy_ref(T_, m_c, yaw_c, dims, Pinv, mu, Ginv, ok, cfg) if len(T_["pj"]) else zero,
               "detect": _detect_energy_ref(T_, m_c, yaw_c, dims, Pinv, mu, Ginv, ok, win, cfg)}
    else:
        from .frame_kernel import geometry

        Pinv, mu, Ginv, ok, kd, nu = geometry(m_c, yaw_c, dims, T_["K"], cfg.axis_scale, cfg.occ_track or cfg.occ_detect)
        out = {"track": _track_energy(T_, m_c, yaw_c, dims, Pinv, mu, Ginv, ok, cfg, kdnu=(kd, nu))
               if len(T_["pj"]) else zero,
               "detect": _detect_energy(T_, m_c, yaw_c, dims, mu, Ginv, ok, kd, nu, win, cfg)}
    dyn = torch.zeros((), dtype=theta.dtype)
    dmask = np.asarray(layout.dynamic, bool)
    if dmask.any() and layout.n_frames >= 3:
        di = torch.as_tensor(np.flatnonzero(dmask))
        p = pos_w[:, di][..., [0, 2]]  # (L, Nd, 2)
        w = yaw_w[:, di]
        acc = p[2:] - 2 * p[1:-1] + p[:-2]
        dw = w[1:] - w[:-1]
        v = p[1:] - p[:-1]
        side = v[..., 0] * torch.cos(w[:-1]) - v[..., 1] * torch.sin(w[:-1])
        dyn = (acc ** 2).sum() / cfg.sigma_acc ** 2 + (dw ** 2).sum() / cfg.sigma_yaw_rate ** 2 \
            + (side ** 2).sum() / cfg.sigma_side ** 2
    out["dyn"] = dyn
    sd = torch.as_tensor(cfg.sigma_dims, dtype=theta.dtype)
    out["size"] = layout.n_frames * (((dims - torch.as_tensor(MEAN_CAR_DIMS, dtype=theta.dtype)) / sd) ** 2).sum()
    return out


def energy(theta, win: Window, layout: Layout, cfg: EnergyConfig = EnergyConfig(), reference: bool = False):
    """The weighted total energy (torch scalar) at ``theta`` (torch float64, may require grad);
    ``reference``: see :func:`energy_terms`."""
    e = energy_terms(theta, win, layout, cfg, reference)
    return cfg.w_track * e["track"] + cfg.w_detect * e["detect"] + cfg.w_dyn * e["dyn"] + cfg.w_size * e["size"]


def energy_and_gradient(theta, win: Window, layout: Layout, cfg: EnergyConfig = EnergyConfig(),
                        want_grad: bool = True):
    """The weighted total energy (float) at ``theta`` (numpy (n,)) and, with ``want_grad``, its gradient
    (numpy (n,); else None) — the same function as :func:`energy`, evaluated without torch: the numba
    kernels (geometry, E_track, E_detect; their gradients in the same pass) and the hand-written chain rule
    through the state unpacking, the camera frames, E_dyn and E_size. This is what MH and L-BFGS call.
    The "assoc" form of E_track has no fast path and goes through torch autograd."""
    theta = np.asarray(theta, dtype=np.float64)
    if theta.shape != (layout.size,):
        raise ValueError(f"theta must have shape ({layout.size},), got {theta.shape}")
    if cfg.track_norm == "assoc":
        t = torch.tensor(theta, requires_grad=want_grad)
        e = energy(t, win, layout, cfg)
        if not want_grad:
            return float(e.detach()), None
        g, = torch.autograd.grad(e, t)
        return float(e.detach()), g.numpy()
    from .frame_kernel import _detect, _geometry, _geometry_vjp
    from .geometry import _CORNER_SIGNS
    from .track_kernel import _E1, _EMPTY, _NOFUSE, _call, _grad_buffers

    T_ = _tensors(win)
    fast = T_.get("fast")
    if fast is None:
        fast = T_["fast"] = {"K": win.K.astype(np.float64), "cam_R": np.asarray(win.cam_R, np.float64),
                             "cam_t": np.asarray(win.cam_t, np.float64), "cam_yaw": np.asarray(win.cam_yaw, np.float64),
                             "logA": np.log(np.maximum(T_["gA_np"], 1e-300))}
    L, N = layout.n_frames, len(layout.dynamic)
    ix, iz, iw = (a.numpy() for a in _unpack_index(layout))
    mean = np.asarray(MEAN_CAR_DIMS, float)
    dims = mean * np.exp(theta[:3 * N].reshape(N, 3))
    ext = np.concatenate([theta, np.asarray(layout.static_yaw, float)])
    pos = np.stack([ext[ix], np.broadcast_to(G.CAMERA_HEIGHT - dims[:, 2] / 2, (L, N)), ext[iz]], -1)
    yaw_w = ext[iw]
    m_c = np.ascontiguousarray(np.einsum("lij,lnj->lni", fast["cam_R"], pos) + fast["cam_t"][:, None, :])
    yaw_c = np.ascontiguousarray(yaw_w - fast["cam_yaw"][:, None])
    occ = cfg.occ_track or cfg.occ_detect
    Pinv, mu, Ginv = np.zeros((L, N, 3, 3)), np.zeros((L, N, 2)), np.zeros((L, N, 2, 2))
    okf, kd, nu = np.zeros((L, N)), np.zeros((L, N)), np.zeros((L, N))
    _geometry(m_c, yaw_c, dims, fast["K"], float(cfg.axis_scale), occ, Pinv, mu, Ginv, okf, kd, nu)
    arrs = [m_c, yaw_c, Pinv, mu, Ginv, kd, nu]
    # E_track (eq 4.15), "background" form
    rows = T_["rows"]
    P = len(rows["f"])
    unit = 2.0 * cfg.sigma_track_px ** 2
    tconsts = (fast["K"], float(K_OCC), ZETA_HALF_WIDTH / K_OCC, reflection_constant(K_OCC), int(cfg.n_depth),
               float(cfg.tau_px) ** 2, bool(cfg.occ_track))
    wj = _track_weights(T_, cfg).numpy()
    mass, cost = np.zeros(P), np.zeros(P)
    grads = _grad_buffers(arrs) if want_grad else None
    if P:
        if want_grad:
            _call(rows, arrs, okf, tconsts, True, _E1, _E1, mass, cost, grads, (True, rows["j"], wj, float(cfg.rho_bg)))
        else:
            _call(rows, arrs, okf, tconsts, False, _E1, _E1, mass, cost, _EMPTY, _NOFUSE)
    n_pts = len(wj)
    mass_j = np.bincount(rows["j"], mass, minlength=n_pts)
    cost_j = np.bincount(rows["j"], cost, minlength=n_pts)
    e_track = float((wj * (cost_j + np.maximum(1.0 - mass_j, 0.0) * cfg.rho_bg)).sum()) / unit if P else 0.0
    # E_detect (eq 4.16–4.19)
    gd = [np.zeros_like(a) for a in (m_c, yaw_c, dims, mu, Ginv, kd, nu)]
    fr = np.ascontiguousarray(cfg.edge_samples, dtype=np.float64)
    e_detect = _detect(m_c, yaw_c, dims, mu, Ginv, okf, kd, nu, T_["det_car_np"], T_["det_frame_np"], fast["K"],
                       float(win.size[0]), float(win.size[1]), _CORNER_SIGNS, fast["logA"], T_["gmu_np"], T_["gLamInv"],
                       fr, float(K_OCC), bool(cfg.occ_detect), float(cfg.c_occ), cfg.detect_form == "inverse", want_grad,
                       *gd)
    # E_dyn, E_size
    dmask = np.asarray(layout.dynamic, bool)
    e_dyn = 0.0
    di = np.flatnonzero(dmask)
    dyn_on = len(di) > 0 and L >= 3
    if dyn_on:
        p = pos[:, di][..., [0, 2]]
        w = yaw_w[:, di]
        acc = p[2:] - 2 * p[1:-1] + p[:-2]
        dw = w[1:] - w[:-1]
        v = p[1:] - p[:-1]
        cw, sw = np.cos(w[:-1]), np.sin(w[:-1])
        side = v[..., 0] * cw - v[..., 1] * sw
        e_dyn = float((acc ** 2).sum() / cfg.sigma_acc ** 2 + (dw ** 2).sum() / cfg.sigma_yaw_rate ** 2
                      + (side ** 2).sum() / cfg.sigma_side ** 2)
    sd = np.asarray(cfg.sigma_dims, float)
    e_size = float(L * (((dims - mean) / sd) ** 2).sum())
    E = cfg.w_track * e_track + cfg.w_detect * e_detect + cfg.w_dyn * e_dyn + cfg.w_size * e_size
    if not want_grad:
        return E, None
    # cotangents of the per-(frame, car) quantities, then the chain rule back to θ
    wt, wd = cfg.w_track / unit, cfg.w_detect
    G_m = wt * grads[0][0] + wd * gd[0]
    G_yaw = wt * grads[1][0] + wd * gd[1]
    G_dims = wd * gd[2]
    _geometry_vjp(m_c, yaw_c, dims, fast["K"], float(cfg.axis_scale), occ, Pinv, mu, Ginv, okf, kd, nu,
                  wt * grads[2][0], wt * grads[3][0] + wd * gd[3], wt * grads[4][0] + wd * gd[4],
                  wt * grads[5][0] + wd * gd[5], wt * grads[6][0] + wd * gd[6], G_m, G_yaw, G_dims)
    G_pos = np.einsum("lji,lnj->lni", fast["cam_R"], G_m)  # m = R p + t
    G_yw = G_yaw.copy()
    if dyn_on:
        gp = np.zeros_like(p)
        ga = 2.0 * cfg.w_dyn * acc / cfg.sigma_acc ** 2
        gp[2:] += ga
        gp[1:-1] -= 2 * ga
        gp[:-2] += ga
        gs = 2.0 * cfg.w_dyn * side / cfg.sigma_side ** 2
        gp[1:, :, 0] += gs * cw
        gp[:-1, :, 0] -= gs * cw
        gp[1:, :, 1] -= gs * sw
        gp[:-1, :, 1] += gs * sw
        gw = np.zeros_like(w)
        gdw = 2.0 * cfg.w_dyn * dw / cfg.sigma_yaw_rate ** 2
        gw[1:] += gdw
        gw[:-1] -= gdw
        gw[:-1] += gs * (-v[..., 0] * sw - v[..., 1] * cw)
        G_pos[:, di, 0] += gp[..., 0]
        G_pos[:, di, 2] += gp[..., 1]
        G_yw[:, di] += gw
    G_dims = G_dims + 2.0 * cfg.w_size * L * (dims - mean) / sd ** 2
    G_dims[:, 2] -= 0.5 * G_pos[..., 1].sum(axis=0)  # y = h_cam − height / 2
    g_ext = np.zeros(len(ext))
    np.add.at(g_ext, ix, G_pos[..., 0])
    np.add.at(g_ext, iz, G_pos[..., 2])
    np.add.at(g_ext, iw, G_yw)
    g = g_ext[:layout.size]
    g[:3 * N] += (G_dims * dims).ravel()
    return E, g


# ----------------------------------------------------------------------------- inference
def metropolis_hastings(win: Window, layout: Layout, theta0, cfg: EnergyConfig = EnergyConfig(), n_iter: int = 2000,
                        seed: int = 0, time_limit: float | None = None, scales=None, temperature: float = 1.0):
    """Metropolis–Hastings with Gaussian proposals (the thesis' inference): each step perturbs the
    unknowns of one car chosen at random and accepts with probability ``min(1, e^{-ΔE/T})``.
    Returns the lowest-energy state and its trace ``(seconds, best energy)`` per step."""
    rng = np.random.default_rng(seed)
    blocks = layout.blocks()
    sc = layout.scales() if scales is None else np.asarray(scales)
    theta = np.asarray(theta0, float).copy()
    t0 = time.perf_counter()
    f = lambda th: energy_and_gradient(th, win, layout, cfg, want_grad=False)[0]
    e = f(theta)
    best, best_e = theta.copy(), e
    trace = [(0.0, e)]
    for it in range(int(n_iter)):
        blk = blocks[rng.integers(len(blocks))]
        prop = theta.copy()
        prop[blk] += sc[blk] * rng.standard_normal(len(blk))
        ep = f(prop)
        if np.isfinite(ep) and (ep <= e or rng.random() < np.exp(-(ep - e) / temperature)):
            theta, e = prop, ep
            if e < best_e:
                best, best_e = theta.copy(), e
        elapsed = time.perf_counter() - t0
        trace.append((elapsed, best_e))
        if time_limit is not None and elapsed > time_limit:
            break
    return best, np.array(trace)


def hessian_diagonal(theta, win: Window, layout: Layout, cfg: EnergyConfig = EnergyConfig(), eps: float = 1e-4):
    """Diagonal of the energy's Hessian at ``theta`` by central differences of the autograd
    gradient, colouring the unknowns so that one difference serves every car: the ``k``-th unknown
    of every car's block is perturbed at once (cars interact only through occlusion, so the
    cross terms are small). ``2 × (largest block)`` gradient evaluations. Returns (n,) numpy."""
    th0 = np.asarray(theta, float)
    blocks = layout.blocks()
    width = max(len(b) for b in blocks)

    def grad(x):
        return energy_and_gradient(x, win, layout, cfg)[1]

    h = np.zeros_like(th0)
    for k in range(width):
        idx = np.array([b[k] for b in blocks if len(b) > k], np.int64)
        v = np.zeros_like(th0)
        v[idx] = eps
        h[idx] = ((grad(th0 + v) - grad(th0 - v)) / (2 * eps))[idx]
    return h


def lbfgs(win: Window, layout: Layout, theta0, cfg: EnergyConfig = EnergyConfig(), max_iter: int = 200,
          target: float | None = None, history: int = 20, log_energy: bool = False, precondition: bool = False,
          min_curvature: float = 1.0, scales=None, backend: str = "scipy"):
    """L-BFGS on the same energy with its exact gradient (:func:`energy_and_gradient`). Stops after
    ``max_iter`` iterations (at most 1.25 × as many evaluations) or once the energy is at most
    ``target``. Returns the state and the trace ``(seconds, best energy)`` per energy evaluation
    (preconditioning included). ``backend``: "scipy" (``scipy.optimize.minimize``, L-BFGS-B without
    bounds: compiled, ~0.1 ms per iteration of its own) or "torch" (``torch.optim.LBFGS`` with the
    strong-Wolfe line search, ~0.5 ms per evaluation of its own); ``history`` is the number of
    correction pairs kept.

    ``precondition=True`` runs L-BFGS in the variables ``φ = √h (θ - θ0)``, ``h`` the Hessian
    diagonal at the start (:func:`hessian_diagonal`, absolute values floored at
    ``min_curvature``): a near car seen by hundreds of tracks and a far one seen by ten differ in
    curvature by four orders of magnitude, and without the rescaling L-BFGS moves only the stiff ones.

    ``scales`` (n,) runs it in ``φ = (θ - θ0) / scales`` instead, e.g. :meth:`Layout.scales`, the
    units MH's proposals use (metres, radians, log-dimensions).

    ``log_energy=True`` minimises ``ln E`` instead: the same minimisers, but a better-conditioned
    function where ``E`` spans many orders of magnitude (the ``1/S'`` form of eq 4.19); the trace
    still records ``E``."""
    th_start = np.asarray(theta0, float)
    if precondition:
        h = hessian_diagonal(th_start, win, layout, cfg)
        scale = 1.0 / np.sqrt(np.maximum(np.abs(h), min_curvature))
    else:
        scale = None if scales is None else np.asarray(scales, float)
    if backend == "scipy":
        return _lbfgs_scipy(win, layout, th_start, cfg, int(max_iter), target, history, log_energy, scale)
    if backend != "torch":
        raise ValueError(f"backend must be 'scipy' or 'torch', got {backend!r}")
    return _lbfgs(win, layout, th_start, cfg, int(max_iter), target, history, log_energy, scale)


class _Reached(Exception):
    pass


def _lbfgs_scipy(win, layout, th_start, cfg, max_iter, target, history, log_energy, scale):
    """:func:`_lbfgs` with ``scipy.optimize.minimize(method="L-BFGS-B")`` (no bounds)."""
    from scipy.optimize import minimize

    t0 = time.perf_counter()
    trace = []
    best = [np.inf, th_start.copy()]
    sc = np.ones(len(th_start)) if scale is None else np.asarray(scale, float)

    def fun(phi):
        theta = th_start + sc * phi
        v, g = energy_and_gradient(theta, win, layout, cfg)
        if v < best[0]:
            best[0], best[1] = v, theta.copy()
        trace.append((time.perf_counter() - t0, best[0]))
        if target is not None and v <= target:
            raise _Reached
        if log_energy:
            return np.log(v), sc * (g / v)
        return v, sc * g

    try:
        minimize(fun, np.zeros(len(th_start)), jac=True, method="L-BFGS-B",
                 options={"maxcor": int(history), "maxiter": max_iter, "maxfun": int(1.25 * max_iter),
                          "gtol": 1e-9, "ftol": 1e-12})
    except _Reached:
        pass
    return best[1], np.array(trace)


def _lbfgs(win, layout, th_start, cfg, max_iter, target, history, log_energy, scale):
    """One L-BFGS run (``torch.optim.LBFGS``) in ``φ`` with ``θ = θ_start + scale ⊙ φ`` (``scale``: None = 1, or per unknown)."""
    t0 = time.perf_counter()
    trace = []
    best = [np.inf, th_start.copy()]
    scale = torch.ones(len(th_start), dtype=torch.float64) if scale is None else torch.as_tensor(np.asarray(scale, float))
    base = torch.as_tensor(th_start)
    phi = torch.zeros(len(th_start), dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([phi], lr=1.0, max_iter=int(max_iter), history_size=history,
                            line_search_fn="strong_wolfe", tolerance_grad=1e-9, tolerance_change=1e-12)

    def closure():
        theta = (base + scale * phi.detach()).numpy()
        v, g = energy_and_gradient(theta, win, layout, cfg)
        obj = np.log(v) if log_energy else v
        phi.grad = scale * torch.from_numpy(g / v if log_energy else g)
        if v < best[0]:
            best[0], best[1] = v, theta.copy()
        trace.append((time.perf_counter() - t0, best[0]))
        if target is not None and v <= target:
            raise _Reached
        return torch.tensor(obj, dtype=torch.float64)

    try:
        opt.step(closure)
    except _Reached:
        pass
    return best[1], np.array(trace)


# ----------------------------------------------------------------------------- baseline and scoring
def point_cloud_fit(win: Window, layout: Layout, theta_init, min_points: int = 8):
    """The "point cloud fitting" baseline of Table 4.3: triangulate the tracks inside each car's detection
    box (the BBox association) between consecutive frames with the known camera motion, as if the
    world were static, and fit a road-aligned cuboid to the points (10–90 % extents); a dimension
    seen over less than 60 % of the prior gets the prior, extending away from the camera. Cars with
    too few points keep their initialisation. Returns positions (L, N, 3), yaws (L, N), dims (N, 3)."""
    import cv2

    from .association import bbox_baseline

    pos0, yaw0, dims0 = state_to_numpy(theta_init, layout)
    L, N = win.n_frames, win.n_cars
    pts = [[] for _ in range(N)]
    for f in range(1, L):
        rows = win.pair_frame == f
        boxes = np.zeros((N, 4))
        have = np.zeros(N, bool)
        for k in np.flatnonzero(win.det_frame == f - 1):
            boxes[win.det_car[k]] = win.det_box[k]
            have[win.det_car[k]] = True
        if not have.any() or not rows.any():
            continue
        depth = np.linalg.norm(pos0[f - 1] - (-win.cam_R[f - 1].T @ win.cam_t[f - 1]), axis=1)
        lab = bbox_baseline(win.prev[rows], boxes[have], depth[have])
        idx = np.flatnonzero(have)
        P0 = win.K @ np.c_[win.cam_R[f - 1], win.cam_t[f - 1]]
        P1 = win.K @ np.c_[win.cam_R[f], win.cam_t[f]]
        Xh = cv2.triangulatePoints(P0, P1, win.prev[rows].T.astype(float), win.cur[rows].T.astype(float))
        X = (Xh[:3] / Xh[3]).T
        c0 = -win.cam_R[f - 1].T @ win.cam_t[f - 1]
        c1 = -win.cam_R[f].T @ win.cam_t[f]
        a, b = X - c0, X - c1
        parallax = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, b) /
                                                (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1) + 1e-12), -1, 1)))
        zc = (X @ win.cam_R[f - 1].T + win.cam_t[f - 1])[:, 2]
        good = (parallax > 0.3) & (zc > 1.0) & (zc < 120.0) & np.all(np.isfinite(X), axis=1)
        for j in np.flatnonzero((lab >= 0) & good):
            pts[idx[lab[j]]].append(X[j])
    pos, yaw, dims = pos0.copy(), yaw0.copy(), dims0.copy()
    for i in range(N):
        P = np.array(pts[i])
        if len(P) < min_points:
            continue
        w0 = yaw0[0, i]
        R = G.yaw_matrix(w0)
        loc = P @ R  # world → car-aligned axes (x = width, z = length)
        lo, hi = np.percentile(loc, 10, axis=0), np.percentile(loc, 90, axis=0)
        cam = -win.cam_R[0].T @ win.cam_t[0]
        cam_loc = cam @ R
        d = np.array([MEAN_CAR_DIMS[1], MEAN_CAR_DIMS[2], MEAN_CAR_DIMS[0]])  # prior on (x, y, z) axes
        ext = hi - lo
        for a in (0, 2):
            if ext[a] < 0.6 * d[a]:  # only one face seen: extend away from the camera
                if cam_loc[a] < (lo[a] + hi[a]) / 2:
                    hi[a] = lo[a] + d[a]
                else:
                    lo[a] = hi[a] - d[a]
        height = max(G.CAMERA_HEIGHT - lo[1], 0.6 * d[1]) if ext[1] >= 0.3 else d[1]
        dims[i] = [hi[2] - lo[2], hi[0] - lo[0], height]
        centre = R @ np.array([(lo[0] + hi[0]) / 2, 0.0, (lo[2] + hi[2]) / 2])
        pos[:, i, 0], pos[:, i, 2] = centre[0], centre[2]
        pos[:, i, 1] = G.CAMERA_HEIGHT - dims[i, 2] / 2
    return pos, yaw, dims


def localization_errors(win: Window, pos, dims) -> dict:
    """Table 4.3's errors per car: translation (mean over frames of the centre distance, m) and
    dimension (norm of the (l, w, h) difference, m); arrays (N,)."""
    t_err = np.linalg.norm(np.asarray(pos) - win.true_pos, axis=-1).mean(axis=0)
    d_err = np.linalg.norm(np.asarray(dims) - win.true_dims, axis=-1)
    return {"t": t_err, "dim": d_err}
