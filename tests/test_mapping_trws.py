"""Chapter 2, §2.8: TRW-S (SRMP form) on ray factors — its dual bound against brute force and the
local-polytope LP, monotonicity, the kernel against the numpy reference, determinism, bad input."""

import numpy as np
import pytest

from navlit import mapping
from navlit.mapping import factors as F, graph as G, lp, trws as T
from navlit.mapping.factors import FactorTables


def all_maps(n):
    return ((np.arange(2 ** n)[:, None] >> np.arange(n)[None, :]) & 1).astype(bool)


def min_energy(g, t):
    """The minimum of eq (2.15) over all 2^N maps (vectorised over the maps, one factor at a time)."""
    t = F.factor_tables(g, t)
    X = all_maps(g.n_cells)
    total = np.zeros(len(X))
    for f in range(g.n_factors):
        s, e = g.factor_ptr[f], g.factor_ptr[f + 1]
        occ = X[:, g.cell_index[s:e]]
        first = np.where(occ.any(1), occ.argmax(1), e - s)
        total += np.r_[t.theta_first[s:e], t.theta_none[f]][first]
    return float(total.min())


def random_graph(seed, shape=(3, 4), n_factors=8, max_len=5):
    rng = np.random.default_rng(seed)
    n = shape[0] * shape[1]
    lists = [list(rng.choice(n, size=int(rng.integers(1, max_len + 1)), replace=False)) for _ in range(n_factors)]
    return G.graph_from_cell_lists(lists, shape, hit=rng.random(n_factors) < 0.8)


def random_tables(g, seed, scale=5.0):
    rng = np.random.default_rng(seed)
    return FactorTables(rng.uniform(0, scale, g.n_edges), rng.uniform(0, scale, g.n_factors), None)


MODELS = (mapping.PiecewiseConstant(), mapping.PiecewiseConstant(0.0, 3.0, 5.0))


# --------------------------------------------------------------------------- the min-marginal kernel
def test_min_marginal_kernel_equals_brute_force_and_the_pattern_reference():
    rng = np.random.default_rng(0)
    for _ in range(300):
        n = int(rng.integers(1, 8))
        a, thf, thn = rng.normal(0, 3, n), rng.normal(0, 3, n), float(rng.normal())
        k = int(rng.integers(n))
        brute = F.brute_force_messages(a, thf, thn, kind="max")[k] + a[k]  # the message plus its own term
        assert T._mm_at(a, thf, thn, 0, n, k) == pytest.approx(brute, abs=1e-9)
        assert T._mm_reference(a, thf, thn, k) == pytest.approx(brute, abs=1e-6)


# --------------------------------------------------------------------------- the bound
@pytest.mark.parametrize("init", T.INITS)
def test_bound_below_min_energy_below_decoded_energy_and_non_decreasing(init):
    for seed in range(8):
        g = random_graph(seed)
        for model in MODELS + (random_tables(g, seed),):
            best = min_energy(g, model)
            r = T.trws(g, model, max_iters=16, tol=0.0, init=init)
            dual = r.trace["dual"]
            assert (dual <= best + 1e-9).all()
            assert (r.trace["rounded_energy"] >= best - 1e-9).all()
            assert (np.diff(dual) >= -1e-9).all()  # the bound never decreases
            assert r.info["gap"] >= -1e-9
            assert F.energy(g, model, r.x) == pytest.approx(r.best_energy)


def test_bound_stays_below_the_local_polytope_lp_and_approaches_it():
    for seed in range(4):
        g = random_graph(seed, n_factors=10)
        t = random_tables(g, seed)
        relax = lp.local_polytope_lp(g, t).value
        r = T.trws(g, t, max_iters=400, tol=1e-13)
        assert r.info["best_dual"] <= relax + 1e-7
        assert r.info["best_dual"] >= relax - 0.1 * max(1.0, abs(relax))  # TRW-S may stop short of it


def test_exact_on_an_acyclic_factor_graph():
    """A chain of rays sharing one cell each: the local polytope is tight, and TRW-S's bound meets
    the minimum energy, which its map attains."""
    g = G.graph_from_cell_lists([[0, 1, 2], [2, 3, 4], [4, 5], [5, 6, 7]], (2, 4))
    for seed in range(6):
        t = random_tables(g, seed)
        best = min_energy(g, t)
        r = T.trws(g, t, max_iters=200, tol=1e-12)
        assert r.info["best_dual"] == pytest.approx(best, abs=1e-6)
        assert r.best_energy == pytest.approx(best)


def test_icm_polish_never_worse_than_rounding():
    g = random_graph(3, n_factors=12)
    r = T.trws(g, MODELS[0], max_iters=6, icm=True, tol=0.0)
    assert (r.trace["energy"] <= r.trace["rounded_energy"] + 1e-9).all()
    assert (r.trace["dual"] <= min_energy(g, MODELS[0]) + 1e-9).all()


# --------------------------------------------------------------------------- kernel = reference
@pytest.mark.parametrize("init", T.INITS)
def test_kernel_equals_numpy_reference(init):
    for seed in range(4):
        g = random_graph(seed)
        t = random_tables(g, seed + 10)
        r = T.trws(g, t, max_iters=6, tol=0.0, init=init)
        a, b, duals, belief = T.trws_reference(g, t, n_passes=r.info["iterations"], init=init)
        np.testing.assert_allclose(r.trace["dual"], duals, rtol=1e-9, atol=1e-7)
        np.testing.assert_allclose(r.info["beliefs"].ravel(), belief, rtol=1e-9, atol=1e-7)
        # the reparametrisation stays one: b = -sum_f a[f, i]
        np.testing.assert_allclose(b, -np.bincount(g.cell_index, weights=a, minlength=g.n_cells), atol=1e-9)


def test_weights_are_trws_weights():
    g = G.graph_from_cell_lists([[0, 1, 2], [2, 1], [3]], (1, 4))
    first, last, omega = T.trws_weights(g)
    assert first.tolist() == [0, 1, 3] and last.tolist() == [2, 2, 3]
    # cell 1: in [0,1,2] (an earlier and a later cell) and [2,1] (a later cell): n_in 1, n_out 2;
    # cell 2: last in both (n_in 2); cell 3: only a one-cell factor (nothing to pass on)
    assert omega.tolist() == [1.0, 0.5, 0.5, 0.0]


def test_deterministic():
    g = random_graph(5, n_factors=12)
    r1, r2 = (T.trws(g, MODELS[0], max_iters=8, icm=True, tol=0.0) for _ in range(2))
    np.testing.assert_array_equal(r1.x, r2.x)
    np.testing.assert_array_equal(r1.trace["dual"], r2.trace["dual"])


def test_on_a_simulated_cave_bound_rises_and_map_beats_all_free():
    world = mapping.procedural_cave((6.0, 6.0), resolution=0.1, seed=1)
    log = mapping.simulate_wander(world, duration_s=2.0, seed=1)
    g = mapping.ray_factor_graph(log, mapping.GridSpec((30, 30), 0.2, world.origin))
    m = mapping.PiecewiseConstant()
    r = T.trws(g, m, max_iters=10, icm=True)
    assert (np.diff(r.trace["dual"]) >= -1e-6 * abs(r.trace["dual"]).max()).all()
    assert r.trace["dual"][-1] <= r.best_energy < mapping.energy(g, m, np.zeros(g.shape, bool))


# --------------------------------------------------------------------------- bad input
def test_bad_input():
    g = random_graph(0)
    with pytest.raises(TypeError, match="graph"):
        T.trws("not a graph", MODELS[0])
    with pytest.raises(ValueError, match="max_iters"):
        T.trws(g, MODELS[0], max_iters=0)
    with pytest.raises(ValueError, match="max_iters"):
        T.trws(g, MODELS[0], max_iters=2.5)
    with pytest.raises(ValueError, match="cpu_budget_s"):
        T.trws(g, MODELS[0], cpu_budget_s=-1.0)
    with pytest.raises(ValueError, match="tol"):
        T.trws(g, MODELS[0], tol=float("nan"))
    with pytest.raises(ValueError, match="init"):
        T.trws(g, MODELS[0], init="bp")
    with pytest.raises(TypeError, match="model"):
        T.trws(g, "pcsm")


# --------------------------------------------------------------------------- protocol
def test_trws_record_compares_with_committed_traces(tmp_path):
    from navlit.mapping import problems, protocols
    from navlit.results import read_result

    prob = problems.make_problem("procedural", duration_s=1.0, seed=2)
    zero = mapping.energy(prob.graph, MODELS[0], np.zeros(prob.graph.shape, bool))
    committed = {"algorithms": {"mh_heat": {"final_energy": zero, "best_energy": zero},
                                "bp_sum_sequential": {"best_energy": zero - 1.0},
                                "dd": {"best_energy": zero, "info": {"best_dual": -1e9}}},
                 "cpu_s_to_mh_heat_final_energy": {"mh_heat": 1.0}}
    rec = protocols.trws_record(prob, 0.5, committed=committed)
    tr = rec["trace"]
    assert len(tr["cpu_s"]) == rec["passes"] >= 1 and sorted(tr) == sorted(
        ["cpu_s", "energy", "rounded_energy", "best_energy", "dual"])
    assert rec["best_dual"] <= rec["best_energy"] <= zero
    cmp = rec["comparison"]
    assert cmp["cpu_s_to_mh_heat_final_energy"]["trws_icm"] == tr["cpu_s"][0]  # ICM beats all free at once
    assert cmp["cpu_s_to_dd_best_dual"] == tr["cpu_s"][0]
    assert 0 <= rec["relative_gap"] and "scores" in rec
    # the book's table and numbers come from exactly these records
    from navlit.mapping import plots

    traces = {"p": {**committed, "problem": {"edges": 10, "rays": 2, "observed_cells": 5}}}
    traces["p"]["algorithms"]["bp_sum_sequential"]["model"] = "pcsm"
    num = plots.trws_numbers(traces, {"p": rec})["p"]
    assert num["trws_best"] == rec["best_energy"] and num["reach_trws"] == tr["cpu_s"][0]
    assert num["best_bp"] == zero - 1.0
    assert "| p " in plots.trws_table(traces, {"p": rec}, {"p": "p"}).replace("|p", "| p")
