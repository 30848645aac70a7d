"""Chapter 1 grid world: map, localize and plan over many random worlds.

For each sensor-noise level and each episode: a random world, a wander of ``--map-steps``
steps that builds a map with the inverse sensor model (eq 1.1), then a closed-loop run from an
unknown start to a random goal, localizing with the histogram filter on the *estimated* map
(eq 1.2) and acting by QMDP on its value function (eq 1.3). Writes ``gridnav.json``.
"""

from __future__ import annotations

import time

import numpy as np
from tqdm.auto import tqdm

from .. import intro as I
from . import provenance, write_result

SIGMAS = (0.0, 0.5, 1.0, 1.5, 2.0)
MAP_STEPS = (0, 50, 200, 800)  # 0 = navigate on the true map


def add_arguments(p) -> None:
    p.add_argument("--episodes", type=int, default=None, help="episodes per setting (default 200 full, 30 else)")


def episode(seed: int, sigma: float, map_steps: int, shape=(24, 36)) -> dict:
    """One world, one map-building wander, one navigation run; returns its measurements."""
    rng = np.random.default_rng(seed)
    occ = I.make_gridworld(shape, seed=seed)
    sensor, motion = I.SensorModel(sigma=sigma), I.MotionModel()
    free = np.argwhere(~occ)
    start, goal, wstart = (tuple(free[k]) for k in rng.choice(len(free), 3, replace=False))
    if map_steps:
        poses, _, z = I.wander(occ, wstart, map_steps, motion, sensor, rng)
        lo = I.inverse_sensor_update(np.zeros(occ.shape), poses, z, sensor.max_range)
        est, seen = I.map_estimate(lo)
        fmap = I.map_for_planning(est, keep_free=(start, goal))
        map_acc = float((est == occ)[seen].mean()) if seen.any() else float("nan")
        coverage = float(seen.mean())
    else:
        fmap, map_acc, coverage = occ, 1.0, 1.0
    run = I.navigate(occ, start, goal, sensor, motion, rng, map_for_filter=fmap, keep_beliefs=0)
    correct = np.all(run.estimates == run.poses[: len(run.estimates)], axis=1)
    wrong = np.flatnonzero(~correct)
    localized_at = int(wrong[-1] + 1) if wrong.size else 0
    return {"reached": bool(run.reached), "steps": run.steps, "optimal": run.optimal_steps,
            "localized_at": localized_at if localized_at < len(correct) else None,
            "map_accuracy": map_acc, "coverage": coverage}


def evaluate(n_episodes: int, sigmas=SIGMAS, map_steps=MAP_STEPS, seed: int = 0, progress: bool = True) -> dict:
    """Run :func:`episode` for every (sigma, map_steps) setting; summary statistics per setting."""
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes!r}")
    rows = []
    settings = [(s, m) for s in sigmas for m in map_steps]
    bar = tqdm(total=len(settings) * n_episodes, desc="gridnav", disable=not progress)
    for s, m in settings:
        eps = []
        for k in range(n_episodes):
            eps.append(episode(seed + 1000 * k + 7, s, m))
            bar.update()
        reached = np.array([e["reached"] for e in eps])
        ratio = np.array([e["steps"] / max(e["optimal"], 1) for e in eps if e["reached"]])
        loc = np.array([e["localized_at"] for e in eps if e["localized_at"] is not None], float)
        rows.append({"sigma": s, "map_steps": m, "episodes": n_episodes,
                     "success_rate": float(reached.mean()),
                     "steps_over_optimal_median": float(np.median(ratio)) if ratio.size else None,
                     "localized_at_median": float(np.median(loc)) if loc.size else None,
                     "map_accuracy_mean": float(np.nanmean([e["map_accuracy"] for e in eps])),
                     "coverage_mean": float(np.mean([e["coverage"] for e in eps]))})
    bar.close()
    return {"settings": rows, "shape": [24, 36], "sensor": {"max_range": 8, "p_random": 0.05},
            "motion": {"p_move": 0.9}, "gamma": 0.98}


def run(args) -> None:
    n = args.episodes or (200 if args.full else 30)
    t0 = time.perf_counter()
    data = evaluate(n, seed=args.seed)
    wall = time.perf_counter() - t0
    path = write_result(args.out / "gridnav.json", data,
                        provenance(wall_time_s=wall, seeds=[args.seed], episodes_per_setting=n))
    for r in data["settings"]:
        print(f"sigma={r['sigma']:.1f} map_steps={r['map_steps']:4d} success={r['success_rate']:.3f} "
              f"steps/opt={r['steps_over_optimal_median']} localized_at={r['localized_at_median']} "
              f"map_acc={r['map_accuracy_mean']:.3f} coverage={r['coverage_mean']:.3f}")
    print(f"wrote {path} ({wall:.1f} s)")
