"""Chapter 6 tabular world: exact values against breadth-first search, kernel = reference."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from navlit.gcrl import tabular as T

WORLD = T.default_world()
D = T.shortest_paths(WORLD)
OFF = ~np.eye(WORLD.n_states, dtype=bool)
ALL = np.array([(s, a, WORLD.next_state[s, a]) for s in range(WORLD.n_states) for a in range(4)])


def test_world_moves_and_distances():
    w = T.make_world(np.array([[0, 0, 1], [0, 0, 0]], bool))
    assert w.n_states == 5
    s = w.state_of((0, 0))
    assert w.next_state[s, 0] == w.state_of((1, 0))  # north
    assert w.next_state[s, 2] == s and w.next_state[s, 3] == s  # walls of the map: stay
    assert w.next_state[w.state_of((0, 1)), 1] == w.state_of((0, 1))  # occupied cell: stay
    d = T.shortest_paths(w)
    assert d[w.state_of((0, 0)), w.state_of((1, 2))] == 3
    assert (D >= 0).all() and (np.diag(D) == 0).all()  # the book's world is connected


@pytest.mark.parametrize("gamma", [0.5, 0.9])
def test_goal_reward_and_path_reward_q_learning_converge_to_shortest_paths(gamma):
    d = D[OFF]
    Qg, n_g = T.learn(WORLD, ALL, "goal-reward", gamma=gamma, sweeps=40)
    Qp, n_p = T.learn(WORLD, ALL, "path-step", gamma=gamma, sweeps=40)
    # eq (6.7): the path reward -1 per step until the goal is reached
    np.testing.assert_allclose(Qp.max(axis=1)[OFF], -(1 - gamma ** d) / (1 - gamma), atol=1e-9)
    # goal reward: 0 on the step that reaches the goal
    np.testing.assert_allclose(Qg.max(axis=1)[OFF], -(1 - gamma ** (d - 1)) / (1 - gamma), atol=1e-9)
    assert T.greedy_success(WORLD, Qp) == (1.0, 1.0) and T.greedy_success(WORLD, Qg) == (1.0, 1.0)
    assert n_g == 40 * len(ALL) * WORLD.n_states and n_p == 0  # recomputation vs none


def test_without_the_step_loss_no_goal_is_distinguished():
    Q, _ = T.learn(WORLD, ALL, "path-nostep", gamma=0.9, sweeps=40)
    spread = Q.max(axis=2) - Q.min(axis=2)  # over goals
    assert spread.max() < 1e-12  # Q[s, a, g] is the same for every goal g


def test_fwrl_is_floyd_warshall_in_one_sweep():
    Q, n = T.learn(WORLD, ALL, "fwrl", gamma=1.0, sweeps=1)
    np.testing.assert_array_equal(Q.max(axis=1)[OFF], -D[OFF])
    nxt = WORLD.next_state  # Q[s, a, g] = -1 - d(s', g) for s' != g
    for s in range(0, WORLD.n_states, 5):
        for a in range(4):
            g = np.flatnonzero(np.arange(WORLD.n_states) != nxt[s, a])
            np.testing.assert_array_equal(Q[s, a, g], -1 - D[nxt[s, a], g])
    assert n == 0


def test_fwrl_only_knows_what_it_has_seen():
    rng = np.random.default_rng(1)
    tr = T.random_walk(WORLD, 30, rng)
    Q, _ = T.learn(WORLD, tr, "fwrl", gamma=1.0, sweeps=2)
    visited = np.unique(tr[:, [0, 2]])
    unseen = np.setdiff1d(np.arange(WORLD.n_states), visited)
    assert np.isneginf(Q[:, :, unseen]).all()  # never reached: unreachable
    finite = np.isfinite(Q)
    V = Q.max(axis=1)
    # every finite value is the length of a real path, so never better than the shortest
    assert (V[OFF & np.isfinite(V)] <= -D[OFF & np.isfinite(V)]).all() and finite.any()


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(1, 120), sweeps=st.integers(1, 3),
       mode=st.sampled_from(T.MODES), alpha=st.sampled_from([1.0, 0.5]))
def test_kernel_equals_numpy_reference(seed, n, sweeps, mode, alpha):
    rng = np.random.default_rng(seed)
    tr = T.random_walk(WORLD, n, rng, start=int(rng.integers(WORLD.n_states)))
    gamma = 1.0 if mode == "fwrl" else 0.8
    a = 1.0 if mode == "fwrl" else alpha
    Qk, ck = T.learn(WORLD, tr, mode, gamma=gamma, sweeps=sweeps, alpha=a)
    Qr, cr = T.learn_reference(WORLD, tr, mode, gamma=gamma, sweeps=sweeps, alpha=a)
    np.testing.assert_allclose(Qk, Qr, rtol=0, atol=1e-12)
    assert ck == cr


def test_learning_continues_from_a_table():
    tr = T.random_walk(WORLD, 50, np.random.default_rng(0))
    Q2, _ = T.learn(WORLD, tr, "path-step", gamma=0.9, sweeps=2)
    Q1, _ = T.learn(WORLD, tr, "path-step", gamma=0.9, sweeps=1)
    Q1b, _ = T.learn(WORLD, tr, "path-step", gamma=0.9, sweeps=1, Q0=Q1)
    np.testing.assert_array_equal(Q2, Q1b)


def test_bad_input():
    tr = T.random_walk(WORLD, 5, np.random.default_rng(0))
    with pytest.raises(ValueError, match="mode"):
        T.learn(WORLD, tr, "sarsa")
    with pytest.raises(ValueError, match="gamma must be 1"):
        T.learn(WORLD, tr, "fwrl", gamma=0.9)
    with pytest.raises(ValueError, match="gamma < 1"):
        T.learn(WORLD, tr, "path-step", gamma=1.0)
    with pytest.raises(TypeError, match="transitions"):
        T.learn(WORLD, tr.astype(float), "path-step")
    with pytest.raises(ValueError, match="outside"):
        T.learn(WORLD, np.array([[0, 9, 1]]), "path-step")
    with pytest.raises(ValueError, match="sweeps"):
        T.learn(WORLD, tr, "path-step", sweeps=-1)
    with pytest.raises(ValueError, match="Q0"):
        T.learn(WORLD, tr, "path-step", Q0=np.zeros((2, 2, 2)))
    with pytest.raises(TypeError, match="boolean"):
        T.make_world(np.zeros((3, 3), int))
    with pytest.raises(ValueError, match="not a free cell"):
        WORLD.state_of((0, 0))
    with pytest.raises(ValueError, match="n_steps"):
        T.random_walk(WORLD, 0, np.random.default_rng())
