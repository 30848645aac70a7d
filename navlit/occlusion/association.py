"""Object–point association, §4.4.1 (eq 4.11–4.14), and the baselines of Table 4.2.

A point tracked from pixel ``p̄_j(t-1)`` to ``p̄_j(t)`` is explained by object ``C_i`` when a depth
``λ`` along its ray at ``t-1`` makes the object's motion carry it onto ``p̄_j(t)``:

* ``E_reproj^{ij}(λ) = ||p̄_j(t) - π_{g_i(t)}(π⁻¹_{g_i(t-1)}(p̄_j(t-1), λ))||²`` (eq 4.14),
* ``P_assoc^{ij} = (1/Z'') ∫ a^{ij}(λ) exp(-E_reproj^{ij}(λ) / 2σ²) dλ`` (eq 4.12–4.13), with the
  association density ``a^{ij}`` of eq (4.11) (approximate transmission eq 4.8 as in the thesis;
  exact eq 4.7 and none, for comparison). ``σ`` (pixels) scales the thesis' ``exp(-E)``
  (``σ = 1/√2`` is the thesis' form). We use ``σ = 30`` px and ``eps_bg = 1e-3``, chosen with the
  ellipsoid scale on validation sequences (seeds 100–107): for oblique rays the ellipsoid's shell
  lies up to metres in front of a car's surface, and a tight ``σ`` punishes the right object for it,
  so the reprojection term only rules out grossly wrong motions.

The integral runs over the reflection nodes of :func:`navlit.occlusion.model.reflection_nodes`, so
``M`` points × ``N`` objects × ``n`` depth samples; a numba kernel fuses everything and a numpy
reference (:func:`association_scores_ref`) spells it out. Points whose best score is below
``eps_bg`` go to the background, which enters ``Z''`` as one more hypothesis of constant score.

Baselines: the BBox heuristic (end of §4.4.1), a spectral clustering of trajectory affinities in the
role of BM (Brox & Malik), a two-frame sequential multi-model RANSAC on fundamental matrices /
homographies (OpenCV; the "RAS (2 frames)" row — the RAS row itself is the multi-frame version of
:mod:`navlit.occlusion.association_ransac`), and z-buffers of opaque cuboids (the given ones, and
the true ones as an oracle upper bound).
"""

from __future__ import annotations

import numba
import numpy as np
from scipy import linalg, optimize
from scipy.sparse import linalg as sparse_linalg
from scipy.cluster.vq import kmeans2

from . import geometry as G
from .model import (K_OCC, ZETA_HALF_WIDTH, _quadratic, _ray_log_transmission, approx_transmission_params,
                    check_ellipsoids, pixel_rays, reflection_constant, reflection_nodes, transmission_approx,
                    transmission_exact)

__all__ = ["reprojection_error", "association_scores", "association_scores_ref", "association_probabilities",
           "assign", "association_errors", "bbox_baseline", "cuboid_baseline", "trajectory_affinities",
           "spectral_clustering", "motion_segmentation_baseline", "ransac_baseline", "match_clusters"]

_MODES = {"approx": 0, "none": 1, "exact": 2}


def _check_pixels(name, p, M=None):
    a = np.asarray(p, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{name} must have shape (M, 2), got {a.shape}")
    if M is not None and len(a) != M:
        raise ValueError(f"{name} has {len(a)} rows, expected {M}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


def _check_motion(R, t, N):
    R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    t = np.asarray(t, dtype=float).reshape(-1, 3)
    if len(R) != N or len(t) != N:
        raise ValueError(f"motions must have one (R, t) per object ({N}), got {len(R)} and {len(t)}")
    if not np.allclose(np.einsum("nij,nkj->nik", R, R), np.eye(3), atol=1e-6):
        raise ValueError("motion rotations must be orthonormal")
    return R, t


def reprojection_error(pix_prev, pix_cur, lambdas, K, R, t) -> np.ndarray:
    """E_reproj^{ij}(λ) of eq (4.14) for depths ``lambdas`` (M, N, S) along the rays of ``pix_prev``;
    object i moves points by ``X → R_i X + t_i`` between the frames. Points carried behind the camera
    get ``inf``."""
    prev = _check_pixels("pix_prev", pix_prev)
    cur = _check_pixels("pix_cur", pix_cur, len(prev))
    lam = np.asarray(lambdas, dtype=float)
    R, t = _check_motion(R, t, lam.shape[1])
    rays = pixel_rays(prev, K)
    X = lam[..., None] * rays[:, None, None, :]  # (M, N, S, 3)
    Xc = np.einsum("nij,mnsj->mnsi", R, X) + t[None, :, None, :]
    x = Xc @ np.asarray(K, dtype=float).T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = x[..., :2] / x[..., 2:3]
        E = ((uv - cur[:, None, None, :]) ** 2).sum(-1)
    return np.where(Xc[..., 2] > 1e-3, E, np.inf)


def _validate(pix_prev, pix_cur, K, means, covs, R, t, transmission, n, sigma_px):
    prev = _check_pixels("pix_prev", pix_prev)
    cur = _check_pixels("pix_cur", pix_cur, len(prev))
    m, S, P = check_ellipsoids(means, covs)
    R, t = _check_motion(R, t, len(m))
    if transmission not in _MODES:
        raise ValueError(f"transmission must be one of {sorted(_MODES)}, got {transmission!r}")
    if int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if not sigma_px > 0:
        raise ValueError(f"sigma_px must be positive, got {sigma_px!r}")
    return prev, cur, np.asarray(K, dtype=float), m, S, P, R, t


def association_scores_ref(pix_prev, pix_cur, K, means, covs, R, t, *, transmission: str = "approx", n: int = 32,
                           sigma_px: float = 30.0, k: float = K_OCC, near: float = 0.5) -> np.ndarray:
    """Numpy reference of :func:`association_scores`: ``∫ a^{ij}(λ) exp(-E/2σ²) dλ`` (M, N)."""
    prev, cur, K, m, S, P, R, t = _validate(pix_prev, pix_cur, K, means, covs, R, t, transmission, n, sigma_px)
    rays = pixel_rays(prev, K)
    lam, w = reflection_nodes(rays, m, S, n, k, near)  # (M, N, n)
    if transmission == "approx":
        T = np.stack([transmission_approx(prev, lam[:, i], m, S, K, k) for i in range(len(m))], axis=1)
    elif transmission == "exact":
        T = transmission_exact(rays, lam.reshape(len(prev), -1), m, S, k, near).reshape(lam.shape)
    else:
        T = np.ones_like(lam)
    E = reprojection_error(prev, cur, np.maximum(lam, near), K, R, t)
    return (w * T * np.exp(-E / (2.0 * sigma_px ** 2))).sum(-1)


@numba.njit(cache=True)
def _sigmoid(x):
    return 0.5 * (1.0 + np.tanh(0.5 * x))


@numba.njit(cache=True)
def _scores_kernel(rays, prev, cur, K, means, P, R, tm, mu, Ginv, nu, kd, n, k, ck, h, inv2s2, near, mode, n_sub):
    M = rays.shape[0]
    N = means.shape[0]
    out = np.zeros((M, N))
    Lu = np.empty(N)
    q = np.empty(N * n)
    logT = np.zeros(N * n)
    A = np.empty(N)
    ls = np.empty(N)
    zmin = np.empty(N)
    for j in range(M):
        r0, r1, r2 = rays[j, 0], rays[j, 1], rays[j, 2]
        for i in range(N):
            A[i], ls[i], zmin[i] = _quadratic(r0, r1, r2, means[i], P[i])
            du = prev[j, 0] - mu[i, 0]
            dv = prev[j, 1] - mu[i, 1]
            Lu[i] = _sigmoid(k * (1.0 - (du * (Ginv[i, 0, 0] * du + Ginv[i, 0, 1] * dv)
                                         + dv * (Ginv[i, 1, 0] * du + Ginv[i, 1, 1] * dv))))
        if mode == 2:  # exact transmission at every node of every object, one quadrature per ray
            for i in range(N):
                lo = max(zmin[i], 1.0 - h)
                dz = max(1.0 + h - lo, 0.0) / n
                for s in range(n):
                    zeta = lo + (s + 0.5) * dz
                    q[i * n + s] = max(ls[i] - np.sqrt(max(zeta - zmin[i], 0.0) / A[i]), near)
            _ray_log_transmission(r0, r1, r2, q, means, P, k, near, n_sub, 1.7, logT)
        for i in range(N):
            lo = max(zmin[i], 1.0 - h)
            if lo >= 1.0 + h:
                continue
            dz = (1.0 + h - lo) / n
            acc = 0.0
            for s in range(n):
                zeta = lo + (s + 0.5) * dz
                lam = ls[i] - np.sqrt(max(zeta - zmin[i], 0.0) / A[i])
                if lam <= near:
                    continue
                sg = _sigmoid(k * (1.0 - zeta))
                w = (2.0 * k * k / ck) * (sg * (1.0 - sg)) ** 2 * np.sqrt(max(zeta - zmin[i], 0.0)) * dz
                if mode == 0:
                    T = 1.0
                    for l in range(N):
                        T *= 1.0 - Lu[l] * _sigmoid(kd[l] * (lam - nu[l]))
                elif mode == 1:
                    T = 1.0
                else:
                    T = np.exp(logT[i * n + s])
                x0, x1, x2 = lam * r0, lam * r1, lam * r2
                y0 = R[i, 0, 0] * x0 + R[i, 0, 1] * x1 + R[i, 0, 2] * x2 + tm[i, 0]
                y1 = R[i, 1, 0] * x0 + R[i, 1, 1] * x1 + R[i, 1, 2] * x2 + tm[i, 1]
                y2 = R[i, 2, 0] * x0 + R[i, 2, 1] * x1 + R[i, 2, 2] * x2 + tm[i, 2]
                if y2 <= 1e-3:
                    continue
                zz = K[2, 0] * y0 + K[2, 1] * y1 + K[2, 2] * y2
                u = (K[0, 0] * y0 + K[0, 1] * y1 + K[0, 2] * y2) / zz
                v = (K[1, 0] * y0 + K[1, 1] * y1 + K[1, 2] * y2) / zz
                E = (u - cur[j, 0]) ** 2 + (v - cur[j, 1]) ** 2
                acc += w * T * np.exp(-E * inv2s2)
            out[j, i] = acc
    return out


def association_scores(pix_prev, pix_cur, K, means, covs, R, t, *, transmission: str = "approx", n: int = 32,
                       sigma_px: float = 30.0, k: float = K_OCC, near: float = 0.5, n_sub: int = 256) -> np.ndarray:
    """Unnormalised ``P_assoc^{ij}`` of eq (4.13), ``∫ a^{ij}(λ) exp(-E_reproj^{ij}(λ)/2σ²) dλ``: (M, N).

    ``means``, ``covs`` are the objects' ellipsoids at ``t-1`` (camera ``t-1`` frame); ``R``, ``t``
    (N, 3, 3), (N, 3) carry points on each object into camera ``t``. ``transmission``: ``"approx"``
    (eq 4.8, the thesis' choice), ``"exact"`` (eq 4.7) or ``"none"`` (no occlusion reasoning)."""
    prev, cur, K, m, S, P, R, t = _validate(pix_prev, pix_cur, K, means, covs, R, t, transmission, n, sigma_px)
    rays = pixel_rays(prev, K)
    if transmission == "approx":
        mu, Ginv, nu, kd = approx_transmission_params(m, S, K)
    else:  # unused by the kernel; only shapes matter
        mu, Ginv, nu, kd = np.zeros((len(m), 2)), np.zeros((len(m), 2, 2)), np.zeros(len(m)), np.zeros(len(m))
    return _scores_kernel(np.ascontiguousarray(rays), prev, cur, K, np.ascontiguousarray(m), np.ascontiguousarray(P),
                          np.ascontiguousarray(R), np.ascontiguousarray(t), mu, Ginv, nu, kd, int(n), float(k),
                          reflection_constant(k), ZETA_HALF_WIDTH / k, 1.0 / (2.0 * sigma_px ** 2), float(near),
                          _MODES[transmission], int(n_sub))


def association_probabilities(scores, eps_bg: float = 1e-3) -> np.ndarray:
    """``P_assoc`` (M, N + 1), rows summing to 1: objects, then the background with constant score ``eps_bg``."""
    s = np.asarray(scores, dtype=float)
    if s.ndim != 2:
        raise ValueError(f"scores must have shape (M, N), got {s.shape}")
    if np.any(s < 0) or not np.all(np.isfinite(s)):
        raise ValueError("scores must be finite and non-negative")
    if not eps_bg > 0:
        raise ValueError(f"eps_bg must be positive, got {eps_bg!r}")
    full = np.c_[s, np.full(len(s), eps_bg)]
    return full / full.sum(axis=1, keepdims=True)


def assign(probs) -> np.ndarray:
    """Most probable hypothesis per point: object index, or -1 for the background (last column)."""
    p = np.asarray(probs)
    lab = np.argmax(p, axis=1)
    return np.where(lab == p.shape[1] - 1, -1, lab)


def association_errors(labels_true, labels_pred=None, probs=None, mask=None) -> dict:
    """Errors over *foreground* points (true label >= 0) within ``mask``, as in Table 4.2: ``hard`` =
    fraction assigned to a wrong hypothesis, ``soft`` = mean ``1 - P(true object)`` (Fig 4.6's
    probabilistic error; equal to ``hard`` for 0/1 assignments), and ``n`` points."""
    y = np.asarray(labels_true)
    fg = y >= 0
    if mask is not None:
        fg &= np.asarray(mask, bool)
    n = int(fg.sum())
    if n == 0:
        return {"hard": float("nan"), "soft": float("nan"), "n": 0}
    if probs is not None:
        p = np.asarray(probs)
        pred = assign(p) if labels_pred is None else np.asarray(labels_pred)
        soft = float(np.mean(1.0 - p[np.flatnonzero(fg), y[fg]]))
    else:
        pred = np.asarray(labels_pred)
        soft = float(np.mean(pred[fg] != y[fg]))
    return {"hard": float(np.mean(pred[fg] != y[fg])), "soft": soft, "n": n}


# ----------------------------------------------------------------------------- baselines
def bbox_baseline(pixels, boxes, mean_depths) -> np.ndarray:
    """The heuristic at the end of §4.4.1: a point goes to the detection box enclosing it, the box
    with the smallest mean depth where boxes overlap, the background (-1) outside every box."""
    p = _check_pixels("pixels", pixels)
    b = np.asarray(boxes, dtype=float).reshape(-1, 4)
    d = np.asarray(mean_depths, dtype=float).reshape(-1)
    if len(d) != len(b):
        raise ValueError(f"boxes ({len(b)}) and mean_depths ({len(d)}) differ in length")
    inside = ((p[:, None, 0] >= b[None, :, 0]) & (p[:, None, 0] <= b[None, :, 2])
              & (p[:, None, 1] >= b[None, :, 1]) & (p[:, None, 1] <= b[None, :, 3]))
    depth = np.where(inside, d[None], np.inf)
    lab = np.argmin(depth, axis=1) if len(b) else np.zeros(len(p), np.int64)
    return np.where(inside.any(axis=1), lab, -1)


def cuboid_baseline(pixels, K, centres, dims, yaws, size=G.KITTI_SIZE) -> np.ndarray:
    """Opaque cuboids: the object whose box the z-buffer shows at each (rounded) pixel, or -1."""
    p = _check_pixels("pixels", pixels)
    _, ids = G.render_zbuffer(K, centres, dims, yaws, size)
    u = np.clip(np.rint(p[:, 0]).astype(int), 0, size[0] - 1)
    v = np.clip(np.rint(p[:, 1]).astype(int), 0, size[1] - 1)
    return ids[v, u]


def trajectory_affinities(tracks_uv, valid, lam: float = 0.1, sigma_floor: float = 2.0) -> np.ndarray:
    """Brox–Malik trajectory affinities ``w_AB = exp(-λ max_t d_t²(A, B))`` with
    ``d_t² = d_sp(A, B) ||∂_t A - ∂_t B||² / (5 σ_t²)``: ``tracks_uv`` (M, T, 2), ``valid`` (M, T)."""
    X = np.asarray(tracks_uv, dtype=float)
    V = np.asarray(valid, bool)
    if X.ndim != 3 or X.shape[2] != 2 or V.shape != X.shape[:2]:
        raise ValueError(f"tracks_uv must be (M, T, 2) and valid (M, T), got {X.shape} and {V.shape}")
    M, T = V.shape
    d_sp = np.zeros((M, M))
    n_common = np.zeros((M, M))
    for s in range(T):  # loop over the few frames; each step vectorised over pairs
        ok = V[:, s]
        pair = ok[:, None] & ok[None, :]
        dist = np.sqrt(((X[:, None, s] - X[None, :, s]) ** 2).sum(-1))
        d_sp += np.where(pair, dist, 0.0)
        n_common += pair
    d_sp /= np.maximum(n_common, 1)
    d2max = np.zeros((M, M))
    for s in range(T - 1):
        ok = V[:, s] & V[:, s + 1]
        vel = np.where(ok[:, None], X[:, s + 1] - X[:, s], 0.0)
        sig = max(np.std(vel[ok]) if ok.sum() > 1 else 1.0, sigma_floor)
        dv2 = ((vel[:, None] - vel[None]) ** 2).sum(-1)
        pair = ok[:, None] & ok[None, :]
        d2max = np.maximum(d2max, np.where(pair, d_sp * dv2 / (5.0 * sig ** 2), 0.0))
    W = np.exp(-lam * d2max)
    W[n_common == 0] = 0.0
    np.fill_diagonal(W, 1.0)
    return W


def spectral_clustering(W, n_clusters: int, seed: int = 0) -> np.ndarray:
    """Normalised spectral clustering (Ng, Jordan & Weiss): k-means on the rows of the top
    eigenvectors of ``D^{-1/2} W D^{-1/2}``. Returns cluster labels (M,)."""
    W = np.asarray(W, dtype=float)
    if W.ndim != 2 or W.shape[0] != W.shape[1]:
        raise ValueError(f"W must be square, got {W.shape}")
    M = len(W)
    if M == 0:
        raise ValueError("W is empty: there is nothing to cluster")
    if not np.all(np.isfinite(W)) or np.any(W < 0):
        raise ValueError("W must be a finite, non-negative affinity matrix")
    if int(n_clusters) != n_clusters or not 1 <= n_clusters <= M:
        raise ValueError(f"n_clusters must be an integer in [1, {M}] (the number of points), got {n_clusters!r}")
    k = int(n_clusters)
    if k == 1:
        return np.zeros(M, np.int64)
    d = W.sum(axis=1)
    Dm = 1.0 / np.sqrt(np.maximum(d, 1e-12))
    L = Dm[:, None] * W * Dm[None, :]
    vec = None
    if M > 400:  # Lanczos on the top k eigenvectors: the dense solver takes seconds on 1,500 tracks
        try:
            _, vec = sparse_linalg.eigsh(L, k=k, which="LA", v0=np.sqrt(np.maximum(d, 1e-12)), tol=1e-8,
                                         maxiter=50)
        except sparse_linalg.ArpackNoConvergence:  # eigenvalue 1 many times over (isolated tracks)
            vec = None
    if vec is None:
        _, vec = linalg.eigh(L, subset_by_index=[M - k, M - 1])
    Y = vec / np.maximum(np.linalg.norm(vec, axis=1, keepdims=True), 1e-12)
    rng = np.random.default_rng(seed)
    best, best_cost = None, np.inf
    for _ in range(5):  # k-means restarts
        cent, lab = kmeans2(Y, Y[rng.choice(M, k, replace=False)], minit="matrix", iter=50, seed=rng)
        cost = ((Y - cent[lab]) ** 2).sum()
        if cost < best_cost:
            best, best_cost = lab, cost
    return best.astype(np.int64)


def match_clusters(clusters, labels_true) -> np.ndarray:
    """Map cluster ids to ground-truth labels (objects and -1) by the Hungarian assignment that
    maximises agreement (the usual motion-segmentation scoring; optimistic for the baseline).
    Clusters left unmatched go to the background."""
    c = np.asarray(clusters)
    y = np.asarray(labels_true)
    cl, ci = np.unique(c, return_inverse=True)
    yl, yi = np.unique(y, return_inverse=True)
    C = np.zeros((len(cl), len(yl)))
    np.add.at(C, (ci, yi), 1.0)
    r, col = optimize.linear_sum_assignment(-C)
    mapping = np.full(len(cl), -1)
    mapping[r] = yl[col]
    return mapping[ci]


def motion_segmentation_baseline(tracks_uv, valid, n_clusters: int, labels_true, seed: int = 0) -> np.ndarray:
    """In the role of BM: spectral clustering of trajectory affinities, clusters matched to labels."""
    W = trajectory_affinities(tracks_uv, valid)
    # more clusters than tracks: every track its own cluster
    return match_clusters(spectral_clustering(W, min(int(n_clusters), len(W)), seed), labels_true)


def ransac_baseline(pix_prev, pix_cur, n_models: int, labels_true, thresh_px: float = 1.5, seed: int = 0,
                    min_inliers: int = 12) -> np.ndarray:
    """In the role of RAS: sequential multi-model RANSAC between two frames. Each round fits a
    fundamental matrix (``cv2.findFundamentalMat``, RANSAC) — or a homography (``cv2.findHomography``)
    when it explains more points — to the points not yet explained, and removes its inliers. Every
    point then joins the model with the smallest error; models are matched to labels like clusters."""
    import cv2

    a = _check_pixels("pix_prev", pix_prev).astype(np.float32)
    b = _check_pixels("pix_cur", pix_cur, len(a)).astype(np.float32)
    cv2.setRNGSeed(int(seed))
    M = len(a)
    remaining = np.ones(M, bool)
    errors = []
    for _ in range(int(n_models)):
        idx = np.flatnonzero(remaining)
        if len(idx) < min_inliers:
            break
        cands = []
        if len(idx) >= 8:
            F, mask = cv2.findFundamentalMat(a[idx], b[idx], cv2.FM_RANSAC, thresh_px, 0.999, 2000)
            if F is not None and F.shape == (3, 3):
                cands.append((int(mask.sum()), _sampson(F, a, b)))
        H, mask = cv2.findHomography(a[idx], b[idx], cv2.RANSAC, 2.0 * thresh_px, maxIters=2000)
        if H is not None:
            cands.append((int(mask.sum()), _transfer(H, a, b)))
        if not cands:
            break
        n_in, err = max(cands, key=lambda c: c[0])
        if n_in < min_inliers:
            break
        errors.append(err)
        remaining &= ~(err < thresh_px ** 2)
    if not errors:
        return np.full(M, -1)
    E = np.stack(errors, axis=1)
    return match_clusters(np.argmin(E, axis=1), labels_true)


def _sampson(F, a, b):
    x1 = np.c_[a, np.ones(len(a))].astype(float)
    x2 = np.c_[b, np.ones(len(b))].astype(float)
    Fx1, Ftx2 = x1 @ F.T, x2 @ F
    num = np.einsum("ij,ij->i", x2, Fx1) ** 2
    return num / (Fx1[:, 0] ** 2 + Fx1[:, 1] ** 2 + Ftx2[:, 0] ** 2 + Ftx2[:, 1] ** 2 + 1e-12)


def _transfer(H, a, b):
    x = np.c_[a, np.ones(len(a))].astype(float) @ H.T
    return ((x[:, :2] / x[:, 2:3] - b) ** 2).sum(1)
