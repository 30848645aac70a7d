"""Five or more markers through the essential-matrix form (3.30), §3.3.6.

Every marker is known in one frame and seen along a bearing from the other camera. With
E = [t]× R, the rays through a marker from the two optical centres meet, so

    qᵢᵀ E p̂ᵢ = 0  for q's markers (eq 3.27: qᵢ = t + γᵢ R p̂ᵢ),
    q̂ᵢᵀ E pᵢ = 0  for p's markers (γᵢ q̂ᵢ = t + R pᵢ),

an ordinary epipolar constraint aᵢᵀ E bᵢ = 0 between directions aᵢ in {q} (qᵢ or q̂ᵢ) and bᵢ
in {p} (p̂ᵢ or pᵢ) — the two-view problem (3.29) with five of its ten ranges known. Following the
thesis we use

* for five to seven markers, Nistér's five-point solution (Nistér 2004, the thesis' [101]) (OpenCV's
  ``cv2.findEssentialMat``, which returns all of its up to ten real solutions for exactly five
  correspondences), on every five-marker subset;
* from eight markers, the linear eight-point algorithm (least-squares null vector of the stacked
  constraints, projected onto the essential manifold).

OpenCV takes image points, not directions, so each set of directions is first rotated by a
known rotation G (chosen so that no direction is near the image plane, ``_frame_rotation``)
and every direction's sign is flipped to z > 0 — the constraint is homogeneous in aᵢ and bᵢ,
so a sign does not change it. With a' = G_q a and b' = G_p b, E = G_qᵀ E' G_p.

Each E gives two rotations and a direction t̂ (``cv2.decomposeEssentialMat``); the scale s of
t = s t̂ — which the two-view problem cannot know — follows in closed form from the known marker
positions (each marker must lie on its observation ray, a linear least-squares problem in s,
whose sign also picks ±t̂). Every candidate is scored by eq (3.7) over all markers, duplicates
(the same pose from several subsets) merged, and the list sorted. A marker at the optical centre
of its own robot's camera (‖qᵢ‖ ≈ 0) gives no epipolar constraint and is used for the scale and
the score only.
"""

from __future__ import annotations

import itertools

import numpy as np

from .geometry import bearings, check_intrinsics
from .solver import Candidate

__all__ = ["solve_essential", "epipolar_directions", "merge_candidates"]

_ALGORITHMS = ("auto", "five_point", "eight_point")
POLISH_TOP = 8     # five-point candidates polished by Newton (the best by eq 3.7)


def _fibonacci_hemisphere(n: int = 256) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = k / n                              # z in (0, 1]: lines, so one hemisphere suffices
    phi = np.pi * (1 + 5 ** 0.5) * k
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


_AXES = _fibonacci_hemisphere()


def _frame_rotation(u: np.ndarray) -> np.ndarray:
    """Rotation G (rows: the new x, y, z axes) that keeps the lines through unit vectors ``u``
    (m, 3) as far from the new image plane z = 0 as possible: G's z-axis maximises minᵢ |uᵢ·z|
    over the principal axes of Σ uᵢuᵢᵀ and 256 directions spread over the sphere."""
    w, V = np.linalg.eigh(u.T @ u)
    axes = np.concatenate([V.T, _AXES])
    z = axes[np.argmax(np.min(np.abs(u @ axes.T), axis=0))]
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


def _normalised(u: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Image points (x/z, y/z) of the directions G u (sign-flipped to z > 0)."""
    v = u @ G.T
    return np.ascontiguousarray(v[:, :2] / v[:, 2:])


def epipolar_directions(pts_q, pts_p, uv_p, uv_q, K_p, K_q):
    """The directions of eq (3.30), markers q's first: ``a`` (n, 3) in {q} (qᵢ, then q̂ᵢ),
    ``b`` (n, 3) in {p} (p̂ᵢ, then pᵢ), unit length (a zero row for a marker at its own camera's
    centre), with aᵢᵀ E bᵢ = 0 for the true E = [t]× R."""
    pts_q, pts_p = np.asarray(pts_q, float).reshape(-1, 3), np.asarray(pts_p, float).reshape(-1, 3)
    b_p = bearings(uv_p, K_p).reshape(-1, 3)
    b_q = bearings(uv_q, K_q).reshape(-1, 3)

    def unit(x):
        nrm = np.linalg.norm(x, axis=1, keepdims=True)
        scale = max(float(nrm.max(initial=0.0)), 1e-300)
        return np.where(nrm > 1e-9 * scale, x / np.where(nrm > 0, nrm, 1.0), 0.0)

    a = np.concatenate([unit(pts_q), b_q])
    b = np.concatenate([b_p, unit(pts_p)])
    return a, b


def _eight_point(a, b):
    """Linear eight-point estimate of E from aᵢᵀ E bᵢ = 0, projected to the essential manifold."""
    A = np.einsum("ni,nj->nij", a, b).reshape(len(a), 9)
    E = np.linalg.svd(A)[2][-1].reshape(3, 3)
    U, _, Vt = np.linalg.svd(E)
    return [U @ np.diag([1.0, 1.0, 0.0]) @ Vt]


def _five_point(a, b, usable):
    """Every real solution of Nistér's five-point problem (cv2.findEssentialMat) on each
    five-marker subset of the markers ``usable``: a list of (E in the original frames, subset)."""
    import cv2

    a, b = a[usable], b[usable]
    G_q, G_p = _frame_rotation(a), _frame_rotation(b)
    x2, x1 = _normalised(a, G_q), _normalised(b, G_p)
    out = []
    for s in itertools.combinations(range(len(usable)), 5):
        s = list(s)
        try:
            E, _ = cv2.findEssentialMat(x1[s], x2[s], np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=1e-3)
        except cv2.error:   # a degenerate subset (e.g. its directions in one frame coplanar): its polynomial vanishes
            continue
        if E is None:
            continue
        for k in range(E.shape[0] // 3):
            Ek = E[3 * k:3 * k + 3]
            if np.all(np.isfinite(Ek)):
                out.append((G_q.T @ Ek @ G_p, usable[s]))
    return out


def _polish(Rs, t_dirs, a, b, iters: int = 4):
    """Newton's method on the five epipolar equations (3.30) of each candidate's own subset —
    a square system in (R, t̂) on the essential manifold (3 + 2 unknowns) — to remove the
    rounding error of the five-point solver (its solutions are accurate to ~1e-10, with a
    tail to ~1e-7). ``a``, ``b`` (C, 5, 3) are the subsets' directions. With
    f_i = (a_i × t̂)·(R b_i): ∂f/∂ω = b_i × Rᵀ(a_i × t̂) for R ← R exp([ω]×) and
    ∂f/∂t̂ = R b_i × a_i in the tangent plane of t̂. A step is kept only where it lowers
    max |f| (a near-double solution can make the Jacobian singular)."""
    from .geometry import _rotations_about

    def resid(R, t):
        return np.abs(np.einsum("cni,cni->cn", np.cross(a, t[:, None]), np.einsum("cij,cnj->cni", R, b))).max(1)

    R, t = Rs.copy(), t_dirs / np.linalg.norm(t_dirs, axis=1, keepdims=True)
    f_best = resid(R, t)
    for _ in range(iters):
        e = np.eye(3)[np.argmin(np.abs(t), axis=1)]
        B1 = np.cross(t, e)
        B1 /= np.linalg.norm(B1, axis=1, keepdims=True)
        B = np.stack([B1, np.cross(t, B1)], axis=2)                                   # (C, 3, 2)
        g = np.cross(a, t[:, None])
        Rb = np.einsum("cij,cnj->cni", R, b)
        f = np.einsum("cni,cni->cn", g, Rb)
        J = np.concatenate([np.cross(b, np.einsum("cji,cnj->cni", R, g)),
                            np.einsum("cni,cik->cnk", np.cross(Rb, a), B)], axis=2)   # (C, 5, 5)
        JtJ = np.einsum("cni,cnj->cij", J, J)
        lam = 1e-14 * np.trace(JtJ, axis1=1, axis2=2)[:, None, None] + 1e-300
        d = -np.linalg.solve(JtJ + lam * np.eye(5), np.einsum("cni,cn->ci", J, f)[..., None])[..., 0]
        w = d[:, :3]
        ang = np.linalg.norm(w, axis=1)
        axis = w / np.where(ang > 0, ang, 1.0)[:, None]
        R_new = R @ _rotations_about(axis, ang)
        t_new = t + np.einsum("cik,ck->ci", B, d[:, 3:])
        t_new /= np.linalg.norm(t_new, axis=1, keepdims=True)
        f_new = resid(R_new, t_new)
        ok = f_new < f_best
        if not ok.any():
            break
        R[ok], t[ok], f_best[ok] = R_new[ok], t_new[ok], f_new[ok]
    return R, t


def _scales(Rs, t_dirs, pts_q, pts_p, b_p, b_q):
    """Least-squares s of t = s t̂ for each candidate rotation (C, 3, 3) and direction (C, 3):
    q's markers lie on their rays, P_i (qᵢ − s t̂) = 0 with P_i = I − r rᵀ, r = R p̂ᵢ; p's markers,
    P_i (s t̂ + R pᵢ) = 0 with P_i = I − q̂ᵢ q̂ᵢᵀ."""
    r = np.einsum("cij,nj->cni", Rs, b_p)                                        # (C, n_q, 3)
    # P (x) = x − r (r·x)
    Pt_q = t_dirs[:, None] - r * np.einsum("cni,ci->cn", r, t_dirs)[..., None]
    Pq_q = pts_q[None] - r * np.einsum("cni,ni->cn", r, pts_q)[..., None]
    Pt_p = t_dirs[:, None] - b_q[None] * (b_q @ t_dirs.T).T[..., None]           # (C, n_p, 3)
    Rp = np.einsum("cij,nj->cni", Rs, pts_p)
    PRp = Rp - b_q[None] * np.einsum("ni,cni->cn", b_q, Rp)[..., None]
    num = np.einsum("cni,cni->c", Pt_q, Pq_q) - np.einsum("cni,cni->c", Pt_p, PRp)
    den = np.einsum("cni,cni->c", Pt_q, Pt_q) + np.einsum("cni,cni->c", Pt_p, Pt_p)
    return num / np.where(den > 0, den, np.inf)


def _errors37(Rs, ts, pts_q, pts_p, uv_p, uv_q, K_p, K_q):
    """Eq (3.7) for C candidate poses at once (inf when a marker is behind its camera)."""
    Xp = np.einsum("cji,cnj->cni", Rs, pts_q[None] - ts[:, None])          # Rᵀ (q − t)
    Xq = np.einsum("cij,nj->cni", Rs, pts_p) + ts[:, None]                 # R p + t
    err = np.zeros(len(Rs))
    for X, K, uv in ((Xp, K_p, uv_p), (Xq, K_q, uv_q)):
        if X.shape[1] == 0:
            continue
        z = X[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            h = X @ K.T
            e = np.sum((h[..., :2] / h[..., 2:] - uv[None]) ** 2, axis=(1, 2))
        err += np.where(np.all(z > 0, axis=1), e, np.inf)
    return err


def solve_essential(pts_q, pts_p, uv_p, uv_q, K_p, K_q, *, algorithm: str = "auto", strict: bool = True,
                    polish: bool = True) -> list:
    """Pose from ≥ 5 markers (any split) through the essential-matrix form (3.30), §3.3.6.

    ``algorithm``: ``"five_point"`` (Nistér's solver on every five-marker subset, needs ≥ 5
    markers with a direction), ``"eight_point"`` (linear, needs ≥ 8) or ``"auto"`` (five-point
    for 5–7 markers, eight-point from 8). See the module docstring for the method. Too few
    markers with a direction raise ``ValueError``, or give ``[]`` when ``strict`` is false.
    ``polish=False`` skips the Newton polish of the five-point solutions (for comparison).

    Returns :class:`~navlit.mutloc.solver.Candidate` s ``q = R p + t`` sorted by eq (3.7); an empty
    list when no candidate puts every marker in front of its camera (``solve`` then falls back
    to the three-marker subsets). Inputs are not validated here beyond shapes: call
    :func:`navlit.mutloc.solve` for the checks.
    """
    if algorithm not in _ALGORITHMS:
        raise ValueError(f"algorithm must be one of {_ALGORITHMS}, got {algorithm!r}")
    pts_q, pts_p = np.asarray(pts_q, float).reshape(-1, 3), np.asarray(pts_p, float).reshape(-1, 3)
    uv_p, uv_q = np.asarray(uv_p, float).reshape(-1, 2), np.asarray(uv_q, float).reshape(-1, 2)
    K_p, K_q = check_intrinsics(K_p, "K_p"), check_intrinsics(K_q, "K_q")
    n = len(pts_q) + len(pts_p)
    a, b = epipolar_directions(pts_q, pts_p, uv_p, uv_q, K_p, K_q)
    usable = np.flatnonzero(np.any(a != 0, axis=1) & np.any(b != 0, axis=1))
    if algorithm == "auto":
        algorithm = "five_point" if n < 8 else "eight_point"
    need = 5 if algorithm == "five_point" else 8
    if len(usable) < need:
        if not strict:
            return []
        raise ValueError(f"the {algorithm.replace('_', '-')} path needs at least {need} markers with a direction "
                         f"(a marker at its own camera's centre gives none), got {len(usable)} of {n}")
    if algorithm == "five_point":
        Es = _five_point(a, b, usable)
    else:
        Es = [(E, None) for E in _eight_point(a[usable], b[usable])]
    if not Es:
        return []
    import cv2

    Rs, t_dirs, subsets = [], [], []
    for E, s in Es:
        R1, R2, t = cv2.decomposeEssentialMat(np.ascontiguousarray(E))
        Rs += [R1, R2]
        t_dirs += [t.ravel(), t.ravel()]
        subsets += [s, s]
    Rs, t_dirs = np.array(Rs), np.array(t_dirs)
    b_p, b_q = bearings(uv_p, K_p).reshape(-1, 3), bearings(uv_q, K_q).reshape(-1, 3)

    def score(R, td):
        t = _scales(R, td, pts_q, pts_p, b_p, b_q)[:, None] * td
        return t, _errors37(R, t, pts_q, pts_p, uv_p, uv_q, K_p, K_q)

    ts, errs = score(Rs, t_dirs)
    if algorithm == "five_point" and polish:   # polish the most promising candidates (eq 3.7 ranks them)
        top = np.argsort(errs, kind="stable")[:POLISH_TOP]
        top = top[np.isfinite(errs[top])]
        if top.size:
            S = np.array([subsets[i] for i in top])
            Rs[top], t_dirs[top] = _polish(Rs[top], t_dirs[top], a[S], b[S])
            ts[top], errs[top] = score(Rs[top], t_dirs[top])
    scale = max(float(np.abs(np.concatenate([pts_q, pts_p])).max()), 1e-300)
    return merge_candidates([Candidate(Rs[i], ts[i], float(errs[i])) for i in np.flatnonzero(np.isfinite(errs))], scale)


def merge_candidates(cands: list, scale: float) -> list:
    """``cands`` sorted by eq (3.7) error with duplicates — the same pose to 1e-7 of the rig's
    size ``scale`` in Σ|Δt| + scale·Σ|ΔR|, found from several subsets — merged into the one with
    the lowest error."""
    if not cands:
        return []
    cands = sorted(cands, key=lambda c: c.error)
    X = np.concatenate([np.array([c.t for c in cands]), scale * np.array([c.R.ravel() for c in cands])], axis=1)
    dup = np.zeros(len(cands), dtype=bool)
    kept = []
    for i in range(len(cands)):
        if dup[i]:
            continue
        kept.append(cands[i])
        dup[i + 1:] |= np.abs(X[i + 1:] - X[i]).sum(axis=1) <= 1e-7 * scale
    return kept
