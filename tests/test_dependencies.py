"""Every dependency imports, and the pinned mujoco works with gymnasium-robotics' Fetch tasks,
so a bad pin fails here rather than in Chapter 6."""

import importlib

import numpy as np
import pytest

MODULES = ["numpy", "scipy", "numba", "sympy", "cv2", "torch", "gymnasium", "gymnasium_robotics",
           "mujoco", "meshcat", "matplotlib", "pooch", "tqdm", "hypothesis", "nbmake", "xdist"]


@pytest.mark.parametrize("name", MODULES)
def test_imports(name):
    importlib.import_module(name)


def test_torch_is_the_cpu_build():
    import torch

    assert torch.__version__.startswith("2.13.0")
    assert not torch.version.cuda


def test_mujoco_below_3_12():
    import mujoco

    major, minor = (int(x) for x in mujoco.__version__.split(".")[:2])
    assert (major, minor) < (3, 12)


def test_fetch_reach_v4_steps():
    import gymnasium as gym
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    env = gym.make("FetchReach-v4")
    env.unwrapped.distance_threshold = 0.01
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
    env.action_space.seed(0)
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert obs["observation"].shape == (10,) and np.isfinite(obs["observation"]).all()
    assert reward in (-1.0, 0.0) and "is_success" in info
    r = env.unwrapped.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
    assert r == reward
    env.close()


def test_numba_compiles():
    import numba

    @numba.njit(cache=False)
    def f(x):
        s = 0.0
        for v in x:
            s += v
        return s

    assert f(np.arange(5.0)) == 10.0
