"""Chapter 6 experiment protocols: run folders of resumable DDPG training runs, their collection
into results files, and the benchmark (env steps/s, updates/s, rewards and time to 0.9 success).

``python -m navlit.experiments gcrl`` and ``python -m navlit.bench gcrl`` are thin command lines
over these functions.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from .. import config
from ..results import atomic_write, provenance, timer, write_result
from . import dist
from .envs import make_env
from .her_ddpg import Agent, HerConfig, _read_json, train, train_worker
from .replay import EpisodeBuffer, sample_her

__all__ = ["RUN_ROOT", "QUEUES", "threshold_tag", "run_name", "result_name", "collect", "queue_runs", "queue_status",
           "benchmark", "scaling"]

RUN_ROOT = config.REPO_ROOT / "_build" / "gcrl_runs"


def threshold_tag(thr: float) -> str:
    """The success radius in a file name: ``0.01`` -> ``"1cm"``."""
    return f"{thr * 100:g}cm"


def run_name(task: str, method: str, thr: float, emulate: int, seed: int) -> str:
    """The run folder of one training run: ``<task>_<method>_<thr>_w<emulate>_s<seed>``."""
    return f"{task}_{method}_{threshold_tag(thr)}_w{emulate}_s{seed}"


def result_name(task: str, method: str, thr: float, emulate: int) -> str:
    """The results file gathering the seeds of one setting: ``<task>_<method>_<thr>_w<emulate>.json``."""
    return f"{task}_{method}_{threshold_tag(thr)}_w{emulate}.json"


def collect(run_root: Path, out: Path, only: str | None = None, *, replace: bool = False) -> list[Path]:
    """Gather every run folder under ``run_root`` into one results file per (task, method,
    threshold, workers); returns the files written.

    Where ``out`` already holds the file, a seed that has no run folder under ``run_root``, or
    one with fewer epochs than the file, keeps the file's record of it (history, commands, run
    folder; the provenance lists these seeds under ``kept_from_previous``), so a run restarted
    elsewhere does not replace a longer committed one until it has more epochs. ``replace``:
    write only what ``run_root`` holds.
    """
    groups: dict[str, list[Path]] = {}
    for prog in sorted(Path(run_root).glob("*/progress.json")):
        name = prog.parent.name
        key = name.rsplit("_s", 1)[0]
        if only is None or key == only:
            groups.setdefault(key, []).append(prog)
    written = []
    for key, progs in groups.items():
        runs, seeds, commands, code_versions, folders = {}, [], {}, {}, {}
        for prog in progs:
            d = _read_json(prog)
            cfg, hist = d["config"], d["history"]
            planned = _read_json(prog.parent / "config.json")["n_epochs"]
            seed = cfg["seed"]
            cmds = prog.parent / "commands.txt"
            commands[seed] = [f"{prog.parent.name}: {c}" for c in (cmds.read_text().splitlines() if cmds.exists() else [])]
            runs[seed] = {"seed": seed, "epochs_done": len(hist), "epochs_planned": planned, "config": cfg,
                          "history": hist}
            code_versions[seed] = d.get("code_versions", "unversioned")
            folders[seed] = [str(prog.parent)]
        path = Path(out) / (key + ".json")
        kept = _keep_previous(path, runs, commands, code_versions, folders) if not replace else {}
        runs_sorted = [runs[s] for s in sorted(runs)]
        cfg0 = runs_sorted[0]["config"]
        wall = sum(r["history"][-1]["wall_s"] for r in runs_sorted if r["history"])
        data = {"task": cfg0["task"], "method": cfg0["method"], "distance_threshold": cfg0["distance_threshold"],
                "emulated_workers": cfg0["emulated_workers"] or cfg0["world_size"], "world_size": cfg0["world_size"],
                "partial": any(r["epochs_done"] < r["epochs_planned"] for r in runs_sorted),
                "runs": runs_sorted}
        write_result(path, data, provenance(
            wall_time_s=wall, seeds=sorted(runs), run_folders=[f for s in sorted(folders) for f in folders[s]],
            epochs_done={r["seed"]: r["epochs_done"] for r in runs_sorted},
            training_commands=[c for s in sorted(commands) for c in commands[s]],
            code_versions=code_versions,  # per seed: the epochs each version of the training code trained
            **({"kept_from_previous": kept} if kept else {}),
            note="training wall time summed over seeds (each on `world_size` processes)"))
        written.append(path)
    return written


def _keep_previous(path: Path, runs: dict, commands: dict, code_versions: dict, folders: dict) -> dict:
    """Put into ``runs`` (and the other per-seed dicts) the seeds of the existing results file
    ``path`` that the run folders lack or hold fewer epochs of; returns ``{seed: epochs}`` kept."""
    if not path.exists():
        return {}
    old = _read_json(path)
    side = path.with_name(path.name + ".provenance.json")
    prov = _read_json(side) if side.exists() else {}
    kept = {}
    for r in old.get("runs", []):
        seed = r["seed"]
        if seed in runs and runs[seed]["epochs_done"] >= r["epochs_done"]:
            continue
        kept[seed] = r["epochs_done"]
        runs[seed] = r
        tag = f"_s{seed}"
        commands[seed] = [c for c in prov.get("training_commands", []) if c.split(":", 1)[0].endswith(tag)]
        folders[seed] = [f for f in prov.get("run_folders", []) if f.endswith(tag)]
        code_versions[seed] = prov.get("code_versions", {}).get(str(seed), "unversioned")
    return kept


# ----------------------------------------------------------------------------------------- queues
#: named queues of runs for ``python -m navlit.experiments gcrl --full --queue NAME``. ``thesis``:
#: issue 18's first item, the two main claims of Fig 6.2 at the thesis' scale (HER and ours,
#: FetchPush and FetchPickAndPlace, 3 seeds × 50 epochs).
QUEUES: dict[str, dict] = {
    "thesis": {"tasks": ("FetchPush", "FetchPickAndPlace"), "methods": ("her", "ours"), "seeds": (0, 1, 2),
               "n_epochs": 50},
}


def queue_runs(name: str = "thesis") -> list[dict]:
    """The runs of queue ``name`` in the order it trains them: seed by seed (every task and
    method of one seed before the next seed), each ``{"task", "method", "seed", "n_epochs"}``."""
    if name not in QUEUES:
        raise ValueError(f"queue must be one of {sorted(QUEUES)}, got {name!r}")
    q = QUEUES[name]
    return [{"task": t, "method": m, "seed": s, "n_epochs": q["n_epochs"]}
            for s in q["seeds"] for t in q["tasks"] for m in q["methods"]]


def queue_status(run_root: Path, results_dir: Path, name: str = "thesis", *, emulate: int = 6,
                 threshold: float = 0.01) -> list[dict]:
    """Where each run of queue ``name`` stands: epochs in its run folder under ``run_root``
    (which a rerun resumes), epochs in the results file under ``results_dir``, and the epochs
    still to train (a run without its folder starts afresh, whatever the results file holds).

    Used in the book's Chapter 6 Fetch page (the queue of issue 18).
    """
    from .her_ddpg import load_progress

    rows = []
    for r in queue_runs(name):
        folder = Path(run_root) / run_name(r["task"], r["method"], threshold, emulate, r["seed"])
        in_folder = len(load_progress(folder)) if folder.exists() else None
        res = Path(results_dir) / result_name(r["task"], r["method"], threshold, emulate)
        committed = next((run["epochs_done"] for run in _read_json(res)["runs"] if run["seed"] == r["seed"]), 0) \
            if res.exists() else 0
        rows.append({**r, "epochs in run folder": in_folder, "epochs in results": committed,
                     "epochs to train": max(r["n_epochs"] - (in_folder or 0), 0)})
    return rows


# ------------------------------------------------------------------------------------- benchmark
def _to_success(method: str, seed: int, max_epochs: int, quick: bool) -> dict:
    import torch

    torch.set_num_threads(1)
    kw = dict(n_cycles=2, n_batches=5, n_test_rollouts=2) if quick else {}
    cfg = HerConfig(task="FetchReach", method=method, n_epochs=max_epochs, seed=seed, distance_threshold=0.01, **kw)
    t0 = time.perf_counter()
    hist = train(cfg, progress=None, stop=lambda r: r["success_rate"] >= 0.9)
    hit = next((h for h in hist if h["success_rate"] >= 0.9), None)
    return {"epochs": hit["epoch"] if hit else None, "reward_computations": hit["reward_computations"] if hit else None,
            "thesis_formula": hit["thesis_formula"] if hit else None, "s": hit["wall_s"] if hit else None,
            "total_s": time.perf_counter() - t0, "last_success": hist[-1]["success_rate"]}


def benchmark(quick: bool = False) -> list[dict]:
    """Chapter 6: env steps/s, DDPG updates/s, and reward computations and wall time to reach 0.9
    test success on FetchReach (1 cm) for HER vs ours (same seeds, same process, one worker with the
    reference sizes: 10 cycles × 2 episodes, 40 updates of 256 per cycle).

    Timings: :func:`navlit.results.timer` (wall clock, the median of at least three repeats, min–max beside it). Used by
    ``python -m navlit.bench gcrl`` (``book/results/gcrl/bench.json``, read in §6.5).
    """
    import torch

    torch.set_num_threads(1)
    env = make_env("FetchReach", seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (50, 4))

    def episode():
        env.reset()
        for a in actions:
            env.step(a)

    t_ep = timer(episode, min_time=0.2 if quick else 1.0)
    cfg = HerConfig(task="FetchReach", method="ours")
    agent = Agent(cfg, 10, 3, 4)
    rng = np.random.default_rng(0)
    buf = EpisodeBuffer(8, 50, 10, 3, 4)
    buf.store({"o": rng.normal(size=(8, 51, 10)), "ag": rng.normal(size=(8, 51, 3)), "g": rng.normal(size=(8, 50, 3)),
               "u": rng.uniform(-1, 1, (8, 50, 4)), "r": -np.ones((8, 50))})
    batch = sample_her(buf, 256, rng, future_prob=0.8)
    t_up = timer(lambda: agent.update(batch), min_time=0.2 if quick else 1.0)
    rows = [{"metric": "env_steps_per_s", "value": 50 / t_ep.median, "unit": "steps/s", "env": "FetchReach-v4",
             "min": 50 / t_ep.max, "max": 50 / t_ep.min, "note": "median of 3 repeats (min-max)"},
            {"metric": "updates_per_s", "value": 1 / t_up.median, "unit": "updates/s", "batch": 256,
             "net": "3x256 actor + critic", "min": 1 / t_up.max, "max": 1 / t_up.min,
             "note": "median of 3 repeats (min-max)"}]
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


# --------------------------------------------------------------------------------------- scaling
def _timed_worker(rank: int, cfg: HerConfig, run_dir: Path, world: int, port: int) -> None:
    """One worker of :func:`scaling`: train, then write this process' wall and CPU seconds."""
    import torch

    torch.set_num_threads(1)
    dist.init(rank, world, port)
    try:
        c0, t0 = time.process_time(), time.perf_counter()
        hist = train_worker(cfg, run_dir, rank, world, progress=None)
        rec = {"rank": rank, "cpu_s": time.process_time() - c0, "wall_s": time.perf_counter() - t0,
               "epoch_wall_s": float(np.mean(np.diff([0.0] + [h["wall_s"] for h in hist]))),
               "history": hist}
        atomic_write(Path(run_dir) / f"timing_rank{rank}.json", json.dumps(rec) + "\n")
    finally:
        dist.shutdown()


def scaling(tasks=("FetchReach", "FetchPush"), processes=(1, 2), *, method: str = "ours", emulate: int = 6,
            n_epochs: int = 1, n_cycles: int = 10, seed: int = 0, **kw) -> list[dict]:
    """Wall and CPU time of a short training run per task and process count (§6.5, the scaling note).

    Each setting trains a fresh run of ``n_epochs`` epochs of ``n_cycles`` cycles with the sizes
    of ``emulate`` thesis workers spread over ``p`` processes (:meth:`HerConfig.emulating`: the same
    episodes per cycle and transitions per gradient step whatever ``p``), every process started
    afresh (``spawn``, one torch thread, gradients averaged with ``torch.distributed`` when
    ``p > 1``), with checkpoints and test rollouts as in a real run. Each process measures its
    own ``time.process_time`` and wall clock around :func:`~navlit.gcrl.her_ddpg.train_worker`
    (environment and network set-up included; interpreter start and imports excluded).

    Parameters
    ----------
    tasks : tasks to time (keys of :data:`navlit.gcrl.TASKS`).
    processes : process counts; each must divide ``emulate``.
    method : training method (a key of :data:`navlit.gcrl.METHODS`).
    emulate : thesis (MPI) workers the sizes stand for (the thesis: 6).
    n_epochs, n_cycles : length of each timed run (a full epoch is 10 cycles on FetchReach, 50 on
        the other tasks).
    seed : training seed.
    **kw : further :class:`~navlit.gcrl.her_ddpg.HerConfig` fields (default: the reference values).

    Returns
    -------
    list of dict, one per (task, processes): ``wall_s`` (slowest process), ``cpu_s`` (summed over
    processes), ``epoch_wall_s`` (rank 0's training-loop seconds per epoch, as in the results
    files), the per-process CPU seconds, the sizes and ``full_epoch_cycles``.

    Used by ``python -m navlit.experiments gcrl --scaling`` (``book/results/gcrl/scaling.json``,
    read in §6.5 of book/gcrl/fetch).
    """
    import torch.multiprocessing as mp

    if isinstance(tasks, str) or not tasks:
        raise ValueError(f"tasks must be a non-empty sequence of task names, got {tasks!r}")
    if not processes or any(isinstance(p, bool) or not isinstance(p, (int, np.integer)) or p < 1 for p in processes):
        raise ValueError(f"processes must be a non-empty sequence of integers >= 1, got {processes!r}")
    for task in tasks:  # every setting is valid before anything is timed
        for p in processes:
            HerConfig.emulating(emulate, p, task=task, method=method, n_epochs=n_epochs, n_cycles=n_cycles,
                                seed=seed, **kw)
    rows = []
    for task in tasks:
        for p in processes:
            cfg = HerConfig.emulating(emulate, p, task=task, method=method, n_epochs=n_epochs, n_cycles=n_cycles,
                                      seed=seed, **kw)
            full = HerConfig(task=task).n_cycles
            with tempfile.TemporaryDirectory(prefix="navlit_scaling_") as tmp:
                run_dir = Path(tmp) / run_name(task, method, cfg.distance_threshold, emulate, seed)
                load0 = os.getloadavg()[0]
                t0 = time.perf_counter()
                mp.start_processes(_timed_worker, args=(cfg, run_dir, p, dist.free_port()), nprocs=p, join=True,
                                   start_method="spawn")
                outer = time.perf_counter() - t0
                recs = [_read_json(run_dir / f"timing_rank{r}.json") for r in range(p)]
            last = recs[0]["history"][-1]
            rows.append({"task": task, "method": method, "processes": p, "emulated_workers": emulate,
                         "n_envs_per_process": cfg.n_envs, "batch_per_process": cfg.batch_size,
                         "n_epochs": n_epochs, "n_cycles": n_cycles, "full_epoch_cycles": full,
                         "n_test_rollouts": cfg.n_test_rollouts,
                         "wall_s": max(r["wall_s"] for r in recs), "cpu_s": sum(r["cpu_s"] for r in recs),
                         "cpu_s_per_process": [r["cpu_s"] for r in recs], "epoch_wall_s": recs[0]["epoch_wall_s"],
                         "spawn_wall_s": outer, "load_avg_1m_before": load0, "load_avg_1m_after": os.getloadavg()[0],
                         "env_steps": last["env_steps"], "updates": last["updates"],
                         "reward_computations": last["reward_computations"], "success_rate": last["success_rate"]})
    return rows
