"""Chapter 6 deep GCRL on the Fetch/Hand tasks: HER vs path rewards + one-step loss vs FWRL.

Train (resumable: rerun the same command after a kill and it continues from the last epoch;
raise --epochs to extend a finished run):

    python -m navlit.experiments gcrl --task FetchPush --method ours --full --seeds 0 1

Each seed trains in its own run folder under --run-root (checkpoints, replay chunks,
progress.json). After each run, and whenever --collect is given, the progress of every run
folder (finished or not) is gathered into ``book/results/gcrl/<task>_<method>_<thr>_w<W>.json``
(with --full; else under _build/results/gcrl/) with a provenance sidecar, so curves of runs that
are still going can be committed and later extended.

--emulate W sizes each of the --workers processes so that together they stand for the thesis'
W MPI workers (2·W episodes per cycle, 256·W transitions per gradient step).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from .. import config
from . import provenance, write_result

RUN_ROOT = config.REPO_ROOT / "_build" / "gcrl_runs"


def add_arguments(p) -> None:
    from ..gcrl.envs import TASKS
    from ..gcrl.her_ddpg import METHODS

    p.add_argument("--task", default="FetchReach", help=f"one of {', '.join(TASKS)} (default FetchReach)")
    p.add_argument("--method", default="ours", choices=sorted(METHODS), help="default ours")
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="seeds to train (default: --seed)")
    p.add_argument("--epochs", type=int, default=None, help="epochs (default 50 with --full, else 3)")
    p.add_argument("--threshold", type=float, default=0.01, help="success/goal-reward radius in m (default 0.01)")
    p.add_argument("--workers", type=int, default=None, help="processes (default 2 with --full, else 1)")
    p.add_argument("--emulate", type=int, default=None,
                   help="thesis MPI workers the processes stand for (default 6 with --full, else 1)")
    p.add_argument("--run-root", type=Path, default=RUN_ROOT, help=f"run folders (default {RUN_ROOT})")
    p.add_argument("--collect", action="store_true", help="only gather run folders into results files")
    p.add_argument("--no-progress", action="store_true", help="no tqdm bars")


def threshold_tag(thr: float) -> str:
    return f"{thr * 100:g}cm"


def run_name(task: str, method: str, thr: float, emulate: int, seed: int) -> str:
    return f"{task}_{method}_{threshold_tag(thr)}_w{emulate}_s{seed}"


def result_name(task: str, method: str, thr: float, emulate: int) -> str:
    return f"{task}_{method}_{threshold_tag(thr)}_w{emulate}.json"


def collect(run_root: Path, out: Path, only: str | None = None) -> list[Path]:
    """Gather every run folder under ``run_root`` into one results file per (task, method,
    threshold, workers); returns the files written."""
    groups: dict[str, list[Path]] = {}
    for prog in sorted(Path(run_root).glob("*/progress.json")):
        name = prog.parent.name
        key = name.rsplit("_s", 1)[0]
        if only is None or key == only:
            groups.setdefault(key, []).append(prog)
    written = []
    for key, progs in groups.items():
        runs, wall, seeds, commands = [], 0.0, [], []
        for prog in progs:
            d = json.loads(prog.read_text())
            cfg, hist = d["config"], d["history"]
            planned = json.loads((prog.parent / "config.json").read_text())["n_epochs"]
            seeds.append(cfg["seed"])
            cmds = prog.parent / "commands.txt"
            commands += [f"{prog.parent.name}: {c}" for c in (cmds.read_text().splitlines() if cmds.exists() else [])]
            wall += hist[-1]["wall_s"] if hist else 0.0
            runs.append({"seed": cfg["seed"], "epochs_done": len(hist), "epochs_planned": planned,
                         "config": cfg, "history": hist})
        cfg0 = runs[0]["config"]
        data = {"task": cfg0["task"], "method": cfg0["method"], "distance_threshold": cfg0["distance_threshold"],
                "emulated_workers": cfg0["emulated_workers"] or cfg0["world_size"], "world_size": cfg0["world_size"],
                "partial": any(r["epochs_done"] < r["epochs_planned"] for r in runs),
                "runs": sorted(runs, key=lambda r: r["seed"])}
        path = Path(out) / (key + ".json")
        write_result(path, data, provenance(
            wall_time_s=wall, seeds=sorted(seeds), run_folders=[str(p.parent) for p in progs],
            epochs_done={r["seed"]: r["epochs_done"] for r in runs}, training_commands=commands,
            note="training wall time summed over seeds (each on `world_size` processes)"))
        written.append(path)
    return written


def run(args) -> None:
    import torch

    from ..gcrl.her_ddpg import HerConfig, train

    torch.set_num_threads(1)
    full = args.full
    epochs = args.epochs or (50 if full else 3)
    workers = args.workers or (2 if full else 1)
    emulate = args.emulate or (6 if full else workers)
    seeds = args.seeds if args.seeds is not None else [args.seed]
    out = Path(args.out)
    if args.collect:
        for p in collect(args.run_root, out):
            print(f"wrote {p}")
        return
    key = result_name(args.task, args.method, args.threshold, emulate)[:-5]
    for seed in seeds:
        cfg = HerConfig.emulating(emulate, workers, task=args.task, method=args.method, n_epochs=epochs,
                                  distance_threshold=args.threshold, seed=seed)
        run_dir = args.run_root / run_name(args.task, args.method, args.threshold, emulate, seed)
        t0 = time.perf_counter()
        run_dir.mkdir(parents=True, exist_ok=True)
        with open(run_dir / "commands.txt", "a") as f:
            f.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {' '.join(['python -m navlit.experiments', *sys.argv[1:]])}\n")
        hist = train(cfg, run_dir, workers=workers, progress=not args.no_progress)  # False: one line per epoch
        last = hist[-1] if hist else {}
        print(f"{run_dir.name}: epoch {last.get('epoch')} success {last.get('success_rate', np.nan):.3f} "
              f"distance {last.get('distance', np.nan):.4f} m reward computations {last.get('reward_computations')} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
        for p in collect(args.run_root, out, only=key):
            print(f"wrote {p}")
