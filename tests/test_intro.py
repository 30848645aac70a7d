"""Chapter 1 grid world: exact answers on small cases, invariants, bad input."""

from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from navlit import intro as I


def bfs_distance(occ, goal):
    dist = np.full(occ.shape, -1)
    dist[goal] = 0
    q = deque([goal])
    while q:
        i, j = q.popleft()
        for di, dj in I.DIRECTIONS:
            a, b = i + di, j + dj
            if 0 <= a < occ.shape[0] and 0 <= b < occ.shape[1] and not occ[a, b] and dist[a, b] < 0:
                dist[a, b] = dist[i, j] + 1
                q.append((a, b))
    return dist


def brute_ranges(occ, R):
    out = np.zeros((4,) + occ.shape, int)
    for d, (di, dj) in enumerate(I.DIRECTIONS):
        for i in range(occ.shape[0]):
            for j in range(occ.shape[1]):
                k = 1
                while k < R:
                    a, b = i + k * di, j + k * dj
                    if not (0 <= a < occ.shape[0] and 0 <= b < occ.shape[1]) or occ[a, b]:
                        break
                    k += 1
                out[d, i, j] = k
    return out


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), R=st.integers(1, 12))
def test_expected_ranges_match_brute_force(seed, R):
    occ = I.make_gridworld((9, 13), n_obstacles=4, seed=seed)
    assert (I.expected_ranges(occ, R) == brute_ranges(occ, R)).all()


def test_world_is_connected_and_walled():
    from scipy import ndimage

    occ = I.make_gridworld((20, 30), seed=3)
    assert occ[0].all() and occ[-1].all() and occ[:, 0].all() and occ[:, -1].all()
    assert ndimage.label(~occ)[1] == 1
    assert (I.make_gridworld((20, 30), seed=3) == occ).all()  # deterministic


@pytest.mark.parametrize("sigma,p", [(0.0, 0.0), (0.7, 0.05), (2.0, 0.3)])
def test_range_likelihood_is_a_distribution_and_matches_sampling(sigma, p):
    sensor = I.SensorModel(max_range=6, sigma=sigma, p_random=p)
    L = I.range_likelihood(sensor)
    np.testing.assert_allclose(L[1:, 1:].sum(axis=1), 1.0)
    # empirical frequencies of sample_ranges agree with the table
    occ = np.ones((3, 9), bool)
    occ[1, 1:8] = False  # a corridor; the east range from (1, 3) is 5
    rng = np.random.default_rng(0)
    e = I.expected_ranges(occ, 6)[1, 1, 3]  # east range from (1, 3)
    z = np.array([I.sample_ranges(occ, (1, 3), sensor, rng)[1] for _ in range(4000)])
    freq = np.bincount(z, minlength=7)[1:] / len(z)
    np.testing.assert_allclose(freq, L[e, 1:], atol=0.03)


def test_value_iteration_is_shortest_path_when_deterministic():
    occ = I.make_gridworld((15, 21), seed=5)
    goal = tuple(np.argwhere(~occ)[7])
    V, policy = I.value_iteration(occ, goal, I.MotionModel(1.0), gamma=1.0)
    d = bfs_distance(occ, goal)
    free = ~occ
    np.testing.assert_allclose(-V[free], d[free])
    start = tuple(np.argwhere(~occ)[-1])
    assert len(I.greedy_path(policy, start)) - 1 == d[start]


def test_value_iteration_discounted_closed_form_on_a_corridor():
    occ = np.ones((3, 12), bool)
    occ[1, 1:11] = False
    p, gamma = 0.8, 0.9
    V, _ = I.value_iteration(occ, (1, 1), I.MotionModel(p), gamma=gamma)
    # V_n = -1 + g (p V_{n-1} + (1-p) V_n)  =>  V_n = (-1 + g p V_{n-1}) / (1 - g (1-p))
    v = [0.0]
    for _ in range(9):
        v.append((-1 + gamma * p * v[-1]) / (1 - gamma * (1 - p)))
    np.testing.assert_allclose(V[1, 1:11], v, rtol=1e-7)
    assert np.isnan(V[0, 0])


def test_unreachable_cells_get_minus_infinity():
    occ = np.ones((5, 7), bool)
    occ[1:4, 1:3] = False
    occ[1:4, 4:6] = False
    V, pol = I.value_iteration(occ, (1, 1), I.MotionModel())
    assert np.isneginf(V[2, 5]) and pol[2, 5] == -1 and np.isfinite(V[3, 2])


def test_predict_conserves_mass_and_respects_walls(rng):
    occ = I.make_gridworld((12, 17), seed=2)
    b = rng.random(occ.shape) * ~occ
    b /= b.sum()
    for a in range(5):
        nb = I.predict(b, occ, a, I.MotionModel(0.7))
        assert nb.sum() == pytest.approx(1.0)
        assert (nb[occ] == 0).all() and (nb >= 0).all()


def test_filter_localizes_without_noise():
    occ = I.make_gridworld((16, 24), seed=4)
    sensor, motion = I.SensorModel(sigma=0.0, p_random=0.0), I.MotionModel(1.0)
    rng = np.random.default_rng(1)
    poses, actions, z = I.wander(occ, tuple(np.argwhere(~occ)[3]), 60, motion, sensor, rng)
    ranges, ll = I.expected_ranges(occ, 8), I.log_range_likelihood(sensor)
    b = (~occ) / (~occ).sum()
    for t in range(61):
        b = I.correct(b, z[t], ll, ranges, ~occ)
        assert b[tuple(poses[t])] > 0  # the truth is never ruled out
        if t < 60:
            b = I.predict(b, occ, actions[t], motion)
    assert b[tuple(poses[-1])] == pytest.approx(1.0)


def test_mapping_converges_to_truth_without_noise():
    occ = I.make_gridworld((14, 20), seed=6)
    sensor = I.SensorModel(sigma=0.0, p_random=0.0)
    rng = np.random.default_rng(2)
    poses, _, z = I.wander(occ, tuple(np.argwhere(~occ)[0]), 3000, I.MotionModel(), sensor, rng)
    lo = I.inverse_sensor_update(np.zeros(occ.shape), poses, z, sensor.max_range)
    est, seen = I.map_estimate(lo)
    assert (est[seen] == occ[seen]).all()
    assert seen[~occ].all()  # every free cell was seen


def test_navigation_reaches_goal_and_is_deterministic():
    occ = I.make_gridworld((16, 24), seed=8)
    free = np.argwhere(~occ)
    args = (occ, tuple(free[0]), tuple(free[-1]), I.SensorModel(), I.MotionModel())
    r1 = I.navigate(*args, np.random.default_rng(3))
    r2 = I.navigate(*args, np.random.default_rng(3))
    assert r1.reached and r1.steps >= r1.optimal_steps
    assert (r1.poses == r2.poses).all()


def test_bad_input():
    occ = I.make_gridworld((8, 8), seed=0)
    with pytest.raises(TypeError, match="occupied"):
        I.expected_ranges(occ.astype(int), 5)
    with pytest.raises(ValueError, match="occupied cell"):
        I.value_iteration(occ, (0, 0), I.MotionModel())
    with pytest.raises(ValueError, match="outside"):
        I.sample_ranges(occ, (50, 1), I.SensorModel(), np.random.default_rng())
    with pytest.raises(ValueError, match="gamma"):
        I.value_iteration(occ, tuple(np.argwhere(~occ)[0]), I.MotionModel(), gamma=1.5)
    with pytest.raises(ValueError, match="p_move"):
        I.MotionModel(0.0)
    with pytest.raises(ValueError, match="sigma"):
        I.SensorModel(sigma=-1)
    with pytest.raises(ValueError, match="action"):
        I.step(occ, tuple(np.argwhere(~occ)[0]), 7, I.MotionModel(), np.random.default_rng())
    with pytest.raises(ValueError, match="readings"):
        I.inverse_sensor_update(np.zeros(occ.shape), [[1, 1]], [[0, 1, 1, 1]], 8)
