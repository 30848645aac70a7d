"""Multi-frame sequential RANSAC motion segmentation: the RAS baseline of Table 4.2 (§4.5.1).

The thesis compares its association with robust algebraic segmentation with hybrid perspective
constraints (RAS, Rao et al. 2010), which groups point tracks by the rigid motion that explains
them, choosing per group between a fundamental matrix (a general rigid motion) and a homography (a
planar one), and is told the number of motions. Its inputs are the point tracks and that number.
This module is a stand-in with the same inputs and the same two kinds of model, made as strong as
plain means allow:

* a model is a *chain* of per-frame-pair models over a window of ``W`` frames (``W - 1``
  homographies, or ``W - 1`` fundamental matrices in calibrated coordinates): one rigid body seen
  over several frames, so a track must agree with the body in every pair it is seen in;
* minimal samples are drawn half from the whole image and half among the spatial neighbours of a
  random track (local sampling, as in NAPSAC / multi-model fitting): a car's face is small in the
  image, and a global sample almost never lands four points on it;
* sequential fitting: the chain with the largest consensus among the tracks not yet explained is
  refitted to its inliers (least squares), its inliers removed, and so on, ``n_models`` times;
* every track then joins the chain with the smallest residual (the median over its frame pairs of
  the homography transfer error or the Sampson error, pixels squared); tracks no chain explains
  within ``(3 thresh_px)²`` form one more cluster. (Refitting each chain to the tracks that chose it
  and reassigning, twice, raised the validation error from 48 % to 52 %, mean of the four subsets.)

Clusters are scored like every motion segmentation here (:func:`~.association.match_clusters`,
Hungarian, optimistic for the baseline). Parameters chosen on validation sequences 100–107 (not the
test set) by the mean error over Table 4.2's four subsets (:data:`RAS_DEFAULTS`): homography chains
48 %, fundamental chains 86 %, both (larger consensus wins) 87 % — on roads most cars move parallel
to the camera, and one fundamental matrix explains them and the background alike —; two chains per
motion 68 %; threshold 2.5 px 49 %; 30 neighbours 49 %. The two-frame version of earlier navlit
versions, :func:`~.association.ransac_baseline`, errs on 77 % of the moving cars' points.
"""

from __future__ import annotations

import numba
import numpy as np

from .association import match_clusters

__all__ = ["RAS_DEFAULTS", "homographies_dlt", "fundamentals_8pt", "transfer_errors", "sampson_errors",
           "chain_residuals", "chain_residuals_ref", "multiframe_ransac", "multiframe_ransac_baseline"]

#: settings of :func:`multiframe_ransac` chosen on validation sequences 100–107 (see the module docstring)
RAS_DEFAULTS = {"models": "H", "thresh_px": 1.5, "n_hyp": 200, "neighbours": 12, "min_inliers": 8,
                "over_segment": 1}

_SIZES = {"H": 4, "F": 8}


# ----------------------------------------------------------------------------- minimal solvers (batched)
def homographies_dlt(a, b) -> np.ndarray:
    """Homographies ``b ~ H a`` by the DLT, batched: ``a``, ``b`` (B, n, 2) with n >= 4 → (B, 3, 3)
    (least squares for n > 4: the smallest eigenvector of ``AᵀA``). Points in normalised (calibrated)
    coordinates, for conditioning."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    B, n, _ = a.shape
    o, z = np.ones((B, n)), np.zeros((B, n, 3))
    ah = np.concatenate([a, o[..., None]], axis=-1)
    r1 = np.concatenate([ah, z, -b[..., :1] * ah], axis=-1)
    r2 = np.concatenate([z, ah, -b[..., 1:] * ah], axis=-1)
    A = np.concatenate([r1, r2], axis=1)  # (B, 2n, 9)
    return _null_vectors(A).reshape(B, 3, 3)


def _null_vectors(A):
    """Unit vectors minimising ``||A h||`` per batch: for minimal samples (9 or fewer rows) the
    eigenvector of ``AᵀA`` of least eigenvalue (fast, batched); for least squares the last right
    singular vector (no squared condition number)."""
    if A.shape[1] > 9:
        return np.linalg.svd(A)[2][:, -1]
    AtA = np.einsum("bki,bkj->bij", A, A)
    _, vec = np.linalg.eigh(AtA)
    return vec[..., 0]


def fundamentals_8pt(a, b) -> np.ndarray:
    """Fundamental matrices ``b^T F a = 0`` by the 8-point algorithm with rank 2 enforced, batched:
    ``a``, ``b`` (B, n, 2), n >= 8 → (B, 3, 3) (essential matrices when the points are calibrated)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    B, n, _ = a.shape
    ah = np.concatenate([a, np.ones((B, n, 1))], axis=-1)
    bh = np.concatenate([b, np.ones((B, n, 1))], axis=-1)
    A = (bh[..., :, None] * ah[..., None, :]).reshape(B, n, 9)
    F = _null_vectors(A).reshape(B, 3, 3)
    u, s, vt = np.linalg.svd(F)
    s[:, 2] = 0.0
    return np.einsum("bij,bj,bjk->bik", u, s, vt)


def transfer_errors(H, a, b) -> np.ndarray:
    """Squared transfer errors ``||b - H a||²`` of every point under every homography: H (B, 3, 3),
    a, b (M, 2) → (B, M); points mapped to infinity get ``inf``."""
    x = np.einsum("bij,mj->bmi", H, np.c_[a, np.ones(len(a))])
    with np.errstate(divide="ignore", invalid="ignore"):
        e = ((x[..., :2] / x[..., 2:3] - b[None]) ** 2).sum(-1)
    return np.where(np.isfinite(e), e, np.inf)


def sampson_errors(F, a, b) -> np.ndarray:
    """First-order geometric (Sampson) errors of ``b^T F a = 0``: F (B, 3, 3), a, b (M, 2) → (B, M)."""
    x1, x2 = np.c_[a, np.ones(len(a))], np.c_[b, np.ones(len(b))]
    Fx1 = np.einsum("bij,mj->bmi", F, x1)
    Ftx2 = np.einsum("bji,mj->bmi", F, x2)
    num = np.einsum("mi,bmi->bm", x2, Fx1) ** 2
    return num / (Fx1[..., 0] ** 2 + Fx1[..., 1] ** 2 + Ftx2[..., 0] ** 2 + Ftx2[..., 1] ** 2 + 1e-300)


def _fit(kind, a, b):
    return homographies_dlt(a, b) if kind == "H" else fundamentals_8pt(a, b)


@numba.njit(cache=True)
def _chain_residuals_kernel(kind_h, chain, X, V, scale, out):
    B, P = chain.shape[0], chain.shape[1]
    M = X.shape[0]
    e = np.empty(P)
    s2 = scale * scale
    for b in range(B):
        for m in range(M):
            n = 0
            for s in range(P):
                if not (V[m, s] and V[m, s + 1]):
                    continue
                a0, a1, b0, b1 = X[m, s, 0], X[m, s, 1], X[m, s + 1, 0], X[m, s + 1, 1]
                G = chain[b, s]
                if kind_h:
                    z = G[2, 0] * a0 + G[2, 1] * a1 + G[2, 2]
                    if z == 0.0:
                        err = np.inf
                    else:
                        u = (G[0, 0] * a0 + G[0, 1] * a1 + G[0, 2]) / z - b0
                        v = (G[1, 0] * a0 + G[1, 1] * a1 + G[1, 2]) / z - b1
                        err = u * u + v * v
                else:
                    f0 = G[0, 0] * a0 + G[0, 1] * a1 + G[0, 2]
                    f1 = G[1, 0] * a0 + G[1, 1] * a1 + G[1, 2]
                    f2 = G[2, 0] * a0 + G[2, 1] * a1 + G[2, 2]
                    g0 = G[0, 0] * b0 + G[1, 0] * b1 + G[2, 0]
                    g1 = G[0, 1] * b0 + G[1, 1] * b1 + G[2, 1]
                    num = b0 * f0 + b1 * f1 + f2
                    err = num * num / (f0 * f0 + f1 * f1 + g0 * g0 + g1 * g1 + 1e-300)
                if not np.isfinite(err):
                    err = np.inf
                e[n] = err * s2
                n += 1
            if n == 0:
                out[b, m] = np.inf
            else:
                w = np.sort(e[:n])
                out[b, m] = w[n // 2] if n % 2 == 1 else 0.5 * (w[n // 2 - 1] + w[n // 2])
    return out


def chain_residuals(kind: str, chain, X, V, scale: float = 1.0) -> np.ndarray:
    """:func:`chain_residuals_ref` in one numba kernel (the hot path of :func:`multiframe_ransac`)."""
    if kind not in _SIZES:
        raise ValueError(f"kind must be 'H' or 'F', got {kind!r}")
    chain = np.ascontiguousarray(chain, dtype=float)
    X = np.ascontiguousarray(X, dtype=float)
    V = np.ascontiguousarray(V, dtype=np.bool_)
    B, P = chain.shape[:2]
    if chain.shape[2:] != (3, 3) or X.ndim != 3 or X.shape[1] != P + 1 or V.shape != X.shape[:2]:
        raise ValueError(f"a chain (B, P, 3, 3) of P pairs needs tracks X (M, P + 1, 2) and V (M, P + 1), got "
                         f"chain {chain.shape}, X {X.shape}, V {V.shape}")
    out = np.empty((B, len(X)))
    return _chain_residuals_kernel(kind == "H", chain, X, V, float(scale), out)


def chain_residuals_ref(kind: str, chain, X, V, scale: float = 1.0) -> np.ndarray:
    """Residual of every track under every model chain: the median, over the frame pairs the track is
    seen in, of the transfer (``"H"``) or Sampson (``"F"``) error, times ``scale²``.

    Parameters
    ----------
    kind : str
        ``"H"`` or ``"F"``.
    chain : ndarray, shape (B, W - 1, 3, 3)
        One model per hypothesis and consecutive frame pair.
    X : ndarray, shape (M, W, 2)
        Track positions (normalised coordinates).
    V : ndarray, shape (M, W)
        Where each track is seen.
    scale : float
        Factor from ``X``'s units to pixels (the focal length).

    Returns
    -------
    ndarray, shape (B, M)
        Median squared error in pixels; ``inf`` for a track seen in no pair.
    """
    if kind not in _SIZES:
        raise ValueError(f"kind must be 'H' or 'F', got {kind!r}")
    chain = np.asarray(chain, float)
    B, P = chain.shape[:2]
    if X.shape[1] != P + 1 or V.shape != X.shape[:2]:
        raise ValueError(f"a chain of {P} pairs needs tracks over {P + 1} frames, got X {X.shape}, V {V.shape}")
    err = np.full((B, len(X), P), np.nan)
    err_fn = transfer_errors if kind == "H" else sampson_errors
    for s in range(P):  # the few frame pairs; each vectorised over hypotheses and tracks
        ok = V[:, s] & V[:, s + 1]
        if ok.any():
            err[:, ok, s] = err_fn(chain[:, s], X[ok, s], X[ok, s + 1]) * scale ** 2
    seen = (V[:, :-1] & V[:, 1:]).any(axis=1)
    with np.errstate(all="ignore"):
        r = np.nanmedian(np.where(seen[None, :, None], err, 0.0), axis=2)
    return np.where(seen[None], r, np.inf)


def _check_tracks(tracks_uv, valid, K):
    X = np.asarray(tracks_uv, dtype=float)
    V = np.asarray(valid, bool)
    if X.ndim != 3 or X.shape[2] != 2 or V.shape != X.shape[:2]:
        raise ValueError(f"tracks_uv must be (M, W, 2) and valid (M, W), got {X.shape} and {V.shape}")
    if X.shape[1] < 2:
        raise ValueError(f"tracks_uv needs at least 2 frames, got {X.shape[1]}")
    if not np.all(np.isfinite(X[V])):
        raise ValueError("tracks_uv must be finite where valid")
    K = np.asarray(K, dtype=float)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or abs(np.linalg.det(K)) < 1e-9:
        raise ValueError(f"K must be an invertible, finite 3x3 matrix, got shape {K.shape}")
    return X, V, K


def multiframe_ransac(tracks_uv, valid, K, n_models: int, *, models: str = RAS_DEFAULTS["models"],
                      thresh_px: float = RAS_DEFAULTS["thresh_px"], n_hyp: int = RAS_DEFAULTS["n_hyp"],
                      neighbours: int = RAS_DEFAULTS["neighbours"], min_inliers: int = RAS_DEFAULTS["min_inliers"],
                      over_segment: int = RAS_DEFAULTS["over_segment"], seed: int = 0) -> np.ndarray:
    """Sequential multi-frame RANSAC of rigid motions (the module docstring): cluster ids (M,).

    Parameters
    ----------
    tracks_uv : array_like, shape (M, W, 2)
        Pixel positions of M tracks over a window of W >= 2 frames.
    valid : array_like, shape (M, W)
        Where each track is seen.
    K : array_like, shape (3, 3)
        Camera intrinsics.
    n_models : int
        Number of motions (the thesis gives RAS the number of objects); at most
        ``over_segment * n_models`` chains are fitted.
    models : str
        ``"H"`` (homography chains, planar motions), ``"F"`` (fundamental chains, general rigid
        motions) or ``"hybrid"`` (both proposed each round; the larger consensus wins).
    thresh_px : float
        Inlier threshold (pixels).
    n_hyp : int
        Hypotheses per round and kind.
    neighbours : int
        Size of the image neighbourhood local samples are drawn from.
    min_inliers : int
        A chain with fewer inliers ends the fitting.
    over_segment : int
        Chains fitted per motion (>= 1).
    seed : int
        Seed of the sampling.

    Returns
    -------
    ndarray of int64, shape (M,)
        Chain index per track; ``n_chains`` for tracks no chain explains.
    """
    X, V, K = _check_tracks(tracks_uv, valid, K)
    if int(n_models) != n_models or n_models < 1:
        raise ValueError(f"n_models must be a positive integer, got {n_models!r}")
    if models not in ("H", "F", "hybrid"):
        raise ValueError(f"models must be 'H', 'F' or 'hybrid', got {models!r}")
    if not thresh_px > 0:
        raise ValueError(f"thresh_px must be positive, got {thresh_px!r}")
    for name, v, lo in (("n_hyp", n_hyp, 1), ("neighbours", neighbours, 8), ("min_inliers", min_inliers, 1),
                        ("over_segment", over_segment, 1)):
        if int(v) != v or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    M, W, _ = X.shape
    f = float(K[0, 0])
    Xn = np.zeros_like(X)
    Xn[V] = (np.c_[X[V], np.ones(V.sum())] @ np.linalg.inv(K).T)[:, :2]
    kinds = ("H", "F") if models == "hybrid" else (models,)
    full = V.all(axis=1)  # minimal samples come from tracks seen in every frame
    rng = np.random.default_rng(seed)
    th2 = float(thresh_px) ** 2
    remaining = np.ones(M, bool)
    residuals = []
    for _ in range(int(over_segment) * int(n_models)):
        pool = np.flatnonzero(remaining & full)
        best = None
        for kind in kinds:
            s = _SIZES[kind]
            if len(pool) < max(s, int(min_inliers)):
                continue
            samples = _samples(rng, Xn[pool, -1], s, int(n_hyp), min(int(neighbours), len(pool)))
            idx = pool[samples]  # (B, s)
            chain = np.stack([_fit(kind, Xn[idx, p], Xn[idx, p + 1]) for p in range(W - 1)], axis=1)
            rem = np.flatnonzero(remaining)
            count = (chain_residuals(kind, chain, Xn[rem], V[rem], f) < th2).sum(axis=1)
            b = int(np.argmax(count))
            if best is None or count[b] > best[0]:
                best = (int(count[b]), kind, chain[b:b + 1])
        if best is None or best[0] < int(min_inliers):
            break
        _, kind, chain = best
        for _ in range(2):  # refit the chain to its inliers (least squares per frame pair)
            r = chain_residuals(kind, chain, Xn, V, f)[0]
            inl = (r < th2) & remaining
            chain = _refit(kind, chain, Xn, V, inl)
        r = chain_residuals(kind, chain, Xn, V, f)[0]
        residuals.append(r)
        remaining &= ~(r < th2)
    if not residuals:
        return np.zeros(M, np.int64)
    R = np.stack(residuals, axis=1)
    lab = np.argmin(R, axis=1)
    return np.where(R[np.arange(M), lab] < 9.0 * th2, lab, len(residuals)).astype(np.int64)


def _samples(rng, pts, s, n_hyp, k):
    """Minimal samples (n_hyp, s) of indices into ``pts``: half global, half among the k nearest
    neighbours (in the image) of a random point."""
    n = len(pts)
    n_glob = n_hyp - n_hyp // 2
    glob = np.argsort(rng.random((n_glob, n)), axis=1)[:, :s]
    centres = rng.integers(0, n, n_hyp // 2)
    d = ((pts[centres, None] - pts[None]) ** 2).sum(-1)
    near = np.argsort(d, axis=1)[:, :k]
    pick = np.argsort(rng.random((len(centres), k)), axis=1)[:, :s]
    loc = np.take_along_axis(near, pick, axis=1)
    return np.concatenate([glob, loc])


def _refit(kind, chain, Xn, V, inliers):
    out = chain.copy()
    for p in range(chain.shape[1]):
        ok = inliers & V[:, p] & V[:, p + 1]
        if ok.sum() >= _SIZES[kind]:
            out[0, p] = _fit(kind, Xn[ok, p][None], Xn[ok, p + 1][None])[0]
    return out


def multiframe_ransac_baseline(tracks_uv, valid, K, n_models: int, labels_true, seed: int = 0, **options):
    """In the role of RAS (Table 4.2): :func:`multiframe_ransac` with ``n_models`` motions (the
    number of given cars + the background), clusters matched to the true labels (Hungarian).

    Parameters
    ----------
    tracks_uv, valid, K, n_models, seed
        As in :func:`multiframe_ransac`; ``options`` override :data:`RAS_DEFAULTS`.
    labels_true : array_like, shape (M,)
        True car index per track, -1 for the background (used only to name the clusters).

    Returns
    -------
    ndarray, shape (M,)
        The car (label) each track is given to, -1 for the background.

    Used in Table 4.2 (book/occlusion/association).
    """
    y = np.asarray(labels_true)
    if y.shape != (np.shape(tracks_uv)[0],):
        raise ValueError(f"labels_true must have one label per track ({np.shape(tracks_uv)[0]}), got {y.shape}")
    return match_clusters(multiframe_ransac(tracks_uv, valid, K, n_models, seed=seed, **options), y)
