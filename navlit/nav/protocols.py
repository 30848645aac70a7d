"""Chapter 5 experiment protocols: the training runs of the 5-stage benchmark (§5.4.1), their
evaluation (§5.4.2, §5.5, §5.5.1) and the collection into ``book/results/nav/``.

* :data:`RUNS` — the run specs (:class:`RunSpec`): stages 1–4 on a chosen static map
  (``stage{k}_m{id:04d}``) and stage 5 on the first N ∈ {1, 10, 100, 500, 1000} of the 1000
  training maps (``stage5_n{N}``), all on navlit's 9×9 mazes (:func:`navlit.nav.mazes.maze_split`)
  with 1200-step episodes, 16 envs per run, apples and random textures on (as the thesis trained).
* :func:`train_run` — one run, resumable: its folder ``run_root/<name>/`` holds the
  :func:`navlit.nav.a2c.train` checkpoint (keyed by the config hash; one per episode of the 16
  envs, i.e. every 19,200 env steps), so rerunning continues and a larger step budget extends it.
  The thesis trained up to 1e8 steps (App. A); the budget and the steps done are recorded.
* :func:`collect` — evaluates every checkpoint found (and the scripted baselines: random, wall
  follower, oracle) on its training map (stages 1–4), the 10 static maps (stage 5, Fig 5.4's
  "Rnd. Maze" row), the same 100 unseen maps (Fig 5.5; the apples × textures ablation for
  :data:`MAIN_RUN`, trained on 1000 maps, and for the baselines) and the Square / Wrench / Goal
  planning maps (§5.5.1, 100 episodes each; that run and the baselines), and writes
  ``stages.json``, ``unseen.json``, ``planning.json``, ``curves.json``, ``baselines.json`` and
  slim checkpoint copies ``checkpoints/<run>.pt`` (:func:`in_book` runs) with provenance (format:
  below). Evaluations are cached per checkpoint step count under
  ``run_root/_eval``, so collecting again only evaluates what changed; a run with no checkpoint
  left keeps its rows from the files already in ``out`` (copied verbatim, ``"carried_over"``).
* :func:`evaluate_cli` — ``python -m navlit.experiments nav --evaluate``: any agent on any folder
  of DeepMind Lab entity layers.

``python -m navlit.experiments nav`` is the thin command line over these functions.

Results format. Every evaluation row (``rows`` of ``stages.json``, ``unseen.json``,
``planning.json``, ``baselines.json``) holds ``agent``, ``kind`` (``"trained"`` or
``"baseline"``), ``run``, ``stage``, ``n_train_maps``, ``eval_set`` (``train_map``,
``static_maps``, ``unseen``, ``planning``; ``planning_map`` with the latter), ``condition``
(``apples``, ``random_textures``), ``env_steps`` / ``budget_steps`` of the run, ``episodes``,
``seed``, ``mean`` / ``std`` / ``n`` of the §5.4.2 metrics (``reward``, ``goal_hits``,
``latency_1_gt_1``, ``distance_inefficiency``; ``shortest_path_choice`` on the planning maps;
a metric with no defined value is left out) and ``maps`` (the same per map). ``curves.json`` has
``runs``: per run its spec (stage, maps, sizes, seed, config), ``budget_steps``, ``env_steps``,
``episodes``, ``updates``, ``wall_s``, ``steps_per_s``, ``checkpoint`` and ``history`` (per
training episode). Rows and runs copied from an earlier file carry ``"carried_over": true``.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import config
from ..results import SIDECAR_SUFFIX, Checkpoint, atomic_write, provenance, write_result
from .agents import SCRIPTED, make_agent
from .env import NavConfig, VecNavMazeEnv
from .mazes import N_TRAIN, STATIC_MAP_IDS, Maze, generate_maze, load_maze_dir, planning_maps

__all__ = ["RUN_ROOT", "RunSpec", "RUNS", "MAIN_RUN", "QUICK_RUNS", "BASELINES", "PLANNING", "THESIS_PLANNING",
           "CONDITIONS", "EvalSizes", "FULL_SIZES", "QUICK_SIZES", "plan", "maze_by_index", "train_mazes",
           "test_mazes", "make_env", "train_run", "find_checkpoint", "run_summary", "collect",
           "evaluate_cli", "make_eval_agent"]

#: Default folder of the run folders (outside ``book/``; only collected results are committed).
RUN_ROOT = config.REPO_ROOT / "_build" / "nav_runs"
#: The scripted reference agents of every table.
BASELINES = ("random", "wall-follower", "oracle")
#: The planning maps of §5.5.1 and the thesis' shortest-path choice rates (mean, std; fractions).
PLANNING = ("square", "wrench", "goal")
THESIS_PLANNING = {"square": {"mean": 0.504, "std": 0.128}, "wrench": {"mean": 0.329, "std": 0.251},
                   "goal": {"mean": 0.426, "std": 0.351}}
#: Evaluation conditions of the apples / texture ablation (Fig 5.5); the first is the training one.
CONDITIONS = ({"apples": True, "random_textures": True}, {"apples": False, "random_textures": True},
              {"apples": True, "random_textures": False}, {"apples": False, "random_textures": False})


@dataclass(frozen=True)
class RunSpec:
    """One training run of §5.4.1.

    Parameters
    ----------
    name : run folder name (``stage1_m0091``, ``stage5_n1000``).
    stage : 1..5 (:data:`navlit.nav.env.STAGES`).
    n_train_maps : training maps; stage 5 uses the first ``n_train_maps`` of the 1000 training maps.
    map_ids : indices into navlit's maze set of the static map(s) (stages 1–4), else None.
    budget_steps : env steps planned (the thesis: up to 1e8).
    n_envs : envs stepped together (one episode of all of them between checkpoints).
    episode_steps : episode length (1200 in the thesis).
    maze_size : 9 (the thesis' 9×9 mazes).
    seed : of the A2C run and its envs.
    lr : Adam learning rate. The thesis' 1e-4 (App. A) was per A3C worker: 16 workers each made
        an Adam step every 20 steps of its own env, i.e. 16 steps per 320 env steps; synchronous
        A2C makes one step of the 16 envs' mean gradient per 320 env steps. We scale the rate by
        √16 (the square-root rule for a 16× larger batch): 4e-4. ``stage1_m0091_lr1e-4`` is the
        same stage-1 run with 1e-4, for comparison.
    """

    name: str
    stage: int
    n_train_maps: int
    map_ids: tuple | None
    budget_steps: int
    n_envs: int = 16
    episode_steps: int = 1200
    maze_size: int = 9
    seed: int = 0
    lr: float = 4e-4

    def env_config(self) -> NavConfig:
        """The training rules: stage ``stage`` of §5.4.1, apples and random textures on."""
        return NavConfig.stage(self.stage, episode_steps=self.episode_steps)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _stage5_runs(budgets: dict, **kw) -> dict:
    return {f"stage5_n{n}": RunSpec(f"stage5_n{n}", 5, n, None, b, **kw) for n, b in budgets.items()}


#: The full runs, in priority order (the order :func:`plan` and the run queue use): a stage-1 run
#: on one static map (does the agent learn at all?), stage 5 on 1000 maps (the thesis' unseen-map
#: claim), stage 5 on 100, 10, 1 maps, stages 2–4 on the same static map, stage 5 on 500 maps.
#: Budgets fit two CPU cores over a few working sessions (≈ 1,000–2,300 env steps/s per core), i.e.
#: 0.3–4.5 % of the thesis' 1e8: stages 2–4 and stage 5 on 1–500 maps 1.536M steps each (80 episodes
#: of 16 envs, the same as stage 1 on map 91), stage 5 on 1000 maps 4M. Stage 1 also runs on the
#: other 9 of the 10 chosen static maps (300k steps each).
RUNS: dict[str, RunSpec] = {}
_S = STATIC_MAP_IDS[0]
RUNS.update({f"stage1_m{_S:04d}": RunSpec(f"stage1_m{_S:04d}", 1, 1, (_S,), 1_500_000)})
RUNS.update(_stage5_runs({1000: 4_000_000, 100: 1_536_000, 10: 1_536_000, 1: 1_536_000}))
RUNS.update({f"stage{k}_m{_S:04d}": RunSpec(f"stage{k}_m{_S:04d}", k, 1, (_S,), 1_536_000) for k in (2, 3, 4)})
RUNS.update(_stage5_runs({500: 1_536_000}))
RUNS.update({f"stage1_m{m:04d}": RunSpec(f"stage1_m{m:04d}", 1, 1, (m,), 300_000) for m in STATIC_MAP_IDS[1:3]})
RUNS[f"stage1_m{_S:04d}_lr1e-4"] = RunSpec(f"stage1_m{_S:04d}_lr1e-4", 1, 1, (_S,), 307_200, lr=1e-4)
RUNS.update({f"stage1_m{m:04d}": RunSpec(f"stage1_m{m:04d}", 1, 1, (m,), 300_000) for m in STATIC_MAP_IDS[3:10]})

#: The run evaluated on the planning maps and under the apples / textures ablation (the thesis:
#: the agent trained on 1000 maps); in quick mode the stage-5 run with most maps.
MAIN_RUN = "stage5_n1000"

#: The tiny runs of quick mode (tests, ``nav`` without ``--full``): 2 envs, 40-step episodes.
QUICK_RUNS: dict[str, RunSpec] = {
    f"stage1_m{_S:04d}": RunSpec(f"stage1_m{_S:04d}", 1, 1, (_S,), 80, n_envs=2, episode_steps=40),
    "stage5_n10": RunSpec("stage5_n10", 5, 10, None, 80, n_envs=2, episode_steps=40),
}


@dataclass(frozen=True)
class EvalSizes:
    """How much every evaluation runs: episodes per map of each evaluation set, how many of the
    100 unseen and 10 static maps, and the episode length."""

    train_map_episodes: int = 10  # stages 1-4, on the run's own map
    static_map_episodes: int = 3  # stage 5 on each of the 10 static maps
    unseen_episodes: int = 1  # per unseen map and condition (100 maps -> 100 episodes)
    ablation_all_runs: bool = False  # the 4 conditions for every stage-5 run, else only the one with most maps
    planning_episodes: int = 100  # §5.5.1: 100 episodes per planning map
    n_test_maps: int = 100
    n_static_maps: int = 10
    episode_steps: int = 1200
    batch_size: int = 100


FULL_SIZES = EvalSizes()
QUICK_SIZES = EvalSizes(train_map_episodes=2, static_map_episodes=1, unseen_episodes=1, planning_episodes=2,
                        n_test_maps=3, n_static_maps=2, episode_steps=40, batch_size=16, ablation_all_runs=True)


def plan(full: bool, names=None) -> list[RunSpec]:
    """The run specs of a mode (all of :data:`RUNS` with ``full``, else :data:`QUICK_RUNS`), or the
    named ones, in priority order. Raises ValueError for an unknown name."""
    runs = RUNS if full else QUICK_RUNS
    if names is None:
        return list(runs.values())
    bad = [n for n in names if n not in runs]
    if bad:
        raise ValueError(f"unknown run(s) {bad}; the {'full' if full else 'quick'} runs are {list(runs)}")
    return [runs[n] for n in names]


# ------------------------------------------------------------------------------ mazes
@functools.lru_cache(maxsize=4096)
def maze_by_index(i: int, size: int = 9, seed: int = 0) -> Maze:
    """Maze ``i`` of navlit's maze set, exactly as :func:`navlit.nav.mazes.generate_maze_set` makes
    it (train = 0..999, unseen test = 1000..1099), without generating the others."""
    return generate_maze(size, seed=(int(seed), int(i)), extra_openings=0.35, name=f"nav-{size}-{seed}-{int(i):04d}")


def train_mazes(spec: RunSpec) -> list[Maze]:
    """The training maps of a run: its static map(s), or the first ``n_train_maps`` training maps."""
    ids = spec.map_ids if spec.map_ids is not None else range(spec.n_train_maps)
    return [maze_by_index(i, spec.maze_size) for i in ids]


def test_mazes(n: int = 100, size: int = 9) -> list[Maze]:
    """The first ``n`` of the 100 unseen test maps (indices 1000..1099), never used in training."""
    return [maze_by_index(N_TRAIN + i, size) for i in range(n)]


def make_env(spec: RunSpec, rank: int = 0) -> VecNavMazeEnv:
    """The training env of a run (worker ``rank``)."""
    seed = spec.seed if rank == 0 else np.random.SeedSequence([spec.seed, rank])
    return VecNavMazeEnv(train_mazes(spec), spec.n_envs, spec.env_config(), seed=seed)


# ------------------------------------------------------------------------------ training
def _a2c_config(spec: RunSpec, steps: int | None, overrides: dict | None):
    from .a2c import A2CConfig

    kw = {"lr": spec.lr, **(overrides or {})}
    return A2CConfig(seed=spec.seed, total_steps=int(steps or spec.budget_steps), **kw)


def train_run(spec: RunSpec, run_root=RUN_ROOT, steps: int | None = None, *, workers: int = 1,
              progress: bool = True, a2c_overrides: dict | None = None, echo: bool = True):
    """Train (or resume, or extend) one run to ``steps`` env steps (default its budget).

    The folder ``run_root/<name>/`` gets ``spec.json``, ``commands.txt`` (one line per call) and the
    A2C checkpoint (:func:`navlit.nav.a2c.checkpoint_path`), written after every episode of all
    ``n_envs`` envs. With ``echo`` one line per episode is printed (run, steps, return, goal hits,
    steps/s). Returns the :class:`navlit.nav.a2c.TrainResult`.
    """
    import sys

    import torch

    from .a2c import checkpoint_path, describe_env, train

    torch.set_num_threads(1)
    run_dir = Path(run_root) / spec.name
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write(run_dir / "spec.json", json.dumps(spec.to_dict(), indent=1) + "\n")
    with open(run_dir / "commands.txt", "a") as f:
        f.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} steps={steps or spec.budget_steps} workers={workers} "
                f"{' '.join(sys.argv)}\n")
    cfg = _a2c_config(spec, steps, a2c_overrides)

    def log(step, **r):
        if echo:
            print(f"{spec.name}: episode {r['episode']} env_steps {r['env_steps']} return {r['reward']:.2f} "
                  f"goal_hits {r['goal_hits']:.2f} entropy {r.get('entropy', float('nan')):.3f} "
                  f"loss {r['loss']:.3f} steps/s {r['steps_per_s']:.0f}", flush=True)

    env = (lambda rank: make_env(spec, rank)) if workers > 1 else make_env(spec)
    env0 = env(0) if workers > 1 else env
    desc = {**describe_env(env0), "workers": int(workers)} if workers > 1 else describe_env(env0)
    expected = checkpoint_path(run_dir, cfg, desc)
    others = [p for p in run_dir.glob("a2c-*.pt") if p != expected]
    if others and not expected.exists():
        print(f"{spec.name}: WARNING the run's config hash is now {expected.stem} (A2C/model/env config or "
              f"code changed); {', '.join(p.name for p in others)} is not resumed, training starts afresh",
              flush=True)
    return train(cfg, env, run_dir, workers=workers, progress=progress, log=log)


def find_checkpoint(run_root, name: str) -> Path | None:
    """The newest A2C checkpoint in ``run_root/<name>/`` (None when there is none)."""
    files = sorted((Path(run_root) / name).glob("a2c-*.pt"), key=lambda p: p.stat().st_mtime)
    return files[-1] if files else None


def _load(path):
    import torch

    return torch.load(path, map_location="cpu", weights_only=False)


def run_summary(spec: RunSpec, ck: dict | None, history: bool = True) -> dict:
    """The run-list entry of curves.json (module docstring: results format) from a loaded checkpoint."""
    run = ck["run"] if ck else {"env_steps": 0, "episode": 0, "updates": 0, "wall_s": 0.0, "history": []}
    d = {"stage": spec.stage, "n_train_maps": spec.n_train_maps,
         "map_ids": list(spec.map_ids) if spec.map_ids is not None else None, "maze_size": spec.maze_size,
         "episode_steps": spec.episode_steps, "n_envs": spec.n_envs, "seed": spec.seed,
         "budget_steps": spec.budget_steps, "env_steps": int(run["env_steps"]), "episodes": int(run["episode"]),
         "updates": int(run["updates"]), "wall_s": float(run["wall_s"]),
         "steps_per_s": float(run["env_steps"] / run["wall_s"]) if run["wall_s"] else None,
         "config": ck["config"] if ck else None, "env_config": spec.env_config().to_dict(),
         "checkpoint": None}  # set by collect() where it copies the checkpoint into the results
    if history:
        d["history"] = list(run.get("history", []))  # a slim copy (_copy_slim) has none
    return d


# ------------------------------------------------------------------------------ evaluation
def make_eval_agent(agent: str, *, greedy: bool = False):
    """A scripted agent by name (:data:`BASELINES`), a trained one from a checkpoint path, or an
    agent object (anything with the :class:`navlit.nav.agents.Agent` protocol) as it is."""
    if not isinstance(agent, (str, Path)):
        return agent
    agent = str(agent)
    if agent in SCRIPTED:
        return make_agent(agent)
    from .a2c import NavA3CAgent

    p = Path(agent)
    if not p.is_file():
        raise FileNotFoundError(f"--agent {agent!r} is neither a scripted agent ({', '.join(BASELINES)}) "
                                f"nor an existing checkpoint file")
    return NavA3CAgent(p, greedy=greedy)


def evaluate_cli(agent: str, maps, episodes: int = 10, seed: int = 0, *, stage: int = 5, apples: bool = True,
                 random_textures: bool = True, episode_steps: int = 1200, planning: bool = False,
                 greedy: bool = False, progress: bool = False) -> dict:
    """Evaluate ``agent`` (a scripted agent's name, a checkpoint path or an agent object) on the DeepMind Lab entity
    layers of a folder or glob ``maps`` (:func:`navlit.nav.mazes.load_maze_dir`); stage ``stage``'s
    goal/spawn rules. Returns the JSON object of :func:`navlit.nav.evaluate.evaluate`:
    ``{"mean": {"reward", "goal_hits", "latency_1_gt_1", "distance_inefficiency"}, "std": {...},
    "maps": [per-map rows], ...}``.

    Raises FileNotFoundError when ``maps`` holds no entity layer or ``agent`` is no checkpoint,
    ValueError for a bad maze file or a checkpoint of another architecture.
    """
    import torch

    from .evaluate import evaluate

    torch.set_num_threads(1)
    mazes = load_maze_dir(maps)
    cfg = NavConfig.stage(int(stage), apples=bool(apples), random_textures=bool(random_textures),
                          episode_steps=int(episode_steps))
    return evaluate(make_eval_agent(agent, greedy=greedy), mazes, episodes=episodes, seed=seed, config=cfg,
                    planning=planning, progress=progress)


def _digest(mazes) -> str:
    h = hashlib.sha256()
    for m in mazes:
        h.update(np.ascontiguousarray(m.walls).tobytes())
        h.update(m.name.encode())
    return h.hexdigest()[:12]


#: The modules a cached evaluation depends on (records of another version are refused unless
#: ``reuse_stale``, see :class:`navlit.results.Checkpoint`).
EVAL_CODE = ("navlit.nav.evaluate", "navlit.nav.a2c")


class _Evaluator:
    """Cached evaluations (``run_root/_eval``), keyed by agent, checkpoint steps, maps, rules, sizes."""

    def __init__(self, run_root, seed: int, progress: bool, reuse_stale: bool = False):
        self.ck = Checkpoint(Path(run_root) / "_eval", code=EVAL_CODE, reuse_stale=reuse_stale)
        self.seed, self.progress = seed, progress
        self.agents: dict = {}
        self.seconds = 0.0

    def row(self, agent_name: str, mazes, episodes: int, cfg: NavConfig, labels: dict, *, ckpt=None,
            planning: bool = False, batch_size: int = 100) -> dict:
        from .evaluate import evaluate

        key = {"agent": agent_name, "ckpt": labels.get("env_steps"), "maps": _digest(mazes), "episodes": episodes,
               "config": cfg.to_dict(), "seed": self.seed, "planning": planning, "run": labels.get("run")}
        name = "ev-" + hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]

        def compute():
            t0 = time.perf_counter()
            if agent_name not in self.agents:
                self.agents[agent_name] = make_eval_agent(agent_name if ckpt is None else str(ckpt))
            r = evaluate(self.agents[agent_name], mazes, episodes=episodes, seed=self.seed, config=cfg,
                         planning=planning, batch_size=batch_size, progress=self.progress)
            r["eval_wall_s"] = time.perf_counter() - t0
            return r

        r = self.ck.cached(name, compute)
        self.seconds += r.get("eval_wall_s", 0.0)
        out = {"agent": r["agent"] if ckpt is None else "NavA3C+D1D2L", **labels, "episodes": r["episodes"],
               "seed": r["seed"], "mean": r["mean"], "std": r["std"], "n": r["n"], "maps": r["maps"]}
        return out


def _labels(kind, run, stage, n_train, eval_set, cond, env_steps=None, budget=None, **more) -> dict:
    return {"kind": kind, "run": run, "stage": stage, "n_train_maps": n_train, "eval_set": eval_set,
            "condition": dict(cond), "env_steps": env_steps, "budget_steps": budget, **more}


def _copy_slim(ck: dict, spec: RunSpec, dest: Path, prov: dict) -> Path:
    import io

    import torch

    slim = {k: ck[k] for k in ("format", "architecture", "config", "config_hash", "env", "workers", "model") if k in ck}
    slim["run"] = {k: v for k, v in ck["run"].items() if k != "history"}
    slim["spec"] = spec.to_dict()
    buf = io.BytesIO()
    torch.save(slim, buf)
    atomic_write(dest, buf.getvalue())
    atomic_write(Path(str(dest) + SIDECAR_SUFFIX), json.dumps(prov, indent=1, default=str) + "\n")
    return dest


class _Carried:
    """What a collection keeps of the runs it cannot evaluate (no checkpoint in the run root nor in
    ``run_root/_collected``, e.g. after the run folders were lost): their run-list entries and
    "trained" rows, copied verbatim from the results files already in ``out`` and marked
    ``"carried_over": true``. :attr:`origins` (run -> file -> commit/date of the file they came from,
    kept through repeated carrying) goes into the provenance."""

    FILES = ("curves", "stages", "unseen", "planning")

    def __init__(self, out):
        self.files = {}
        for f in self.FILES:
            p = Path(out) / f"{f}.json"
            if p.exists():
                side = Path(str(p) + SIDECAR_SUFFIX)
                self.files[f] = (json.loads(p.read_text()), json.loads(side.read_text()) if side.exists() else {})
        self.origins: dict = {}

    def _use(self, name: str, f: str) -> None:
        prov = self.files[f][1]
        before = prov.get("carried_over", {}).get(name, {}).get(f"{f}.json")
        self.origins.setdefault(name, {})[f"{f}.json"] = before or {
            k: prov.get(k) for k in ("git_commit", "date", "command")}

    def peek(self, name: str) -> tuple | None:
        """(file, entry) of the first file that lists run ``name`` as trained (curves.json holds
        the history), or None."""
        for f in self.FILES:
            runs = self.files.get(f, ({}, {}))[0].get("runs", {})
            if runs.get(name, {}).get("env_steps"):
                return f, runs[name]
        return None

    def run(self, name: str) -> dict | None:
        """The run's entry (:meth:`peek`), marked carried over, or None."""
        found = self.peek(name)
        if found is None:
            return None
        self._use(name, found[0])
        return {**found[1], "carried_over": True}

    def rows(self, f: str, name: str, **match) -> list[dict]:
        """The "trained" rows of run ``name`` in ``f``.json (with the given label values), in file order."""
        rows = [{**r, "carried_over": True} for r in self.files.get(f, ({}, {}))[0].get("rows", [])
                if r.get("kind") == "trained" and r.get("run") == name and all(r.get(k) == v for k, v in match.items())]
        if rows:
            self._use(name, f)
        return rows


def collect(run_root=RUN_ROOT, out=None, *, full: bool = False, names=None, baselines_only: bool = False,
            seed: int = 0, progress: bool = False, echo: bool = True, reuse_stale: bool = False,
            ablation: bool = True) -> list[Path]:
    """Evaluate every run found under ``run_root`` (as far as it has trained) and the scripted
    baselines, and write the results files (module docstring: results format) into ``out``
    (default ``book/results/nav`` with ``full``, else ``_build/results/nav``). Returns the paths
    written. ``names`` restricts which runs are evaluated at their newest checkpoint; the others keep
    the checkpoint copy collected before (``run_root/_collected/<run>.pt``, evaluations cached), so
    collecting run by run adds up; the run list (curves.json) always holds every run.
    ``baselines_only`` evaluates only the scripted baselines (no checkpoint needed); without
    ``ablation`` the trained agents meet the unseen maps only under the training condition.
    A run with no checkpoint to evaluate keeps its rows and run entry from the files already in
    ``out`` (:class:`_Carried`: verbatim, ``"carried_over": true``, listed in the provenance)."""
    import torch

    torch.set_num_threads(1)  # one torch thread per process (a second one only spins on 2 shared cores)
    t_start = time.perf_counter()
    sizes = FULL_SIZES if full else QUICK_SIZES
    out = Path(out) if out is not None else ((config.RESULTS_DIR if full else config.REPO_ROOT / "_build" / "results") / "nav")
    specs = plan(full)  # the run list and the baselines' maps: always every run of the mode
    evaluated = {s.name for s in plan(full, names)}  # the runs whose checkpoints are evaluated
    ev = _Evaluator(run_root, seed, progress, reuse_stale)
    say = (lambda *a: print(*a, flush=True)) if echo else (lambda *a: None)
    # ---- the runs as far as they got
    found, summaries = {}, {}
    carried = _Carried(out)
    for spec in specs:
        path = find_checkpoint(run_root, spec.name)
        ck = _load(path) if path is not None else None
        if ck is not None:
            summaries[spec.name] = run_summary(spec, ck)
        if not baselines_only:
            if spec.name not in evaluated or ck is None:  # the checkpoint collected before (evaluations cached)
                path = _collected(run_root, spec.name)
                ck = _load(path) if path.exists() else None
            if ck is not None:
                found[spec.name] = (spec, path, ck)
        if spec.name not in summaries:  # no run folder: the entry of the files in out, if it fits
            prev = carried.peek(spec.name)
            fits = prev is not None and (ck is None or prev[1]["env_steps"] == int(ck["run"]["env_steps"]))
            summaries[spec.name] = carried.run(spec.name) if fits else run_summary(spec, ck)
    for name, (spec, _, _) in found.items():
        if in_book(spec):
            summaries[name]["checkpoint"] = f"checkpoints/{name}.pt"
    partial = any(s["env_steps"] < s["budget_steps"] for s in summaries.values())
    T = sizes.episode_steps
    written: list[Path] = []
    static_ids = list(STATIC_MAP_IDS[:sizes.n_static_maps])
    static = [maze_by_index(i) for i in static_ids]
    test = test_mazes(sizes.n_test_maps)
    base_rows = []

    def trained_label(spec, ck, stage, eval_set, cond, **more):
        return _labels("trained", spec.name, stage, spec.n_train_maps, eval_set, cond,
                       int(ck["run"]["env_steps"]), spec.budget_steps, **more)

    # ---- stages.json: stages 1-4 on their training map, stage 5 (most maps) on the static maps
    rows, cond0 = [], CONDITIONS[0]
    stage_sets = {}  # (stage, map ids) -> mazes, for the baselines
    for spec in [s for s in specs if s.stage <= 4]:
        if spec.name not in found:
            rows += carried.rows("stages", spec.name, eval_set="train_map")
            continue
        name, (_, path, ck) = spec.name, found[spec.name]
        mz = train_mazes(spec)
        cfg = NavConfig.stage(spec.stage, episode_steps=T)
        say(f"evaluate {name} on its training map")
        rows.append(ev.row(name, mz, sizes.train_map_episodes, cfg, trained_label(spec, ck, spec.stage, "train_map", cond0),
                           ckpt=path, batch_size=sizes.batch_size))
        stage_sets[(spec.stage, tuple(spec.map_ids))] = (mz, "train_map", sizes.train_map_episodes)
    stage5 = sorted((v for v in found.values() if v[0].stage == 5), key=lambda v: -v[0].n_train_maps)
    main = MAIN_RUN if full else max((s for s in QUICK_RUNS.values() if s.stage == 5), key=lambda s: s.n_train_maps).name
    for spec, path, ck in [v for v in stage5 if v[0].name == main]:
        say(f"evaluate {spec.name} on the static maps")
        rows.append(ev.row(spec.name, static, sizes.static_map_episodes, NavConfig.stage(5, episode_steps=T),
                           trained_label(spec, ck, 5, "static_maps", cond0), ckpt=path, batch_size=sizes.batch_size))
    if main not in found:
        rows += carried.rows("stages", main, eval_set="static_maps")
    for spec in specs:  # baselines also where no run exists yet
        if spec.stage <= 4:
            stage_sets.setdefault((spec.stage, tuple(spec.map_ids)), (train_mazes(spec), "train_map", sizes.train_map_episodes))
    stage_sets[(5, tuple(static_ids))] = (static, "static_maps", sizes.static_map_episodes)
    for (stage, _), (mz, eval_set, eps) in sorted(stage_sets.items()):
        for b in BASELINES:
            say(f"evaluate {b} stage {stage} {eval_set}")
            r = ev.row(b, mz, eps, NavConfig.stage(stage, episode_steps=T),
                       _labels("baseline", None, stage, None, eval_set, cond0), batch_size=sizes.batch_size)
            rows.append(r)
            base_rows.append(r)
    runs_nohist = {k: {kk: vv for kk, vv in v.items() if kk != "history"} for k, v in summaries.items()}
    meta = {"full": full, "eval_sizes": dataclasses.asdict(sizes), "seed": seed}

    def prov():
        return provenance(wall_time_s=time.perf_counter() - t_start, seeds=[seed], run_root=str(run_root),
                          checkpoints={k: str(v[1]) for k, v in found.items()},
                          env_steps={k: v["env_steps"] for k, v in summaries.items()},
                          eval_wall_s=round(ev.seconds, 1), eval_cache=ev.ck.summary(),
                          carried_over=carried.origins)

    written.append(write_result(out / "stages.json", {
        "maze_size": 9, "episode_steps": T, "static_map_ids": static_ids, "partial": partial,
        "runs": {k: v for k, v in runs_nohist.items() if v["stage"] <= 4 or k == main},
        "rows": rows, **meta}, prov()))
    # ---- unseen.json: stage 5 runs on the same unseen maps, 4 conditions
    rows = []
    for spec in sorted((s for s in specs if s.stage == 5), key=lambda s: s.n_train_maps):
        if spec.name not in found:
            rows += carried.rows("unseen", spec.name)
            continue
        _, path, ck = found[spec.name]
        main_run = spec.name == main
        for cond in CONDITIONS if ablation and (main_run or sizes.ablation_all_runs) else CONDITIONS[:1]:
            say(f"evaluate {spec.name} unseen {cond}")
            cfg = NavConfig.stage(5, episode_steps=T, **cond)
            rows.append(ev.row(spec.name, test, sizes.unseen_episodes, cfg, trained_label(spec, ck, 5, "unseen", cond),
                               ckpt=path, batch_size=sizes.batch_size))
    for b in BASELINES:
        for cond in CONDITIONS:
            say(f"evaluate {b} unseen {cond}")
            r = ev.row(b, test, sizes.unseen_episodes, NavConfig.stage(5, episode_steps=T, **cond),
                       _labels("baseline", None, 5, None, "unseen", cond), batch_size=sizes.batch_size)
            rows.append(r)
            base_rows.append(r)
    written.append(write_result(out / "unseen.json", {
        "n_test_maps": len(test), "test_maps": [m.name for m in test],
        "n_train_maps": sorted(s.n_train_maps for s in specs if s.stage == 5), "partial": partial,
        "runs": {k: v for k, v in runs_nohist.items() if v["stage"] == 5}, "rows": rows, **meta}, prov()))
    # ---- planning.json: Square / Wrench / Goal
    pmaps = planning_maps()
    rows = []
    pcfg = NavConfig.stage(1, episode_steps=T)
    for pm in PLANNING:
        for spec, path, ck in [v for v in stage5 if v[0].name == main]:  # the thesis: 1000 maps
            say(f"evaluate {spec.name} planning {pm}")
            rows.append(ev.row(spec.name, [pmaps[pm]], sizes.planning_episodes, pcfg,
                               trained_label(spec, ck, 1, "planning", cond0, planning_map=pm), ckpt=path,
                               planning=True, batch_size=sizes.batch_size))
        if main not in found:
            rows += carried.rows("planning", main, planning_map=pm)
        for b in BASELINES:
            say(f"evaluate {b} planning {pm}")
            r = ev.row(b, [pmaps[pm]], sizes.planning_episodes, pcfg,
                       _labels("baseline", None, 1, None, "planning", cond0, planning_map=pm), planning=True,
                       batch_size=sizes.batch_size)
            rows.append(r)
            base_rows.append(r)
    written.append(write_result(out / "planning.json", {
        "maps": list(PLANNING), "episodes": sizes.planning_episodes, "thesis": THESIS_PLANNING, "partial": partial,
        "runs": {k: v for k, v in runs_nohist.items() if v["stage"] == 5}, "rows": rows, **meta}, prov()))
    # ---- curves.json, baselines.json, checkpoints
    written.append(write_result(out / "curves.json", {"partial": partial, "runs": summaries, **meta}, prov()))
    written.append(write_result(out / "baselines.json", {"rows": base_rows, **meta}, prov()))
    for name, (spec, path, ck) in found.items():
        prov_ck = provenance(wall_time_s=float(ck["run"]["wall_s"]), seeds=[spec.seed], source=str(path),
                             env_steps=int(ck["run"]["env_steps"]), budget_steps=spec.budget_steps, spec=spec.to_dict())
        pin = _collected(run_root, name)
        if Path(path).resolve() != pin.resolve():
            _copy_slim(ck, spec, pin, prov_ck)
        dest = out / "checkpoints" / f"{name}.pt"
        if in_book(spec) and not (dest.exists() and _load(dest)["run"]["env_steps"] == ck["run"]["env_steps"]):
            written.append(_copy_slim(ck, spec, dest, prov_ck))
    return written


def _collected(run_root, name: str) -> Path:
    """Where :func:`collect` keeps (a slim copy of) the checkpoint it evaluated for run ``name``."""
    return Path(run_root) / "_collected" / f"{name}.pt"


def in_book(spec: RunSpec) -> bool:
    """Whether a run's evaluated checkpoint is copied into the results (``checkpoints/<run>.pt``,
    ~6 MB each): :data:`MAIN_RUN` (the unseen-map and planning-map claims), the main stage-1 run,
    and in quick mode every run."""
    return spec.name in (MAIN_RUN, f"stage1_m{_S:04d}") or spec.name in QUICK_RUNS and spec == QUICK_RUNS[spec.name]


def write_curves(run_root=RUN_ROOT, out=None, *, full: bool = False, names=None, seed: int = 0) -> Path:
    """Only ``curves.json`` (the learning curves and run list; cheap, no evaluation)."""
    t0 = time.perf_counter()
    out = Path(out) if out is not None else ((config.RESULTS_DIR if full else config.REPO_ROOT / "_build" / "results") / "nav")
    summaries, carried = {}, _Carried(out)  # a run without a checkpoint keeps its entry (see collect)
    for spec in plan(full, names):
        p = find_checkpoint(run_root, spec.name)
        summaries[spec.name] = (run_summary(spec, _load(p)) if p is not None
                                else carried.run(spec.name) or run_summary(spec, None))
    partial = any(s["env_steps"] < s["budget_steps"] for s in summaries.values())
    return write_result(out / "curves.json", {"partial": partial, "runs": summaries, "full": full, "seed": seed},
                        provenance(wall_time_s=time.perf_counter() - t0, seeds=[seed], run_root=str(run_root),
                                   carried_over=carried.origins))
