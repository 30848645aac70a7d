"""The continuous occlusion model, eq (4.1)–(4.11): cars as translucent ellipsoids.

Everything here lives in one camera frame (x right, y down, z forward, metres; pixels with the
principal point of ``K``). An object ``i`` is an ellipsoid with centre ``m_i`` and shape matrix
``Σ_i``; along the back-projected ray of pixel ``p̄_j`` (unit direction ``p̂_j``) a point at
distance ``λ`` is ``λ p̂_j``.

* occupancy ``f_occ^i(p) = L(p; m_i, Σ_i) = 1 / (1 + exp(-k (1 - ζ)))``, ``ζ`` the (squared)
  Mahalanobis distance, ``k = 10 ln 49`` (eq 4.1–4.2): 0.98 at ``ζ = 0.9``, 0.5 on the
  ellipsoid ``ζ = 1``;
* reflection ``P_refl^{ij}(λ) = max(0, ∇f_occ^i · p̂_j)² / Z`` (eq 4.4);
* transmission: exact, the product integral ``exp ∫_c^λ ln(1 - Σ_i f_occ^i) dγ`` (eq 4.6–4.7), by
  quadrature in log space; approximate, ``Π_i (1 - L_u(p̄; μ_i, Γ_i) L_γ(λ; ν_i))`` with the
  ellipsoid's projected conic ``(μ_i, Γ_i)`` and a sigmoid at its mean depth (eq 4.8–4.10);
* association density ``a^{ij}(λ) = P_refl^{ij}(λ) P_trans^j(λ)`` (eq 4.11).

Choices the thesis leaves to its supplement, made here and used everywhere:

* ``Σ`` from dimensions (length ``l``, width ``w``, height ``h``, yaw ``ω`` about the down axis):
  ``Σ = R_y(ω) diag(s w/2, s h/2, s l/2)² R_y(ω)ᵀ``, semi-axes ``s`` times the half-dimensions.
  ``s = (6/π)^{1/3} ≈ 1.24`` gives the ellipsoid ``ζ = 1`` (occupancy 0.5) the box's volume; we use
  ``s = 1.5`` (:data:`AXIS_SCALE`), the best association on validation sequences (seeds 100–107,
  not the test set) among 1.24, 1.4, 1.5, 1.6 and √3 (a car's corners stick out of smaller ellipsoids);
* ``Z`` in eq (4.4) normalises the reflection so that it integrates to one along a ray that passes
  through the object's centre in the same direction: ``Z = C_k sqrt(p̂ᵀ Σ⁻¹ p̂)`` with the
  constant ``C_k`` of :func:`reflection_constant`. Along other rays it integrates to less
  (about the cosine of the incidence angle) and to ~0 along rays that miss the object;
* in eq (4.9) ``k_u = k`` on the projected conic of the ``ζ = 1`` ellipsoid; in eq (4.10) ``ν_i =
  ||m_i||`` and ``k_d = ln 49 / r_i`` with ``r_i`` the ellipsoid's radius along the viewing ray of its
  centre, so ``L_γ`` is 0.02 at the front and 0.98 at the back of the object;
* where ellipsoids overlap, ``Σ f_occ`` may exceed 1; ``1 - Σ f_occ`` is floored at 1e-300.
"""

from __future__ import annotations

import functools

import numba
import numpy as np
from scipy import integrate

__all__ = [
    "K_OCC", "VOLUME_SCALE", "AXIS_SCALE", "ZETA_HALF_WIDTH", "sigma_from_dimensions", "check_ellipsoids", "mahalanobis",
    "occupancy", "total_occupancy", "occupancy_gradient", "ray_quadratic", "reflection_constant",
    "reflection_density", "reflection_nodes", "transmission_from_occupancy", "transmission_exact", "transmission_exact_ref",
    "project_ellipsoid", "approx_transmission_params", "transmission_approx", "association_density",
    "pixel_rays",
]

#: eq (4.2): k = 10 ln 49, so that L = 0.98 at Mahalanobis distance 0.9.
K_OCC: float = 10.0 * np.log(49.0)
#: semi-axes = VOLUME_SCALE × half-dimensions: the ζ = 1 ellipsoid has the box's volume.
VOLUME_SCALE: float = (6.0 / np.pi) ** (1.0 / 3.0)
#: the scale used by default (chosen on validation sequences, see the module docstring).
AXIS_SCALE: float = 1.5
#: the reflection is integrated over ζ ∈ [1 - 12/k, 1 + 12/k]; outside, σ'(k(1-ζ))² < 4e-11.
ZETA_HALF_WIDTH: float = 12.0


# ----------------------------------------------------------------------------- objects
def sigma_from_dimensions(dims, yaw, scale: float = AXIS_SCALE) -> np.ndarray:
    """Σ_i of eq (4.1) from dimensions ``dims`` (N, 3) = (length, width, height) in metres and
    ``yaw`` (N,) in radians (rotation about the camera's y axis; yaw 0 = pointing along +z).

    Semi-axes are ``scale`` × half-dimensions (see the module docstring for the default).
    """
    d = np.asarray(dims, dtype=float)
    if d.ndim == 1:
        d = d[None]
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"dims must have shape (N, 3) = (length, width, height), got {d.shape}")
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise ValueError("dims must be positive and finite")
    w = np.asarray(yaw, dtype=float)
    if w.shape not in ((), (1,), (len(d),)):
        raise ValueError(f"yaw must be a scalar or have shape ({len(d)},) (one per object), got {w.shape}")
    w = np.broadcast_to(w, (len(d),))
    if not np.all(np.isfinite(w)):
        raise ValueError("yaw must be finite")
    axes = scale * 0.5 * d[:, [1, 2, 0]]  # object frame: x = width, y = height (down), z = length
    c, s = np.cos(w), np.sin(w)
    R = np.zeros((len(d), 3, 3))
    R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, s, 1.0, -s, c
    return np.einsum("nij,nj,nkj->nik", R, axes ** 2, R)


def check_ellipsoids(means, covs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate centres (N, 3) and shape matrices (N, 3, 3); return them and their inverses.

    Raises ``ValueError`` for an empty scene, wrong shapes, non-finite values, and a Σ that is
    not symmetric positive definite (the error names the object)."""
    m = np.asarray(means, dtype=float)
    S = np.asarray(covs, dtype=float)
    if m.ndim == 1:
        m = m[None]
    if S.ndim == 2:
        S = S[None]
    if m.ndim != 2 or m.shape[1] != 3:
        raise ValueError(f"means must have shape (N, 3), got {m.shape}")
    if len(m) == 0:
        raise ValueError("the scene is empty: means has no objects")
    if S.shape != (len(m), 3, 3):
        raise ValueError(f"covs must have shape ({len(m)}, 3, 3), got {S.shape}")
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(S))):
        raise ValueError("means and covs must be finite")
    if not np.allclose(S, np.swapaxes(S, 1, 2), rtol=1e-9, atol=1e-12):
        bad = int(np.flatnonzero(~np.isclose(S, np.swapaxes(S, 1, 2)).all(axis=(1, 2)))[0])
        raise ValueError(f"covs[{bad}] (Σ of object {bad}) is not symmetric")
    ev = np.linalg.eigvalsh(S)
    if np.any(ev[:, 0] <= 0):
        bad = int(np.flatnonzero(ev[:, 0] <= 0)[0])
        raise ValueError(f"covs[{bad}] (Σ of object {bad}) is not positive definite "
                         f"(smallest eigenvalue {ev[bad, 0]:.3g})")
    return m, S, np.linalg.inv(S)


def mahalanobis(points, means, covs) -> np.ndarray:
    """ζ(p, m_i) = (p - m_i)ᵀ Σ_i⁻¹ (p - m_i) for points (..., 3) and N objects: (..., N)."""
    m, _, P = check_ellipsoids(means, covs)
    d = np.asarray(points, dtype=float)[..., None, :] - m
    return np.einsum("...ni,nij,...nj->...n", d, P, d)


def _logistic(x):
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # = 1 / (1 + e^-x), without overflow


def occupancy(points, means, covs, k: float = K_OCC) -> np.ndarray:
    """Occupancy of each object at each point, eq (4.1)–(4.2): (..., N).

    Used in §4.3 (book/occlusion/index).
    """
    return _logistic(k * (1.0 - mahalanobis(points, means, covs)))


def total_occupancy(points, means, covs, k: float = K_OCC) -> np.ndarray:
    """``f_occ(p) = Σ_i f_occ^i(p)``, the total occupancy of §4.3 (may exceed 1 where ellipsoids overlap)."""
    return occupancy(points, means, covs, k).sum(axis=-1)


def occupancy_gradient(points, means, covs, k: float = K_OCC) -> np.ndarray:
    """∇_p f_occ^i(p) = -2 k f (1 - f) Σ_i⁻¹ (p - m_i): (..., N, 3)."""
    m, _, P = check_ellipsoids(means, covs)
    d = np.asarray(points, dtype=float)[..., None, :] - m
    zeta = np.einsum("...ni,nij,...nj->...n", d, P, d)
    f = _logistic(k * (1.0 - zeta))
    return (-2.0 * k * f * (1.0 - f))[..., None] * np.einsum("nij,...nj->...ni", P, d)


# ----------------------------------------------------------------------------- rays
def check_camera(K) -> np.ndarray:
    """``K`` as a finite, invertible 3x3 camera matrix (raise a clear ``ValueError`` otherwise)."""
    K = np.asarray(K, dtype=float)
    if K.shape != (3, 3):
        raise ValueError(f"K must be 3x3, got {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ValueError("K must be finite")
    if not np.linalg.cond(K) < 1e12:
        raise ValueError(f"K must be an invertible camera matrix, got a singular one: {K.tolist()}")
    return K


def _check_pixels(pixels) -> np.ndarray:
    p = np.asarray(pixels, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"pixels must have shape (M, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("pixels must be finite (found NaN or inf)")
    return p


def _check_lambdas(lambdas, m: int) -> np.ndarray:
    lam = np.asarray(lambdas, dtype=float)
    if lam.ndim not in (1, 2) or lam.shape[-1] == 0 or (lam.ndim == 2 and lam.shape[0] not in (1, m)):
        raise ValueError(f"lambdas must have shape (S,) or ({m}, S) with S >= 1, got {lam.shape}")
    if not np.all(np.isfinite(lam)):
        raise ValueError("lambdas must be finite (found NaN or inf)")
    return np.broadcast_to(lam, (m, lam.shape[-1]))


def pixel_rays(pixels, K) -> np.ndarray:
    """Unit back-projected rays ``p̂ = K⁻¹ p̄ / ||K⁻¹ p̄||`` of pixels (M, 2): (M, 3)."""
    p = _check_pixels(pixels)
    Kinv = np.linalg.inv(check_camera(K))
    r = np.c_[p, np.ones(len(p))] @ Kinv.T
    return r / np.linalg.norm(r, axis=1, keepdims=True)


def _check_rays(rays) -> np.ndarray:
    r = np.asarray(rays, dtype=float)
    if r.ndim != 2 or r.shape[1] != 3:
        raise ValueError(f"rays must have shape (M, 3), got {r.shape}")
    if not np.allclose(np.linalg.norm(r, axis=1), 1.0, atol=1e-9):
        raise ValueError("rays must be unit vectors (use pixel_rays)")
    if np.any(r[:, 2] <= 0):
        raise ValueError("rays must point in front of the camera (positive z)")
    return r


def ray_quadratic(rays, means, covs):
    """ζ along each ray as ``ζ(λ) = A (λ - λ*)² + ζ_min``: returns ``A, λ*, ζ_min``, each (M, N)."""
    r = _check_rays(rays)
    m, _, P = check_ellipsoids(means, covs)
    A = np.einsum("mi,nij,mj->mn", r, P, r)
    b = np.einsum("mi,nij,nj->mn", r, P, m)
    c0 = np.einsum("ni,nij,nj->n", m, P, m)
    lam_star = b / A
    return A, lam_star, np.maximum(c0[None] - b * lam_star, 0.0)


# ----------------------------------------------------------------------------- reflection, eq (4.4)
@functools.lru_cache(maxsize=8)
def reflection_constant(k: float = K_OCC) -> float:
    """``C_k = 2 k² ∫ σ'(k (1 - ζ))² sqrt(ζ) dζ`` over ζ ∈ [1 - 12/k, 1 + 12/k]: the integral of
    ``max(0, ∇f·p̂)²`` along a ray through the centre is ``C_k sqrt(p̂ᵀ Σ⁻¹ p̂)`` (eq 4.4's Z)."""
    if not (np.isfinite(k) and k > ZETA_HALF_WIDTH):
        raise ValueError(f"k must be finite and > {ZETA_HALF_WIDTH}, got {k!r}")
    h = ZETA_HALF_WIDTH / k

    def integrand(z):
        s = _logistic(k * (1.0 - z))
        return (s * (1.0 - s)) ** 2 * np.sqrt(z)

    val, _ = integrate.quad(integrand, 1.0 - h, 1.0 + h, points=[1.0], epsabs=0, epsrel=1e-12, limit=200)
    return float(2.0 * k * k * val)


def reflection_density(rays, lambdas, means, covs, k: float = K_OCC) -> np.ndarray:
    """P_refl^{ij}(λ) of eq (4.4) at depths ``lambdas`` (S,) or (M, S) along each ray: (M, N, S).

    ``∇f·p̂ = -k f (1 - f) dζ/dλ`` with ``dζ/dλ = 2 A (λ - λ*)``; positive only on the camera-facing
    half of the ellipsoid. Normalised by ``Z = C_k sqrt(A)`` (module docstring)."""
    A, lam_star, zmin = ray_quadratic(rays, means, covs)
    lam = _check_lambdas(lambdas, A.shape[0])[:, None, :]
    zeta = A[..., None] * (lam - lam_star[..., None]) ** 2 + zmin[..., None]
    f = _logistic(k * (1.0 - zeta))
    g = -k * f * (1.0 - f) * 2.0 * A[..., None] * (lam - lam_star[..., None])
    return np.maximum(g, 0.0) ** 2 / (reflection_constant(k) * np.sqrt(A)[..., None])


def reflection_nodes(rays, means, covs, n: int = 32, k: float = K_OCC, near: float = 0.0):
    """Quadrature of eq (4.4) along each ray, for every object: ``(λ_s, w_s)``, each (M, N, n).

    The reflection of object i is non-negligible only where the ray enters its ``ζ ≈ 1`` shell.
    Nodes are the midpoints of ``n`` equal steps in ζ over ``[max(ζ_min, 1 - 12/k), 1 + 12/k]`` on
    the entering side, ``λ = λ* - sqrt((ζ - ζ_min)/A)``; the weight is the reflection probability
    mass of the step, ``w = P_refl dλ = (2k²/C_k) σ'(k(1-ζ))² sqrt(ζ - ζ_min) Δζ`` (the change of
    variable removes ``A``). ``Σ_s w_s`` is 1 along a ray through the centre, less elsewhere, 0
    for rays missing the shell. Nodes nearer than ``near`` get weight 0.

    Used in §4.3 (book/occlusion/index).
    """
    if int(n) != n or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    A, lam_star, zmin = ray_quadratic(rays, means, covs)
    h = ZETA_HALF_WIDTH / k
    lo = np.maximum(zmin, 1.0 - h)
    hi = 1.0 + h
    dz = np.maximum(hi - lo, 0.0)[..., None] / n
    zeta = lo[..., None] + (np.arange(n) + 0.5) * dz
    lam = lam_star[..., None] - np.sqrt(np.maximum(zeta - zmin[..., None], 0.0) / A[..., None])
    s = _logistic(k * (1.0 - zeta))
    w = (2.0 * k * k / reflection_constant(k)) * (s * (1.0 - s)) ** 2 * np.sqrt(
        np.maximum(zeta - zmin[..., None], 0.0)) * dz
    return lam, np.where(lam > near, w, 0.0)


# ----------------------------------------------------------------------------- exact transmission, eq (4.7)
def transmission_from_occupancy(lambdas, f) -> np.ndarray:
    """Product integral of eq (4.7) from samples: ``T(λ_s) = exp Σ trapezoid ln(1 - f)`` from the
    first node, for ``lambdas`` (..., S) increasing and occupancies ``f`` (..., S) in [0, 1].

    Used in §4.3, eq (4.7) (book/occlusion/index).
    """
    lam = np.asarray(lambdas, dtype=float)
    occ = np.asarray(f, dtype=float)
    if lam.shape != occ.shape:
        raise ValueError(f"lambdas {lam.shape} and f {occ.shape} must have the same shape")
    if np.any(np.diff(lam, axis=-1) < 0):
        raise ValueError("lambdas must be increasing along the last axis")
    if np.any((occ < 0) | (occ > 1)) or not np.all(np.isfinite(occ)):
        raise ValueError("f must lie in [0, 1]")
    g = np.log(np.maximum(1.0 - occ, 1e-300))
    steps = 0.5 * (g[..., 1:] + g[..., :-1]) * np.diff(lam, axis=-1)
    return np.exp(np.concatenate([np.zeros(lam.shape[:-1] + (1,)), np.cumsum(steps, axis=-1)], axis=-1))


@numba.njit(cache=True)
def _softplus(x):
    return max(x, 0.0) + np.log1p(np.exp(-abs(x)))


@numba.njit(cache=True)
def _log1m_total(x):
    """ln(1 - Σ_i σ(x_i)) for logits x (N,), stable when one σ(x_i) is close to 1."""
    imax = 0
    for i in range(x.shape[0]):
        if x[i] > x[imax]:
            imax = i
    rest = 0.0
    for i in range(x.shape[0]):
        if i != imax:
            rest += 1.0 / (1.0 + np.exp(-x[i]))
    if rest == 0.0:
        return -_softplus(x[imax])
    v = np.exp(-_softplus(x[imax])) - rest  # (1 - σ(x_max)) - rest
    return np.log(max(v, 1e-300))


@numba.njit(cache=True)
def _quadratic(r0, r1, r2, m, P):
    """A, λ*, ζ_min of ζ(λ) = A (λ - λ*)² + ζ_min along the unit ray r for one ellipsoid."""
    A = 0.0
    b = 0.0
    c0 = 0.0
    for a in range(3):
        ra = r0 if a == 0 else (r1 if a == 1 else r2)
        for c in range(3):
            rc = r0 if c == 0 else (r1 if c == 1 else r2)
            A += ra * P[a, c] * rc
            b += ra * P[a, c] * m[c]
            c0 += m[a] * P[a, c] * m[c]
    ls = b / A
    return A, ls, max(c0 - b * ls, 0.0)


@numba.njit(cache=True)
def _zeta(lam, r0, r1, r2, m, P):
    d0 = lam * r0 - m[0]
    d1 = lam * r1 - m[1]
    d2 = lam * r2 - m[2]
    return (d0 * (P[0, 0] * d0 + P[0, 1] * d1 + P[0, 2] * d2)
            + d1 * (P[1, 0] * d0 + P[1, 1] * d1 + P[1, 2] * d2)
            + d2 * (P[2, 0] * d0 + P[2, 1] * d1 + P[2, 2] * d2))


@numba.njit(cache=True)
def _ray_log_transmission(r0, r1, r2, queries, means, P, k, near, n_sub, zeta_cut, out):
    """ln P_trans at each depth of ``queries`` (Q,) along one ray, into ``out`` (Q,)."""
    Q = queries.shape[0]
    N = means.shape[0]
    qmax = near
    for q in range(Q):
        qmax = max(qmax, queries[q])
    lo = np.full(N, np.inf)
    hi = np.full(N, -np.inf)
    n_obj = 0
    for i in range(N):
        A, ls, zmin = _quadratic(r0, r1, r2, means[i], P[i])
        if zmin < zeta_cut:
            half = np.sqrt((zeta_cut - zmin) / A)
            lo[i] = max(ls - half, near)
            hi[i] = min(ls + half, qmax)
            if hi[i] > lo[i]:
                n_obj += 1
    # quadrature grid: near, the queries, n_sub uniform nodes over each object's support
    G = 1 + Q + n_obj * n_sub
    grid = np.empty(G)
    grid[0] = near
    for q in range(Q):
        grid[1 + q] = max(queries[q], near)
    g = 1 + Q
    for i in range(N):
        if hi[i] > lo[i]:
            for s in range(n_sub):
                grid[g] = lo[i] + (hi[i] - lo[i]) * s / (n_sub - 1)
                g += 1
    grid = np.sort(grid)
    logt = np.empty(G)
    x = np.empty(N)
    prev = 0.0
    for s in range(G):
        for i in range(N):
            x[i] = k * (1.0 - _zeta(grid[s], r0, r1, r2, means[i], P[i]))
        cur = _log1m_total(x)
        logt[s] = 0.0 if s == 0 else logt[s - 1] + 0.5 * (prev + cur) * (grid[s] - grid[s - 1])
        prev = cur
    for q in range(Q):
        lam = max(queries[q], near)
        a, b = 0, G - 1  # binary search: the grid holds lam exactly
        while a < b:
            mid = (a + b) // 2
            if grid[mid] < lam:
                a = mid + 1
            else:
                b = mid
        out[q] = logt[a]


@numba.njit(cache=True)
def _log_transmission_exact(rays, queries, means, P, k, near, n_sub, zeta_cut):
    M, Q = queries.shape
    out = np.empty((M, Q))
    for j in range(M):
        _ray_log_transmission(rays[j, 0], rays[j, 1], rays[j, 2], queries[j], means, P, k, near, n_sub,
                              zeta_cut, out[j])
    return out


def transmission_exact(rays, lambdas, means, covs, k: float = K_OCC, near: float = 0.0,
                       n_sub: int = 256) -> np.ndarray:
    """P_trans^j(λ) of eq (4.7), the product integral of ``1 - Σ_i f_occ^i`` from ``near`` (the
    camera screen ``c``) to each depth in ``lambdas`` (S,) or (M, S): (M, S).

    Quadrature in log space (trapezoid) on a per-ray grid made of the query depths plus ``n_sub``
    uniform nodes over each object's support (where ``ζ <= 1.7``, beyond which ``f < 2e-12``).

    Used in §4.3 and Fig 4.3 (book/occlusion/index).
    """
    r = _check_rays(rays)
    m, _, P = check_ellipsoids(means, covs)
    lam = np.ascontiguousarray(_check_lambdas(lambdas, len(r)))
    if int(n_sub) != n_sub or n_sub < 2:
        raise ValueError(f"n_sub must be an integer >= 2, got {n_sub!r}")
    # beyond every object's support (ζ > 1.7) the transmission is constant: clamp far queries there
    # (1e155 m would overflow the quadrature)
    A, lam_star, zmin = ray_quadratic(r, m, covs)
    far = np.max(lam_star + np.sqrt(np.maximum(1.7 - zmin, 0.0) / A), axis=1)
    lam = np.ascontiguousarray(np.minimum(lam, np.maximum(far, float(near))[:, None] + 1.0))
    logt = _log_transmission_exact(np.ascontiguousarray(r), lam, np.ascontiguousarray(m), np.ascontiguousarray(P),
                                   float(k), float(near), int(n_sub), 1.7)
    return np.exp(logt)


def transmission_exact_ref(rays, lambdas, means, covs, k: float = K_OCC, near: float = 0.0,
                           n_grid: int = 40001) -> np.ndarray:
    """Numpy reference for :func:`transmission_exact`: a uniform grid of ``n_grid`` nodes from
    ``near`` to the largest query, :func:`transmission_from_occupancy`, linear interpolation."""
    r = _check_rays(rays)
    lam = np.broadcast_to(np.asarray(lambdas, dtype=float), (len(r), np.shape(lambdas)[-1]))
    grid = np.linspace(near, max(float(lam.max()), near + 1e-9), n_grid)
    f = np.minimum(total_occupancy(r[:, None, :] * grid[None, :, None], means, covs, k), 1.0)
    T = transmission_from_occupancy(np.broadcast_to(grid, f.shape), f)
    return np.stack([np.interp(np.maximum(lam[j], near), grid, T[j]) for j in range(len(r))])


# ----------------------------------------------------------------------------- approximate transmission, eq (4.8)–(4.10)
def project_ellipsoid(means, covs, K) -> tuple[np.ndarray, np.ndarray]:
    """The image conic of each ellipsoid ``ζ = 1``: centre ``μ_i`` (N, 2) and shape ``Γ_i`` (N, 2, 2)
    such that its silhouette is ``(p̄ - μ)ᵀ Γ⁻¹ (p̄ - μ) = 1`` (eq 4.9).

    With the dual quadric ``Q* = [[Σ - m mᵀ, -m], [-mᵀ, -1]]`` and ``P = K [I | 0]`` the dual conic is
    ``C* = P Q* Pᵀ``; normalised to ``C*_33 = -1`` it reads ``[[Γ - μ μᵀ, -μ], [-μᵀ, -1]]``.
    Raises ``ValueError`` if an ellipsoid reaches behind the camera plane (its conic is not an ellipse)."""
    m, S, _ = check_ellipsoids(means, covs)
    K = check_camera(K)
    zmin = m[:, 2] - np.sqrt(S[:, 2, 2])
    if np.any(zmin <= 0):
        bad = int(np.flatnonzero(zmin <= 0)[0])
        raise ValueError(f"object {bad} reaches behind the camera plane (nearest z = {zmin[bad]:.3g} m)")
    Qs = np.zeros((len(m), 4, 4))
    Qs[:, :3, :3] = S - m[:, :, None] * m[:, None, :]
    Qs[:, :3, 3] = Qs[:, 3, :3] = -m
    Qs[:, 3, 3] = -1.0
    Pm = np.c_[K, np.zeros(3)]
    C = np.einsum("ij,njk,lk->nil", Pm, Qs, Pm)
    C = C / -C[:, 2:3, 2:3]
    mu = -C[:, :2, 2]
    Gamma = C[:, :2, :2] + mu[:, :, None] * mu[:, None, :]
    return mu, Gamma


def approx_transmission_params(means, covs, K):
    """Per-object parameters of eq (4.8)–(4.10): ``μ`` (N, 2), ``Γ⁻¹`` (N, 2, 2), ``ν`` (N,), ``k_d`` (N,).

    ``ν_i = ||m_i||`` (mean depth); ``k_d = ln 49 / r_i`` with ``r_i = (q̂ᵀ Σ⁻¹ q̂)^{-1/2}``, ``q̂ = m/||m||``."""
    m, _, P = check_ellipsoids(means, covs)
    mu, Gamma = project_ellipsoid(means, covs, K)
    nu = np.linalg.norm(m, axis=1)
    q = m / nu[:, None]
    r = 1.0 / np.sqrt(np.einsum("ni,nij,nj->n", q, P, q))
    return mu, np.linalg.inv(Gamma), nu, np.log(49.0) / r


def transmission_approx(pixels, lambdas, means, covs, K, k_u: float = K_OCC, exclude=None) -> np.ndarray:
    """Approximate transmission, eq (4.8)–(4.10), at pixels (M, 2) and depths (S,) or (M, S): (M, S).

    ``exclude`` (optional, (M,) object index or -1) leaves one object out of the product, as the
    occlusion term of eq (4.17) needs (an object does not occlude itself).

    Used in §4.3 and Fig 4.3 (book/occlusion/index).
    """
    p = _check_pixels(pixels)
    mu, Ginv, nu, kd = approx_transmission_params(means, covs, K)
    lam = _check_lambdas(lambdas, len(p))
    d = p[:, None, :] - mu[None]
    u = np.einsum("mni,nij,mnj->mn", d, Ginv, d)
    Lu = _logistic(k_u * (1.0 - u))  # (M, N)
    Lg = _logistic(kd[None, :, None] * (lam[:, None, :] - nu[None, :, None]))  # (M, N, S)
    term = 1.0 - Lu[..., None] * Lg
    if exclude is not None:
        ex = np.asarray(exclude)
        term = np.where((np.arange(len(mu))[None, :] == ex[:, None])[..., None], 1.0, term)
    return term.prod(axis=1)


# ----------------------------------------------------------------------------- association density, eq (4.11)
def association_density(pixels, lambdas, means, covs, K, transmission: str = "approx",
                        k: float = K_OCC) -> np.ndarray:
    """a^{ij}(λ) = P_refl^{ij}(λ) P_trans^j(λ), eq (4.11), at depths (S,) or (M, S): (M, N, S).
    ``transmission`` is ``"approx"`` (eq 4.8, as in the thesis) or ``"exact"`` (eq 4.7).

    Used in §4.3 and Fig 4.2 (book/occlusion/index).
    """
    if transmission not in ("approx", "exact"):
        raise ValueError(f"transmission must be 'approx' or 'exact', got {transmission!r}")
    rays = pixel_rays(pixels, K)
    refl = reflection_density(rays, lambdas, means, covs, k)
    if transmission == "approx":
        T = transmission_approx(pixels, lambdas, means, covs, K, k)
    elif transmission == "exact":
        T = transmission_exact(rays, lambdas, means, covs, k)
    else:
        raise ValueError(f"transmission must be 'approx' or 'exact', got {transmission!r}")
    return refl * T[:, None, :]
