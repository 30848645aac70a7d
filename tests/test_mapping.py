"""Chapter 2: factor-graph occupancy mapping. Exact answers on small cases (brute force,
trees), invariants (dual bound, energy bookkeeping), round trips, bad input."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from navlit.datasets import LaserLog, OccupancyGrid
from navlit.mapping import bp, dd, factors as F, graph as G, inverse, metrics, mh, raycast, simulate, worlds
from navlit.mapping.factors import FactorTables

# --------------------------------------------------------------------------- helpers


def pcsm_table(n, hit, model=F.PiecewiseConstant()):
    tf = np.full(n, model.theta_other)
    if hit:
        tf[-1] = model.theta_hit
    return tf, (model.theta_free if hit else model.theta_hit)


def random_tree(rng, n_cells=10, max_len=4):
    """Cell lists of a tree-structured factor graph: each new factor shares at most one cell."""
    lists, used, nxt = [], [], 0
    while nxt < n_cells:
        size = int(rng.integers(1, max_len + 1))
        cells = []
        if used:
            cells.append(int(rng.choice(used)))
        while len(cells) < size and nxt < n_cells:
            cells.append(nxt)
            nxt += 1
        rng.shuffle(cells)
        lists.append(cells)
        used.extend(c for c in cells if c not in used)
    return lists


def random_tables(graph, rng, scale=3.0):
    return FactorTables(rng.uniform(0, scale, graph.n_edges), rng.uniform(0, scale, graph.n_factors), None)


def all_maps(n):
    return ((np.arange(2 ** n)[:, None] >> np.arange(n)[None, :]) & 1).astype(bool)


def brute_force(graph, tables):
    X = all_maps(graph.n_cells)
    E = np.array([F.energy(graph, tables, x) for x in X])
    p = np.exp(-(E - E.min()))
    p /= p.sum()
    return X, E, (p[:, None] * X).sum(axis=0)


@pytest.fixture(scope="module")
def small_run():
    world = worlds.procedural_cave((8.0, 8.0), resolution=0.05, seed=3)
    log = simulate.simulate_wander(world, 6.0, seed=1)
    grid = worlds.GridSpec((32, 32), 0.25, world.origin)
    return world, log, G.ray_factor_graph(log, grid)


# --------------------------------------------------------------------------- pattern factors


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 12), hit=st.booleans(), gaussian=st.booleans(), seed=st.integers(0, 2 ** 31))
def test_pattern_messages_equal_brute_force(n, hit, gaussian, seed):
    rng = np.random.default_rng(seed)
    if gaussian:  # eq (2.30)-(2.33): one pattern per first-occupied cell
        dist = (np.arange(n) + 0.5) * 0.2
        z = dist[-1] if hit else 8.0
        tf = (dist - z) ** 2 / (2 * 0.1 ** 2)
        tn = ((dist[-1] + 0.2 if hit else 8.0) - z) ** 2 / (2 * 0.1 ** 2)
        pats, log_psi_min = F.gsm_patterns(tf, tn)
    else:  # eq (2.28) with the thesis' 1 / e^-900 / e^-1000
        tf, tn = pcsm_table(n, hit)
        pats, log_psi_min = F.pcsm_patterns(n, hit, F.PiecewiseConstant())
    lam = rng.normal(0, 4, n)
    brute = F.brute_force_messages(lam, tf, tn, "sum")
    np.testing.assert_allclose(F.sum_product_messages(lam, tf, tn), brute, atol=1e-7)
    ref = F.pattern_sum_product_reference(lam, pats, log_psi_min, otherwise="all_free" if gaussian else "complement")
    other = "all_free" if gaussian else "nbest"
    np.testing.assert_allclose(ref, brute, atol=1e-7)
    if not gaussian:
        np.testing.assert_allclose(F.sum_product_messages_pcsm(lam, tf, tn), brute, atol=1e-7)
    d = rng.normal(0, 50, n)
    brute_max = F.brute_force_messages(d, tf, tn, "max")
    np.testing.assert_allclose(F.max_product_messages(d, tf, tn), brute_max, atol=1e-7)
    np.testing.assert_allclose(F.pattern_max_product_reference(d, pats, -log_psi_min, other), brute_max, atol=1e-6)
    val, x = F.slave_minimum(d, tf, tn)
    assert val == pytest.approx(F.brute_force_slave(d, tf, tn), abs=1e-9)
    assert val == pytest.approx(F.pattern_slave_reference(np.zeros(n), d, pats, -log_psi_min, other), abs=1e-9)
    assert F.theta_of_config(x, tf, tn) + x @ d == pytest.approx(val, abs=1e-9)  # the minimiser attains it


def test_messages_survive_saturated_inputs():
    tf, tn = pcsm_table(20, True)
    for lam in (np.full(20, 1e6), np.full(20, -1e6), np.r_[np.full(10, 5e5), np.full(10, -5e5)]):
        for fn in (F.sum_product_messages, F.sum_product_messages_pcsm):
            out = fn(lam, tf, tn)
            assert np.isfinite(out).all() and np.abs(out).max() <= 1000 + 1e-9


# --------------------------------------------------------------------------- BP, DD, MH on small graphs


@pytest.mark.parametrize("schedule", bp.SCHEDULES)
def test_sum_product_is_exact_on_trees(schedule):
    rng = np.random.default_rng(7)
    for trial in range(3):
        lists = random_tree(rng, n_cells=11)
        g = G.graph_from_cell_lists(lists, (1, 11))
        t = random_tables(g, rng)
        _, _, exact = brute_force(g, t)
        res = bp.belief_propagation(g, t, kind="sum", schedule=schedule, max_sweeps=200, tol=1e-12,
                                    damping=0.3 if schedule == "flooding" else 0.0, seed=trial)
        np.testing.assert_allclose(res.marginals.ravel(), exact, atol=1e-8)


def test_sum_product_pcsm_kernel_is_exact_on_a_tree():
    rng = np.random.default_rng(3)
    lists = random_tree(rng, n_cells=12, max_len=5)
    hit = rng.random(len(lists)) < 0.7
    g = G.graph_from_cell_lists(lists, (3, 4), hit=hit)
    model = F.PiecewiseConstant(theta_hit=0.0, theta_free=2.0, theta_other=3.0)  # soft enough to test
    _, _, exact = brute_force(g, F.factor_tables(g, model))
    res = bp.belief_propagation(g, model, schedule="sequential", max_sweeps=100, tol=1e-12)
    np.testing.assert_allclose(res.marginals.ravel(), exact, atol=1e-8)


def test_max_product_and_dd_find_the_map_on_trees():
    rng = np.random.default_rng(11)
    for trial in range(4):
        g = G.graph_from_cell_lists(random_tree(rng, n_cells=12), (1, 12))
        t = random_tables(g, rng)
        X, E, _ = brute_force(g, t)
        e_min = E.min()
        res = bp.belief_propagation(g, t, kind="max", schedule="sequential", max_sweeps=100, tol=1e-12)
        assert res.final_energy == pytest.approx(e_min, abs=1e-9)
        d = dd.dual_decomposition(g, t, step="polyak", max_iters=3000)
        assert d.best_energy == pytest.approx(e_min, abs=1e-9)
        assert d.info["best_dual"] <= e_min + 1e-9
        assert d.info["best_dual"] >= e_min - 1e-2  # the LP is tight on trees: the bound closes


def test_dd_dual_is_a_lower_bound_on_every_energy():
    rng = np.random.default_rng(5)
    for trial in range(4):  # loopy random graphs
        lists = [list(rng.choice(10, size=int(rng.integers(2, 5)), replace=False)) for _ in range(9)]
        g = G.graph_from_cell_lists(lists, (2, 5))
        t = random_tables(g, rng, scale=5.0)
        _, E, _ = brute_force(g, t)
        for step, alpha in (("constant", 0.5), ("sqrt", 2.0), ("polyak", 1.0)):
            res = dd.dual_decomposition(g, t, step=step, alpha=alpha, max_iters=300)
            assert (res.trace["dual"] <= E.min() + 1e-9).all()
            assert res.trace["dual"].max() <= res.trace["energy"].min() + 1e-9
            if res.info["gap"] <= 1e-9:  # a certificate: then the map is optimal
                assert res.best_energy == pytest.approx(E.min())


def test_dd_bound_holds_on_simulated_data(small_run):
    _, _, g = small_run
    res = dd.dual_decomposition(g, F.PiecewiseConstant(), step="constant", alpha=50.0, max_iters=40)
    assert (res.trace["dual"] <= res.trace["best_energy"] + 1e-6).all()
    assert np.isfinite(res.trace["dual"]).all()


def test_mh_bookkeeping_and_determinism(small_run):
    _, _, g = small_run
    model = F.PiecewiseConstant()
    a = mh.metropolis_hastings(g, model, n_steps=30_000, heat_map=True, seed=4, chunk=5000)
    b = mh.metropolis_hastings(g, model, n_steps=30_000, heat_map=True, seed=4, chunk=5000)
    assert (a.x == b.x).all() and np.array_equal(a.trace["energy"], b.trace["energy"])
    assert a.final_energy == pytest.approx(F.energy(g, model, a.x), rel=1e-12)  # incremental == recomputed
    assert a.info["heat_cells"] == np.unique(g.hit_cells).size
    assert ((a.marginals >= 0) & (a.marginals <= 1)).all()


def test_mh_samples_the_posterior_on_a_tiny_graph():
    rng = np.random.default_rng(2)
    g = G.graph_from_cell_lists([[0, 1, 2], [2, 3], [1, 3]], (1, 4))
    t = random_tables(g, rng, scale=1.5)
    _, _, exact = brute_force(g, t)
    res = mh.metropolis_hastings(g, t, n_steps=400_000, chunk=2, seed=1)
    np.testing.assert_allclose(res.marginals.ravel(), exact, atol=0.02)


def test_energy_is_the_sum_of_factor_energies(small_run, rng):
    _, _, g = small_run
    for model in (F.PiecewiseConstant(), F.Gaussian(0.1)):
        x = rng.random(g.shape) < 0.3
        t = F.factor_tables(g, model)
        per = [F.theta_of_config(x.ravel()[g.factor_cells(f)], t.theta_first[g.factor_ptr[f]:g.factor_ptr[f + 1]],
                                 t.theta_none[f]) for f in range(0, g.n_factors, 7)]
        np.testing.assert_allclose(F.factor_energies(g, model, x)[::7], per)
    # the PCSM charges theta_hit only for "free ... free, occupied" on a hit ray
    g1 = G.graph_from_cell_lists([[0, 1, 2]], (1, 3))
    m = F.PiecewiseConstant()
    assert F.energy(g1, m, [0, 0, 1]) == m.theta_hit
    assert F.energy(g1, m, [0, 0, 0]) == m.theta_free
    assert F.energy(g1, m, [0, 1, 1]) == m.theta_other
    g2 = G.graph_from_cell_lists([[0, 1, 2]], (1, 3), hit=[False])
    assert F.energy(g2, m, [0, 0, 0]) == m.theta_hit and F.energy(g2, m, [0, 0, 1]) == m.theta_other


def test_forward_models_beat_nothing_on_simulated_data(small_run):
    world, log, g = small_run
    model = F.PiecewiseConstant()
    e_free = F.energy(g, model, np.zeros(g.shape, bool))
    r = bp.belief_propagation(g, model, schedule="sequential", max_sweeps=20)
    d = dd.dual_decomposition(g, model, max_iters=30)
    assert r.final_energy < e_free and d.best_energy < e_free
    truth = worlds.coarsen(worlds.with_boundary(world), 0.25).occupied[:32, :32]
    s = metrics.map_scores(truth, r.x, g.observed, r.marginals)
    assert s["accuracy"] > 0.85 and s["f1"] > 0.4


# --------------------------------------------------------------------------- ray casting and data


def test_dda_cells_equal_the_reference_ray(rng):
    grid = worlds.GridSpec((40, 50), 0.18, (-3.0, -2.0))
    n = 400
    starts = np.c_[rng.uniform(-3, 6, n), rng.uniform(-2, 5.2, n)]
    ang = rng.uniform(-np.pi, np.pi, n)
    lengths = rng.uniform(0, 8, n)
    lengths[:5] = 0.0
    ang[5:9] = [0.0, np.pi / 2, np.pi, -np.pi / 2]  # axis-aligned rays
    ptr, cells, mid, inside = raycast.trace_rays(grid, starts, ang, lengths)
    for k in range(n):
        ref = raycast.trace_ray_reference(grid, starts[k], ang[k], lengths[k])
        np.testing.assert_array_equal(cells[ptr[k]:ptr[k + 1]], ref)
        assert (np.diff(mid[ptr[k]:ptr[k + 1]]) >= 0).all()
        if inside[k]:  # the last cell holds the end point
            end = starts[k] + lengths[k] * np.array([np.cos(ang[k]), np.sin(ang[k])])
            i, j = grid.world_to_cell(end)
            assert cells[ptr[k + 1] - 1] == i * grid.shape[1] + j


def test_cast_rays_matches_a_marching_reference(rng):
    world = worlds.procedural_cave((6.0, 6.0), resolution=0.1, seed=2)
    free = np.argwhere(~world.occupied)
    c = free[rng.integers(len(free), size=300)]
    starts = np.c_[world.origin[0] + (c[:, 1] + rng.random(300)) * 0.1, world.origin[1] + (c[:, 0] + rng.random(300)) * 0.1]
    ang = rng.uniform(-np.pi, np.pi, 300)
    got = raycast.cast_rays(world, starts, ang, 5.0)
    ref = raycast.cast_rays_reference(world, starts, ang, 5.0, step=1e-3)
    assert np.abs(got - ref).max() <= 1e-3 * 0.1 + 1e-12
    assert raycast.cast_rays(world, starts[:3], ang[:3], 5.0).shape == (3,)  # serial path too


def test_parallel_cast_equals_the_serial_kernel_bit_for_bit(rng, monkeypatch):
    world = worlds.procedural_cave((6.0, 6.0), resolution=0.1, seed=2)
    world = type(world)(occupied=world.occupied.copy(), resolution=world.resolution, origin=world.origin)
    world.occupied[:, -1] = False  # an open side: rays leave the grid there
    free = np.argwhere(~world.occupied)
    n = 3000
    c = free[rng.integers(len(free), size=n)]
    frac = rng.random((n, 2))
    frac[: n // 4] = 0.0  # starts on cell corners
    starts = np.c_[world.origin[0] + (c[:, 1] + frac[:, 0]) * 0.1, world.origin[1] + (c[:, 0] + frac[:, 1]) * 0.1]
    ang = rng.uniform(-np.pi, np.pi, n)
    ang[::7] = rng.choice([0.0, np.pi / 2, np.pi, -np.pi / 2, np.pi / 4], size=ang[::7].size)  # axis-aligned too
    serial = raycast.cast_rays(world, starts, ang, 5.0)
    monkeypatch.setattr(raycast, "PARALLEL_MIN_RAYS", 1)
    parallel = raycast.cast_rays(world, starts, ang, 5.0)
    np.testing.assert_array_equal(parallel, serial)
    ok = (ang % (np.pi / 4) != 0) & (frac > 0).all(axis=1)  # the marching reference is ambiguous on grid lines
    ref = raycast.cast_rays_reference(world, starts[ok][:300], ang[ok][:300], 5.0, step=1e-3)
    assert np.abs(parallel[ok][:300] - ref).max() <= 1e-3 * 0.1 + 1e-12
    for k, bad, match in ((5, [np.nan, 1.0], "finite"), (9, [1e3, 0.0], "off the map")):  # checked in the kernel
        s2 = starts.copy()
        s2[k] = bad
        with pytest.raises(ValueError, match=match):
            raycast.cast_rays(world, s2, ang, 5.0)
    a2 = ang.copy()
    a2[3] = np.inf
    with pytest.raises(ValueError, match="finite"):
        raycast.cast_rays(world, starts, a2, 5.0)


def test_simulator_stays_in_free_space_and_is_seeded():
    world = worlds.procedural_cave((10.0, 10.0), resolution=0.05, seed=5)
    wander = simulate.Wander()
    log = simulate.simulate_wander(world, 40.0, wander=wander, seed=2)
    clear = simulate.free_space_clearance(worlds.with_boundary(world))
    cells = world.world_to_cell(log.poses[:, :2])
    assert (clear[cells[:, 0], cells[:, 1]] >= wander.robot_radius).all()
    assert not world.occupied[cells[:, 0], cells[:, 1]].any()
    assert np.linalg.norm(log.poses[-1, :2] - log.poses[0, :2]) > 0 or np.ptp(log.poses[:, 0]) > 1.0
    assert log.ranges.shape == (400, 180) and (log.ranges <= 8.0).all() and (log.ranges >= 0).all()
    again = simulate.simulate_wander(world, 40.0, wander=wander, seed=2)
    np.testing.assert_array_equal(log.ranges, again.ranges)


def test_two_minute_wander_gives_the_thesis_ray_count():
    laser = simulate.Laser()
    assert round(150 * laser.rate_hz) * laser.n_beams == 270_000


def test_graph_structure(small_run):
    _, log, g = small_run
    assert g.factor_ptr[-1] == g.n_edges and (g.factor_sizes >= 1).all()
    # the variable side lists exactly the factor side's edges
    assert np.array_equal(np.sort(g.cell_edges), np.arange(g.n_edges))
    assert (g.cell_index[g.cell_edges] == np.repeat(np.arange(g.n_cells), g.degree)).all()
    assert (g.edge_factor == np.repeat(np.arange(g.n_factors), g.factor_sizes)).all()
    # max-range rays cover the model range; hit rays end at their reading
    last = g.factor_ptr[1:] - 1
    assert (g.distance[last][g.hit] <= g.z[g.hit] + 0.25).all()
    assert g.hit.sum() == (log.ranges < 8.0).sum()


def test_inverse_model_counts_hits_and_passes():
    g = G.graph_from_cell_lists([[0, 1, 2], [0, 1], [0, 2], [1], [2]], (1, 3), hit=[True, True, False, True, True])
    lo = inverse.inverse_log_odds(g, p_occ=0.8, p_free=0.3)
    lo_occ, lo_free = np.log(0.8 / 0.2), np.log(0.3 / 0.7)
    # cell 0: passed by three rays; cell 1: passed by one, hit by two; cell 2: hit twice, passed once
    np.testing.assert_allclose(lo.ravel(), [3 * lo_free, lo_free + 2 * lo_occ, 2 * lo_occ + lo_free])
    res = inverse.inverse_sensor_model(g, F.PiecewiseConstant())
    assert (res.x.ravel() == [False, True, True]).all() and np.isfinite(res.final_energy)


def test_auc_equals_pairwise_definition(rng):
    truth = rng.random((6, 7)) < 0.4
    p = np.round(rng.random((6, 7)), 1)  # with ties
    obs = rng.random((6, 7)) < 0.8
    t, s = truth[obs], p[obs]
    pos, neg = s[t], s[~t]
    pairwise = ((pos[:, None] > neg[None]).sum() + 0.5 * (pos[:, None] == neg[None]).sum()) / (pos.size * neg.size)
    assert metrics.occupancy_auc(truth, p, obs) == pytest.approx(pairwise)
    sc = metrics.map_scores(truth, truth, obs)
    assert sc["accuracy"] == 1 and sc["f1"] == 1


# --------------------------------------------------------------------------- bad input


def test_bad_input_gives_clear_errors(small_run):
    world, log, g = small_run
    grid = worlds.GridSpec((32, 32), 0.25, world.origin)
    bad = LaserLog(poses=log.poses, ranges=np.where(np.arange(log.ranges.shape[1]) == 3, np.nan, log.ranges),
                   angles=log.angles, max_range=8.0)
    with pytest.raises(ValueError, match="NaN"):
        G.ray_factor_graph(bad, grid)
    neg = LaserLog(poses=log.poses, ranges=log.ranges - 100.0, angles=log.angles, max_range=8.0)
    with pytest.raises(ValueError, match="negative"):
        G.ray_factor_graph(neg, grid)
    off = LaserLog(poses=log.poses + [100.0, 0, 0], ranges=log.ranges, angles=log.angles, max_range=8.0)
    with pytest.raises(ValueError, match="off the map"):
        G.ray_factor_graph(off, grid)
    with pytest.raises(ValueError, match="shape"):
        G.ray_factor_graph(LaserLog(poses=log.poses, ranges=log.ranges[:, :5], angles=log.angles, max_range=8.0), grid)
    with pytest.raises(ValueError, match="shape"):
        G.ray_factor_graph(LaserLog(poses=log.poses[:, :2], ranges=log.ranges, angles=log.angles, max_range=8.0), grid)
    with pytest.raises(ValueError, match="no readings"):
        G.ray_factor_graph(log, grid, scans=np.zeros(0, int))
    with pytest.raises(TypeError, match="LaserLog"):
        G.ray_factor_graph(log.ranges, grid)
    with pytest.raises(ValueError, match="at least one factor"):
        G.graph_from_cell_lists([], (2, 2))
    empty = g.subgraph(np.zeros(0, int))
    for run in (lambda: bp.belief_propagation(empty, F.PiecewiseConstant()),
                lambda: dd.dual_decomposition(empty, F.PiecewiseConstant()),
                lambda: mh.metropolis_hastings(empty, F.PiecewiseConstant(), n_steps=10)):
        with pytest.raises(ValueError, match="empty"):
            run()
    with pytest.raises(ValueError, match="shape"):
        F.energy(g, F.PiecewiseConstant(), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="schedule"):
        bp.belief_propagation(g, F.PiecewiseConstant(), schedule="nope")
    with pytest.raises(ValueError, match="step"):
        dd.dual_decomposition(g, F.PiecewiseConstant(), step="nope")
    with pytest.raises(ValueError, match="sigma"):
        F.Gaussian(sigma=-1.0)
    with pytest.raises(ValueError, match="finite"):
        F.sum_product_messages([np.nan, 1.0], [0.0, 1.0], 1.0)
    with pytest.raises(ValueError, match="obstacle"):
        simulate.simulate_wander(world, 1.0, start=[world.origin[0] + 0.01, world.origin[1] + 0.01, 0.0])
    with pytest.raises(ValueError, match="off the map"):
        raycast.cast_rays(world, [[1e3, 0.0]], [0.0], 5.0)
    with pytest.raises(ValueError, match="starts"):
        raycast.trace_rays(grid, np.zeros((3, 3)), np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="lengths"):
        raycast.trace_rays(grid, np.zeros((1, 2)), np.zeros(1), [-1.0])
    with pytest.raises(TypeError, match="OccupancyGrid"):
        simulate.simulate_wander(np.zeros((5, 5), bool), 1.0)
    with pytest.raises(ValueError, match="observed"):
        metrics.map_scores(np.zeros((2, 2), bool), np.zeros((2, 2), bool), np.zeros((2, 2), bool))


def test_procedural_world_is_seeded_and_connected():
    from scipy import ndimage

    a = worlds.procedural_cave((8.0, 6.0), resolution=0.1, seed=9)
    b = worlds.procedural_cave((8.0, 6.0), resolution=0.1, seed=9)
    assert isinstance(a, OccupancyGrid) and a.shape == (60, 80)
    assert (a.occupied == b.occupied).all()
    assert ndimage.label(~a.occupied)[1] == 1
    assert 0.05 < a.occupied.mean() < 0.8
