"""Chapter 2: dual decomposition against the LP it solves, the ICM primal heuristic, the fused BP
kernels. Brute force and an explicit local-polytope LP on small graphs are the references."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog

from navlit.mapping import bp, dd, factors as F, graph as G, local, lp
from navlit.mapping.factors import FactorTables


def all_maps(n):
    return ((np.arange(2 ** n)[:, None] >> np.arange(n)[None, :]) & 1).astype(bool)


def random_loopy(rng, n_cells=10, n_factors=9, max_len=4, scale=5.0, shape=(2, 5)):
    lists = [list(rng.choice(n_cells, size=int(rng.integers(2, max_len + 1)), replace=False)) for _ in range(n_factors)]
    g = G.graph_from_cell_lists(lists, shape)
    return g, FactorTables(rng.uniform(0, scale, g.n_edges), rng.uniform(0, scale, g.n_factors), None)


def min_energy(g, t):
    return min(F.energy(g, t, x) for x in all_maps(g.n_cells))


def enumerated_lp(g, t):
    """The local polytope LP written out: a distribution over all 2^|n(f)| configurations of every
    factor, its cell marginals tied to shared cell variables mu_i."""
    obs = np.flatnonzero(g.degree > 0)
    col = {int(c): k for k, c in enumerate(obs)}
    cost, rows, cols, vals, b = [np.zeros(obs.size)], [], [], [], []
    off, r = obs.size, 0
    for f in range(g.n_factors):
        cs = g.factor_cells(f)
        X = all_maps(cs.size)
        first = np.where(X.any(1), X.argmax(1), cs.size)
        cost.append(np.r_[t.theta_first[g.factor_ptr[f]:g.factor_ptr[f + 1]], t.theta_none[f]][first])
        rows += [r] * len(X)
        cols += list(range(off, off + len(X)))
        vals += [1.0] * len(X)
        b.append(1.0)
        r += 1
        for j, cell in enumerate(cs):
            idx = np.flatnonzero(X[:, j])
            rows += [r] * (idx.size + 1)
            cols += list(off + idx) + [col[int(cell)]]
            vals += [1.0] * idx.size + [-1.0]
            b.append(0.0)
            r += 1
        off += len(X)
    A = sp.csr_matrix((vals, (rows, cols)), shape=(r, off))
    return linprog(np.concatenate(cost), A_eq=A, b_eq=b, bounds=(0, 1), method="highs").fun


# --------------------------------------------------------------------------- the LP and the MAP


def test_compact_lp_is_the_local_polytope_and_the_milp_is_the_map():
    rng = np.random.default_rng(5)
    for _ in range(6):
        g, t = random_loopy(rng)
        relax = lp.local_polytope_lp(g, t)
        exact = lp.local_polytope_lp(g, t, integral=True)
        assert relax.optimal and exact.optimal
        assert relax.value == pytest.approx(enumerated_lp(g, t), abs=1e-7)
        e_min = min_energy(g, t)
        assert exact.value == pytest.approx(e_min, abs=1e-7)
        x = exact.marginals > 0.5
        assert F.energy(g, t, x) == pytest.approx(e_min, abs=1e-7)  # the MILP's map attains it
        assert relax.value <= e_min + 1e-7


def test_dd_dual_climbs_to_the_lp_and_closes_the_gap_where_the_lp_is_tight():
    """Every dual value is <= the LP optimum (= the best dual); with diminishing steps DD gets
    within 0.5% of it; where the LP is tight (LP = min energy) DD proves the optimum."""
    rng = np.random.default_rng(5)
    tight = loose = 0
    for _ in range(8):
        g, t = random_loopy(rng)
        v_lp = lp.local_polytope_lp(g, t).value
        e_min = min_energy(g, t)
        res = dd.dual_decomposition(g, t, step="sqrt", alpha=2.0, max_iters=3000)
        assert (res.trace["dual"] <= v_lp + 1e-9).all()
        assert res.info["best_dual"] >= v_lp - 5e-3 * v_lp
        if v_lp >= e_min - 1e-9:
            tight += 1
            assert res.best_energy == pytest.approx(e_min, abs=1e-9)
            assert res.info["gap"] <= 5e-3 * e_min
            assert dd.dual_decomposition(g, t, step="polyak", max_iters=3000).info["gap"] <= 1e-6  # closes
        else:
            loose += 1
            assert res.info["gap"] >= e_min - v_lp - 1e-9  # no dual can certify past the LP
    assert tight and loose  # both cases were exercised


def test_improved_dd_keeps_the_bound_and_finds_the_map():
    rng = np.random.default_rng(5)
    for _ in range(6):
        g, t = random_loopy(rng)
        e_min = min_energy(g, t)
        res = dd.dual_decomposition(g, t, step="polyak", local_search=True, ls_share=1.0, max_iters=300)
        assert (res.trace["dual"] <= e_min + 1e-9).all()
        assert res.best_energy == pytest.approx(F.energy(g, t, res.x), abs=1e-9)
        plain = dd.dual_decomposition(g, t, step="polyak", max_iters=300)
        assert res.best_energy <= plain.best_energy + 1e-9
    assert res.best_energy == pytest.approx(e_min, abs=1e-9)


# --------------------------------------------------------------------------- ICM


def test_local_search_equals_its_reference_and_stops_at_a_local_minimum():
    rng = np.random.default_rng(0)
    for trial in range(15):
        g, t = random_loopy(rng, n_cells=12, n_factors=10, max_len=5, shape=(3, 4))
        x0 = rng.random(12) < 0.5
        cells = None if trial % 3 else rng.choice(12, size=4, replace=False)
        a, ea = local.local_search(g, t, x0, cells=cells)
        b, eb = local.local_search_reference(g, t, x0, cells=cells)
        assert (a == b).all() and ea == pytest.approx(eb, abs=1e-9)
        assert ea == pytest.approx(F.energy(g, t, a), abs=1e-9) and ea <= F.energy(g, t, x0) + 1e-12
        if cells is None:  # no single flip of an observed cell lowers the energy
            for i in np.flatnonzero(g.degree > 0):
                y = a.ravel().copy()
                y[i] ^= True
                assert F.energy(g, t, y) >= ea - 1e-9


def test_icm_baseline_and_bad_input():
    g = G.graph_from_cell_lists([[0, 1, 2], [0, 1], [2, 3]], (1, 4))
    m = F.PiecewiseConstant()
    res = local.icm(g, m)
    assert res.final_energy == F.energy(g, m, res.x) < F.energy(g, m, np.zeros(4, bool))
    with pytest.raises(ValueError, match="cells"):
        local.local_search(g, m, np.zeros(4, bool), cells=[7])
    with pytest.raises(ValueError, match="shape"):
        local.local_search(g, m, np.zeros(5, bool))
    with pytest.raises(ValueError, match="ls_share"):
        dd.dual_decomposition(g, m, local_search=True, ls_share=0.0)
    with pytest.raises(ValueError, match="time_limit"):
        lp.local_polytope_lp(g, m, time_limit=-1.0)


# --------------------------------------------------------------------------- fused BP kernels


@pytest.mark.parametrize("schedule,parallel", [("flooding", False), ("flooding", True), ("sequential", False),
                                               ("residual", False), ("random", False)])
def test_fused_pcsm_sweeps_equal_the_generic_path(schedule, parallel):
    rng = np.random.default_rng(1)
    lists = [list(rng.choice(30, size=int(rng.integers(1, 8)), replace=False)) for _ in range(40)]
    g = G.graph_from_cell_lists(lists, (5, 6), hit=rng.random(40) < 0.7)
    for model in (F.PiecewiseConstant(), F.PiecewiseConstant(0.0, 2.0, 3.0)):
        t = F.factor_tables(g, model)
        out = []
        for fused in (True, False):
            st, r = bp.BPState(g, "sum"), np.random.default_rng(0)
            for _ in range(6):
                res = bp.bp_sweep(g, t, st, "sum", schedule, r, 0.3 if schedule == "flooding" else 0.0, 1e-3,
                                  parallel, fused)
            out.append((st.L.copy(), st.nu.copy(), res))
        np.testing.assert_array_equal(out[0][0], out[1][0])
        np.testing.assert_array_equal(out[0][1], out[1][1])
        assert out[0][2] == out[1][2]
