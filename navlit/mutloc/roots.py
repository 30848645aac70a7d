"""Real roots of a polynomial in an interval, compiled (the octic of eq 3.17 in γ₁).

The roots of ``f`` in ``[lo, hi]`` are separated by the roots of ``f'`` there, which are
separated by those of ``f''``, and so on down to a linear polynomial. Going back up, ``f^(k)``
is monotonic between consecutive roots of ``f^(k+1)``, so each such piece holds at most one
root, found by Newton's method safeguarded with bisection (the derivative is the polynomial of
the level below). This is exact isolation, needs no complex arithmetic, and for a degree-8
polynomial costs 1–2 µs — a companion-matrix eigenvalue solve costs ~20 µs in numba.
A critical point where ``|f|`` is at rounding level is returned as a (double) root; the solver
uses a looser tolerance and lets Newton's method on the original equations decide.

The numpy reference is :func:`real_roots_reference` (``numpy.roots`` = companion eigenvalues).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["real_roots", "real_roots_reference", "root_bound"]

_MAXDEG = 16


@numba.njit(cache=True, inline="always")
def _horner(c, n, x):
    """f(x) for ascending coefficients c[0..n]."""
    v = c[n]
    for i in range(n - 1, -1, -1):
        v = v * x + c[i]
    return v


@numba.njit(cache=True, inline="always")
def _horner2(c, n, x):
    """(f(x), f'(x)) in one pass."""
    p = c[n]
    d = 0.0
    for i in range(n - 1, -1, -1):
        d = d * x + p
        p = p * x + c[i]
    return p, d


@numba.njit(cache=True, inline="always")
def _horner_abs(c, n, x):
    """Σ |c_i| |x|^i, the rounding scale of f(x)."""
    ax = abs(x)
    v = abs(c[n])
    for i in range(n - 1, -1, -1):
        v = v * ax + abs(c[i])
    return v


@numba.njit(cache=True, inline="always")
def _split(a, b):
    """Bisection point: geometric when the bracket spans a wide positive (or negative) range."""
    if a > 0.0 and b > 4.0 * a:
        return np.sqrt(a * b)
    if b < 0.0 and a < 4.0 * b:
        return -np.sqrt(a * b)
    return 0.5 * (a + b)


@numba.njit(cache=True, inline="always")
def _safe_newton(c, n, a, b, fa, fb, flat_a, flat_b, step_tol):
    """The root of f (degree n) in [a, b], where f(a), f(b) differ in sign and f is monotonic:
    Newton's method, bisecting whenever Newton would leave the bracket or fails to halve the
    step (Numerical Recipes' rtsafe). Stops after a Newton step smaller than ``step_tol``·|x|
    (in the quadratic regime the result is then accurate to about step_tol²).

    When both ends are critical points (``flat_a``, ``flat_b``: f' = 0 there), Newton starts at
    the root of the cubic Hermite interpolant with zero end slopes, f(a) + (f(b) − f(a))(3s² − 2s³)."""
    if flat_a and flat_b:
        r = fa / (fa - fb)
        x = a + (b - a) * (0.5 - np.sin(np.arcsin(1.0 - 2.0 * r) / 3.0))
        if not (a < x < b):
            x = _split(a, b)
    else:
        x = _split(a, b)
    if fa > 0.0:          # orient so that f(a) < 0 < f(b)
        a, b = b, a
    dxold = abs(b - a)
    dx = dxold
    f, df = _horner2(c, n, x)
    for _ in range(200):
        if f == 0.0:
            return x
        if f < 0.0:
            a = x
        else:
            b = x
        lo, hi = min(a, b), max(a, b)
        newton_ok = df != 0.0 and lo < x - f / df < hi and abs(2.0 * f) <= abs(dxold * df)
        dxold = dx
        if newton_ok:
            dx = f / df
            x -= dx
            if abs(dx) <= step_tol * abs(x):
                return x
        else:
            xn = _split(lo, hi)
            dx = x - xn
            x = xn
        if hi - lo <= 4e-16 * max(abs(lo), abs(hi)):
            return x
        f, df = _horner2(c, n, x)
    return x


@numba.njit(cache=True)
def _real_roots(coef, lo, hi, out, tangent_tol=1e-11):
    """Roots of ascending ``coef`` in [lo, hi] into ``out``; returns how many (sorted)."""
    m = coef.shape[0]
    return _real_roots_ws(coef, lo, hi, out, np.empty((m, m)), np.empty(m + 1), np.empty(m + 1), tangent_tol)


@numba.njit(cache=True)
def _real_roots_ws(coef, lo, hi, out, D, pts, newp, tangent_tol):
    """:func:`_real_roots` with caller-provided work arrays D (≥ n+1 × n+1), pts, newp (≥ n+2).
    A critical point where |f| ≤ ``tangent_tol`` · Σ|cᵢ||x|ⁱ is returned as a (double) root."""
    n = coef.shape[0] - 1
    while n > 0 and coef[n] == 0.0:
        n -= 1
    if n == 0 or not (lo < hi):
        return 0
    # derivative table: D[k] = k-th derivative, degree n - k
    for i in range(n + 1):
        D[0, i] = coef[i]
    for k in range(1, n + 1):
        for i in range(n - k + 1):
            D[k, i] = D[k - 1, i + 1] * (i + 1)
    # the lowest level solved in closed form: D[n-1] (linear) or D[n-2] (quadratic)
    npts = 0
    if n == 1:
        r = -coef[0] / coef[1]
        if lo <= r <= hi:
            pts[0] = r
            npts = 1
        kstart = -1
    else:
        qa, qb, qc = D[n - 2, 2], D[n - 2, 1], D[n - 2, 0]
        disc = qb * qb - 4.0 * qa * qc
        if disc >= 0.0:
            sq = np.sqrt(disc)
            qq = -0.5 * (qb + (sq if qb >= 0 else -sq))
            r1 = qq / qa
            r2 = qc / qq if qq != 0.0 else r1
            if r1 > r2:
                r1, r2 = r2, r1
            if lo < r1 < hi:
                pts[npts] = r1
                npts += 1
            if lo < r2 < hi and r2 > r1:
                pts[npts] = r2
                npts += 1
        kstart = n - 3
    for k in range(kstart, -1, -1):  # level k: polynomial D[k] of degree n - k
        deg = n - k
        c = D[k]
        nn = 0
        a = lo
        fa = _horner(c, deg, a)
        for j in range(npts + 1):
            b = pts[j] if j < npts else hi
            fb = _horner(c, deg, b)
            if fa == 0.0:
                if nn == 0 or newp[nn - 1] < a:
                    newp[nn] = a
                    nn += 1
            elif fb != 0.0 and (fa < 0.0) != (fb < 0.0):
                newp[nn] = _safe_newton(c, deg, a, b, fa, fb, j > 0, j < npts, 1e-8 if k == 0 else 1e-5)
                nn += 1
            elif k == 0 and j < npts and abs(fb) <= tangent_tol * _horner_abs(c, deg, b):
                # tangent (double) root at a critical point
                if nn == 0 or newp[nn - 1] < b:
                    newp[nn] = b
                    nn += 1
            a, fa = b, fb
        if fa == 0.0 and (nn == 0 or newp[nn - 1] < hi):
            newp[nn] = hi
            nn += 1
        for j in range(nn):
            pts[j] = newp[j]
        npts = nn
    for j in range(npts):
        out[j] = pts[j]
    return npts


@numba.njit(cache=True)
def _root_bound(coef):
    """Fujiwara's bound on |roots| of ascending ``coef``."""
    n = coef.shape[0] - 1
    while n > 0 and coef[n] == 0.0:
        n -= 1
    if n == 0:
        return 0.0
    m = 0.0
    for i in range(n):
        r = abs(coef[i] / coef[n])
        if i == 0:
            r *= 0.5
        v = r ** (1.0 / (n - i))
        if v > m:
            m = v
    return 2.0 * m


def root_bound(coef) -> float:
    """Fujiwara's bound: every root of ``Σ coef[i] x^i`` has modulus at most this."""
    c = _check_coef(coef)
    return float(_root_bound(c))


def _check_coef(coef):
    c = np.asarray(coef, dtype=float)
    if c.ndim != 1 or c.size < 2 or c.size > _MAXDEG + 1:
        raise ValueError(f"coef must be a 1-D array of 2..{_MAXDEG + 1} coefficients, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("coef must be finite")
    return c


def real_roots(coef, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """Sorted real roots of ``Σ coef[i] x^i`` (ascending coefficients) in ``[lo, hi]``
    (default: all real roots, within Fujiwara's bound)."""
    c = _check_coef(coef)
    b = _root_bound(c) * (1 + 1e-12) + 1e-300
    lo = -b if lo is None else float(lo)
    hi = b if hi is None else float(hi)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError(f"lo and hi must be finite, got {lo!r}, {hi!r}")
    out = np.empty(c.size)
    k = _real_roots(c, lo, hi, out)
    return out[:k].copy()


def real_roots_reference(coef, lo: float | None = None, hi: float | None = None, tol: float = 1e-7) -> np.ndarray:
    """numpy reference: eigenvalues of the companion matrix (``numpy.roots``) whose imaginary
    part is below ``tol`` relative to their modulus, in ``[lo, hi]``."""
    c = _check_coef(coef)
    r = np.roots(c[::-1])
    r = np.sort(r[np.abs(r.imag) <= tol * np.maximum(1.0, np.abs(r))].real)
    if lo is not None:
        r = r[r >= lo]
    if hi is not None:
        r = r[r <= hi]
    return r
