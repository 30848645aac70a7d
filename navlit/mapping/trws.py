"""Sequential tree-reweighted message passing (TRW-S) on the ray factor graph, with its dual bound.

§2.8 names TRW-S {cite}`kolmogorov2006convergent` as the way past DD's step size and BP's lack of
a bound. Kolmogorov's TRW-S is for pairwise models; for higher-order factors its generalisation
is SRMP (sequential reweighted message passing, Kolmogorov 2015, "A new look at reweighted
message passing", TPAMI 37(5)). We implement that scheme for the first-hit ray factors of
:mod:`navlit.mapping.factors`.

Why TRW-S and not smoothed (Nesterov-accelerated) DD: TRW-S needs only min-marginals of a ray
factor given unary terms, which the pattern method of §2.6.4 gives in ``O(|n(f)|)`` (the
max-product kernel of :mod:`navlit.mapping.factors`); it has no step size and no temperature to
tune, and its dual bound never decreases. Smoothed DD needs a temperature small against the
PCSM's energy gaps (100 nats), hence a gradient step of about ``T / |n(f)|`` and thousands of
full passes; on 6.5 million edges a pass costs about a second.

Dual (a reparametrisation of eq 2.15). Every edge ``e = (f, i)`` holds ``a[e]``, a unary term
``a[e] x_i`` added to factor ``f``; every cell holds ``b[i] x_i``, with ``b[i] = -sum_f a[f, i]``
at all times, so ``sum_f [theta_f(x_f) + sum_i a[f, i] x_i] + sum_i b[i] x_i = E(x)`` for every map.
Hence, for every ``x``,

``Phi(a) = sum_f min_{x_f} (theta_f(x_f) + sum_{i in n(f)} a[f, i] x_i) + sum_i min(0, b[i]) <= E(x)``,

the dual bound, computed with the slave kernel of dual decomposition (eq 2.25).

Passes. Cells are visited in raster order, then in reverse, alternately. At cell ``i``:

1. *collect*: for every factor ``f`` of ``i``, move the min-marginal difference of
   ``f``'s reparametrised energy at ``i``, ``mu = min_{x_i = 1} - min_{x_i = 0}``, from the factor
   to the cell (``a[f, i] -= mu``, ``b[i] += mu``); ``b[i]`` is then the cell's belief
   (``x_i = [b[i] < 0]`` is its rounded label);
2. *distribute*: give each factor of ``i`` that has a cell still to come in this pass the share
   ``omega_i b[i]`` (``a[f, i] += omega_i b[i]``, ``b[i] -= omega_i b[i]``), with
   ``omega_i = 1 / max(n_in, n_out)``: ``n_in`` the factors of ``i`` with an earlier cell,
   ``n_out`` those with a later one (TRW-S's weights ``gamma = 1 / max(n_in, n_out)``).

Both steps never lower ``Phi``: so the bound is non-decreasing pass after pass (the tests check
it, and that it stays below the minimum energy found by brute force). A factor whose first cell
(in the pass order) is ``i`` has not changed since ``i`` collected from it at the end of the
previous pass, so it is skipped. Each collection scans its factor: a pass costs
``O(sum_f |n(f)|^2)``, about 25 times a BP sweep's ``O(|E|)`` on these rays.

Primal maps: the beliefs rounded (``x_i = [b_i < 0]``), optionally polished by ICM
(:func:`navlit.mapping.local.local_search`, exact single-flip descent on eq 2.15) inside the
timed loop (``icm=True``). ``trws_reference`` is the same schedule in plain numpy, with
min-marginals from the literal pattern method (:func:`navlit.mapping.factors.pattern_slave_reference`).
"""

from __future__ import annotations

import numba
import numpy as np

from .factors import _mp_factor, _slave_factor, energy, factor_tables, gsm_patterns, pattern_slave_reference
from .graph import check_graph
from .local import LocalSearch
from .result import CpuClock, MapResult

__all__ = ["trws", "trws_reference", "trws_weights", "INITS"]

INITS = ("split", "zero")


# ----------------------------------------------------------------------------- kernels
@numba.njit(cache=True)
def _mm_at(a, thf, thn, s, n, k):
    """Min-marginal difference ``min_{x: x_k = 1} - min_{x: x_k = 0}`` of one first-hit factor's
    reparametrised energy ``theta_f(x) + sum_j a_j x_j`` (factor cells ``s .. s+n-1``), in O(n).

    With ``c_j = min(0, a_j)`` (a free node takes its better label), ``C_m = sum_{j>m} c_j`` and
    ``G_m = theta_m + a_m + C_m`` (pattern R_m of eq 2.30 at its best, §2.6.4):
    ``min_{x_k = 1} = min(min_{m<k} G_m - c_k + a_k, G_k)`` and
    ``min_{x_k = 0} = min(min_{m<k} G_m - c_k, min_{m>k} G_m, theta_none)``.
    """
    c = 0.0
    after = thn
    before = np.inf
    gk = 0.0
    for m in range(n - 1, -1, -1):
        am = a[s + m]
        g = thf[s + m] + am + c
        if m > k:
            after = min(after, g)
        elif m == k:
            gk = g
        else:
            before = min(before, g)
        c += min(0.0, am)
    ak = a[s + k]
    ck = min(0.0, ak)
    m1 = min(before - ck + ak, gk)
    m0 = min(before - ck, after)
    return m1 - m0


@numba.njit(cache=True)
def _trws_pass(order, cell_ptr, cell_edges, edge_factor, ptr, thf, thn, a, b, first_cell, last_cell, omega,
               skip_first, belief):
    """One TRW-S pass over the cells in ``order`` (collect, then distribute; see the module doc).
    ``first_cell`` / ``last_cell``: each factor's first and last cell in this pass's order;
    ``skip_first``: skip collecting at a factor's first cell (true after the first pass)."""
    for idx in range(order.shape[0]):
        i = order[idx]
        e0 = cell_ptr[i]
        e1 = cell_ptr[i + 1]
        if e0 == e1:
            continue
        bi = b[i]
        for t in range(e0, e1):
            e = cell_edges[t]
            f = edge_factor[e]
            s = ptr[f]
            n = ptr[f + 1] - s
            if skip_first and n > 1 and first_cell[f] == i:
                continue
            mu = _mm_at(a, thf, thn[f], s, n, e - s)
            a[e] -= mu
            bi += mu
        belief[i] = bi
        w = omega[i] * bi
        if w != 0.0:
            for t in range(e0, e1):
                e = cell_edges[t]
                f = edge_factor[e]
                if last_cell[f] != i:
                    a[e] += w
                    bi -= w
        b[i] = bi


@numba.njit(cache=True)
def _split_init(ptr, thf, thn, a, maxlen):
    """Start point: each factor's min-marginal differences at ``a = 0`` (eq 2.22 with zero incoming
    messages), split evenly among its cells: ``a[f, k] = -mu_k / |n(f)|``."""
    out = np.empty(maxlen)
    g = np.empty(maxlen)
    cgt = np.empty(maxlen)
    pm = np.empty(maxlen)
    zero = np.zeros(maxlen)
    for f in range(ptr.shape[0] - 1):
        s = ptr[f]
        n = ptr[f + 1] - s
        _mp_factor(zero[:n], thf[s:s + n], thn[f], n, out, g, cgt, pm)
        for k in range(n):
            a[s + k] = -out[k] / n


@numba.njit(cache=True)
def _dual_value(ptr, thf, thn, a, b, xbuf):
    """``Phi(a)`` (module doc): every factor's slave minimum (eq 2.25) plus ``sum_i min(0, b_i)``."""
    total = 0.0
    for f in range(ptr.shape[0] - 1):
        s = ptr[f]
        n = ptr[f + 1] - s
        total += _slave_factor(a[s:s + n], thf[s:s + n], thn[f], n, xbuf)
    for i in range(b.shape[0]):
        total += min(0.0, b[i])
    return total


# ----------------------------------------------------------------------------- set-up
def trws_weights(graph):
    """Each factor's first and last cell in raster order, ``(first, last)`` (F,), and each cell's
    TRW-S weight ``omega_i = 1 / max(n_in, n_out)`` (N,; 0 for cells with no factor of 2+ cells).

    ``n_in`` counts the factors of cell ``i`` that have a cell before ``i`` (in raster order),
    ``n_out`` those with a cell after it; the backward pass swaps them, and the weight with them.
    """
    graph = check_graph(graph)
    ptr, cells = graph.factor_ptr, graph.cell_index.astype(np.int64)
    first = np.minimum.reduceat(cells, ptr[:-1])
    last = np.maximum.reduceat(cells, ptr[:-1])
    f_of = graph.edge_factor
    n_in = np.bincount(cells, weights=(cells != first[f_of]), minlength=graph.n_cells)
    n_out = np.bincount(cells, weights=(cells != last[f_of]), minlength=graph.n_cells)
    m = np.maximum(n_in, n_out)
    omega = np.divide(1.0, m, out=np.zeros(graph.n_cells), where=m > 0)
    return first.astype(np.int64), last.astype(np.int64), omega


def _check(graph, model, max_iters, cpu_budget_s, tol):
    graph = check_graph(graph)
    if not isinstance(max_iters, (int, np.integer)) or isinstance(max_iters, bool) or max_iters < 1:
        raise ValueError(f"max_iters must be an integer >= 1, got {max_iters!r}")
    if cpu_budget_s is not None and not (np.isfinite(cpu_budget_s) and cpu_budget_s > 0):
        raise ValueError(f"cpu_budget_s must be > 0 seconds, got {cpu_budget_s!r}")
    if not (np.isfinite(tol) and tol >= 0):
        raise ValueError(f"tol must be a finite number >= 0, got {tol!r}")
    return graph, factor_tables(graph, model)


# ----------------------------------------------------------------------------- public
def trws(graph, model, *, max_iters: int = 100, cpu_budget_s: float | None = None, icm: bool = False,
         init: str = "split", tol: float = 1e-9, name: str | None = None) -> MapResult:
    """TRW-S (SRMP form) on the ray factor graph: MAP maps with a non-decreasing dual bound.

    Parameters
    ----------
    graph : RayFactorGraph
        The factor graph of eq (2.12).
    model : PiecewiseConstant, Gaussian or FactorTables
        The sensor model (eq 2.27 or 2.28).
    max_iters : int
        Most passes (a forward or a backward sweep over the cells each).
    cpu_budget_s : float, optional
        Stop after this many CPU seconds of the algorithm.
    icm : bool
        Polish every rounded map by ICM (exact single-flip descent on eq 2.15), in the timed loop.
    init : {"split", "zero"}
        Start point: ``"zero"`` (``a = 0``) or ``"split"`` (each factor's min-marginals at
        ``a = 0`` split evenly among its cells; its bound climbs faster, see the module doc).
    tol : float
        Stop when a pass raises the bound by at most ``tol`` times its magnitude, or when the
        best energy is within that of the bound (the map is then optimal).
    name : str, optional
        Label of the result.

    Returns
    -------
    MapResult
        The best map found; the trace has, after every pass, ``cpu_s``, ``energy`` (the map of
        that pass: rounded, or rounded + ICM), ``rounded_energy``, ``best_energy`` and ``dual``
        (the bound ``Phi``: ``dual <= E(x)`` for every map ``x``). ``info`` holds ``best_dual``,
        ``gap`` (best energy minus best dual), ``iterations`` (passes) and ``beliefs``.

    Examples
    --------
    Two rays that disagree about cell 2 (the first ends there, the second passes it): the bound
    meets the best map's energy, which certifies that map optimal.

    >>> from navlit import mapping
    >>> from navlit.mapping.trws import trws
    >>> g = mapping.graph_from_cell_lists([[0, 1, 2], [2, 3]], (1, 4))
    >>> res = trws(g, mapping.PiecewiseConstant())
    >>> res.info["best_dual"], res.best_energy, res.x.astype(int).tolist()
    (900.0, 900.0, [[0, 0, 0, 1]])

    Used in §2.8, the Fig 2.3 counterpart (book/mapping/experiments).
    """
    graph, tables = _check(graph, model, max_iters, cpu_budget_s, tol)
    if init not in INITS:
        raise ValueError(f"init must be one of {INITS}, got {init!r}")
    ptr, thf, thn = graph.factor_ptr, tables.theta_first, tables.theta_none
    first, last, omega = trws_weights(graph)
    fwd = np.arange(graph.n_cells, dtype=np.int64)
    bwd = fwd[::-1].copy()
    a = np.zeros(graph.n_edges)
    if init == "split":
        _split_init(ptr, thf, thn, a, int(graph.factor_sizes.max()))
    b = -np.bincount(graph.cell_index, weights=a, minlength=graph.n_cells)
    belief = np.zeros(graph.n_cells)
    xbuf = np.empty(int(graph.factor_sizes.max()), np.uint8)
    ls = LocalSearch(graph, tables) if icm else None
    clock = CpuClock()
    trace = {"cpu_s": [], "energy": [], "rounded_energy": [], "best_energy": [], "dual": []}
    best_e, best_x, best_dual = np.inf, None, -np.inf
    for t in range(int(max_iters)):
        with clock:
            if t % 2 == 0:
                _trws_pass(fwd, graph.cell_ptr, graph.cell_edges, graph.edge_factor, ptr, thf, thn, a, b, first,
                           last, omega, t > 0, belief)
            else:
                _trws_pass(bwd, graph.cell_ptr, graph.cell_edges, graph.edge_factor, ptr, thf, thn, a, b, last,
                           first, omega, True, belief)
            dual = _dual_value(ptr, thf, thn, a, b, xbuf)
            x = (belief < 0).astype(np.uint8)
            if ls is not None:
                x_r = x.copy()
                e_now, _, _ = ls(x)
        e_round = energy(graph, tables, x_r if ls is not None else x)
        if ls is None:
            e_now = e_round
        if e_now < best_e:
            best_e, best_x = e_now, x.copy()
        prev_dual = best_dual
        best_dual = max(best_dual, dual)
        for k, v in (("cpu_s", clock.total), ("energy", e_now), ("rounded_energy", e_round),
                     ("best_energy", best_e), ("dual", dual)):
            trace[k].append(float(v))
        scale = tol * max(1.0, abs(best_dual))
        if best_e - best_dual <= scale or (t >= 2 and best_dual - prev_dual <= scale):
            break
        if cpu_budget_s is not None and clock.total >= cpu_budget_s:
            break
    label = name or ("TRW-S + ICM" if icm else "TRW-S")
    return MapResult(label, best_x.astype(bool).reshape(graph.shape), {k: np.asarray(v) for k, v in trace.items()},
                     None, {"iterations": len(trace["cpu_s"]), "best_dual": float(best_dual),
                            "gap": float(best_e - best_dual), "icm": bool(icm),
                            "beliefs": belief.reshape(graph.shape).copy()})


def _mm_reference(a_f, theta_first, theta_none, k):
    """The min-marginal difference at position ``k`` by the literal pattern method of §2.6.4."""
    pats, log_psi_min = gsm_patterns(theta_first, theta_none)
    big = 1e12
    m = []
    for label in (0, 1):
        u0, u1 = np.zeros(a_f.size), a_f.astype(float).copy()
        if label == 0:
            u1[k] = big
        else:
            u0[k] = big
        m.append(pattern_slave_reference(u0, u1, pats, -log_psi_min, otherwise="all_free"))
    return m[1] - m[0]


def trws_reference(graph, model, n_passes: int = 4, init: str = "split"):
    """:func:`trws`'s passes in plain numpy (small graphs only): returns ``(a, b, duals, beliefs)``
    after ``n_passes`` passes, ``duals`` the bound after each."""
    graph = check_graph(graph)
    t = factor_tables(graph, model)
    ptr, cells = graph.factor_ptr, graph.cell_index.astype(np.int64)
    first, last, omega = trws_weights(graph)
    a = np.zeros(graph.n_edges)
    if init == "split":
        for f in range(graph.n_factors):
            s, n = int(ptr[f]), int(ptr[f + 1] - ptr[f])
            for k in range(n):
                a[s + k] = -_mm_reference(np.zeros(n), t.theta_first[s:s + n], t.theta_none[f], k) / n
    b = -np.bincount(cells, weights=a, minlength=graph.n_cells)
    belief = np.zeros(graph.n_cells)
    duals = []
    for p in range(int(n_passes)):
        order = np.arange(graph.n_cells) if p % 2 == 0 else np.arange(graph.n_cells)[::-1]
        fc, lc = (first, last) if p % 2 == 0 else (last, first)
        for i in order:
            edges = np.flatnonzero(cells == i)
            if edges.size == 0:
                continue
            for e in edges:
                f = int(graph.edge_factor[e])
                s, n = int(ptr[f]), int(ptr[f + 1] - ptr[f])
                if p > 0 and n > 1 and fc[f] == i:
                    continue
                mu = _mm_reference(a[s:s + n], t.theta_first[s:s + n], t.theta_none[f], int(e - s))
                a[e] -= mu
                b[i] += mu
            belief[i] = b[i]
            w = omega[i] * b[i]
            for e in edges:
                if lc[int(graph.edge_factor[e])] != i:
                    a[e] += w
                    b[i] -= w
        dual = 0.0
        for f in range(graph.n_factors):
            s, n = int(ptr[f]), int(ptr[f + 1] - ptr[f])
            pats, lpm = gsm_patterns(t.theta_first[s:s + n], t.theta_none[f])
            dual += pattern_slave_reference(np.zeros(n), a[s:s + n], pats, -lpm, otherwise="all_free")
        duals.append(dual + np.minimum(0.0, b).sum())
    return a, b, np.array(duals), belief
