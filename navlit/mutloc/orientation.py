"""Absolute orientation, §3.3.3 (Arun, Huang & Blostein 1987), eq (3.18)–(3.23).

Given points ``P`` in {p} and the same points ``Q`` in {q}, find ``R, t`` minimising
Σ‖qᵢ − (R pᵢ + t)‖²: centre both sets (eq 3.19–3.20), form H = Σ p'ᵢ q'ᵢᵀ, take its SVD
H = U Λ Vᵀ and set R = V Uᵀ (eq 3.23) — with the reflection fix: when det(V Uᵀ) = −1 the sign of
the singular vector of the smallest singular value is flipped (for three points H has rank 2 and
V Uᵀ is a reflection half of the time). ``t = q̄ − R p̄``.

The compiled kernel uses a one-sided Jacobi SVD of the 3×3 H (numba's LAPACK SVD costs ~2 µs a
call, the Jacobi one ~0.2 µs); :func:`arun_reference` is the numpy/LAPACK reference.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["arun", "arun_reference"]


@numba.njit(cache=True)
def _svd3(H, U, s, V):
    """H = U diag(s) Vᵀ for 3×3 H, s descending, by one-sided Jacobi on H's columns.
    U's last column is completed by a cross product when H is rank-deficient."""
    W = H.copy()
    for i in range(3):
        for j in range(3):
            V[i, j] = 1.0 if i == j else 0.0
    for _ in range(12):
        off = 0.0
        for p, q in ((0, 1), (0, 2), (1, 2)):
            a = W[0, p] * W[0, p] + W[1, p] * W[1, p] + W[2, p] * W[2, p]
            b = W[0, q] * W[0, q] + W[1, q] * W[1, q] + W[2, q] * W[2, q]
            g = W[0, p] * W[0, q] + W[1, p] * W[1, q] + W[2, p] * W[2, q]
            if g == 0.0 or abs(g) <= 1e-16 * np.sqrt(a * b):
                continue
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
        if off <= 1e-15:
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
    m = P.shape[0]
    pc = np.zeros(3)
    qc = np.zeros(3)
    for i in range(m):
        for k in range(3):
            pc[k] += P[i, k] / m
            qc[k] += Q[i, k] / m
    H = np.zeros((3, 3))
    for i in range(m):
        for a in range(3):
            pa = P[i, a] - pc[a]
            for b in range(3):
                H[a, b] += pa * (Q[i, b] - qc[b])
    U = np.empty((3, 3))
    V = np.empty((3, 3))
    s = np.empty(3)
    _svd3(H, U, s, V)
    d = 1.0 if _det3(U) * _det3(V) > 0 else -1.0   # reflection fix
    for a in range(3):
        for b in range(3):
            R[a, b] = V[a, 0] * U[b, 0] + V[a, 1] * U[b, 1] + d * V[a, 2] * U[b, 2]
    for a in range(3):
        t[a] = qc[a] - (R[a, 0] * pc[0] + R[a, 1] * pc[1] + R[a, 2] * pc[2])
    return s[1] / s[0] if s[0] > 0 else 0.0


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
    ratio = _arun(P, Q, R, t)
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
