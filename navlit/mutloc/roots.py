"""Real roots of a polynomial in an interval, compiled (the octic of eq 3.17 in γ₁).

The roots of ``f`` in ``[lo, hi]`` are separated by the roots of ``f'`` there, which are
separated by those of ``f''``, and so on down to a quadratic (solved in closed form). Going back
up, ``f^(k)`` is monotonic between consecutive roots of ``f^(k+1)``, so each such piece holds at
most one root, found by a safeguarded iteration (bisection whenever a step would leave the
bracket or fails to halve). The step is the series of the root of the local cubic Taylor
model, u(1 + c₂u + (2c₂² − c₃)u²) with u = f/f', c₂ = f''/(2f'), c₃ = f'''/(6f') — fourth-order
convergence for one division, f'' and f''' from the same Horner pass — truncated to Chebyshev's
u(1 + c₂u) or Newton's u where its corrections are large, so that a small step always means a
nearby root. Each piece starts at the root of a local model: at a critical end the Taylor
quadratic there, f + (f''/2) s² (f'' from the evaluation the bracket needs anyway; the nearer
one when both ends are critical); else the secant, the quadratic with zero slope at a critical
end, or the cubic Hermite with zero slopes at both ends (one Newton step on 3s² − 2s³ = r
instead of its trigonometric solution). Two to three evaluations per root, no complex
arithmetic, and exact isolation: under 1 µs for a degree-8 polynomial, where a
companion-matrix eigenvalue solve costs ~20 µs in numba.

A critical point where ``|f|`` is at rounding level is returned as a (double) root — the
solver uses a loose tolerance (1e-4 relative) and lets Newton's method on the original
equations decide, because rounding can turn a near-double root of the octic into a complex pair.

The compiled kernel works on one work table (``_roots_table``) and indexes it instead of taking
rows as views: numba reference-counts array views and array arguments with atomic operations,
which cost as much as the arithmetic. The numpy reference is :func:`real_roots_reference`
(``numpy.roots`` = companion eigenvalues).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["real_roots", "real_roots_reference", "root_bound"]

_MAXDEG = 16
#: :func:`real_roots`' stopping steps (relative): roots to full precision (the step converges
#: with order four, so the last step's error is ~step⁴); critical points of the derivatives only
#: bracket the next level, where an error δ changes f at the critical point by ~f''δ²/2 (f' = 0
#: there): 1e-5 leaves δ far below rounding level
ROOT_STEP, CRIT_STEP = 1e-8, 1e-5
_FM = {"contract"}   # fused multiply-add only (no NaN/inf or reassociation assumptions)


@numba.njit(cache=True, inline="always", fastmath=_FM)
def _horner(D, k, n, x):
    """f(x) for ascending coefficients D[k, 0..n] (a row of the derivative table; indexing the
    table instead of taking the row as a view avoids reference counting in the hot loop)."""
    v = D[k, n]
    for i in range(n - 1, -1, -1):
        v = v * x + D[k, i]
    return v


@numba.njit(cache=True, inline="always", fastmath=_FM)
def _horner2(D, k, n, x):
    """(f(x), f'(x)) in one pass."""
    p = D[k, n]
    d = 0.0
    for i in range(n - 1, -1, -1):
        d = d * x + p
        p = p * x + D[k, i]
    return p, d


@numba.njit(cache=True, inline="always", fastmath=_FM)
def _horner3(D, k, n, x):
    """(f(x), f'(x), f''(x)/2) in one pass."""
    p = D[k, n]
    d = 0.0
    dd = 0.0
    for i in range(n - 1, -1, -1):
        dd = dd * x + d
        d = d * x + p
        p = p * x + D[k, i]
    return p, d, dd


@numba.njit(cache=True, inline="always", fastmath=_FM)
def _horner4(D, k, n, x):
    """(f(x), f'(x), f''(x)/2, f'''(x)/6) in one pass."""
    p = D[k, n]
    d = 0.0
    dd = 0.0
    ddd = 0.0
    for i in range(n - 1, -1, -1):
        ddd = ddd * x + dd
        dd = dd * x + d
        d = d * x + p
        p = p * x + D[k, i]
    return p, d, dd, ddd


@numba.njit(cache=True, inline="always", fastmath=_FM)
def _horner_abs(D, k, n, x):
    """Σ |c_i| |x|^i, the rounding scale of f(x)."""
    ax = abs(x)
    v = abs(D[k, n])
    for i in range(n - 1, -1, -1):
        v = v * ax + abs(D[k, i])
    return v


@numba.njit(cache=True, inline="always", fastmath=_FM)
def _split(a, b):
    """Bisection point: geometric when the bracket spans a wide positive (or negative) range."""
    if a > 0.0 and b > 4.0 * a:
        return np.sqrt(a * b)
    if b < 0.0 and a < 4.0 * b:
        return -np.sqrt(a * b)
    return 0.5 * (a + b)


@numba.njit(cache=True, inline="always", fastmath=_FM)
def _safe_newton(D, k, n, a, b, fa, fb, flat_a, flat_b, step_tol, ha, hb):
    """The root of f = D[k] (degree n) in [a, b], where f(a), f(b) differ in sign and f is monotonic:
    the fourth-order (or Chebyshev's, or Newton's) step, bisecting whenever it would leave the bracket or fails to
    halve the step (Numerical Recipes' rtsafe). Stops after a step smaller than ``step_tol``·|x|
    (the result is then accurate to about step_tol⁴ where the fourth-order step was taken,
    step_tol² where only Newton's). A step may land on the bracket's end (that end is then the
    root to rounding): excluding the ends made every converged root cost a bisection and
    another evaluation.

    Starts at the root of a local model: at a critical end (``flat_a``/``flat_b``: f' = 0 there,
    ``ha``/``hb`` = f''/2 there) its Taylor quadratic f + h s², the nearer of the two when both
    ends are critical; otherwise (or when that root is not inside) the secant, the quadratic
    through f(a), f(b) with zero slope at the critical end, or the cubic Hermite interpolant with
    zero end slopes, f(a) + (f(b) − f(a))(3s² − 2s³)."""
    r = fa / (fa - fb)
    if flat_a and flat_b:
        # 3s² − 2s³ = r: start at the root of its quadratic model at the nearer end, one Newton step
        sh = np.sqrt(r / 3.0) if r < 0.5 else 1.0 - np.sqrt((1.0 - r) / 3.0)
        g = sh * sh * (3.0 - 2.0 * sh) - r
        dg = 6.0 * sh * (1.0 - sh)
        if dg > 0.0:
            sh -= g / dg
        x = a + (b - a) * sh
    elif flat_a:
        x = a + (b - a) * np.sqrt(r)
    elif flat_b:
        x = b - (b - a) * np.sqrt(1.0 - r)
    else:
        x = a + (b - a) * r
    # the Taylor quadratics at critical ends: accurate near their end, where the interpolants are not
    xa = a + np.sqrt(-fa / ha) if flat_a and fa * ha < 0.0 else np.nan
    xb = b - np.sqrt(-fb / hb) if flat_b and fb * hb < 0.0 else np.nan
    if a < xa < b and a < xb < b:
        x = xa if xa - a < b - xb else xb
    elif a < xa < b:
        x = xa
    elif a < xb < b:
        x = xb
    if not (a < x < b):
        x = _split(a, b)
    if fa > 0.0:          # orient so that f(a) < 0 < f(b)
        a, b = b, a
    dxold = abs(b - a)
    dx = dxold
    f, df, h, g = _horner4(D, k, n, x)
    for _ in range(200):
        if f == 0.0:
            return x
        if f < 0.0:
            a = x
        else:
            b = x
        lo, hi = min(a, b), max(a, b)
        # the cubic model's step u(1 + c₂u + (2c₂² − c₃)u²) (order four, one division) where its
        # corrections to Newton's u are small (near the root); Chebyshev's u(1 + c₂u) or Newton's
        # where not, so that a small step always means a nearby root
        inv = 1.0 / df if df != 0.0 else 0.0
        step = f * inv
        corr = step * h * inv
        if abs(corr) < 0.5:
            corr3 = step * step * g * inv
            if abs(corr3) < 0.5:
                step = step * (1.0 + corr + 2.0 * corr * corr - corr3)
            else:
                step = step * (1.0 + corr)
        newton_ok = df != 0.0 and lo <= x - step <= hi and abs(2.0 * step) <= abs(dxold)
        dxold = dx
        if newton_ok:
            dx = step
            x -= dx
            if abs(dx) <= step_tol * abs(x):
                return x
        else:
            xn = _split(lo, hi)
            dx = x - xn
            x = xn
        if hi - lo <= 4e-16 * max(abs(lo), abs(hi)):
            return x
        f, df, h, g = _horner4(D, k, n, x)
    return x


@numba.njit(cache=True, fastmath=_FM)
def _real_roots(coef, lo, hi, out, tangent_tol=1e-11):
    """Roots of ascending ``coef`` in [lo, hi] into ``out``; returns how many (sorted)."""
    m = coef.shape[0]
    W = np.empty((m + 2, m + 1))   # n = m - 1: rows 0..n, n+1, n+2; n+2 columns
    for i in range(m):
        W[0, i] = coef[i]
    k = _roots_table(W, m - 1, lo, hi, tangent_tol, ROOT_STEP, CRIT_STEP)
    for j in range(k):
        out[j] = W[m, j]
    return k


@numba.njit(cache=True, fastmath=_FM)
def _roots_table(W, n, lo, hi, tangent_tol, root_step, crit_step):
    """Roots in [lo, hi] of the polynomial with ascending coefficients W[0, 0..n]; returns how
    many; they are left sorted in W[n + 1, :count] (n as given, before dropping zero leading
    coefficients). W (≥ n+3 rows, ≥ n+2 columns) is the work
    table: rows 0..n the derivatives (row k = f⁽ᵏ⁾, degree n − k), rows n+1, n+2 the current and
    next level's points — one array, indexed rather than sliced, so that the compiled loop does
    no reference counting. A critical point where |f| ≤ ``tangent_tol`` · Σ|cᵢ||x|ⁱ is returned
    as a (double) root. The iterations stop after a step below ``root_step``·|x| for the roots
    and ``crit_step``·|x| for the critical points of the derivatives (see :data:`CRIT_STEP`)."""
    P, NP = n + 1, n + 2          # rows of the current and the next level's points (of the given n)
    while n > 0 and W[0, n] == 0.0:
        n -= 1
    if n == 0 or not (lo < hi):
        return 0
    for k in range(1, n + 1):     # derivative table
        for i in range(n - k + 1):
            W[k, i] = W[k - 1, i + 1] * (i + 1)
    # the lowest level solved in closed form: row n-1 (linear) or n-2 (quadratic)
    npts = 0
    if n == 1:
        r = -W[0, 0] / W[0, 1]
        if lo <= r <= hi:
            W[P, 0] = r
            npts = 1
        kstart = -1
    else:
        qa, qb, qc = W[n - 2, 2], W[n - 2, 1], W[n - 2, 0]
        disc = qb * qb - 4.0 * qa * qc
        if disc >= 0.0:
            sq = np.sqrt(disc)
            qq = -0.5 * (qb + (sq if qb >= 0 else -sq))
            r1 = qq / qa
            r2 = qc / qq if qq != 0.0 else r1
            if r1 > r2:
                r1, r2 = r2, r1
            if lo < r1 < hi:
                W[P, npts] = r1
                npts += 1
            if lo < r2 < hi and r2 > r1:
                W[P, npts] = r2
                npts += 1
        kstart = n - 3
    for k in range(kstart, -1, -1):  # level k: polynomial W[k] of degree n - k
        deg = n - k
        nn = 0
        a = lo
        fa = _horner(W, k, deg, a)
        ha = 0.0
        for j in range(npts + 1):
            if j < npts:            # a critical point: f''/2 there too, for the Taylor starts
                b = W[P, j]
                fb, _, hb = _horner3(W, k, deg, b)
            else:
                b = hi
                fb = _horner(W, k, deg, b)
                hb = 0.0
            if fa == 0.0:
                if nn == 0 or W[NP, nn - 1] < a:
                    W[NP, nn] = a
                    nn += 1
            elif fb != 0.0 and (fa < 0.0) != (fb < 0.0):
                W[NP, nn] = _safe_newton(W, k, deg, a, b, fa, fb, j > 0, j < npts,
                                         root_step if k == 0 else crit_step, ha, hb)
                nn += 1
            elif k == 0 and j < npts and abs(fb) <= tangent_tol * _horner_abs(W, k, deg, b):
                # tangent (double) root at a critical point
                if nn == 0 or W[NP, nn - 1] < b:
                    W[NP, nn] = b
                    nn += 1
            a, fa, ha = b, fb, hb
        if fa == 0.0 and (nn == 0 or W[NP, nn - 1] < hi):
            W[NP, nn] = hi
            nn += 1
        for j in range(nn):
            W[P, j] = W[NP, j]
        npts = nn
    return npts


@numba.njit(cache=True, fastmath=_FM)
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
    if not np.any(c):
        raise ValueError("coef is the zero polynomial (every x is a root)")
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
