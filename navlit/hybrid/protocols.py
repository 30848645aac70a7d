"""Chapter 7 experiment and benchmark protocols (the command lines ``python -m navlit.experiments
hybrid`` and ``python -m navlit.bench hybrid`` are thin wrappers over these).

:func:`run_experiment` evaluates the hybrid navigator, its ablations (oracle map in place of the
built one; the forward-model BP map in place of the inverse model) and Chapter 5's scripted
references (wall follower, BFS oracle) with :func:`navlit.nav.evaluate.evaluate` on

* the same 100 unseen maps as Chapter 5 (:func:`navlit.nav.protocols.test_mazes`, the test split
  of :func:`navlit.nav.mazes.maze_split`), stage 5 rules (random goal and spawn, apples, random
  textures), 1 episode per map and seed as Chapter 5's ``unseen.json``, so the episodes are the
  same ones;
* the planning maps Square / Wrench / Goal (stage 1 rules: the map file's goal and spawn), 100
  episodes each, with the shortest-path choice rate (§5.5.1).

The ``hybrid-learned`` rows use the learned goal-conditioned controller of
:mod:`navlit.hybrid.learned` (Chapter 6's method) in place of pure pursuit, from the checkpoint
``controller.pt`` (``train_controller=True`` trains it first and also writes ``controller.json``:
its training log and the waypoint benchmark against pure pursuit on the unseen maps).

The NavA3C+D1D2L rows (run :data:`NAV_RUNS`, the agent whose checkpoint Chapter 5 commits,
``book/results/nav/checkpoints/stage5_n1000.pt``) come from Chapter 5's committed
``book/results/nav/{unseen,planning}.json``, which hold them on the same 100 unseen maps and
episodes, or are evaluated here from ``nav_checkpoint``. Files: ``unseen.json`` and
``planning.json`` with rows in Chapter 5's eval-row format (:mod:`navlit.nav.protocols`, results format),
plus ``targets.json`` (the issue's three targets, measured). With ``add=True`` only the named
agents are evaluated and the other rows of the existing files are kept.

:func:`benchmark`: ``steps_per_s`` — env-steps/s of the hybrid agent with mapping, planning and
control, env included, 64 envs on one core (numba with one thread); ``replan_ms`` — median time
of one replan (Dijkstra to the goal and the frontier fallback) on a 9×9 maze map.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .. import config
from ..results import provenance, write_result
from .agent import MAPS, HybridAgent

__all__ = ["AGENTS", "make_agent", "run_experiment", "train_learned_controller", "benchmark", "TARGETS",
           "PLANNING_MAPS", "NAV_RUNS", "CONTROLLER"]

#: the committed learned controller (written by ``python -m navlit.experiments hybrid --full
#: --train-controller``)
CONTROLLER = "controller.pt"
#: Chapter 5's NavA3C+D1D2L runs shown beside the hybrid (the one whose checkpoint is committed)
NAV_RUNS = ("stage5_n1000",)

#: agent name -> constructor (the rows of the Chapter 7 table)
AGENTS = {
    "hybrid": lambda: HybridAgent("inverse"),
    "hybrid-bp": lambda: HybridAgent("bp"),
    "hybrid-oracle-map": lambda: HybridAgent("oracle", name="hybrid-oracle-map"),
    "hybrid-learned": lambda: _learned_agent(None),
    "wall-follower": lambda: "wall-follower",
    "oracle": lambda: "oracle",
}
PLANNING_MAPS = ("square", "wrench", "goal")
#: the issue's targets: (metric, eval set, comparison, value)
TARGETS = (("latency_1_gt_1", "unseen", ">", 1.0), ("distance_inefficiency", "unseen", "<=", 1.2),
           ("shortest_path_choice", "planning", ">=", 0.9))
THESIS_NAVA3C_PLANNING = {"square": 0.504, "wrench": 0.329, "goal": 0.426}


def _learned_agent(checkpoint=None, map: str = "inverse"):
    """The hybrid with the learned controller of ``checkpoint`` (default: the committed one)."""
    from .learned import LearnedController, LearnedHybridAgent

    path = Path(checkpoint) if checkpoint is not None else config.results_path("hybrid", CONTROLLER)
    return LearnedHybridAgent(LearnedController.load(path), map)


def make_agent(name: str, controller=None):
    """The agent of a Chapter 7 row by name (:data:`AGENTS`), the ``--agent hybrid[:...]`` spelling
    of Chapter 5's evaluation command line, or NavA3C from a checkpoint path.

    Parameters
    ----------
    name : a key of :data:`AGENTS`; ``"hybrid:<map>"`` with ``<map>`` one of
        :data:`navlit.hybrid.agent.MAPS`; ``"hybrid:learned"`` (the learned controller) or
        ``"hybrid:<file>.pt"`` (the learned controller of that checkpoint); or a NavA3C
        checkpoint file.
    controller : learned-controller checkpoint for ``hybrid-learned`` / ``hybrid:learned``
        (default: the committed ``book/results/hybrid/controller.pt``).
    """
    if name in ("hybrid-learned", "hybrid:learned"):
        return _learned_agent(controller)
    if name in AGENTS:
        return AGENTS[name]()
    if name.startswith("hybrid:"):
        kind = name.split(":", 1)[1]
        if kind in MAPS:
            return HybridAgent(kind)
        if kind.endswith(".pt"):
            return _learned_agent(kind)
        raise ValueError(f"--agent {name!r}: after 'hybrid:' give a map ({', '.join(MAPS)}), 'learned' "
                         f"or a learned-controller checkpoint file (.pt)")
    p = Path(name)
    if p.is_file():
        from ..nav.a2c import NavA3CAgent

        return NavA3CAgent(p, greedy=False)
    raise ValueError(f"unknown agent {name!r}: one of {sorted(AGENTS)} or a NavA3C checkpoint file")


def _nav_rows(name: str) -> list[dict]:
    """Chapter 5's NavA3C rows (runs :data:`NAV_RUNS`) of results file ``name``, stage 5
    conditions (apples, random textures); none if the file is not there."""
    try:
        from ..results import read_result

        data, _ = read_result("nav", f"{name}.json")
    except Exception:  # noqa: BLE001 - no Chapter 5 results yet
        return []
    return [r for r in data.get("rows", []) if r.get("kind") == "trained" and r.get("run") in NAV_RUNS
            and r.get("condition", {}) == {"apples": True, "random_textures": True}]


def _read_rows(path: Path) -> list[dict]:
    import json

    try:
        return list(json.loads(Path(path).read_text()).get("rows", []))
    except (OSError, ValueError):
        return []


def _kept(path: Path, old: list[dict], rows: list[dict]) -> dict:
    """Provenance of the rows an ``add`` run kept: their agents and the run that computed them."""
    kept = sorted({r["agent"] for r in rows if any(r is o for o in old)})
    if not kept:
        return {}
    import json

    try:
        before = json.loads(Path(str(path) + ".provenance.json").read_text())
    except (OSError, ValueError):
        before = {}
    return {"kept_rows": {"agents": kept, **{k: before.get(k) for k in ("command", "git_commit", "date")}}}


def train_learned_controller(out, *, full: bool = False, seed: int = config.SEED, command=None,
                             progress: bool = False) -> list[Path]:
    """Train the learned controller (:func:`navlit.hybrid.learned.train_controller`; the default
    :class:`~navlit.hybrid.learned.ControllerConfig` with ``full``, else its quick one), write
    ``controller.pt`` and ``controller.json`` (training log; :func:`~navlit.hybrid.learned.waypoint_benchmark`
    of it and of pure pursuit on the unseen maps, which training never sees) with provenance.

    Returns the written paths.
    """
    import resource

    from ..nav.protocols import test_mazes
    from .control import PurePursuit
    from .learned import ControllerConfig, train_controller, waypoint_benchmark

    out = Path(out)
    cfg = ControllerConfig() if full else ControllerConfig.quick()
    log = (lambda s, **m: print(f"controller {s} env steps: " + ", ".join(f"{k} {v:.3g}" for k, v in m.items()),
                                flush=True)) if progress else None
    t0 = time.perf_counter()
    ctrl = train_controller(cfg, seed=seed, log=log)
    train_s = time.perf_counter() - t0
    prov = provenance(wall_time_s=train_s, seeds=[seed], command=command, full=bool(full),
                      controller_config=cfg.to_dict(), cpu_s=ctrl.history["cpu_s"][-1])
    written = [ctrl.save(out / CONTROLLER, prov)]
    n_maps, steps = (100, 1200) if full else (8, 200)
    mazes = test_mazes(n_maps)
    bench = {}
    for key, c in (("learned", ctrl), ("pure-pursuit", PurePursuit())):
        c0 = time.process_time()
        bench[key] = {**waypoint_benchmark(c, mazes, n_envs=n_maps, steps=steps, seed=seed + 1),
                      "cpu_s": time.process_time() - c0}
    data = {"full": bool(full), "seed": int(seed), "config": cfg.to_dict(), "history": ctrl.history,
            "train_cpu_s": ctrl.history["cpu_s"][-1], "train_wall_s": train_s,
            "benchmark": {"mazes": f"the first {n_maps} unseen test maps", "steps_per_env": steps,
                          "n_envs": n_maps, **bench},
            "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    prov = provenance(wall_time_s=time.perf_counter() - t0, seeds=[seed], command=command, full=bool(full))
    written.append(write_result(out / "controller.json", data, prov))
    return written


def _label(r: dict, agent: str, eval_set: str, stage: int, **more) -> dict:
    return {"agent": agent, "kind": "baseline" if agent in ("wall-follower", "oracle") else "hybrid",
            "run": None, "stage": stage, "n_train_maps": None, "eval_set": eval_set,
            "condition": {"apples": True, "random_textures": True}, **more, **r}


def run_experiment(out, *, full: bool = False, seed: int = config.SEED, agents=None, nav_checkpoint=None,
                   progress: bool = False, command=None, planning_episodes: int | None = None,
                   controller=None, train_controller: bool = False, add: bool = False) -> list[Path]:
    """Evaluate every Chapter 7 agent on the unseen and the planning maps; write the results.

    Parameters
    ----------
    out : folder for ``unseen.json``, ``planning.json``, ``targets.json`` (with sidecars).
    full : the book's sizes (100 maps x 1 episode, 100 episodes per planning map, 1200 steps);
        else 2 maps, 2 planning episodes, 200 steps.
    agents : names from :data:`AGENTS` (default all).
    nav_checkpoint : a NavA3C+D1D2L checkpoint to evaluate beside them (optional).
    planning_episodes : episodes per planning map (default 100 with ``full``, else 2).
    controller : learned-controller checkpoint of the ``hybrid-learned`` rows (default:
        ``out/controller.pt`` if it exists, else the committed one).
    train_controller : first train the learned controller (:func:`train_learned_controller`).
    add : keep the rows of the agents not evaluated now from the existing files in ``out``.

    Returns the written paths.
    """
    from ..nav.env import NavConfig
    from ..nav.evaluate import evaluate
    from ..nav.mazes import planning_maps
    from ..nav.protocols import test_mazes

    names = list(agents or AGENTS)
    for n in names:
        if n not in AGENTS:
            raise ValueError(f"unknown agent {n!r}: one of {sorted(AGENTS)}")
    if nav_checkpoint is not None:
        names.append(str(nav_checkpoint))
    n_maps = 100 if full else 2
    steps = 1200 if full else 200
    plan_eps = int(planning_episodes or (100 if full else 2))
    out = Path(out)
    written = []
    if train_controller:
        written += train_learned_controller(out, full=full, seed=seed, command=command, progress=progress)
    if controller is None and (out / CONTROLLER).is_file():
        controller = out / CONTROLLER
    old_unseen = _read_rows(out / "unseen.json") if add else []
    old_planning = _read_rows(out / "planning.json") if add else []
    # ---- unseen maps (stage 5 rules, as Chapter 5's unseen.json)
    t0 = time.perf_counter()
    mazes = test_mazes(n_maps)
    cfg = NavConfig.stage(5, episode_steps=steps)
    rows = []
    for n in names:
        r = evaluate(make_agent(n, controller), mazes, episodes=1, seed=seed, config=cfg, progress=progress)
        rows.append(_label(r, r["agent"] if n not in AGENTS else n, "unseen", 5))
    labels = {r["agent"] for r in rows}
    rows = [r for r in old_unseen if r["agent"] not in labels and "reference" not in r] + rows
    rows += [dict(r, reference="book/results/nav/unseen.json") for r in _nav_rows("unseen")] if full else []
    unseen = {"n_test_maps": len(mazes), "test_maps": [m.name for m in mazes], "episode_steps": steps,
              "full": bool(full), "seed": int(seed), "rows": rows}
    prov = provenance(wall_time_s=time.perf_counter() - t0, seeds=[seed], command=command, full=bool(full),
                      **_kept(out / "unseen.json", old_unseen, rows))
    written.append(write_result(out / "unseen.json", unseen, prov))
    # ---- planning maps (stage 1 rules)
    t0 = time.perf_counter()
    pm = planning_maps()
    cfg1 = NavConfig.stage(1, episode_steps=steps)
    prow = []
    for n in names:
        for key in PLANNING_MAPS:
            r = evaluate(make_agent(n, controller), pm[key], episodes=plan_eps, seed=seed, config=cfg1,
                         planning=True, progress=progress)
            prow.append(_label(r, r["agent"] if n not in AGENTS else n, "planning", 1, planning_map=key))
    labels = {r["agent"] for r in prow}
    prow = [r for r in old_planning if r["agent"] not in labels and "reference" not in r] + prow
    prow += [dict(r, reference="book/results/nav/planning.json") for r in _nav_rows("planning")] if full else []
    planning = {"maps": list(PLANNING_MAPS), "episodes": plan_eps, "episode_steps": steps, "full": bool(full),
                "seed": int(seed), "thesis_nava3c": THESIS_NAVA3C_PLANNING, "rows": prow}
    prov = provenance(wall_time_s=time.perf_counter() - t0, seeds=[seed], command=command, full=bool(full),
                      **_kept(out / "planning.json", old_planning, prow))
    written.append(write_result(out / "planning.json", planning, prov))
    # ---- the targets, measured
    targets = []
    for metric, where, op, value in TARGETS:
        src = rows if where == "unseen" else prow
        for agent in sorted({r["agent"] for r in src}):
            vals = [r["mean"].get(metric) for r in src if r["agent"] == agent]
            vals = [v for v in vals if v is not None]
            got = float(np.mean(vals)) if vals else None
            ok = None if got is None else bool({">": got > value, "<=": got <= value, ">=": got >= value}[op])
            targets.append({"metric": metric, "eval_set": where, "agent": agent, "target": f"{op} {value}",
                            "value": got, "met": ok})
    prov = provenance(wall_time_s=0.0, seeds=[seed], command=command, full=bool(full))
    written.append(write_result(out / "targets.json", {"targets": targets, "full": bool(full)}, prov))
    return written


def benchmark(quick: bool = False) -> list[dict]:
    """Rows ``steps_per_s`` and ``replan_ms`` (module docstring); one core, one numba thread."""
    import numba

    from ..nav.env import NavConfig, VecNavMazeEnv
    from ..nav.mazes import maze_split
    from ..results import timer
    from .mapping import InverseModelMap, depth_scan
    from .planning import Planner

    old = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        n_envs = 16 if quick else 64
        steps = 20 if quick else 200
        mazes = maze_split()["test"][:n_envs]
        env = VecNavMazeEnv(mazes, n_envs, NavConfig(episode_steps=1200).replace(static_map=True), seed=0)
        agent = HybridAgent()
        obs, info = env.reset()
        state = agent.initial_state(env)
        for _ in range(10):
            a, state = agent.act(obs, info, state)
            obs, _, _, info = env.step(a)
        t0 = time.perf_counter()
        for _ in range(steps):
            a, state = agent.act(obs, info, state)
            obs, _, _, info = env.step(a)
        dt = time.perf_counter() - t0
        sps = n_envs * steps / dt
        # one replan on a 9x9 maze map: the map after a few hundred steps, the goal known
        m = mazes[0]
        cells = np.where(m.walls, 1, 0).astype(np.int8)
        p = Planner(1, m.shape)
        goal, me = m.open_cells()[0], m.open_cells()[-1]
        p.replan(0, cells, goal, me)
        tm = timer(lambda: p.replan(0, cells, goal, me), min_time=0.05 if quick else 0.2)
        replan_ms = 1e3 * tm.median
    finally:
        numba.set_num_threads(old)
    return [{"metric": "steps_per_s", "value": sps, "unit": "env-steps/s", "n_envs": n_envs, "target": 2000,
             "meets_target": bool(sps >= 2000), "threads": 1},
            {"metric": "replan_ms", "value": replan_ms, "unit": "ms", "map": "9x9"}]
