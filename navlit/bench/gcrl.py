"""Chapter 6: env steps/s, DDPG updates/s, and reward computations and wall time to reach 0.9
test success on FetchReach (1 cm) for HER vs ours (same seeds, same process, one worker with the
reference sizes: 10 cycles × 2 episodes, 40 updates of 256 per cycle)."""

from __future__ import annotations

import time

import numpy as np

from . import timeit


def _to_success(method: str, seed: int, max_epochs: int, quick: bool) -> dict:
    import torch

    from ..gcrl.her_ddpg import HerConfig, train

    torch.set_num_threads(1)
    kw = dict(n_cycles=2, n_batches=5, n_test_rollouts=2) if quick else {}
    cfg = HerConfig(task="FetchReach", method=method, n_epochs=max_epochs, seed=seed, distance_threshold=0.01, **kw)
    t0 = time.perf_counter()
    hist = train(cfg, progress=None, stop=lambda r: r["success_rate"] >= 0.9)
    hit = next((h for h in hist if h["success_rate"] >= 0.9), None)
    return {"epochs": hit["epoch"] if hit else None, "reward_computations": hit["reward_computations"] if hit else None,
            "thesis_formula": hit["thesis_formula"] if hit else None, "s": hit["wall_s"] if hit else None,
            "total_s": time.perf_counter() - t0, "last_success": hist[-1]["success_rate"]}


def run(quick: bool = False) -> list[dict]:
    import torch

    from ..gcrl import make_env
    from ..gcrl.her_ddpg import Agent, HerConfig
    from ..gcrl.replay import EpisodeBuffer, sample_her

    torch.set_num_threads(1)
    env = make_env("FetchReach", seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (50, 4))

    def episode():
        env.reset()
        for a in actions:
            env.step(a)

    t_ep = timeit(episode, min_time=0.2 if quick else 1.0)
    cfg = HerConfig(task="FetchReach", method="ours")
    agent = Agent(cfg, 10, 3, 4)
    rng = np.random.default_rng(0)
    buf = EpisodeBuffer(8, 50, 10, 3, 4)
    buf.store({"o": rng.normal(size=(8, 51, 10)), "ag": rng.normal(size=(8, 51, 3)), "g": rng.normal(size=(8, 50, 3)),
               "u": rng.uniform(-1, 1, (8, 50, 4)), "r": -np.ones((8, 50))})
    batch = sample_her(buf, 256, rng, future_prob=0.8)
    t_up = timeit(lambda: agent.update(batch), min_time=0.2 if quick else 1.0)
    rows = [{"metric": "env_steps_per_s", "value": 50 / t_ep, "unit": "steps/s", "env": "FetchReach-v4"},
            {"metric": "updates_per_s", "value": 1 / t_up, "unit": "updates/s", "batch": 256,
             "net": "3x256 actor + critic"}]
    max_epochs = 1 if quick else 20
    for seed in (0,) if quick else (0, 1):
        for method in ("her", "ours"):
            r = _to_success(method, seed, max_epochs, quick)
            sfx = "" if seed == 0 else f"_seed{seed}"
            rows += [{"metric": f"{method}_reward_computations_to_0p9{sfx}", "value": r["reward_computations"],
                      "unit": "rewards", "epochs": r["epochs"], "thesis_formula": r["thesis_formula"], "seed": seed,
                      "max_epochs": max_epochs, "last_success": r["last_success"]},
                     {"metric": f"{method}_s_to_0p9{sfx}", "value": r["s"], "unit": "s", "epochs": r["epochs"],
                      "seed": seed}]
    return rows
