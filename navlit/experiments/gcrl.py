"""Chapter 6 deep GCRL on the Fetch/Hand tasks: HER vs path rewards with the one-step loss vs FWRL.

Train (resumable: rerun the same command after a kill and it continues from the last epoch
that loads; raise --epochs to extend a finished run; a run folder written by another version of
the training code is refused unless --reuse-stale):

    python -m navlit.experiments gcrl --task FetchPush --method ours --full --seeds 0 1

Each seed trains in its own run folder under --run-root (checkpoints, replay chunks,
progress.json). After each run, and whenever --collect is given, the progress of every run
folder (finished or not) is gathered into ``book/results/gcrl/<task>_<method>_<thr>_w<W>.json``
(with --full; else under _build/results/gcrl/) with a provenance sidecar, so curves of runs that
are still going can be committed and later extended.

--emulate W sizes each of the --workers processes so that together they stand for the thesis'
W MPI workers (2·W episodes per cycle, 256·W transitions per gradient step); --n-envs and
--batch-size are then per thesis worker. Every field of :class:`navlit.gcrl.HerConfig` is an
option (generated from the dataclass; its help is the field's comment there). The protocols are
in :mod:`navlit.gcrl.protocols`.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

from ..gcrl.her_ddpg import METHODS, HerConfig
from ..gcrl.protocols import RUN_ROOT, collect, result_name, run_name, threshold_tag  # noqa: F401
from ..cli import add_dataclass_options, dataclass_kwargs
from ..results import provenance, write_result

#: HerConfig fields whose default here is not the dataclass' (it depends on the mode)
MODE_DEFAULTS = {"method": "default 'ours' here", "n_epochs": "default 50 with --full, else 3",
                 "emulated_workers": "default 6 with --full, else --workers"}
#: older spellings of generated options, still accepted
ALIASES = {"n_epochs": ["--epochs"], "distance_threshold": ["--threshold"], "emulated_workers": ["--emulate"]}


def add_arguments(p) -> None:
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="seeds to train (default: --seed)")
    p.add_argument("--workers", type=int, default=None, help="processes (default 2 with --full, else 1)")
    p.add_argument("--run-root", type=Path, default=RUN_ROOT, help=f"run folders (default {RUN_ROOT})")
    p.add_argument("--collect", action="store_true", help="only gather run folders into results files")
    p.add_argument("--no-progress", action="store_true", help="no tqdm bars")
    p.add_argument("--scaling", nargs="+", metavar="TASK", default=None,
                   help="only time a short run of each TASK with each of --scaling-processes processes "
                        "(navlit.gcrl.protocols.scaling) and write scaling.json")
    p.add_argument("--scaling-processes", type=int, nargs="+", default=[1, 2],
                   help="process counts timed by --scaling (default 1 2)")
    p.add_argument("--scaling-cycles", type=int, default=10, help="cycles per epoch timed by --scaling (default 10)")
    # every HerConfig field; its seed is --seed / --seeds
    add_dataclass_options(p, HerConfig, skip=("seed",), aliases=ALIASES, defaults_note=MODE_DEFAULTS,
                          choices={"method": sorted(METHODS)})


def config_from_args(args, seed: int) -> tuple[HerConfig, int]:
    """The HerConfig of one seed's run and the number of processes it runs on."""
    full = args.full
    kw = dataclass_kwargs(args, HerConfig)
    kw.setdefault("method", "ours")
    kw["n_epochs"] = kw.get("n_epochs") or (50 if full else 3)
    workers = args.workers or (2 if full else 1)
    emulate = kw.pop("emulated_workers", None) or (6 if full else workers)
    per_worker = {k: kw.pop(k) for k in ("n_envs", "batch_size") if k in kw}
    cfg = HerConfig.emulating(emulate, workers, seed=seed, **kw)
    if per_worker:  # given per thesis worker: each process stands for emulate / workers of them
        k = emulate // workers
        cfg = dataclasses.replace(cfg, **{name: v * k for name, v in per_worker.items()})
    return cfg, workers


def run(args) -> None:
    import torch

    from ..gcrl.her_ddpg import train

    torch.set_num_threads(1)
    seeds = args.seeds if args.seeds is not None else [args.seed]
    out = Path(args.out)
    if args.collect:
        for p in collect(args.run_root, out):
            print(f"wrote {p}")
        return
    if args.scaling:
        run_scaling(args, out)
        return
    for seed in seeds:
        cfg, workers = config_from_args(args, seed)
        emulate = cfg.emulated_workers
        key = result_name(cfg.task, cfg.method, cfg.distance_threshold, emulate)[:-5]
        run_dir = args.run_root / run_name(cfg.task, cfg.method, cfg.distance_threshold, emulate, seed)
        t0 = time.perf_counter()
        run_dir.mkdir(parents=True, exist_ok=True)
        with open(run_dir / "commands.txt", "a") as f:  # an append-only log: a kill costs at most its last line
            f.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {' '.join(['python -m navlit.experiments', *sys.argv[1:]])}\n")
            f.flush()
            os.fsync(f.fileno())
        hist = train(cfg, run_dir, workers=workers, progress=not args.no_progress,  # False: one line per epoch
                     reuse_stale=getattr(args, "reuse_stale", False))
        last = hist[-1] if hist else {}
        print(f"{run_dir.name}: epoch {last.get('epoch')} success {last.get('success_rate', np.nan):.3f} "
              f"distance {last.get('distance', np.nan):.4f} m reward computations {last.get('reward_computations')} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
        for p in collect(args.run_root, out, only=key):
            print(f"wrote {p}")


def run_scaling(args, out: Path) -> Path:
    """``--scaling``: time the tasks with 1, 2, ... processes and write ``scaling.json``."""
    from ..gcrl.protocols import scaling

    kw = dataclass_kwargs(args, HerConfig)
    for name in ("task", "n_cycles", "n_envs", "batch_size"):  # set by --scaling, --scaling-cycles, --emulate
        kw.pop(name, None)
    method, emulate = kw.pop("method", None) or "ours", kw.pop("emulated_workers", None) or 6
    n_epochs = kw.pop("n_epochs", None) or 1
    c0, t0 = time.process_time(), time.perf_counter()
    rows = scaling(tuple(args.scaling), tuple(args.scaling_processes), method=method, emulate=emulate,
                   n_epochs=n_epochs, n_cycles=args.scaling_cycles, seed=args.seed, **kw)
    for r in rows:
        print(f"{r['task']:18s} {r['processes']} process(es): wall {r['wall_s']:.1f} s, CPU {r['cpu_s']:.1f} s "
              f"({r['n_epochs']} epoch(s) of {r['n_cycles']} cycles; load {r['load_avg_1m_before']:.2f})", flush=True)
    path = out / "scaling.json"
    write_result(path, {"rows": rows}, provenance(
        wall_time_s=time.perf_counter() - t0, seeds=[args.seed], cpu_time_s=time.process_time() - c0,
        niceness=os.nice(0), method=method, emulated_workers=emulate,
        note="wall_s: the slowest process, cpu_s: time.process_time summed over the processes, both around "
             "train_worker (set-up included, interpreter start and imports excluded); each setting a fresh run"))
    print(f"wrote {path}")
    return path
