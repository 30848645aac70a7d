"""Absolute orientation, §3.3.3 (Arun, Huang & Blostein 1987), eq (3.18)–(3.23).

Given points ``P`` in {p} and the same points ``Q`` in {q}, find ``R, t`` minimising
Σ‖qᵢ − (R pᵢ + t)‖²: centre both sets (eq 3.19–3.20), form H = Σ p'ᵢ q'ᵢᵀ, take its SVD
H = U Λ Vᵀ and set R = V Uᵀ (eq 3.23) — with the reflection fix: when det(V Uᵀ) = −1 the sign of
the singular vector of the smallest singular value is flipped (for three points H has rank 2 and
V Uᵀ is a reflection half of the time). ``t = q̄ − R p̄``.

The compiled kernel uses a one-sided Jacobi SVD of the 3×3 H (numba's LAPACK SVD costs ~2 µs a
call). For exactly three points (the solver's case) H has rank 2 and its SVD is closed-form:
in orthonormal bases of the two triangles' planes H reduces to a 2×2 matrix, whose best
orthogonal factor is a planar rotation by atan2(S, C) or a planar reflection — taking the
larger trace of the two is the reflection fix. :func:`arun_reference` is the numpy/LAPACK
reference.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["arun", "arun_reference"]


@numba.njit(cache=True)
def _svd3(H, U, s, V):
    """H = U diag(s) Vᵀ for 3×3 H, s descending, by one-sided Jacobi on H's columns (H is
    overwritten). U's last column is completed by a cross product when H is rank-deficient."""
    W = H
    for i in range(3):
        for j in range(3):
            V[i, j] = 1.0 if i == j else 0.0
    for _ in range(12):
        off = 0.0
        for p, q in ((0, 1), (0, 2), (1, 2)):
            a = W[0, p] * W[0, p] + W[1, p] * W[1, p] + W[2, p] * W[2, p]
            b = W[0, q] * W[0, q] + W[1, q] * W[1, q] + W[2, q] * W[2, q]
            g = W[0, p] * W[0, q] + W[1, p] * W[1, q] + W[2, p] * W[2, q]
            if g == 0.0 or abs(g) <= 1e-15 * np.sqrt(a * b) or min(a, b) <= 1e-28 * (a + b):
                continue   # orthogonal already, or one column is rounding noise (rank-deficient H)
            off = max(off, abs(g) / np.sqrt(a * b))
            zeta = (b - a) / (2.0 * g)
            tt = (1.0 if zeta >= 0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
            c = 1.0 / np.sqrt(1.0 + tt * tt)
            sn = c * tt
            for i in range(3):
                wp, wq = W[i, p], W[i, q]
                W[i, p] = c * wp - sn * wq
                W[i, q] = sn * wp + c * wq
                vp, vq = V[i, p], V[i, q]
                V[i, p] = c * vp - sn * vq
                V[i, q] = sn * vp + c * vq
        if off <= 1e-8:   # Jacobi converges quadratically: this sweep brought off to ~1e-16
            break
    for k in range(3):
        s[k] = np.sqrt(W[0, k] ** 2 + W[1, k] ** 2 + W[2, k] ** 2)
    # sort descending (swap columns of W and V together)
    for i in range(3):
        for j in range(2 - i):
            if s[j] < s[j + 1]:
                s[j], s[j + 1] = s[j + 1], s[j]
                for r in range(3):
                    W[r, j], W[r, j + 1] = W[r, j + 1], W[r, j]
                    V[r, j], V[r, j + 1] = V[r, j + 1], V[r, j]
    for k in range(2):
        inv = 1.0 / s[k] if s[k] > 0 else 0.0
        for r in range(3):
            U[r, k] = W[r, k] * inv
    if s[2] > 1e-13 * s[0]:
        for r in range(3):
            U[r, 2] = W[r, 2] / s[2]
    else:
        U[0, 2] = U[1, 0] * U[2, 1] - U[2, 0] * U[1, 1]
        U[1, 2] = U[2, 0] * U[0, 1] - U[0, 0] * U[2, 1]
        U[2, 2] = U[0, 0] * U[1, 1] - U[1, 0] * U[0, 1]


@numba.njit(cache=True, inline="always")
def _det3(A):
    return (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]) - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))


@numba.njit(cache=True)
def _arun(P, Q, R, t):
    """Kernel of :func:`arun` for m×3 arrays; fills R, t; returns σ₂/σ₁ of H (0 = degenerate)."""
    return _arun_ws(P, Q, R, t, np.empty((4, 3, 3)))


@numba.njit(cache=True)
def _arun_ws(P, Q, R, t, ws):
    """:func:`_arun` with a (4, 3, 3) work array."""
    m = P.shape[0]
    H, U, V, w = ws[0], ws[1], ws[2], ws[3]
    pc, qc, s = w[0], w[1], w[2]
    for k in range(3):
        pc[k] = 0.0
        qc[k] = 0.0
        for b in range(3):
            H[k, b] = 0.0
    for i in range(m):
        for k in range(3):
            pc[k] += P[i, k] / m
            qc[k] += Q[i, k] / m
    for i in range(m):
        for a in range(3):
            pa = P[i, a] - pc[a]
            for b in range(3):
                H[a, b] += pa * (Q[i, b] - qc[b])
    _svd3(H, U, s, V)
    d = 1.0 if _det3(U) * _det3(V) > 0 else -1.0   # reflection fix
    for a in range(3):
        for b in range(3):
            R[a, b] = V[a, 0] * U[b, 0] + V[a, 1] * U[b, 1] + d * V[a, 2] * U[b, 2]
    for a in range(3):
        t[a] = qc[a] - (R[a, 0] * pc[0] + R[a, 1] * pc[1] + R[a, 2] * pc[2])
    return s[1] / s[0] if s[0] > 0 else 0.0


@numba.njit(cache=True, inline="always")
def _plane_frame(p0, p1, p2):
    """Centroid c and an orthonormal frame (e1, e2, n) of the plane of three points (3-tuples);
    returns (c, e1, e2, n, |p'₁ × p'₂| / (|p'₁|² + |p'₂|²)) — the last 0 when collinear."""
    c = ((p0[0] + p1[0] + p2[0]) / 3.0, (p0[1] + p1[1] + p2[1]) / 3.0, (p0[2] + p1[2] + p2[2]) / 3.0)
    a0, a1, a2 = p0[0] - c[0], p0[1] - c[1], p0[2] - c[2]
    b0, b1, b2 = p1[0] - c[0], p1[1] - c[1], p1[2] - c[2]
    n0, n1, n2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    na = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    scale = a0 * a0 + a1 * a1 + a2 * a2 + b0 * b0 + b1 * b1 + b2 * b2
    if na == 0.0 or nn == 0.0:
        z = (0.0, 0.0, 0.0)
        return c, z, z, z, 0.0
    e1 = (a0 / na, a1 / na, a2 / na)
    nv = (n0 / nn, n1 / nn, n2 / nn)
    e2 = (nv[1] * e1[2] - nv[2] * e1[1], nv[2] * e1[0] - nv[0] * e1[2], nv[0] * e1[1] - nv[1] * e1[0])
    return c, e1, e2, nv, nn / scale


@numba.njit(cache=True, inline="always")
def _in_plane(p, q, cp, cq, E0, E1, F0, F1):
    """One point's terms of the in-plane 2×2 H: (px qx, px qy, py qx, py qy)."""
    d0, d1, d2 = p[0] - cp[0], p[1] - cp[1], p[2] - cp[2]
    g0, g1, g2 = q[0] - cq[0], q[1] - cq[1], q[2] - cq[2]
    px = d0 * E0[0] + d1 * E0[1] + d2 * E0[2]
    py = d0 * E1[0] + d1 * E1[1] + d2 * E1[2]
    qx = g0 * F0[0] + g1 * F0[1] + g2 * F0[2]
    qy = g0 * F1[0] + g1 * F1[1] + g2 * F1[2]
    return px * qx, px * qy, py * qx, py * qy


@numba.njit(cache=True)
def _arun3_t(p0, p1, p2, q0, q1, q2):
    """Arun's method (eq 3.18–3.23, reflection fix) for exactly three points in closed form, on
    3-tuples (no arrays: nothing to allocate or reference-count). Returns (R as a row-major
    9-tuple, t, collinearity measure — 0 = degenerate)."""
    cp, E0, E1, Epn, dp = _plane_frame(p0, p1, p2)
    cq, F0, F1, F2, dq = _plane_frame(q0, q1, q2)
    if dp == 0.0 or dq == 0.0:
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0
    # 2×2 H in the plane frames: A[a, b] = Σ (p'ᵢ·e_a)(q'ᵢ·f_b)
    a0 = _in_plane(p0, q0, cp, cq, E0, E1, F0, F1)
    a1 = _in_plane(p1, q1, cp, cq, E0, E1, F0, F1)
    a2 = _in_plane(p2, q2, cp, cq, E0, E1, F0, F1)
    A00 = a0[0] + a1[0] + a2[0]
    A01 = a0[1] + a1[1] + a2[1]
    A10 = a0[2] + a1[2] + a2[2]
    A11 = a0[3] + a1[3] + a2[3]
    # planar rotation (normal to normal) vs planar reflection (normal to −normal): larger trace
    C, S = A00 + A11, A01 - A10
    Cr, Sr = A00 - A11, A01 + A10
    if C * C + S * S >= Cr * Cr + Sr * Sr:
        h = np.sqrt(C * C + S * S)
        c, s, sg = (C / h, S / h, 1.0) if h > 0 else (1.0, 0.0, 1.0)
    else:
        h = np.sqrt(Cr * Cr + Sr * Sr)
        c, s, sg = Cr / h, Sr / h, -1.0
    # R e1 = c f1 + s f2,  R e2 = sg(−s f1 + c f2),  R n = sg n_q: R = Σ (R e_a) e_aᵀ
    r1 = (c * F0[0] + s * F1[0], c * F0[1] + s * F1[1], c * F0[2] + s * F1[2])
    r2 = (sg * (-s * F0[0] + c * F1[0]), sg * (-s * F0[1] + c * F1[1]), sg * (-s * F0[2] + c * F1[2]))
    r3 = (sg * F2[0], sg * F2[1], sg * F2[2])
    R = (r1[0] * E0[0] + r2[0] * E1[0] + r3[0] * Epn[0], r1[0] * E0[1] + r2[0] * E1[1] + r3[0] * Epn[1],
         r1[0] * E0[2] + r2[0] * E1[2] + r3[0] * Epn[2],
         r1[1] * E0[0] + r2[1] * E1[0] + r3[1] * Epn[0], r1[1] * E0[1] + r2[1] * E1[1] + r3[1] * Epn[1],
         r1[1] * E0[2] + r2[1] * E1[2] + r3[1] * Epn[2],
         r1[2] * E0[0] + r2[2] * E1[0] + r3[2] * Epn[0], r1[2] * E0[1] + r2[2] * E1[1] + r3[2] * Epn[1],
         r1[2] * E0[2] + r2[2] * E1[2] + r3[2] * Epn[2])
    t = (cq[0] - (R[0] * cp[0] + R[1] * cp[1] + R[2] * cp[2]),
         cq[1] - (R[3] * cp[0] + R[4] * cp[1] + R[5] * cp[2]),
         cq[2] - (R[6] * cp[0] + R[7] * cp[1] + R[8] * cp[2]))
    return R, t, min(dp, dq)


@numba.njit(cache=True)
def _arun3(P, Q, R, t):
    """:func:`_arun3_t` on 3×3 arrays of points (rows), filling R, t; returns the collinearity
    measure (0 = degenerate)."""
    Rt, tt, d = _arun3_t((P[0, 0], P[0, 1], P[0, 2]), (P[1, 0], P[1, 1], P[1, 2]), (P[2, 0], P[2, 1], P[2, 2]),
                         (Q[0, 0], Q[0, 1], Q[0, 2]), (Q[1, 0], Q[1, 1], Q[1, 2]), (Q[2, 0], Q[2, 1], Q[2, 2]))
    for a in range(3):
        t[a] = tt[a]
        for b in range(3):
            R[a, b] = Rt[3 * a + b]
    return d


def _check_pairs(P, Q):
    P = np.asarray(P, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or P.shape != Q.shape:
        raise ValueError(f"P and Q must both have shape (m, 3), got {P.shape} and {Q.shape}")
    if P.shape[0] < 3:
        raise ValueError(f"absolute orientation needs at least 3 points, got {P.shape[0]}")
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(Q))):
        raise ValueError("P and Q must be finite")
    return np.ascontiguousarray(P), np.ascontiguousarray(Q)


def arun(P, Q) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with Q ≈ R P + t, eq (3.18)–(3.23); det R = +1 always. Raises ``ValueError`` when the
    points are collinear (the rotation about their line is then undetermined)."""
    P, Q = _check_pairs(P, Q)
    R, t = np.empty((3, 3)), np.empty(3)
    ratio = _arun3(P, Q, R, t) if len(P) == 3 else _arun(P, Q, R, t)
    if ratio < 1e-10:
        raise ValueError("absolute orientation is degenerate: the points are collinear or coincident")
    return R, t


def arun_reference(P, Q) -> tuple[np.ndarray, np.ndarray]:
    """numpy reference of :func:`arun` (LAPACK SVD)."""
    P, Q = _check_pairs(P, Q)
    pc, qc = P.mean(0), Q.mean(0)
    H = (P - pc).T @ (Q - qc)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, qc - R @ pc
