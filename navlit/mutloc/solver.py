"""The mutual-localization solver, §3.3: ranges from the octic (3.17), root filter (3.25),
absolute orientation (3.18–3.23), choice by reprojection error (3.7).

Markers on robot q are known in {q} (``pts_q``) and seen by camera p at pixels ``uv_p``; markers
on robot p are known in {p} (``pts_p``) and seen by camera q at ``uv_q``. Every marker has one
unknown range (its distance from the camera that sees it). Any three markers give three distance
equations (3.12); by which robot carries them a triple is a

* ``21`` triple — two markers on one robot, one on the other (the thesis' case; 1-2 is the same
  template with the robots swapped), or a
* ``30`` triple — three markers on one robot: classic P3P (the thesis' 0-3).

For each triple the generated octic (:mod:`navlit.mutloc._octic`) is solved for its real roots
in the range allowed by eq (3.25); γ₂ and γ₃ come from the two quadratics that contain γ₁ (both
have leading coefficient ±1, so nothing is divided by a quantity that vanishes for markers side
by side), the pairs that (nearly) satisfy the third equation are polished by Newton's method on
all three equations (at least one step, which took the 2-1 p99 rotation error from 10^-14.0 to
10^-14.2 rad; a pair that misses it by more than :data:`START_RES` belongs to a solution with a
negative range and is not polished, except in the loose fallback) — near-double roots of the
octic (two solutions with almost the same γ₁) make two pairs almost equally good, so all close
ones are tried and duplicates merged — and Arun's method gives ``R, t``. Every candidate is
scored by eq (3.7) over *all* markers, so with four markers (2-2, §3.3.5) the four triples' candidates
compete and the fourth marker picks the root. With five or more markers the candidates of the
essential-matrix form (3.30) (§3.3.6, :mod:`navlit.mutloc.essential`) join them.

**Near-double roots.** The hard noise-free instances are those where a true range is at (or
within a few per cent of) its law-of-sines bound γ_i ≤ ‖k_i − k_j‖ / sin θ_ij — a right angle
at marker j, where γ_j is a double root of its quadratic (3.12a). The octic then has a cluster of
two or three roots, and in double precision the true one can drift past the bound (by ~ε^(1/3))
or merge with its neighbours into a complex pair; the three-equation system itself stays
regular there. So the bound has a margin (:data:`HI_MARGIN`), a slightly negative discriminant
counts as a double root (:data:`DISC_CLAMP`), any critical point of the octic with a small
value is tried as a root (:data:`TANGENT_TOL`), Newton is also started from the bound itself
when the octic nearly vanishes there (:data:`BOUND_TOL`), and Newton may take up to
:data:`NEWTON_ITERS` (linearly convergent) steps; a start that converges to a solution with
residual ≤ 1e-10 is kept. On 10⁶ random P3P rigs this took the failures (no candidate within
1e-6) from 33 to 0 (``tests/test_mutloc.py::HARD_P3P`` holds six of them).

**Fallback, ambiguity, conditioning.** The root filter (3.25) assumes each camera sees the other
robot's markers beyond its own; robots closer than that (a few in 10³ random 2-1 rigs at
0.3–1 m) can lose the true root to it. When no candidate survives, the unfiltered roots are
solved, and failing those, the roots at looser tolerances (:data:`LOOSE_TOL`; nearly collinear
markers); :class:`Candidates` / :attr:`BatchSolution.fallback` say which, with an ambiguity count
(candidates that explain the pixels about as well as the best) and :func:`pose_sensitivity`.
Pixels more than :data:`MAX_OFF_AXIS_DEG` off the optical axis are rejected (a pixel at 10⁷ px
used to give a pose 76° wrong with a near-zero residual).

**One call.** :func:`solve` checks plain float arrays inside the compiled kernel
(:func:`_solve_single_kernel`: shapes, finiteness, K, degeneracy) and falls back to the Python
checks only to say what is wrong, so one call costs ~6 µs of CPU (2-1 or P3P; ~2 µs of it the
solve, the rest three small numpy allocations, the call into compiled code and the candidate
objects) instead of ~45 µs (``book/results/mutloc/bench.json``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from itertools import repeat
from typing import NamedTuple

import numba
import numpy as np

from . import _octic
from .geometry import bearings, check_intrinsics
from .orientation import _arun3_t
from .roots import CRIT_STEP, ROOT_STEP, _root_bound, _roots_table

__all__ = ["Candidate", "Candidates", "BatchSolution", "pose_sensitivity", "NoValidRootError", "Octic", "octic", "solve", "solve_batch",
           "refine", "reprojection_error", "triples", "split_name"]

T21, T30 = 0, 1
MAX_ROOTS = 8


class NoValidRootError(RuntimeError):
    """The polynomial system has no real root that passes the root filter (eq 3.25) and puts
    every marker in front of the camera that sees it."""


class Candidate(NamedTuple):
    """One solution: ``q = R p + t`` (eq 3.3) and its eq (3.7) error (sum of squared pixels).
    Immutable (a named tuple: four times cheaper to make than a frozen dataclass, which
    mattered for one :func:`solve` call)."""

    R: np.ndarray
    t: np.ndarray
    error: float


#: candidates whose eq (3.7) error is within n_markers · AMBIGUITY_PX² of the best one explain the
#: pixels about as well (to half a pixel per marker): the ambiguity count of :class:`Candidates`
AMBIGUITY_PX = 0.5
FALLBACKS = ("", "unfiltered", "loose")


def _ambiguity(err, n_markers):
    """Number of candidates within n_markers · AMBIGUITY_PX² of the best (``err`` sorted; inf = padding)."""
    err = np.asarray(err, float)
    return np.sum(err <= err[..., :1] + n_markers * AMBIGUITY_PX ** 2, axis=-1)


class Candidates(list):
    """What :func:`solve` returns: the list of :class:`Candidate` (best eq (3.7) first) with

    * ``fallback`` — ``""`` when the candidates passed the root filter (3.25);
      ``"unfiltered"`` when none did (robots closer than the filter assumes) and these are the
      unfiltered roots; ``"loose"`` when those gave none either and these come with looser
      tolerances (nearly collinear markers). Treat a fallback pose with care.
    * ``ambiguity`` — how many candidates explain the pixels about as well as the best one
      (eq (3.7) within n_markers times :data:`AMBIGUITY_PX` squared, in px²): 1 means the markers pick one
      pose; three markers alone (P3P, 2-1) usually leave 2–4.
    * ``condition`` — :func:`pose_sensitivity` of the best candidate (computed when first read).
    """

    __slots__ = ("fallback", "ambiguity", "_args", "_condition")

    @property
    def condition(self) -> float:
        if self._condition is None:
            a = self._args
            self._condition = pose_sensitivity(self[0].R, self[0].t, a[0], a[1], a[4], a[5]) if self else np.inf
        return self._condition


def _candidates(items, fallback, n_markers, args):
    """Candidates from the list ``items`` (sorted); ``args``: the six checked arguments of solve."""
    out = Candidates(items)
    out.fallback = fallback
    if items:
        lim = items[0].error + n_markers * AMBIGUITY_PX ** 2
        out.ambiguity = sum(1 for c in items if c.error <= lim)
    else:
        out.ambiguity = 0
    out._args = args
    out._condition = None
    return out


def pose_sensitivity(R, t, pts_q, pts_p, K_p, K_q) -> float:
    """Conditioning estimate of a pose: the largest first-order change of the pose per pixel of
    image noise, 1 / σ_min of the Jacobian of the predicted pixels (eq 3.7's model) with respect to
    (rotation in rad, translation in units of ‖t‖). A value of 0.01 means one pixel can move the
    pose by 0.01 rad or 1 % of the distance; near-degenerate geometry (nearly collinear markers,
    near-double roots) makes it large; inf when the pose is undetermined to first order."""
    R, t = np.asarray(R, float), np.asarray(t, float)
    pts_q, pts_p = np.asarray(pts_q, float).reshape(-1, 3), np.asarray(pts_p, float).reshape(-1, 3)
    K_p, K_q = check_intrinsics(K_p, "K_p"), check_intrinsics(K_q, "K_q")
    d = max(float(np.linalg.norm(t)), 1e-12)

    def pixels(x):
        w, tt = x[:3], t + d * x[3:]
        th = np.linalg.norm(w)
        Wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        E = np.eye(3) + (np.sin(th) / th if th > 0 else 1.0) * Wx + ((1 - np.cos(th)) / th ** 2 if th > 0 else 0.5) * Wx @ Wx
        Rx = E @ R
        out = []
        for X, K in (((pts_q - tt) @ Rx, K_p), (pts_p @ Rx.T + tt, K_q)):
            h = X @ K.T
            out.append((h[:, :2] / h[:, 2:]).ravel())
        return np.concatenate(out)

    h = 1e-6
    J = np.stack([(pixels(h * e) - pixels(-h * e)) / (2 * h) for e in np.eye(6)], axis=1)
    sv = np.linalg.svd(J, compute_uv=False)
    return float(1.0 / sv[-1]) if sv[-1] > 0 and len(sv) == 6 else float("inf")


@dataclass(frozen=True)
class BatchSolution:
    """Candidates of N problems, sorted by eq (3.7) error; slot ``k >= count[i]`` is padding
    (``error`` = inf, ``R``, ``t`` = NaN). ``fallback[i]``: 0, or 1 / 2 when problem i's
    candidates are the unfiltered / loose ones (see :class:`Candidates`)."""

    R: np.ndarray       # (N, M, 3, 3)
    t: np.ndarray       # (N, M, 3)
    error: np.ndarray   # (N, M)
    count: np.ndarray   # (N,) number of valid candidates
    fallback: np.ndarray  # (N,) int8: 0 filtered (3.25), 1 unfiltered, 2 loose
    n_markers: int = 0

    @property
    def ok(self) -> np.ndarray:
        return self.count > 0

    @property
    def ambiguity(self) -> np.ndarray:
        """(N,) the ambiguity count of each problem (see :class:`Candidates`)."""
        return np.where(self.count > 0, _ambiguity(self.error, self.n_markers), 0)

    @property
    def best_R(self) -> np.ndarray:
        return self.R[:, 0]

    @property
    def best_t(self) -> np.ndarray:
        return self.t[:, 0]


def split_name(n_q: int, n_p: int) -> str:
    """The thesis' split label ``"<n_q>-<n_p>"`` (markers on q - markers on p)."""
    return f"{n_q}-{n_p}"


def triples(n_q: int, n_p: int, max_triples: int | None = None) -> np.ndarray:
    """Every three-marker subset as rows ``(template, i, j, l)`` over markers numbered q's first
    (0 … n_q−1) then p's. For ``21`` rows, i and j share a robot and l is on the other."""
    if min(n_q, n_p) < 0 or int(n_q) != n_q or int(n_p) != n_p:
        raise ValueError(f"n_q and n_p must be integers >= 0, got {n_q!r}, {n_p!r}")
    if max_triples is not None and not max_triples >= 1:
        raise ValueError(f"max_triples must be >= 1 or None, got {max_triples!r}")
    rows = []
    for tri in itertools.combinations(range(n_q + n_p), 3):
        on_q = [m < n_q for m in tri]
        if all(on_q) or not any(on_q):
            rows.append((T30, *tri))
        else:
            lone = [m for m, s in zip(tri, on_q) if on_q.count(s) == 1][0]
            pair = [m for m in tri if m != lone]
            rows.append((T21, pair[0], pair[1], lone))
    out = np.array(rows, dtype=np.int64).reshape(-1, 4)
    return out[:max_triples] if max_triples else out


# ----------------------------------------------------------------------------------------------
# compiled kernels


# The kernels pass small vectors as tuples and index whole arrays instead of slicing them: array
# views and array arguments of compiled calls are reference-counted with atomic operations, which
# cost a third of the solve time when every helper took arrays.

HI_MARGIN = 1e-5       # relative slack of the law-of-sines bound (see _triple_ranges)
DISC_CLAMP = 1e-6      # a quadratic's discriminant this far below 0 (relative) counts as a double root
NEWTON_ITERS = 40      # Newton's method on (3.12) converges linearly near a double solution
TANGENT_TOL = 1e-4     # a critical point of the octic with |f| below this (relative) is tried as a double root
BOUND_TOL = 1e-6       # |f| this small (relative) at a law-of-sines bound: also start Newton there
START_RES = 1e-2       # a back-substitution missing the third equation by more than this (relative) is not polished
LOOSE_TOL = 1e-7       # fallback: Newton residual accepted (relative) when no candidate passes at 1e-10
OCTIC_ROOT_STEP = 1e-5   # the octic's roots start Newton on (3.12) (_solve3: at least one step); error up to ~1e-4 relative near other roots, far less for separated ones
OCTIC_CRIT_STEP = 3e-3   # critical points only bracket the next level (see navlit.mutloc.roots.CRIT_STEP)
MAX_OFF_AXIS_DEG = 85.0   # a pixel whose bearing is farther off the optical axis is outside any pinhole image
_MAX_TAN2 = float(np.tan(np.radians(MAX_OFF_AXIS_DEG)) ** 2)


@numba.njit(cache=True, inline="always")
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@numba.njit(cache=True, inline="always")
def _dist2(a, b):
    """‖a − b‖²."""
    d0, d1, d2 = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return d0 * d0 + d1 * d1 + d2 * d2


@numba.njit(cache=True, inline="always")
def _row(A, i):
    """Row i of an (n, 3) array as a 3-tuple."""
    return A[i, 0], A[i, 1], A[i, 2]


@numba.njit(cache=True)
def _pair(same, km, bm, kn, bn):
    """Coefficients of the distance equation of markers m, n (eq 3.12) in their ranges
    (x_m, x_n): e = (a, b, c, d, f, g, w) for a x_m² + b x_n² + c x_m x_n + d x_m + f x_n + g = 0;
    w = ‖b_m − b_n‖² for a same-side pair (then c = −2 + w), −1 for a mixed pair."""
    if same:   # ‖x_m b_m − x_n b_n‖² = ‖k_m − k_n‖²  (3.12a)
        w = _dist2(bm, bn)
        return 1.0, 1.0, -2.0 + w, 0.0, 0.0, -_dist2(km, kn), w
    # ‖x_m b_m − k_n‖² = ‖k_m − x_n b_n‖²  (3.12b, c)
    return 1.0, -1.0, 0.0, -2.0 * _dot(bm, kn), 2.0 * _dot(km, bn), _dot(kn, kn) - _dot(km, km), -1.0


@numba.njit(cache=True, inline="always")
def _ev(e, x, y):
    """The distance equation's residual, evaluated without the cancellation of the expanded form:
    (x − y)² + w x y − d² for same-side pairs, (x − y)(x + y) + d x + f y + g for mixed ones."""
    if e[6] >= 0.0:
        d = x - y
        return d * d + e[6] * x * y + e[5]
    return (x - y) * (x + y) + e[3] * x + e[4] * y + e[5]


@numba.njit(cache=True)
def _quad_roots(a, b, c):
    """Real roots of a x² + b x + c (a = ±1 here) as (count, r0, r1); a discriminant slightly
    below zero (by :data:`DISC_CLAMP` of b² + 4|ac|) counts as a double root."""
    disc = b * b - 4.0 * a * c
    scale = b * b + 4.0 * abs(a * c)
    if disc < 0.0:
        if disc < -DISC_CLAMP * scale:
            return 0, 0.0, 0.0
        disc = 0.0
    sq = np.sqrt(disc)
    qq = -0.5 * (b + (sq if b >= 0 else -sq))
    if qq == 0.0:
        return 1, 0.0, 0.0
    return 2, qq / a, c / qq


@numba.njit(cache=True)
def _solve3(e12, e23, e13, x0, x1, x2):
    """Newton's method on the three equations for the ranges from (x0, x1, x2); returns the
    polished ranges and max |residual|. Takes at least one step (the back-substituted start is
    accurate to the quadratics' rounding only), stops when the step is at rounding level or the
    residual no longer shrinks; gives up early from a wrong start. Near a double solution Newton
    converges only linearly (halving the error per step), hence up to :data:`NEWTON_ITERS` steps."""
    prev = np.inf
    for it in range(NEWTON_ITERS):
        f0 = _ev(e12, x0, x1)
        f1 = _ev(e23, x1, x2)
        f2 = _ev(e13, x0, x2)
        s = x0 * x0 + x1 * x1 + x2 * x2
        res = max(abs(f0), abs(f1), abs(f2))
        if (it >= 1 and res <= 1e-15 * s) or (it >= 2 and res > 1e-4 * s and res > 0.5 * prev) or (it >= 10 and res >= prev):
            break
        prev = res
        # Jacobian rows: d/dx0, d/dx1, d/dx2
        j00 = 2 * e12[0] * x0 + e12[2] * x1 + e12[3]
        j01 = 2 * e12[1] * x1 + e12[2] * x0 + e12[4]
        j11 = 2 * e23[0] * x1 + e23[2] * x2 + e23[3]
        j12 = 2 * e23[1] * x2 + e23[2] * x1 + e23[4]
        j20 = 2 * e13[0] * x0 + e13[2] * x2 + e13[3]
        j22 = 2 * e13[1] * x2 + e13[2] * x0 + e13[4]
        # J = [[j00, j01, 0], [0, j11, j12], [j20, 0, j22]]
        det = j00 * (j11 * j22) - j01 * (-j12 * j20)
        if det == 0.0 or not np.isfinite(det):
            break
        idet = 1.0 / det
        d0 = (f0 * (j11 * j22) - j01 * (f1 * j22 - j12 * f2)) * idet
        d1 = (j00 * (f1 * j22 - j12 * f2) - f0 * (-j12 * j20)) * idet
        d2 = (j00 * j11 * f2 + j01 * f1 * j20 - f0 * j11 * j20) * idet
        x0 -= d0
        x1 -= d1
        x2 -= d2
        if abs(d0) + abs(d1) + abs(d2) <= 1e-15 * (abs(x0) + abs(x1) + abs(x2)):
            break
    r = max(abs(_ev(e12, x0, x1)), abs(_ev(e23, x1, x2)))
    return x0, x1, x2, max(r, abs(_ev(e13, x0, x2)))


ROOT_ROWS = 8 + 3      # rows of the root finder's work table (degree 8: _roots_table)


@numba.njit(cache=True, inline="always")
def _horner_row(W, n, x):
    v = W[0, n]
    for i in range(n - 1, -1, -1):
        v = v * x + W[0, i]
    return v


@numba.njit(cache=True, inline="always")
def _horner_abs_row(W, n, x):
    ax = abs(x)
    v = abs(W[0, n])
    for i in range(n - 1, -1, -1):
        v = v * ax + abs(W[0, i])
    return v


@numba.njit(cache=True)
def _polish_store(e12, e23, e13, x1, g2, g3, lb_ij, lb_l, out, n, tol):
    """Newton-polish the start (x1, g2, g3); if it converges (relative residual ≤ ``tol``) to a
    solution that passes eq (3.25) and is new, store it as row n of ``out`` (else keep the better
    polished duplicate); returns the new count."""
    sc = x1 * x1 + g2 * g2 + g3 * g3
    y0, y1, y2, res = _solve3(e12, e23, e13, x1, g2, g3)
    if not (res <= tol * sc):
        return n
    if y0 < lb_ij * (1 - 1e-9) or y1 < lb_ij * (1 - 1e-9) or y2 < lb_l * (1 - 1e-9):
        return n
    if y0 <= 0 or y1 <= 0 or y2 <= 0:
        return n
    for m in range(n):
        if abs(out[m, 0] - y0) + abs(out[m, 1] - y1) + abs(out[m, 2] - y2) <= 1e-9 * np.sqrt(sc):
            if res < out[m, 3]:   # the same solution from another start: keep the better polished one
                out[m, 0], out[m, 1], out[m, 2], out[m, 3] = y0, y1, y2, res
            return n
    if n >= out.shape[0]:
        return n
    out[n, 0], out[n, 1], out[n, 2], out[n, 3] = y0, y1, y2, res
    return n + 1


@numba.njit(cache=True)
def _triple_ranges(tmpl, ki, bi, kj, bj, kl, bl, use_filter, loose, out, W):
    """Ranges (x_i, x_j, x_l) solving the triple's equations into rows of ``out`` (columns 0–2,
    column 3 the final residual); returns how many (≤ 8). Markers and bearings are 3-tuples;
    ``W`` is the root finder's (:data:`ROOT_ROWS`, 10) work table. ``loose``: accept Newton
    solutions to a relative residual of :data:`LOOSE_TOL` instead of 1e-10 (the fallback)."""
    tol = LOOSE_TOL if loose else 1e-10
    if tmpl == 0:  # 21: i, j on one robot, l on the other
        e12 = _pair(True, ki, bi, kj, bj)
        e23 = _pair(False, kj, bj, kl, bl)
        e13 = _pair(False, ki, bi, kl, bl)
        w12 = e12[6]
        d12 = -e12[5]
        c = _octic.octic_21(w12, d12, _dot(bj, kl), _dot(kj, bl), _dot(kl, kl),
                            _dot(kj, kj), _dot(bi, kl), _dot(ki, bl), _dot(ki, ki))
        lb_ij = np.sqrt(_dot(kl, kl)) if use_filter else 0.0            # eq (3.25)
        lb_l = np.sqrt(max(_dot(ki, ki), _dot(kj, kj))) if use_filter else 0.0
    else:          # 30: P3P
        e12 = _pair(True, ki, bi, kj, bj)
        e23 = _pair(True, kj, bj, kl, bl)
        e13 = _pair(True, ki, bi, kl, bl)
        w12 = e12[6]
        d12 = -e12[5]
        c = _octic.octic_30(w12, e23[6], e13[6], d12, -e23[5], -e13[5])
        lb_ij = 0.0
        lb_l = 0.0
    # scale-free tolerances: the problem's length scale
    L = np.sqrt(max(abs(e12[5]), abs(e23[5]), abs(e13[5]), 1e-300))
    # law of sines in the triangle (camera, marker i, marker j): γ_i ≤ ‖k_i − k_j‖ / sin θ_ij,
    # attained when the angle at marker j is right — then γ_j is a double root of (3.12a) and
    # γ_i sits in a cluster of the octic's roots whose computed value can drift past the bound
    # by ~ε^(1/3), hence the margin; Fujiwara's bound when the bearings are (anti)parallel
    sin2 = w12 * (1.0 - 0.25 * w12)
    if sin2 > 1e-12:
        hi = np.sqrt(d12 / sin2)
    else:
        for k in range(9):
            W[0, k] = c[k]
        hi = _root_bound(W[0, :9])
    hi = hi * (1.0 + HI_MARGIN) + 1e-300
    lo = max(lb_ij, 1e-12 * L)
    if tmpl == 0:
        for k in range(9):
            W[0, k] = c[k]
        nr = _roots_table(W, 8, lo, hi, TANGENT_TOL, OCTIC_ROOT_STEP, OCTIC_CRIT_STEP)
    else:
        # P3P: the octic has only even powers (γ → −γ solves it too), a quartic in u = γ₁²
        for k in range(5):
            W[0, k] = c[2 * k]
        nr = _roots_table(W, 4, lo * lo, hi * hi, TANGENT_TOL, ROOT_STEP, CRIT_STEP)
    P = 9 if tmpl == 0 else 5        # the row _roots_table leaves the roots in: degree + 1
    n = 0
    for r in range(nr):
        x1 = W[P, r] if tmpl == 0 else np.sqrt(W[P, r])
        # γ₂ from the equation linking it to γ₁, γ₃ from the one linking γ₃ to γ₁; the pairs
        # that (nearly) satisfy the third equation are polished — near-double roots of the
        # octic can make two pairs almost equally good, so all close ones are tried
        n2, a0, a1 = _quad_roots(e12[1], e12[2] * x1 + e12[4], e12[0] * x1 * x1 + e12[3] * x1 + e12[5])
        n3, b0, b1 = _quad_roots(e13[1], e13[2] * x1 + e13[4], e13[0] * x1 * x1 + e13[3] * x1 + e13[5])
        best = np.inf
        for a in range(n2):
            g2 = a0 if a == 0 else a1
            for b in range(n3):
                g3 = b0 if b == 0 else b1
                if g2 > 0.0 and g3 > 0.0:
                    best = min(best, abs(_ev(e23, g2, g3)))
        if best == np.inf:
            continue
        for a in range(n2):
            g2 = a0 if a == 0 else a1
            for b in range(n3):
                g3 = b0 if b == 0 else b1
                if not (g2 > 0.0 and g3 > 0.0):
                    continue
                sc = x1 * x1 + g2 * g2 + g3 * g3
                res = abs(_ev(e23, g2, g3))
                if res > best and res > 1e-3 * sc:
                    continue
                if res > START_RES * sc and not loose:   # belongs to a solution with a negative range
                    continue
                n = _polish_store(e12, e23, e13, x1, g2, g3, lb_ij, lb_l, out, n, tol)
    # a solution at the law-of-sines bound of a same-side pair (a right angle at the second
    # marker: that marker's range is a double root of its quadratic) sits in a cluster of the
    # octic's roots, which rounding can turn complex; when f(bound) is that small, start Newton
    # from the bound itself (the three-equation system is regular there)
    for pair in range(2 if tmpl == 1 else 1):
        e = e12 if pair == 0 else e13
        s2 = e[6] * (1.0 - 0.25 * e[6])
        if not s2 > 1e-12:
            continue
        xb = np.sqrt(-e[5] / s2)
        ub = xb if tmpl == 0 else xb * xb
        deg = 8 if tmpl == 0 else 4
        if abs(_horner_row(W, deg, ub)) > BOUND_TOL * _horner_abs_row(W, deg, ub):
            continue
        gb = xb * (1.0 - 0.5 * e[6])            # the double root: the foot of the perpendicular
        other = e13 if pair == 0 else e12
        no, c0, c1 = _quad_roots(other[1], other[2] * xb + other[4], other[0] * xb * xb + other[3] * xb + other[5])
        for b in range(no):
            g = c0 if b == 0 else c1
            if g > 0.0:
                n = _polish_store(e12, e23, e13, xb, gb if pair == 0 else g, g if pair == 0 else gb, lb_ij, lb_l,
                                  out, n, tol)
    return n


@numba.njit(cache=True)
def _error37(R, t, kk, uv, n_q, Kp, Kq):
    """Eq (3.7) for R (row-major 9-tuple), t (3-tuple): Σ squared pixel residuals over all markers
    (the first n_q on q, seen by p; the rest on p, seen by q); inf when a marker falls behind the
    camera that sees it. Kp, Kq are (fx, skew, cx, fy, cy)."""
    err = 0.0
    for m in range(kk.shape[0]):
        k0, k1, k2 = kk[m, 0], kk[m, 1], kk[m, 2]
        if m < n_q:   # seen by p at Rᵀ(q − t)
            d0, d1, d2 = k0 - t[0], k1 - t[1], k2 - t[2]
            x0 = R[0] * d0 + R[3] * d1 + R[6] * d2
            x1 = R[1] * d0 + R[4] * d1 + R[7] * d2
            x2 = R[2] * d0 + R[5] * d1 + R[8] * d2
            K = Kp
        else:         # seen by q at R p + t
            x0 = R[0] * k0 + R[1] * k1 + R[2] * k2 + t[0]
            x1 = R[3] * k0 + R[4] * k1 + R[5] * k2 + t[1]
            x2 = R[6] * k0 + R[7] * k1 + R[8] * k2 + t[2]
            K = Kq
        if not x2 > 0.0:
            return np.inf
        iz = 1.0 / x2
        u = (K[0] * x0 + K[1] * x1) * iz + K[2]
        v = K[3] * x1 * iz + K[4]
        err += (u - uv[m, 0]) ** 2 + (v - uv[m, 1]) ** 2
    return err


@numba.njit(cache=True)
def _solve_one(kk, bb, uv, n_q, tri, Kp, Kq, use_filter, loose, Rout, tout, eout, i, W, ranges):
    """All candidates of problem i into Rout[i], tout[i], eout[i], sorted by eq (3.7), duplicates
    removed; returns the count. ``W``, ``ranges`` are work arrays (see :func:`_solve_batch_kernel`);
    ``loose`` (the fallback): looser Newton tolerance, and nearly collinear reconstructions kept."""
    M = eout.shape[1]
    n = 0
    scale = 0.0
    for m in range(kk.shape[0]):
        scale = max(scale, np.sqrt(kk[m, 0] ** 2 + kk[m, 1] ** 2 + kk[m, 2] ** 2))
    for r in range(tri.shape[0]):
        tmpl, i1, i2, i3 = tri[r, 0], tri[r, 1], tri[r, 2], tri[r, 3]
        k1, k2, k3 = _row(kk, i1), _row(kk, i2), _row(kk, i3)
        b1, b2, b3 = _row(bb, i1), _row(bb, i2), _row(bb, i3)
        nr = _triple_ranges(tmpl, k1, b1, k2, b2, k3, b3, use_filter, loose, ranges, W)
        for s in range(nr):
            g1, g2, g3 = ranges[s, 0], ranges[s, 1], ranges[s, 2]
            # the three markers in {p} and in {q}: known in their own frame, range · bearing in the other
            p1 = (g1 * b1[0], g1 * b1[1], g1 * b1[2]) if i1 < n_q else k1
            p2 = (g2 * b2[0], g2 * b2[1], g2 * b2[2]) if i2 < n_q else k2
            p3 = (g3 * b3[0], g3 * b3[1], g3 * b3[2]) if i3 < n_q else k3
            q1 = k1 if i1 < n_q else (g1 * b1[0], g1 * b1[1], g1 * b1[2])
            q2 = k2 if i2 < n_q else (g2 * b2[0], g2 * b2[1], g2 * b2[2])
            q3 = k3 if i3 < n_q else (g3 * b3[0], g3 * b3[1], g3 * b3[2])
            R, t, measure = _arun3_t(p1, p2, p3, q1, q2, q3)
            if measure < (1e-14 if loose else 1e-10):   # collinear reconstruction: rotation undetermined
                continue
            err = _error37(R, t, kk, uv, n_q, Kp, Kq)
            if not np.isfinite(err):
                continue
            # duplicate of a kept candidate (same pose from another triple)?
            dup = -1
            for c in range(n):
                d = abs(tout[i, c, 0] - t[0]) + abs(tout[i, c, 1] - t[1]) + abs(tout[i, c, 2] - t[2])
                for a in range(3):
                    for b in range(3):
                        d += scale * abs(Rout[i, c, a, b] - R[3 * a + b])
                if d <= 1e-7 * (scale + 1e-300):
                    dup = c
                    break
            slot = dup if dup >= 0 else n
            if dup >= 0 and not err < eout[i, dup]:
                continue
            if slot >= M:
                continue
            eout[i, slot] = err
            for a in range(3):
                tout[i, slot, a] = t[a]
                for b in range(3):
                    Rout[i, slot, a, b] = R[3 * a + b]
            if dup < 0:
                n += 1
    # insertion sort by error (adjacent swaps: no temporaries)
    for a in range(1, n):
        b = a
        while b > 0 and eout[i, b - 1] > eout[i, b]:
            eout[i, b - 1], eout[i, b] = eout[i, b], eout[i, b - 1]
            for u in range(3):
                tout[i, b - 1, u], tout[i, b, u] = tout[i, b, u], tout[i, b - 1, u]
                for v in range(3):
                    Rout[i, b - 1, u, v], Rout[i, b, u, v] = Rout[i, b, u, v], Rout[i, b - 1, u, v]
            b -= 1
    return n


@numba.njit(cache=True)
def _degenerate(kk, bb, n_q):
    """0, or 1 when two markers of one robot coincide, 2 when two of one camera's bearings do,
    3 / 4 when all markers are on q / p and collinear."""
    n = kk.shape[0]
    scale = 0.0
    for m in range(n):
        for c in range(3):
            scale = max(scale, abs(kk[m, c]))
    for m in range(n):
        for l in range(m + 1, n):
            if (m < n_q) != (l < n_q):
                continue
            d = 0.0
            w = 0.0
            for c in range(3):
                d += (kk[m, c] - kk[l, c]) ** 2
                w += (bb[m, c] - bb[l, c]) ** 2
            if d <= (1e-9 * scale) ** 2:
                return 1
            if w <= 1e-14:
                return 2
    if n >= 3 and (n_q == 0 or n_q == n) and _collinear(kk):
        return 3 if n_q == n else 4
    return 0


@numba.njit(cache=True)
def _collinear(kk):
    """All points on one line (to 1e-9 of their extent): P3P's rotation about it is undetermined."""
    n = kk.shape[0]
    c0 = c1 = c2 = 0.0
    for m in range(n):
        c0 += kk[m, 0] / n
        c1 += kk[m, 1] / n
        c2 += kk[m, 2] / n
    far, u0, u1, u2 = 0.0, 0.0, 0.0, 0.0
    for m in range(n):
        d0, d1, d2 = kk[m, 0] - c0, kk[m, 1] - c1, kk[m, 2] - c2
        r = d0 * d0 + d1 * d1 + d2 * d2
        if r > far:
            far, u0, u1, u2 = r, d0, d1, d2
    if far == 0.0:
        return True
    far = np.sqrt(far)
    u0, u1, u2 = u0 / far, u1 / far, u2 / far
    for m in range(n):
        d0, d1, d2 = kk[m, 0] - c0, kk[m, 1] - c1, kk[m, 2] - c2
        a = d0 * u0 + d1 * u1 + d2 * u2
        e0, e1, e2 = d0 - a * u0, d1 - a * u1, d2 - a * u2
        if e0 * e0 + e1 * e1 + e2 * e2 > (1e-9 * far) ** 2:
            return False
    return True


@numba.njit(cache=True)
def _problem(kk, bb, uv, n_q, tri, Kpi, Kqi, use_filter, Rout, tout, eout, i, W, ranges, fallback):
    """Degeneracy check, candidates and fallback of problem i (markers, bearings and pixels
    gathered in ``kk``, ``bb``, ``uv``); pads the unused slots. Returns the count, or −code for
    degenerate input (see :func:`_degenerate`). ``fallback[i]``: 0 — the candidates passed
    eq (3.25); 1 — none did, these are the unfiltered roots; 2 — none of those either, these
    come with the looser tolerances (:data:`LOOSE_TOL`, nearly collinear reconstructions)."""
    bad = _degenerate(kk, bb, n_q)
    fallback[i] = 0
    if bad:
        k = -bad
    else:
        k = _solve_one(kk, bb, uv, n_q, tri, Kpi, Kqi, use_filter, False, Rout, tout, eout, i, W, ranges)
        if k == 0 and use_filter:
            k = _solve_one(kk, bb, uv, n_q, tri, Kpi, Kqi, False, False, Rout, tout, eout, i, W, ranges)
            fallback[i] = 1
        if k == 0:
            k = _solve_one(kk, bb, uv, n_q, tri, Kpi, Kqi, False, True, Rout, tout, eout, i, W, ranges)
            fallback[i] = 2
    M = eout.shape[1]
    for j in range(max(k, 0), M):
        eout[i, j] = np.inf
        for a in range(3):
            tout[i, j, a] = np.nan
            for b in range(3):
                Rout[i, j, a, b] = np.nan
    return k


@numba.njit(cache=True, inline="always")
def _gather(kk, bb, uv, m, k0, k1, k2, u, v, K):
    """Marker m: its position, pixel and bearing (eq 3.8); False when the pixel's bearing is more
    than :data:`MAX_OFF_AXIS_DEG` off the optical axis."""
    kk[m, 0], kk[m, 1], kk[m, 2] = k0, k1, k2
    uv[m, 0], uv[m, 1] = u, v
    y = (v - K[4]) / K[3]
    x = (u - K[2] - K[1] * y) / K[0]
    r2 = x * x + y * y
    inv = 1.0 / np.sqrt(r2 + 1.0)
    bb[m, 0], bb[m, 1], bb[m, 2] = x * inv, y * inv, inv
    return r2 <= _MAX_TAN2


@numba.njit(cache=True)
def _solve_batch_kernel(pts_q, pts_p, uv_p, uv_q, Kp, Kq, tri, use_filter, Rout, tout, eout, count, fallback):
    """Bearings (eq 3.8), degeneracy check and all candidates for every problem. Leading axes of
    length 1 broadcast. count[i] = −code flags bad problem i (see :data:`_DEGENERATE`)."""
    N = count.shape[0]
    n_q, n_p = pts_q.shape[1], pts_p.shape[1]
    n = n_q + n_p
    kk = np.empty((n, 3))
    bb = np.empty((n, 3))
    uv = np.empty((n, 2))
    W = np.empty((ROOT_ROWS, 10))
    ranges = np.empty((MAX_ROOTS, 4))
    for i in range(N):
        iq = i if pts_q.shape[0] > 1 else 0
        ip = i if pts_p.shape[0] > 1 else 0
        iu = i if uv_p.shape[0] > 1 else 0
        iv = i if uv_q.shape[0] > 1 else 0
        ikp = i if Kp.shape[0] > 1 else 0
        ikq = i if Kq.shape[0] > 1 else 0
        Kpi = (Kp[ikp, 0, 0], Kp[ikp, 0, 1], Kp[ikp, 0, 2], Kp[ikp, 1, 1], Kp[ikp, 1, 2])
        Kqi = (Kq[ikq, 0, 0], Kq[ikq, 0, 1], Kq[ikq, 0, 2], Kq[ikq, 1, 1], Kq[ikq, 1, 2])
        code = 0
        for m in range(n_q):
            if not _gather(kk, bb, uv, m, pts_q[iq, m, 0], pts_q[iq, m, 1], pts_q[iq, m, 2],
                           uv_p[iu, m, 0], uv_p[iu, m, 1], Kpi):
                code = 5
        for m in range(n_p):
            if not _gather(kk, bb, uv, n_q + m, pts_p[ip, m, 0], pts_p[ip, m, 1], pts_p[ip, m, 2],
                           uv_q[iv, m, 0], uv_q[iv, m, 1], Kqi):
                code = 6 if code == 0 else code
        if code:
            count[i] = -code
            fallback[i] = 0
            continue
        count[i] = _problem(kk, bb, uv, n_q, tri, Kpi, Kqi, use_filter, Rout, tout, eout, i, W, ranges, fallback)


@numba.njit(cache=True, inline="always")
def _k_ok(K):
    """An intrinsic matrix the fast path takes as it is: finite, upper triangular, last row
    (0, 0, 1), positive and not vanishing focal lengths (else the full check decides)."""
    for a in range(3):
        for b in range(3):
            if not np.isfinite(K[a, b]):
                return False
    if K[1, 0] != 0.0 or K[2, 0] != 0.0 or K[2, 1] != 0.0 or K[2, 2] != 1.0:
        return False
    fx, fy = K[0, 0], K[1, 1]
    return fx > 0 and fy > 0 and min(fx, fy) >= 1e-6 * max(1.0, abs(K[0, 2]), abs(K[1, 2]))


#: the single kernel's return value packs (count, fallback, ambiguity) into one integer (one
#: boxed int instead of a tuple): count | fallback << 8 | ambiguity << 16
_PACK_FB, _PACK_AMB = 8, 16


@numba.njit(cache=True)
def _solve_single_kernel(pts_q, pts_p, uv_p, uv_q, Kp, Kq, tri, use_filter, Rout, tout, eout):
    """One problem from its 2-D arrays with the checks of the public wrapper compiled in. Fills
    ``Rout`` (M, 3, 3), ``tout`` (M, 3), ``eout`` (M,) and returns count | fallback << 8 |
    ambiguity << 16 (see :class:`Candidates`); −9 when the shapes do not match, an input is
    non-finite or a K is not one the fast path takes (the wrapper then validates in Python and
    says why), or −code as :func:`_solve_batch_kernel`."""
    n_q, n_p = pts_q.shape[0], pts_p.shape[0]
    n = n_q + n_p
    if (pts_q.shape[1] != 3 or pts_p.shape[1] != 3 or uv_p.shape[0] != n_q or uv_p.shape[1] != 2
            or uv_q.shape[0] != n_p or uv_q.shape[1] != 2 or Kp.shape[0] != 3 or Kp.shape[1] != 3
            or Kq.shape[0] != 3 or Kq.shape[1] != 3):
        return -9
    if not (_k_ok(Kp) and _k_ok(Kq)):
        return -9
    for m in range(n_q):
        for c in range(3):
            if not np.isfinite(pts_q[m, c]):
                return -9
        if not (np.isfinite(uv_p[m, 0]) and np.isfinite(uv_p[m, 1])):
            return -9
    for m in range(n_p):
        for c in range(3):
            if not np.isfinite(pts_p[m, c]):
                return -9
        if not (np.isfinite(uv_q[m, 0]) and np.isfinite(uv_q[m, 1])):
            return -9
    kk = np.empty((n, 3))
    bb = np.empty((n, 3))
    uv = np.empty((n, 2))
    W = np.empty((ROOT_ROWS, 10))
    ranges = np.empty((MAX_ROOTS, 4))
    fallback = np.empty(1, dtype=np.int8)
    Kpi = (Kp[0, 0], Kp[0, 1], Kp[0, 2], Kp[1, 1], Kp[1, 2])
    Kqi = (Kq[0, 0], Kq[0, 1], Kq[0, 2], Kq[1, 1], Kq[1, 2])
    for m in range(n_q):
        if not _gather(kk, bb, uv, m, pts_q[m, 0], pts_q[m, 1], pts_q[m, 2], uv_p[m, 0], uv_p[m, 1], Kpi):
            return -5
    for m in range(n_p):
        if not _gather(kk, bb, uv, n_q + m, pts_p[m, 0], pts_p[m, 1], pts_p[m, 2], uv_q[m, 0], uv_q[m, 1], Kqi):
            return -6
    M = eout.shape[0]
    k = _problem(kk, bb, uv, n_q, tri, Kpi, Kqi, use_filter, Rout.reshape((1, M, 3, 3)), tout.reshape((1, M, 3)),
                 eout.reshape((1, M)), 0, W, ranges, fallback)
    if k <= 0:
        return k
    lim = eout[0] + n * AMBIGUITY_PX ** 2
    amb = 0
    for j in range(k):
        amb += eout[j] <= lim
    return k | (np.int64(fallback[0]) << _PACK_FB) | (amb << _PACK_AMB)


# ----------------------------------------------------------------------------------------------
# validation and public entry points

_DEGENERATE = {1: "two markers of one robot coincide", 2: "two markers project to the same pixel (coincident bearings)",
               3: "pts_q: the markers are collinear, the pose about their line is undetermined",
               4: "pts_p: the markers are collinear, the pose about their line is undetermined",
               5: "uv_p", 6: "uv_q"}   # 5, 6: a pixel outside any pinhole image (message from _far_pixel)


def _far_pixel(uv, K, name):
    """The message for pixels more than :data:`MAX_OFF_AXIS_DEG` off the optical axis."""
    uv, K = np.asarray(uv, float).reshape(-1, 2), np.asarray(K, float)
    y = (uv[:, 1] - K[1, 2]) / K[1, 1]
    x = (uv[:, 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
    off = np.degrees(np.arctan(np.hypot(x, y)))
    m = int(np.argmax(off))
    return (f"{name}[{m}] = ({uv[m, 0]:.6g}, {uv[m, 1]:.6g}) px is {off[m]:.4f}° off the optical axis "
            f"(more than {MAX_OFF_AXIS_DEG:g}°; {np.hypot(x[m], y[m]):.3g} focal lengths from the principal point): "
            f"outside any pinhole image — check the pixel units and the detection")


def _bad_problem(code, uv_p, uv_q, K_p, K_q, where=""):
    if code == 5:
        return ValueError(_far_pixel(uv_p, K_p, "uv_p") + where)
    if code == 6:
        return ValueError(_far_pixel(uv_q, K_q, "uv_q") + where)
    return ValueError(f"degenerate input{where}: {_DEGENERATE[code]}")


def _points(a, name, batch):
    a = np.asarray(a, dtype=float)
    if a.shape[-1:] != (3,) or a.ndim not in ((2, 3) if batch else (2,)):
        raise ValueError(f"{name} must have shape (n, 3){' or (N, n, 3)' if batch else ''}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite")
    return a


def _pixels(uv, n, name, batch):
    uv = np.asarray(uv, dtype=float)
    if uv.shape[-1:] != (2,) or uv.ndim not in ((2, 3) if batch else (2,)) or uv.shape[-2] != n:
        raise ValueError(f"{name} must have shape ({n}, 2){f' or (N, {n}, 2)' if batch else ''}, got {uv.shape}")
    if not np.isfinite(uv).all():
        raise ValueError(f"{name} must be finite (a marker that was not detected should be left out)")
    return uv


def _intrinsics(K, name, batch):
    K = np.asarray(K, dtype=float)
    if batch and K.ndim == 3:
        return np.stack([check_intrinsics(k, name) for k in K])
    return check_intrinsics(K, name)


def _validate(pts_q, pts_p, uv_p, uv_q, K_p, K_q, batch):
    pts_q = _points(pts_q, "pts_q", batch)
    pts_p = _points(pts_p, "pts_p", batch)
    n_q, n_p = pts_q.shape[-2], pts_p.shape[-2]
    uv_p = _pixels(uv_p, n_q, "uv_p", batch)
    uv_q = _pixels(uv_q, n_p, "uv_q", batch)
    K_p = _intrinsics(K_p, "K_p", batch)
    K_q = _intrinsics(K_q, "K_q", batch)
    if n_q + n_p < 3:
        raise ValueError(f"need at least 3 markers in all (n_q + n_p), got {n_q} + {n_p}")
    # collinear markers of a one-sided split (P3P) are flagged by the compiled _degenerate
    return pts_q, pts_p, uv_p, uv_q, K_p, K_q


_TRIPLES: dict = {}


def _triples_cached(n_q, n_p, max_triples):
    key = (n_q, n_p, max_triples)
    if key not in _TRIPLES:
        _TRIPLES[key] = triples(n_q, n_p, max_triples)
    return _TRIPLES[key]


def _run_kernel(pts_q, pts_p, uv_p, uv_q, K_p, K_q, N, root_filter, max_triples):
    def lead(a, nd):
        return np.ascontiguousarray(a if a.ndim == nd else a[None])
    n_q, n_p = pts_q.shape[-2], pts_p.shape[-2]
    tri = _triples_cached(n_q, n_p, max_triples)
    M = MAX_ROOTS * len(tri)
    R = np.empty((N, M, 3, 3))
    t = np.empty((N, M, 3))
    err = np.empty((N, M))
    count = np.empty(N, dtype=np.int64)
    fallback = np.empty(N, dtype=np.int8)
    _solve_batch_kernel(lead(pts_q, 3), lead(pts_p, 3), lead(uv_p, 3), lead(uv_q, 3), lead(K_p, 3), lead(K_q, 3), tri,
                        bool(root_filter), R, t, err, count, fallback)
    bad = np.flatnonzero(count < 0)
    if bad.size:
        i = int(bad[0])
        pick = (lambda a, nd: a[i] if a.ndim == nd and N > 1 and len(a) == N else a.reshape(a.shape[-nd + 1:]))
        raise _bad_problem(int(-count[i]), pick(uv_p, 3), pick(uv_q, 3), pick(K_p, 3), pick(K_q, 3),
                           f" (problem {i})" if N > 1 else "")
    return R, t, err, count, fallback


def solve_batch(pts_q, pts_p, uv_p, uv_q, K_p, K_q, *, root_filter: bool = True,
                max_triples: int | None = None) -> BatchSolution:
    """Solve N problems with the same marker split at once (one compiled loop).

    Shapes as :func:`solve` with an optional leading N on every argument (markers and
    intrinsics may be shared by all problems). A problem with no root passing eq (3.25) gets the
    fallback candidates of :func:`solve` (flagged in ``fallback``); problems without any valid
    root get ``count == 0``; degenerate input raises ``ValueError`` naming the first bad problem. Candidates of each
    problem are sorted by eq (3.7).
    """
    pts_q, pts_p, uv_p, uv_q, K_p, K_q = _validate(pts_q, pts_p, uv_p, uv_q, K_p, K_q, batch=True)
    lead = [a.shape[0] for a in (pts_q, pts_p, uv_p, uv_q) if a.ndim == 3]
    lead += [k.shape[0] for k in (K_p, K_q) if k.ndim == 3]
    N = lead[0] if lead else 1
    if any(n != N for n in lead):
        raise ValueError(f"batch sizes differ: {lead}")
    return BatchSolution(*_run_kernel(pts_q, pts_p, uv_p, uv_q, K_p, K_q, N, root_filter, max_triples),
                         n_markers=pts_q.shape[-2] + pts_p.shape[-2])


def solve(pts_q, pts_p, uv_p, uv_q, K_p, K_q, *, root_filter: bool = True, refine: bool = False,
          method: str = "auto") -> list[Candidate]:
    """Relative pose of two cameras from reciprocal marker observations, §3.3.

    Parameters
    ----------
    pts_q : (n_q, 3) markers fixed on robot q, in frame {q}
    pts_p : (n_p, 3) markers fixed on robot p, in frame {p}
    uv_p : (n_q, 2) pixels of q's markers in camera p
    uv_q : (n_p, 2) pixels of p's markers in camera q
    K_p, K_q : 3×3 intrinsics
    root_filter : apply eq (3.25) (observed markers farther than the observer's own markers)
        to the octics' roots
    refine : polish the three best candidates by nonlinear least squares on eq (3.7)
    method : where the candidates come from —

        * ``"triples"``: the octic (3.17) of every three-marker subset (§3.3.1–3.3.5);
        * ``"essential"``: the essential-matrix form (3.30), §3.3.6 — Nistér's five-point
          solution on every five-marker subset for 5–7 markers, the linear eight-point
          algorithm from 8 (:func:`navlit.mutloc.essential.solve_essential`); falls back to
          the triples when it gives no candidate with every marker in front of its camera;
        * ``"auto"`` (default): the triples below five markers; from five on, the candidates of
          both compete under eq (3.7). The essential form alone is exact on noise-free input
          but, with pixel noise, two to ten times less accurate than the triples on the
          random rigs of ``navlit.mutloc.protocols.essential_vs_triples`` (it uses the known marker
          positions only for the scale); pooled, eq (3.7) picks a candidate at least as good
          as the triples' on average.

    Returns
    -------
    Candidates
        A list of :class:`Candidate` ``q = R p + t`` (eq 3.3) sorted by eq (3.7) error, with
        ``fallback`` (whether the root filter had to be dropped), ``ambiguity`` (how many
        candidates fit about as well as the best) and ``condition`` (:func:`pose_sensitivity`).
        When no root passes eq (3.25) — robots closer than the filter assumes — the unfiltered
        roots are returned (``fallback == "unfiltered"``), and failing those, the roots at looser
        tolerances (``"loose"``). Leave undetected (occluded) markers out: 2-2 with one marker
        missing is solved as 2-1 or 1-2.

    Raises
    ------
    ValueError
        On degenerate input (shapes, non-finite values, singular K, coincident or collinear
        markers, coincident pixels, a pixel more than :data:`MAX_OFF_AXIS_DEG` off the optical
        axis — outside any pinhole image —, fewer than three markers, or fewer than five for
        ``method="essential"``).
    NoValidRootError
        When no root puts every marker in front of its camera, even without the filter.

    Used in §3.3.2–3.3.4 (book/mutloc/index) and every experiment of
    book/mutloc/experiments.
    """
    if method not in _METHODS:
        raise ValueError(f"method must be 'auto', 'triples' or 'essential', got {method!r}")
    cands = _solve_fast(pts_q, pts_p, uv_p, uv_q, K_p, K_q, root_filter, method)
    if cands is None:
        cands = _solve_checked(pts_q, pts_p, uv_p, uv_q, K_p, K_q, root_filter, method)
    args = cands._args
    if not cands:
        n_q, n_p = len(args[0]), len(args[1])
        raise NoValidRootError(f"no real root puts every marker in front of its camera, with or without the "
                               f"root filter (eq 3.25) (split {split_name(n_q, n_p)})")
    if refine:
        top = [_refine(c, *args) for c in cands[:3]]
        cands = _candidates(sorted(top, key=lambda c: c.error) + cands[3:], cands.fallback,
                            len(args[0]) + len(args[1]), args)
    return cands


_METHODS = frozenset(("auto", "triples", "essential"))
_CACHE_SINGLE: dict = {}   # (n_q, n_p) -> (triples, number of candidate slots, five or more markers)
_F8 = np.dtype(np.float64)
_ND = np.ndarray
_new_tuple = tuple.__new__   # a Candidate from its fields without NamedTuple's Python-level __new__


def _solve_fast(pts_q, pts_p, uv_p, uv_q, K_p, K_q, root_filter, method):
    """:class:`Candidates` of one problem from the triples, with the input checks compiled in
    (:func:`_solve_single_kernel`); None when the input needs the full Python checks (other
    shapes, non-finite values, a K to normalise, five or more markers with the essential form).

    Written for the cost of one call (profiled): float64 arrays pass untouched (np.asarray costs
    ~0.15 µs each), the shapes are checked in the kernel, which packs count, fallback and
    ambiguity into its return value, and the candidates are built by C-level calls."""
    nd, f8 = _ND, _F8
    if not (type(pts_q) is nd and pts_q.dtype is f8):
        pts_q = np.asarray(pts_q, dtype=float)
    if not (type(pts_p) is nd and pts_p.dtype is f8):
        pts_p = np.asarray(pts_p, dtype=float)
    if not (type(uv_p) is nd and uv_p.dtype is f8):
        uv_p = np.asarray(uv_p, dtype=float)
    if not (type(uv_q) is nd and uv_q.dtype is f8):
        uv_q = np.asarray(uv_q, dtype=float)
    if not (type(K_p) is nd and K_p.dtype is f8):
        K_p = np.asarray(K_p, dtype=float)
    if not (type(K_q) is nd and K_q.dtype is f8):
        K_q = np.asarray(K_q, dtype=float)
    # 2-D everywhere (the kernel is compiled for that only; it checks the lengths)
    if pts_q.ndim != 2 or pts_p.ndim != 2 or uv_p.ndim != 2 or uv_q.ndim != 2 or K_p.ndim != 2 or K_q.ndim != 2:
        return None
    key = (len(pts_q), len(pts_p))
    work = _CACHE_SINGLE.get(key)
    if work is None:
        n_q, n_p = key
        if n_q + n_p < 3:
            return None
        tri = triples(n_q, n_p)
        work = _CACHE_SINGLE[key] = (tri, MAX_ROOTS * len(tri), n_q + n_p >= 5)
    tri, M, five = work
    if five and method != "triples" or method == "essential":
        return None
    R = np.empty((M, 3, 3))
    t = np.empty((M, 3))
    err = np.empty(M)
    code = _solve_single_kernel(pts_q, pts_p, uv_p, uv_q, K_p, K_q, tri, bool(root_filter), R, t, err)
    if code < 0:
        if code == -9:
            return None      # the full checks say what is wrong (or normalise K)
        raise _bad_problem(-code, uv_p, uv_q, K_p, K_q)
    k = code & 255
    out = Candidates(map(_new_tuple, repeat(Candidate, k), zip(R, t, err.tolist())))
    out.fallback = FALLBACKS[(code >> _PACK_FB) & 255]
    out.ambiguity = code >> _PACK_AMB
    out._args = (pts_q, pts_p, uv_p, uv_q, K_p, K_q)
    out._condition = None
    return out


def _solve_checked(pts_q, pts_p, uv_p, uv_q, K_p, K_q, root_filter, method):
    """:func:`solve`'s :class:`Candidates` after the full Python checks (every path)."""
    from .essential import merge_candidates, solve_essential

    pts_q, pts_p, uv_p, uv_q, K_p, K_q = _validate(pts_q, pts_p, uv_p, uv_q, K_p, K_q, batch=False)
    n_q, n_p = pts_q.shape[0], pts_p.shape[0]
    if method == "essential" and n_q + n_p < 5:
        raise ValueError(f"method='essential' needs at least 5 markers (eq 3.30), got {n_q} + {n_p}")
    args = (pts_q, pts_p, uv_p, uv_q, K_p, K_q)
    fallback = [0]

    def from_triples():
        R, t, err, count, fb = _run_kernel(*args, 1, root_filter, None)
        fallback[0] = int(fb[0])
        return [Candidate(R[0, i], t[0, i], float(err[0, i])) for i in range(count[0])]

    if method == "triples" or n_q + n_p < 5:
        cands = from_triples()
    else:
        _run_kernel(*args, 1, root_filter, 1)   # the kernel's degeneracy checks
        cands = solve_essential(*args, strict=method == "essential")
        if method == "auto" or not cands:
            scale = max(float(np.abs(np.concatenate([pts_q, pts_p])).max()), 1e-300)
            ess = bool(cands)
            cands = merge_candidates(cands + from_triples(), scale)
            if ess:
                fallback[0] = 0     # the essential form needs no root filter
    return _candidates(cands, FALLBACKS[fallback[0]], n_q + n_p, args)


@dataclass(frozen=True)
class Octic:
    """The degree-8 polynomial (3.17) of a three-marker problem and its admissible real roots."""

    coef: np.ndarray     # k0 … k8, ascending powers of the first range
    lower: float         # eq (3.25) lower bound on it (0 for P3P)
    upper: float         # law-of-sines upper bound
    roots: np.ndarray    # real roots in [lower, upper]
    template: str        # "21" or "30"


def octic(pts_q, pts_p, uv_p, uv_q, K_p, K_q) -> Octic:
    """The octic (3.17) of a problem with exactly three markers (the first triple of
    :func:`triples`), for inspection: coefficients, root bounds and real roots.

    Used in §3.3.2–3.3.4 (book/mutloc/index).
    """
    pts_q, pts_p, uv_p, uv_q, K_p, K_q = _validate(pts_q, pts_p, uv_p, uv_q, K_p, K_q, batch=False)
    if len(pts_q) + len(pts_p) != 3:
        raise ValueError(f"octic() needs exactly three markers, got {len(pts_q)} + {len(pts_p)}")
    kk = np.concatenate([pts_q, pts_p])
    bb = np.concatenate([bearings(uv_p, K_p).reshape(-1, 3), bearings(uv_q, K_q).reshape(-1, 3)])
    tmpl, i, j, l = triples(len(pts_q), len(pts_p))[0]
    ki, kj, kl, bi, bj, bl = kk[i], kk[j], kk[l], bb[i], bb[j], bb[l]
    w12, d12 = np.sum((bi - bj) ** 2), np.sum((ki - kj) ** 2)
    if tmpl == T21:
        coef = np.array(_octic.octic_21(w12, d12, bj @ kl, kj @ bl, kl @ kl, kj @ kj, bi @ kl, ki @ bl, ki @ ki))
        lower = float(np.linalg.norm(kl))
    else:
        coef = np.array(_octic.octic_30(w12, np.sum((bj - bl) ** 2), np.sum((bi - bl) ** 2), d12,
                                        np.sum((kj - kl) ** 2), np.sum((ki - kl) ** 2)))
        lower = 0.0
    upper = float(np.sqrt(d12 / (w12 * (1 - 0.25 * w12))))
    from .roots import real_roots
    return Octic(coef, lower, upper, real_roots(coef, lower, upper), "21" if tmpl == T21 else "30")


def reprojection_error(R, t, pts_q, pts_p, uv_p, uv_q, K_p, K_q) -> float:
    """Eq (3.7) for a pose: Σ‖p̄ᵢ − π(K_p Rᵀ(qᵢ − t))‖² + Σ‖q̄ᵢ − π(K_q (R pᵢ + t))‖² (pixels²)."""
    kk = np.ascontiguousarray(np.concatenate([np.asarray(pts_q, float), np.asarray(pts_p, float)]))
    uv = np.ascontiguousarray(np.concatenate([np.asarray(uv_p, float), np.asarray(uv_q, float)]))
    Kp, Kq = check_intrinsics(K_p), check_intrinsics(K_q)
    return float(_error37(tuple(np.asarray(R, float).ravel()), tuple(np.asarray(t, float).ravel()), kk, uv, len(pts_q),
                          (Kp[0, 0], Kp[0, 1], Kp[0, 2], Kp[1, 1], Kp[1, 2]),
                          (Kq[0, 0], Kq[0, 1], Kq[0, 2], Kq[1, 1], Kq[1, 2])))


def _residuals(x, pts_q, pts_p, uv_p, uv_q, K_p, K_q):
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(x[:3]).as_matrix()
    t = x[3:]
    Xp = (pts_q - t) @ R
    Xq = pts_p @ R.T + t
    res = []
    for X, K, uv in ((Xp, K_p, uv_p), (Xq, K_q, uv_q)):
        if len(X):
            h = X @ K.T
            z = np.where(np.abs(h[:, 2:]) < 1e-12, 1e-12, h[:, 2:])
            res.append((h[:, :2] / z - uv).ravel())
    return np.concatenate(res)


def refine(candidate: Candidate, pts_q, pts_p, uv_p, uv_q, K_p, K_q) -> Candidate:
    """Minimise eq (3.7) from ``candidate``; see :func:`_refine`."""
    return _refine(candidate, pts_q, pts_p, uv_p, uv_q, K_p, K_q)


def _refine(candidate, pts_q, pts_p, uv_p, uv_q, K_p, K_q):
    """Minimise eq (3.7) over (R, t) from ``candidate`` by Levenberg–Marquardt-type nonlinear
    least squares (``scipy.optimize.least_squares``, rotation as a rotation vector)."""
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    pts_q, pts_p = np.asarray(pts_q, float), np.asarray(pts_p, float)
    uv_p, uv_q = np.asarray(uv_p, float), np.asarray(uv_q, float)
    K_p, K_q = check_intrinsics(K_p, "K_p"), check_intrinsics(K_q, "K_q")
    x0 = np.concatenate([Rotation.from_matrix(candidate.R).as_rotvec(), candidate.t])
    if len(pts_q) + len(pts_p) < 4:   # 3 markers give 6 residuals for 6 unknowns: already exact
        return candidate
    sol = least_squares(_residuals, x0, args=(pts_q, pts_p, uv_p, uv_q, K_p, K_q), method="lm")
    R = Rotation.from_rotvec(sol.x[:3]).as_matrix()
    t = sol.x[3:]
    err = reprojection_error(R, t, pts_q, pts_p, uv_p, uv_q, K_p, K_q)
    if not err <= candidate.error:
        return candidate
    return Candidate(R, t, err)
