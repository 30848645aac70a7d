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


@numba.njit(cache=True)
def _plane_frame(P, F, c):
    """Centroid c and an orthonormal frame F (rows e1, e2, n) of the plane of three points;
    returns |p'₁ × p'₂| / (|p'₁|² + |p'₂|²) (0 when collinear)."""
    for k in range(3):
        c[k] = (P[0, k] + P[1, k] + P[2, k]) / 3.0
    a0, a1, a2 = P[0, 0] - c[0], P[0, 1] - c[1], P[0, 2] - c[2]
    b0, b1, b2 = P[1, 0] - c[0], P[1, 1] - c[1], P[1, 2] - c[2]
    n0, n1, n2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    na = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    scale = a0 * a0 + a1 * a1 + a2 * a2 + b0 * b0 + b1 * b1 + b2 * b2
    if na == 0.0 or nn == 0.0:
        return 0.0
    F[0, 0], F[0, 1], F[0, 2] = a0 / na, a1 / na, a2 / na
    F[2, 0], F[2, 1], F[2, 2] = n0 / nn, n1 / nn, n2 / nn
    F[1, 0] = F[2, 1] * F[0, 2] - F[2, 2] * F[0, 1]
    F[1, 1] = F[2, 2] * F[0, 0] - F[2, 0] * F[0, 2]
    F[1, 2] = F[2, 0] * F[0, 1] - F[2, 1] * F[0, 0]
    return nn / scale


@numba.njit(cache=True)
def _arun3(P, Q, R, t, ws):
    """Arun's method (eq 3.18–3.23, reflection fix) for exactly three points in closed form;
    ``ws`` is a (4, 3, 3) work array. Returns the collinearity measure (0 = degenerate)."""
    E, F, w = ws[0], ws[1], ws[2]
    pc, qc = w[0], w[1]
    dp = _plane_frame(P, E, pc)
    dq = _plane_frame(Q, F, qc)
    if dp == 0.0 or dq == 0.0:
        return 0.0
    # 2×2 H in the plane frames: A[a, b] = Σ (p'ᵢ·e_a)(q'ᵢ·f_b)
    A00 = A01 = A10 = A11 = 0.0
    for i in range(3):
        px = py = qx = qy = 0.0
        for k in range(3):
            pk = P[i, k] - pc[k]
            qk = Q[i, k] - qc[k]
            px += pk * E[0, k]
            py += pk * E[1, k]
            qx += qk * F[0, k]
            qy += qk * F[1, k]
        A00 += px * qx
        A01 += px * qy
        A10 += py * qx
        A11 += py * qy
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
    for a in range(3):
        r1 = c * F[0, a] + s * F[1, a]
        r2 = sg * (-s * F[0, a] + c * F[1, a])
        r3 = sg * F[2, a]
        for b in range(3):
            R[a, b] = r1 * E[0, b] + r2 * E[1, b] + r3 * E[2, b]
    for a in range(3):
        t[a] = qc[a] - (R[a, 0] * pc[0] + R[a, 1] * pc[1] + R[a, 2] * pc[2])
    return min(dp, dq)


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
    ratio = _arun3(P, Q, R, t, np.empty((4, 3, 3))) if len(P) == 3 else _arun(P, Q, R, t)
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
