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

Queues: ``--queue thesis`` trains HER and ours on FetchPush and FetchPickAndPlace, seeds 0, 1, 2,
50 epochs each, seed by seed (:data:`navlit.gcrl.protocols.QUEUES`); rerun the same command after a
kill and it skips the finished runs and resumes the others. ``collect`` keeps a committed seed
that the run folders lack (or hold fewer epochs of), so a queue restarted elsewhere does not
shorten a committed result.

More cores: with ``torchrun`` the job's processes are the workers (``--workers`` is the job's
size), on one machine or several (the ``torch.distributed`` gloo code of
:mod:`navlit.gcrl.dist`)::

    torchrun --standalone --nproc-per-node 6 -m navlit.experiments gcrl --full --queue thesis
    torchrun --nnodes 2 --node-rank 0 --master-addr HOST --master-port 29500 --nproc-per-node 3 \\
        -m navlit.experiments gcrl --full --task FetchPush --method ours --seeds 0 --run-root /shared/runs

With ``--emulate 6`` (the default with --full) the process count must divide 6; 6 processes are
the thesis' own layout (2 environments and 256 transitions each). Several nodes need --run-root
on a filesystem they share. ``--scaling TASK ...`` times a short run with 1, 2, ... processes
(:func:`navlit.gcrl.protocols.scaling`, ``scaling.json``).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

from ..gcrl.her_ddpg import METHODS, HerConfig
from ..gcrl.protocols import QUEUES, RUN_ROOT, collect, queue_runs, result_name, run_name, threshold_tag  # noqa: F401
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
    p.add_argument("--queue", choices=sorted(QUEUES), default=None,
                   help="train every run of a named queue in turn (navlit.gcrl.protocols.QUEUES; 'thesis': HER and "
                        "ours on FetchPush and FetchPickAndPlace, seeds 0 1 2, 50 epochs), each resuming from its run "
                        "folder; --task, --method, --epochs and --seeds are then the queue's")
    p.add_argument("--scaling", nargs="+", metavar="TASK", default=None,
                   help="only time a short run of each TASK with each of --scaling-processes processes "
                        "(navlit.gcrl.protocols.scaling) and write scaling.json")
    p.add_argument("--scaling-processes", type=int, nargs="+", default=[1, 2],
                   help="process counts timed by --scaling (default 1 2)")
    p.add_argument("--scaling-cycles", type=int, default=10, help="cycles per epoch timed by --scaling (default 10)")
    p.add_argument("--scaling-append", action="store_true",
                   help="keep the rows of scaling.json for other settings (task, processes, cycles) and add these")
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


def torchrun_rank() -> tuple[int, int] | None:
    """``(rank, world size)`` when this process was started by ``torchrun`` (its ``RANK``,
    ``WORLD_SIZE`` and ``LOCAL_RANK`` variables), else None."""
    env = os.environ
    if all(k in env for k in ("RANK", "WORLD_SIZE", "LOCAL_RANK")):
        return int(env["RANK"]), int(env["WORLD_SIZE"])
    return None


def run(args) -> None:
    import torch

    torch.set_num_threads(1)
    out = Path(args.out)
    if args.collect:
        for p in collect(args.run_root, out):
            print(f"wrote {p}")
        return
    if args.scaling:
        run_scaling(args, out)
        return
    launched = torchrun_rank()
    if launched is not None:  # one rank of a torchrun job: the job's processes are the workers
        from ..gcrl import dist

        rank, world = launched
        if args.workers not in (None, world):
            raise SystemExit(f"error: --workers {args.workers} but torchrun started {world} processes")
        args.workers = world
        dist.init(rank, world)
    try:
        if args.queue:
            for entry in queue_runs(args.queue):
                one = argparse.Namespace(**vars(args))
                one.cfg_task, one.cfg_method, one.cfg_n_epochs = entry["task"], entry["method"], entry["n_epochs"]
                _train_seeds(one, [entry["seed"]], out, launched)
        else:
            _train_seeds(args, args.seeds if args.seeds is not None else [args.seed], out, launched)
    finally:
        if launched is not None:
            dist.shutdown()


def _train_seeds(args, seeds, out: Path, launched) -> None:
    from ..gcrl.her_ddpg import load_progress, train, train_worker

    rank, world = launched or (0, 1)
    for seed in seeds:
        cfg, workers = config_from_args(args, seed)
        emulate = cfg.emulated_workers
        key = result_name(cfg.task, cfg.method, cfg.distance_threshold, emulate)[:-5]
        run_dir = args.run_root / run_name(cfg.task, cfg.method, cfg.distance_threshold, emulate, seed)
        done = float(bool(args.queue) and run_dir.exists() and len(load_progress(run_dir)) >= cfg.n_epochs)
        if launched:  # rank 0's view decides (other nodes may not share the run folder)
            from ..gcrl import dist

            done = float(dist.all_reduce_sum(np.array([done if rank == 0 else 0.0]))[0])
        if done:
            if rank == 0:
                print(f"{run_dir.name}: done ({cfg.n_epochs} epochs)", flush=True)
            continue
        t0 = time.perf_counter()
        if rank == 0:
            run_dir.mkdir(parents=True, exist_ok=True)
            with open(run_dir / "commands.txt", "a") as f:  # an append-only log: a kill costs at most its last line
                launcher = f"torchrun ({world} processes) " if launched else ""
                f.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {launcher}"
                        f"{' '.join(['python -m navlit.experiments', *sys.argv[1:]])}\n")
                f.flush()
                os.fsync(f.fileno())
        reuse = getattr(args, "reuse_stale", False)
        if launched:
            hist = train_worker(cfg, run_dir, rank, world, not args.no_progress, reuse_stale=reuse)
        else:
            hist = train(cfg, run_dir, workers=workers, progress=not args.no_progress,  # False: one line per epoch
                         reuse_stale=reuse)
        if rank != 0:
            continue
        last = hist[-1] if hist else {}
        print(f"{run_dir.name}: epoch {last.get('epoch')} success {last.get('success_rate', np.nan):.3f} "
              f"distance {last.get('distance', np.nan):.4f} m reward computations {last.get('reward_computations')} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
        for p in collect(args.run_root, out, only=key):
            print(f"wrote {p}")


def _cpu_with_children() -> float:
    """CPU seconds of this process and of its finished children (the spawned workers)."""
    import resource

    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + ch.ru_utime + ch.ru_stime


def run_scaling(args, out: Path) -> Path:
    """``--scaling``: time the tasks with 1, 2, ... processes and write ``scaling.json``."""
    from ..gcrl.protocols import scaling

    kw = dataclass_kwargs(args, HerConfig)
    for name in ("task", "n_cycles", "n_envs", "batch_size"):  # set by --scaling, --scaling-cycles, --emulate
        kw.pop(name, None)
    method, emulate = kw.pop("method", None) or "ours", kw.pop("emulated_workers", None) or 6
    n_epochs = kw.pop("n_epochs", None) or 1
    c0, t0 = _cpu_with_children(), time.perf_counter()
    rows = scaling(tuple(args.scaling), tuple(args.scaling_processes), method=method, emulate=emulate,
                   n_epochs=n_epochs, n_cycles=args.scaling_cycles, seed=args.seed, **kw)
    for r in rows:
        print(f"{r['task']:18s} {r['processes']} process(es): wall {r['wall_s']:.1f} s, CPU {r['cpu_s']:.1f} s "
              f"({r['n_epochs']} epoch(s) of {r['n_cycles']} cycles; load {r['load_avg_1m_before']:.2f})", flush=True)
    path = out / "scaling.json"
    earlier = []
    if args.scaling_append and path.exists():
        from ..gcrl.her_ddpg import _read_json

        new = {(r["task"], r["processes"], r["n_epochs"], r["n_cycles"]) for r in rows}
        old = _read_json(path)
        rows = [r for r in old["rows"] if (r["task"], r["processes"], r["n_epochs"], r["n_cycles"]) not in new] + rows
        side = path.with_name(path.name + ".provenance.json")
        if side.exists():
            prev = _read_json(side)
            earlier = prev.pop("earlier", []) + [prev]
    write_result(path, {"rows": rows}, provenance(
        wall_time_s=time.perf_counter() - t0, seeds=[args.seed], cpu_time_s=_cpu_with_children() - c0,
        niceness=os.nice(0), method=method, emulated_workers=emulate,
        **({"earlier": earlier} if earlier else {}),  # the provenance of the rows kept (--scaling-append)
        note="wall_s: the slowest process, cpu_s: time.process_time summed over the processes, both around "
             "train_worker (set-up included, interpreter start and imports excluded); each setting a fresh run; "
             "cpu_time_s: this command's CPU with its workers (imports included; before 2026-12-16T20:30 this "
             "process' own only)"))
    print(f"wrote {path}")
    return path
