"""Exact grid traversal (Amanatides & Woo's DDA) for laser rays, eq (2.12).

Two uses, one traversal:

* :func:`cast_rays` — the simulator's laser: distance along each ray to the first occupied cell;
* :func:`trace_rays` — the factor graph: the ordered cells each *measured* ray passes through, from
  the sensor's cell to the cell holding the end point, as flat CSR arrays.

Internally everything is in cell units: ``u = (x - x0) / res`` (column), ``v = (y - y0) / res`` (row),
so cell ``(i, j) = (floor(v), floor(u))``, the :class:`navlit.datasets.OccupancyGrid` convention.
A ray that leaves the grid stops at its border.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["cast_rays", "trace_rays", "trace_ray_reference", "cast_rays_reference", "ray_geometry"]

_INF = np.inf


# ------------------------------------------------------------------------- the DDA, one ray
@numba.njit(cache=True, inline="always")
def _dda_init(u0, v0, dx, dy):
    """Start cell, steps, first crossing parameters and per-cell increments of one ray."""
    j = int(np.floor(u0))
    i = int(np.floor(v0))
    if dx > 0:
        sj, tdj, tmj = 1, 1.0 / dx, (j + 1 - u0) / dx
    elif dx < 0:
        sj, tdj, tmj = -1, -1.0 / dx, (u0 - j) / -dx
    else:
        sj, tdj, tmj = 0, _INF, _INF
    if dy > 0:
        si, tdi, tmi = 1, 1.0 / dy, (i + 1 - v0) / dy
    elif dy < 0:
        si, tdi, tmi = -1, -1.0 / dy, (v0 - i) / -dy
    else:
        si, tdi, tmi = 0, _INF, _INF
    return i, j, si, sj, tdi, tdj, tmi, tmj


@numba.njit(cache=True)
def _cast_one(occ, u0, v0, dx, dy, tmax):
    """Distance (cell units) to the entry of the first occupied cell, or ``tmax`` if none."""
    rows, cols = occ.shape
    i, j, si, sj, tdi, tdj, tmi, tmj = _dda_init(u0, v0, dx, dy)
    t = 0.0
    while 0 <= i < rows and 0 <= j < cols:
        if occ[i, j]:
            return min(t, tmax)
        if tmj < tmi:
            t = tmj
            j += sj
            tmj += tdj
        else:
            t = tmi
            i += si
            tmi += tdi
        if t >= tmax:
            return tmax
    return tmax


@numba.njit(cache=True)
def _trace_one(rows, cols, u0, v0, dx, dy, tend, out_cells, out_mid, k0, write):
    """Visit the cells of a ray from t = 0 to the cell containing t = ``tend``.

    Returns ``(count, inside)``: number of cells, and whether the end point lies in the grid.
    When ``write`` it stores flat cell ids and the mid-segment distance at ``k0, k0 + 1, ...``.
    """
    i, j, si, sj, tdi, tdj, tmi, tmj = _dda_init(u0, v0, dx, dy)
    t = 0.0
    n = 0
    while 0 <= i < rows and 0 <= j < cols:
        texit = min(tmi, tmj)
        if write:
            out_cells[k0 + n] = i * cols + j
            out_mid[k0 + n] = 0.5 * (t + min(texit, tend))
        n += 1
        if texit >= tend:
            return n, True
        if tmj < tmi:
            t = tmj
            j += sj
            tmj += tdj
        else:
            t = tmi
            i += si
            tmi += tdi
    return n, False


# ------------------------------------------------------------------------- many rays
@numba.njit(cache=True)
def _cast_kernel_serial(occ, u0, v0, ang, tmax, out):
    """The plain loop over rays (one thread); :func:`cast_rays` uses it for small batches."""
    for r in range(u0.shape[0]):
        out[r] = _cast_one(occ, u0[r], v0[r], np.cos(ang[r]), np.sin(ang[r]), tmax)


_BIG = 1e300  # "never": a crossing parameter for rays parallel to an axis (finite, unlike inf)
_BLOCK = 256  # rays per block: start-ups first (libm calls, divisions), then the traversals
_CHUNK = 8  # blocks per hand-out to a thread


@numba.njit(cache=True, inline="always")
def _start_padded(cols, u0, v0, dx, dy):
    """:func:`_dda_init` for the padded code grid (see :func:`_padded_codes`), as flat index and
    signed index steps; the same arithmetic, with the sign tests written as selects (they are
    unpredictable branches) and ``_BIG`` for "never" (rays parallel to an axis)."""
    j = np.floor(u0)
    i = np.floor(v0)
    adx = abs(dx)
    ady = abs(dy)
    nj = (j + 1.0 - u0) if dx > 0.0 else (u0 - j)
    ni = (i + 1.0 - v0) if dy > 0.0 else (v0 - i)
    tdj = 1.0 / adx if adx > 0.0 else _BIG
    tdi = 1.0 / ady if ady > 0.0 else _BIG
    tmj = nj / adx if adx > 0.0 else _BIG
    tmi = ni / ady if ady > 0.0 else _BIG
    sj = 1 if dx > 0.0 else -1
    si = cols if dy > 0.0 else -cols
    return (int(i) + 1) * cols + int(j) + 1, sj, si, tdj, tdi, tmj, tmi


@numba.njit(cache=True, inline="always")
def _walk_padded(code, idx, sj, si, tdj, tdi, tmj, tmi, tmax):
    """:func:`_cast_one`'s traversal on the padded code grid: no bounds checks (the border cells
    stop the ray); the same steps, so the same result to the last bit."""
    t = 0.0
    while True:
        c = code[idx]
        if c != 0:  # 1: occupied, 2: off the grid
            return min(t, tmax) if c == 1 else tmax
        if tmj < tmi:
            t = tmj
            idx += sj
            tmj += tdj
        else:
            t = tmi
            idx += si
            tmi += tdi
        if t >= tmax:
            return tmax


@numba.njit(cache=True)
def _cast_range(code, cols, starts, ang, x0, y0, res, tmax, out, lo, hi):
    """Rays ``lo:hi`` on the padded code grid, from world starts (m) to ranges (m). First every
    ray's start-up (cell-unit start, the checks of :func:`ray_geometry`, direction by libm,
    divisions: straight-line code the CPU overlaps across rays), then the traversals. Returns the
    number of invalid rays (non-finite, or starting off the grid; their range is NaN)."""
    m = hi - lo
    rows = code.shape[0] // cols - 2
    idx = np.empty(m, np.int64)
    sj = np.empty(m, np.int64)
    si = np.empty(m, np.int64)
    tdj = np.empty(m)
    tdi = np.empty(m)
    tmj = np.empty(m)
    tmi = np.empty(m)
    bad = 0
    for k in range(m):
        r = lo + k
        u0 = (starts[r, 0] - x0) / res
        v0 = (starts[r, 1] - y0) / res
        if not (np.isfinite(ang[r]) and 0.0 <= u0 < cols - 2 and 0.0 <= v0 < rows):  # NaN fails too
            bad += 1
            idx[k] = -1
            continue
        idx[k], sj[k], si[k], tdj[k], tdi[k], tmj[k], tmi[k] = _start_padded(cols, u0, v0, np.cos(ang[r]),
                                                                             np.sin(ang[r]))
    for k in range(m):
        if idx[k] < 0:
            out[lo + k] = np.nan
        else:
            out[lo + k] = _walk_padded(code, idx[k], sj[k], si[k], tdj[k], tdi[k], tmj[k], tmi[k], tmax) * res
    return bad


@numba.njit(cache=True, parallel=True)
def _cast_kernel(code, cols, starts, ang, x0, y0, res, tmax, out):
    """All rays, in blocks of ``_BLOCK`` over numba's threads (the caller sets the chunk size); the
    work of a block is a separate function. Returns the number of invalid rays."""
    n = ang.shape[0]
    n_blocks = (n + _BLOCK - 1) // _BLOCK
    bad = np.zeros(n_blocks, np.int64)
    for blk in numba.prange(n_blocks):
        bad[blk] = _cast_range(code, cols, starts, ang, x0, y0, res, tmax, out, blk * _BLOCK,
                               min((blk + 1) * _BLOCK, n))
    return bad.sum()


def _padded_codes(occ):
    """``occ`` with a one-cell border, flattened: 0 free, 1 occupied, 2 off the grid."""
    code = np.full((occ.shape[0] + 2, occ.shape[1] + 2), 2, np.uint8)
    code[1:-1, 1:-1] = occ
    return code.reshape(-1), code.shape[1]


#: below this many rays the serial kernels are used (thread start-up costs more than it saves)
PARALLEL_MIN_RAYS = 20_000


@numba.njit(cache=True, parallel=True)
def _count_kernel(rows, cols, u0, v0, ang, tend, counts, inside):
    dummy_c = np.empty(0, np.int32)
    dummy_m = np.empty(0, np.float32)
    for r in numba.prange(u0.shape[0]):
        n, ok = _trace_one(rows, cols, u0[r], v0[r], np.cos(ang[r]), np.sin(ang[r]), tend[r],
                           dummy_c, dummy_m, 0, False)
        counts[r] = n
        inside[r] = ok


@numba.njit(cache=True, parallel=True)
def _fill_kernel(rows, cols, u0, v0, ang, tend, ptr, cells, mid):
    for r in numba.prange(u0.shape[0]):
        _trace_one(rows, cols, u0[r], v0[r], np.cos(ang[r]), np.sin(ang[r]), tend[r],
                   cells, mid, ptr[r], True)


def _grid_args(grid):
    try:
        shape, res, origin = tuple(grid.shape), float(grid.resolution), tuple(map(float, grid.origin))
    except AttributeError as exc:
        raise TypeError("grid must have .shape, .resolution and .origin (an OccupancyGrid or GridSpec)") from exc
    if len(shape) != 2 or min(shape) < 1:
        raise ValueError(f"grid shape must be 2D and non-empty, got {shape}")
    if not (np.isfinite(res) and res > 0):
        raise ValueError(f"grid resolution must be a positive number of metres, got {res!r}")
    return shape, res, origin


def ray_geometry(grid, starts, angles):
    """Validate ray starts (R, 2) in metres and world angles (R,); return cell-unit starts.

    Raises ``ValueError`` for wrong shapes, non-finite values or starts off the grid.
    """
    shape, res, origin = _grid_args(grid)
    starts = np.asarray(starts, dtype=np.float64)
    angles = np.asarray(angles, dtype=np.float64)
    if starts.ndim != 2 or starts.shape[1] != 2:
        raise ValueError(f"starts must have shape (R, 2), got {starts.shape}")
    if angles.shape != (starts.shape[0],):
        raise ValueError(f"angles must have shape ({starts.shape[0]},), got {angles.shape}")
    if not (np.isfinite(starts).all() and np.isfinite(angles).all()):
        raise ValueError("starts and angles must be finite (found NaN or inf)")
    u0 = (starts[:, 0] - origin[0]) / res
    v0 = (starts[:, 1] - origin[1]) / res
    off = (u0 < 0) | (u0 >= shape[1]) | (v0 < 0) | (v0 >= shape[0])
    if off.any():
        k = int(np.flatnonzero(off)[0])
        raise ValueError(f"{int(off.sum())} ray start(s) lie off the map, e.g. #{k} at {tuple(starts[k])}; "
                         f"the grid covers x in [{origin[0]}, {origin[0] + shape[1] * res}], "
                         f"y in [{origin[1]}, {origin[1] + shape[0] * res}]")
    return np.ascontiguousarray(u0), np.ascontiguousarray(v0), np.ascontiguousarray(angles), shape, res


def cast_rays(grid, starts, angles, max_range: float) -> np.ndarray:
    """Range (m) from each start along each world angle to the first occupied cell of
    ``grid.occupied``; ``max_range`` where there is none within range (or the ray leaves the grid).

    The laser of the simulator (§2.7); exact DDA traversal in numba. Batches of at least
    ``PARALLEL_MIN_RAYS`` rays run in parallel over rays (numba's threads), with the checks of
    :func:`ray_geometry` inside the kernel, on a copy of the grid with a border that spares the
    bounds checks; both paths give the same numbers to the last bit.
    """
    occ = np.asarray(getattr(grid, "occupied", None))
    if occ.ndim != 2 or occ.dtype != bool:
        raise TypeError("grid.occupied must be a 2D bool array")
    if not (np.isfinite(max_range) and max_range > 0):
        raise ValueError(f"max_range must be a positive number of metres, got {max_range!r}")
    starts = np.asarray(starts, dtype=np.float64)
    angles = np.asarray(angles, dtype=np.float64)
    if starts.ndim == 2 and starts.shape[1] == 2 and angles.shape == (starts.shape[0],) \
            and starts.shape[0] >= PARALLEL_MIN_RAYS:
        shape, res, origin = _grid_args(grid)
        code, cols = _padded_codes(occ)
        out = np.empty(starts.shape[0], dtype=np.float64)
        # blocks are handed out a few at a time (dynamic scheduling): on a shared machine one
        # thread may get less of its core than the other
        old = numba.set_parallel_chunksize(_CHUNK)
        try:
            bad = _cast_kernel(code, cols, np.ascontiguousarray(starts), np.ascontiguousarray(angles), origin[0],
                               origin[1], res, float(max_range) / res, out)
        finally:
            numba.set_parallel_chunksize(old)
        if bad:
            ray_geometry(grid, starts, angles)  # raises the detailed error
            raise ValueError(f"{bad} ray(s) start off the map or are not finite")
        return out
    u0, v0, ang, _, res = ray_geometry(grid, starts, angles)
    out = np.empty(u0.shape[0], dtype=np.float64)
    _cast_kernel_serial(np.ascontiguousarray(occ), u0, v0, ang, float(max_range) / res, out)
    return out * res


def trace_rays(grid, starts, angles, lengths):
    """Cells passed by each ray of length ``lengths`` (m), in order from the start, eq (2.12).

    Returns ``(ptr, cells, mid, inside)``: ray ``r`` visits flat cells ``cells[ptr[r]:ptr[r+1]]``
    (``i * cols + j``), ``mid`` is the distance (m) from the start to the middle of the ray's segment in
    each cell, and ``inside[r]`` tells whether the end point lies on the grid (the last listed cell
    holds it); rays leaving the grid stop at the border.
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    u0, v0, ang, shape, res = ray_geometry(grid, starts, angles)
    if lengths.shape != u0.shape:
        raise ValueError(f"lengths must have shape {u0.shape}, got {lengths.shape}")
    if not np.isfinite(lengths).all() or (lengths < 0).any():
        raise ValueError("lengths must be finite and >= 0 (found NaN, inf or a negative range)")
    tend = np.ascontiguousarray(lengths / res)
    counts = np.empty(u0.shape[0], np.int64)
    inside = np.empty(u0.shape[0], np.bool_)
    _count_kernel(shape[0], shape[1], u0, v0, ang, tend, counts, inside)
    ptr = np.zeros(u0.shape[0] + 1, np.int64)
    np.cumsum(counts, out=ptr[1:])
    cells = np.empty(ptr[-1], np.int32)
    mid = np.empty(ptr[-1], np.float32)
    _fill_kernel(shape[0], shape[1], u0, v0, ang, tend, ptr, cells, mid)
    mid *= np.float32(res)
    return ptr, cells, mid, inside


# ------------------------------------------------------------------------- numpy references
def trace_ray_reference(grid, start, angle, length) -> np.ndarray:
    """Reference for one ray, in plain numpy: every parameter where the ray crosses a grid line,
    sorted; one sample at the middle of each piece between crossings; the distinct cells of those
    samples, in order (stops at the grid border)."""
    shape, res, origin = _grid_args(grid)
    u0, v0 = (start[0] - origin[0]) / res, (start[1] - origin[1]) / res
    dx, dy, tend = np.cos(angle), np.sin(angle), length / res
    ts = [np.array([0.0, tend])]
    for p0, d in ((u0, dx), (v0, dy)):
        if d != 0:
            lines = np.arange(np.floor(min(p0, p0 + d * tend)), np.ceil(max(p0, p0 + d * tend)) + 1)
            ts.append((lines - p0) / d)
    t = np.unique(np.concatenate(ts))
    t = t[(t >= 0) & (t <= tend)]
    mids = 0.5 * (t[1:] + t[:-1]) if t.size > 1 else t[:1]
    mids = mids[np.diff(t) > 1e-12] if t.size > 1 else mids
    j = np.floor(u0 + mids * dx).astype(np.int64)
    i = np.floor(v0 + mids * dy).astype(np.int64)
    ok = (i >= 0) & (i < shape[0]) & (j >= 0) & (j < shape[1])
    if not ok.all():
        stop = int(np.argmin(ok))
        i, j = i[:stop], j[:stop]
    flat = i * shape[1] + j
    keep = np.ones(flat.shape, bool)
    keep[1:] = flat[1:] != flat[:-1]
    return flat[keep]


def cast_rays_reference(grid, starts, angles, max_range: float, step: float = 1e-3) -> np.ndarray:
    """Reference laser: march every ray in steps of ``step`` cells; first occupied sample."""
    shape, res, origin = _grid_args(grid)
    t = np.arange(0.0, max_range / res, step)
    starts = np.asarray(starts, float)
    u = (starts[:, :1] - origin[0]) / res + t[None] * np.cos(angles)[:, None]
    v = (starts[:, 1:] - origin[1]) / res + t[None] * np.sin(angles)[:, None]
    j, i = np.floor(u).astype(int), np.floor(v).astype(int)
    inside = (i >= 0) & (i < shape[0]) & (j >= 0) & (j < shape[1])
    hit = np.zeros(i.shape, bool)
    hit[inside] = grid.occupied[i[inside], j[inside]]
    first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
    # the sample stands for the interval ending at it: the entry point is at most one step earlier
    return np.where(first >= 0, t[np.maximum(first, 0)] * res, max_range)
