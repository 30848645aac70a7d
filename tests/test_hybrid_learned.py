"""navlit.hybrid.learned: Chapter 6's method (path rewards, one-step loss, HER without reward
recomputation) trains a goal-conditioned controller that drives Chapter 7's hybrid.

The trained-controller tests use the committed checkpoint (book/results/hybrid/controller.pt,
written by ``python -m navlit.experiments hybrid --full --train-controller``); the learning
tests train tiny controllers for a few seconds."""

import math

import numpy as np
import pytest
import torch

from navlit import config
from navlit.hybrid import HybridAgent, PurePursuit
from navlit.hybrid.learned import (MAX_RUN, N_BEAMS, N_FEATURES, ControllerConfig, LearnedController,
                                   LearnedHybridAgent, QNet, controller_features, pool_scan, scan_ranges,
                                   segment_goals, segment_goals_reference, straight_targets,
                                   straight_targets_reference, train_controller, waypoint_benchmark)
from navlit.nav.env import NavConfig, VecNavMazeEnv
from navlit.nav.evaluate import evaluate
from navlit.nav.mazes import Maze, generate_maze

CHECKPOINT = config.results_path("hybrid", "controller.pt")
TINY = dict(total_steps=1_600, n_envs=8, n_maps=5, warmup=400, buffer_steps=120, batch_size=32,
            updates_per_step=1, hidden=16, max_future=16)


def _corridor(length=9):
    walls = np.ones((3, length), bool)
    walls[1, 1:-1] = False
    return Maze(walls, np.array([[1, length - 2]]), np.array([[1, 1]]), np.zeros((0, 2), np.int64), None,
                name="corridor")


@pytest.fixture(scope="module")
def trained():
    return LearnedController.load(CHECKPOINT)


# --------------------------------------------------------------------------- features and targets
def test_features_put_the_goal_in_the_agents_own_frame():
    beams = np.ones((3, N_BEAMS), np.float32)
    pose = np.array([[1.5, 1.5, 0.0], [1.5, 1.5, 0.0], [1.5, 1.5, math.pi / 2]])
    goal = np.array([[4.5, 1.5], [1.5, 2.5], [1.5, 2.5]])  # ahead; to the right (y grows); ahead
    f = controller_features(beams, pose, goal)
    assert f.shape == (3, N_FEATURES) and f.dtype == np.float32
    fwd, right, d, c, s = f[:, N_BEAMS:].T
    np.testing.assert_allclose(fwd, [1.0, 0.0, 1 / 3], atol=1e-6)
    np.testing.assert_allclose(right, [0.0, 1 / 3, 0.0], atol=1e-6)
    np.testing.assert_allclose(d, [1.0, 1 / 3, 1 / 3], atol=1e-6)
    np.testing.assert_allclose(np.hypot(c, s), 1.0, atol=1e-6)
    at_goal = controller_features(beams[:1], pose[:1], pose[:1, :2])
    np.testing.assert_allclose(at_goal[0, N_BEAMS:], [0, 0, 0, 1, 0], atol=1e-7)


def test_scan_is_the_depth_scans_ranges_min_pooled():
    from navlit.hybrid.mapping import depth_scan

    env = VecNavMazeEnv(generate_maze(7, seed=1), 2, NavConfig(), seed=0)
    obs, info = env.reset()
    r = scan_ranges(info["depth"])
    np.testing.assert_allclose(r, depth_scan(obs, info["depth"], info["pose"])[1], rtol=1e-6)
    b = pool_scan(r)
    np.testing.assert_allclose(b, np.minimum(r.reshape(2, N_BEAMS, -1).min(2), 3.0) / 3.0, rtol=1e-6)
    assert ((0 <= b) & (b <= 1)).all()


def test_straight_target_is_the_end_of_the_straight_run_and_stays_until_reached():
    pose = np.array([[1.5, 1.5, 0.0]])
    cell = np.array([[1, 1]])
    wp = np.array([[[1, 2], [1, 3], [1, 4], [1, 5], [2, 5], [0, 0]]])
    t, r = straight_targets(pose, cell, wp, [5])
    assert t.tolist() == [[1, 4]] and not r[0]  # at most MAX_RUN = 3 cells
    assert straight_targets(pose, cell, wp, [5], max_run=2)[0].tolist() == [[1, 3]]
    # the latched corner stays the goal until reached, also once the agent stands in its cell
    nxt = [[[1, 5], [2, 5], [3, 5], [0, 0], [0, 0], [0, 0]]]
    t2, r2 = straight_targets([[4.1, 1.5, 0.0]], [[1, 4]], nxt, [3], latched=t, tolerance=0.25)
    assert t2.tolist() == [[1, 4]] and not r2[0]
    # reached: on to the next run (the planner's waypoints start after the agent's cell)
    t3, r3 = straight_targets([[4.45, 1.5, 0.0]], [[1, 4]], nxt, [3], latched=t, tolerance=0.25)
    assert t3.tolist() == [[1, 5]] and not r3[0]
    # no waypoint: the own cell
    assert straight_targets(pose, cell, wp, [0])[0].tolist() == [[1, 1]]


def test_straight_targets_kernel_equals_the_reference():
    rng = np.random.default_rng(0)
    N, K = 200, 6
    cell = rng.integers(1, 8, (N, 2))
    steps = np.array([[-1, 0], [0, 1], [1, 0], [0, -1]])
    wp = np.zeros((N, K, 2), np.int64)
    cur = cell.copy()
    for k in range(K):  # mostly straight, sometimes turning paths
        cur = cur + steps[np.where(rng.random(N) < 0.7, 0, rng.integers(0, 4, N))]
        wp[:, k] = cur
    n = rng.integers(0, K + 1, N)
    pose = np.column_stack([cell[:, 1] + rng.uniform(0, 1, N), cell[:, 0] + rng.uniform(0, 1, N), rng.uniform(0, 6, N)])
    latched = np.where(rng.random((N, 1)) < 0.5, wp[:, 0], -1)
    for mr in (1, 3):
        a = straight_targets(pose, cell, wp, n, latched, max_run=mr, tolerance=0.3)
        b = straight_targets_reference(pose, cell, wp, n, latched, max_run=mr, tolerance=0.3)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_segment_goals_are_straight_open_runs_of_one_to_three_cells_and_equal_the_reference():
    maze = generate_maze(9, seed=2)
    free = maze.open_cells()
    rng = np.random.default_rng(1)
    N = 300
    walls = np.repeat(maze.walls[None], N, 0)
    cell = free[rng.integers(len(free), size=N)]
    avoid = free[rng.integers(len(free), size=N)]
    u, need = rng.random(N), rng.random(N) < 0.8
    out = np.full((N, 2), -7, np.int64)
    segment_goals(walls, cell, avoid, u, need, out)
    ref = segment_goals_reference(walls, cell, avoid, u, need, np.full((N, 2), -7, np.int64))
    assert np.array_equal(out, ref)
    assert (out[~need] == -7).all()
    d = out[need] - cell[need]
    length = np.abs(d).sum(1)
    assert ((d == 0).any(1)).all() and ((1 <= length) & (length <= MAX_RUN) | (length == 0)).all()
    for c, g in zip(cell[need], out[need]):  # every cell of the run is open and not the avoided one
        step = np.sign(g - c)
        for k in range(1, np.abs(g - c).sum() + 1):
            assert not maze.walls[tuple(c + k * step)]


# --------------------------------------------------------------------------- learning
def test_learning_lowers_the_loss_on_a_tiny_run():
    c = train_controller(ControllerConfig(**{**TINY, "total_steps": 4_000}), seed=0)
    loss = [x for x in c.history["loss"] if np.isfinite(x)]
    assert len(loss) >= 2 and np.isfinite(c.history["step"]).all()
    assert loss[-1] < loss[0]
    assert c.history["q_mean"][-1] < 0  # path rewards: values are minus (discounted) step counts


def test_training_is_deterministic_for_a_seed():
    a = train_controller(ControllerConfig(**TINY), seed=3)
    b = train_controller(ControllerConfig(**TINY), seed=3)
    c = train_controller(ControllerConfig(**TINY), seed=4)
    sa, sb, sc = a.net.state_dict(), b.net.state_dict(), c.net.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)
    assert a.history["loss"] == b.history["loss"]
    assert torch.get_num_threads() >= 1


def test_checkpoint_round_trip(tmp_path):
    c = LearnedController(QNet(16, 1), ControllerConfig(hidden=16, layers=1, tolerance=0.2), {"loss": [1.0, 0.5]})
    p = c.save(tmp_path / "c.pt")
    d = LearnedController.load(p)
    assert d.config == c.config and d.history == c.history and d.tolerance == 0.2
    x = torch.randn(5, N_FEATURES)
    assert torch.equal(c.net(x), d.net(x))
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(Exception):
        LearnedController.load(tmp_path / "bad.pt")
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a navlit.hybrid.learned"):
        LearnedController.load(tmp_path / "other.pt")
    with pytest.raises(FileNotFoundError, match="train-controller"):
        LearnedController.load(tmp_path / "missing.pt")


def test_committed_checkpoint_is_small_and_has_its_provenance():
    assert CHECKPOINT.is_file() and CHECKPOINT.stat().st_size < 1_000_000
    assert (CHECKPOINT.parent / (CHECKPOINT.name + ".provenance.json")).is_file()


# --------------------------------------------------------------------------- the trained controller
def test_trained_controller_drives_down_a_straight_corridor(trained):
    """Stage 1 rules: spawn at (1, 1) facing anywhere; the waypoints are the corridor's cells."""
    env = VecNavMazeEnv(_corridor(), 8, NavConfig.stage(1), seed=0)
    obs, info = env.reset()
    ctrl = trained(env)
    goal = np.array([1, 5])
    done_at = np.full(8, -1)
    for t in range(120):
        cell = info["cell"]
        n = np.clip(goal[1] - cell[:, 1], 0, MAX_RUN)
        wp = np.stack([np.column_stack([np.ones(8, int), cell[:, 1] + k + 1]) for k in range(MAX_RUN)], 1)
        ctrl.observe(obs, info)
        a = ctrl.act(info["pose"], cell, wp, n)
        obs, _, _, info = env.step(a)
        d = np.hypot(info["pose"][:, 0] - 5.5, info["pose"][:, 1] - 1.5)
        done_at[(done_at < 0) & (d < 0.25)] = t + 1
    assert (done_at > 0).all(), done_at
    # 4 cells at 8 steps each, plus at most a half turn (16 steps) and a little
    assert done_at.max() <= 4 * 8 + 16 + 12


def test_trained_controller_reaches_waypoints_on_unseen_mazes(trained):
    from navlit.nav.protocols import test_mazes

    r = waypoint_benchmark(trained, test_mazes(4), n_envs=8, steps=150, seed=5)
    assert r["segments"] >= 20 and r["success_rate"] >= 0.9


def test_learned_hybrid_agent_finds_goals(trained):
    r = evaluate(LearnedHybridAgent(trained), generate_maze(7, seed=3), episodes=2,
                 config=NavConfig(episode_steps=400))
    assert r["agent"] == "hybrid-learned" and r["mean"]["goal_hits"] >= 2


def test_the_controller_is_its_own_factory_and_keeps_pure_pursuits_interface(trained):
    env = VecNavMazeEnv(generate_maze(7, seed=3), 3, NavConfig(), seed=0)
    a, b = trained(env), trained(env)
    assert a is not b and a.net is b.net
    st = HybridAgent(controller=trained).initial_state(env)
    assert isinstance(st.controller, LearnedController)


# --------------------------------------------------------------------------- bad input
def test_bad_inputs_raise_clear_errors(trained):
    c = trained()
    z = np.zeros((2, 3))
    with pytest.raises(RuntimeError, match="observe"):
        c.act(z, np.zeros((2, 2), int), np.zeros((2, 4, 2), int), np.zeros(2, int))
    with pytest.raises(ValueError, match="pose"):
        c.act(np.zeros((2, 2)), np.zeros((2, 2), int), np.zeros((2, 4, 2), int), np.zeros(2, int))
    with pytest.raises(ValueError, match="n must be"):
        straight_targets(z, np.zeros((2, 2), int), np.zeros((2, 4, 2), int), [5, 0])
    with pytest.raises(ValueError, match="max_run"):
        straight_targets(z, np.zeros((2, 2), int), np.zeros((2, 4, 2), int), [0, 0], max_run=0)
    with pytest.raises(TypeError, match="info"):
        c.observe(None, {"pose": z})
    with pytest.raises(ValueError, match="depth"):
        scan_ranges(np.zeros((2, 10, 84)))
    with pytest.raises(ValueError, match="ranges"):
        pool_scan(np.zeros((2, 13)))
    with pytest.raises(ValueError, match="goal_xy"):
        controller_features(np.zeros((2, N_BEAMS)), z, np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match="gamma"):
        ControllerConfig(gamma=1.0)
    with pytest.raises(ValueError, match="total_steps"):
        ControllerConfig(total_steps=0)
    with pytest.raises(TypeError, match="config"):
        train_controller({"total_steps": 10})
    with pytest.raises(TypeError, match="LearnedController"):
        LearnedHybridAgent(PurePursuit())
    with pytest.raises(TypeError, match="QNet"):
        LearnedController(torch.nn.Linear(3, 4))
    with pytest.raises(TypeError, match="act"):
        waypoint_benchmark(object(), [generate_maze(7, seed=0)])
    with pytest.raises(ValueError, match="u must be"):
        segment_goals(np.zeros((1, 3, 3), bool), [[1, 1]], [[0, 0]], [1.0], [True], np.zeros((1, 2), np.int64))


# --------------------------------------------------------------------------- the experiment's wiring
def test_make_agent_names_the_learned_hybrid(tmp_path):
    from navlit.hybrid.protocols import make_agent

    assert isinstance(make_agent("hybrid-learned"), LearnedHybridAgent)
    a = make_agent("hybrid:learned")
    assert isinstance(a, LearnedHybridAgent) and a.name == "hybrid-learned"
    assert isinstance(make_agent(f"hybrid:{CHECKPOINT}"), LearnedHybridAgent)
    with pytest.raises(FileNotFoundError, match="controller checkpoint"):
        make_agent(f"hybrid:{tmp_path / 'none.pt'}")
    with pytest.raises(ValueError, match="learned"):
        make_agent("hybrid:nonsense")


def test_nav_rows_are_the_committed_navA3C_run_on_stage_5_conditions():
    from navlit.hybrid.protocols import NAV_RUNS, _nav_rows

    for name in ("unseen", "planning"):
        rows = _nav_rows(name)
        assert rows and {r["run"] for r in rows} <= set(NAV_RUNS)
        assert all(r["condition"] == {"apples": True, "random_textures": True} for r in rows)


def test_experiment_add_keeps_the_other_agents_rows(tmp_path):
    from navlit.hybrid.protocols import run_experiment

    run_experiment(tmp_path, agents=["oracle"], planning_episodes=1)
    run_experiment(tmp_path, agents=["wall-follower"], planning_episodes=1, add=True)
    import json

    unseen = json.loads((tmp_path / "unseen.json").read_text())
    assert [r["agent"] for r in unseen["rows"]] == ["oracle", "wall-follower"]
    prov = json.loads((tmp_path / "unseen.json.provenance.json").read_text())
    assert prov["kept_rows"]["agents"] == ["oracle"]
    targets = json.loads((tmp_path / "targets.json").read_text())["targets"]
    assert {t["agent"] for t in targets} == {"oracle", "wall-follower"}
