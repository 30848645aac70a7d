"""Chapter 2 occupancy grid mapping: energy vs CPU time (Fig 2.3), DD step sizes (Fig 2.2), maps
(Fig 2.4) and map accuracy, on cave, hospital section and a real CARMEN log.

Every (dataset, algorithm) run is checkpointed under ``_build/mapping_ckpt/``; a killed run
restarted with the same command skips the finished ones. At the end it writes, in ``--out``:
``traces_<dataset>.json`` (per algorithm: CPU seconds, energy, dual bound; map scores),
``maps_<dataset>.npz`` (ground truth, maps, marginals, trajectory), ``dd_steps.json`` (Fig 2.2),
``lp_check.json`` (on a cave subgraph: the LP behind DD and the exact MAP, by HiGHS, beside every
algorithm) and ``summary.json`` (accuracy table, CPU seconds to reach MH's final energy), each with a
provenance sidecar. ``--rerun KEYS`` recomputes only those algorithms (e.g. after changing them).
``--summary-only`` rebuilds ``summary.json`` from the traces in ``--out``;
``--bench-only`` runs the benchmark (:func:`navlit.mapping.protocols.benchmark`) into ``bench.json``
instead. ``--trws-only`` runs §2.8's TRW-S (:func:`navlit.mapping.protocols.trws_experiment`) on the
data sets for ``--trws-budget`` CPU seconds each and writes ``traces_trws_<dataset>.json``, beside
(not over) the committed traces. The protocol is :func:`navlit.mapping.protocols.run_experiment`.
"""

from __future__ import annotations

import time
from pathlib import Path

from .. import config
from ..mapping.protocols import DATASETS_FULL, FIG_2_3, benchmark, run_experiment, trws_experiment, write_summary
from ..mapping.suite import ALGORITHMS
from ..results import provenance, write_result


def add_arguments(p) -> None:
    p.add_argument("--datasets", default=None,
                   help=f"comma-separated (default: {','.join(DATASETS_FULL)} with --full, else cave)")
    p.add_argument("--algorithms", default=",".join(FIG_2_3 + ("bp_sum_gsm",)), help="comma-separated keys")
    p.add_argument("--mh-budget", type=float, default=None, help="CPU s per MH run (default 100 full, 3 else)")
    p.add_argument("--budget", type=float, default=None, help="CPU s per BP/DD run (default 20 full, 2 else)")
    p.add_argument("--duration", type=float, default=None, help="wander seconds (default 150 full, 30 else)")
    p.add_argument("--no-dd-steps", action="store_true", help="skip the DD step-size study (Fig 2.2)")
    p.add_argument("--ckpt", type=Path, default=None,
                   help="checkpoint folder (default _build/mapping_ckpt/); finished runs found there are reused")
    p.add_argument("--rerun", default="",
                   help="comma-separated algorithm keys whose checkpoints are discarded and recomputed (the others "
                        "are reused), e.g. --rerun dd_ls,icm")
    p.add_argument("--no-lp-check", action="store_true",
                   help="skip the LP / exact-MAP check on a cave subgraph (lp_check.json)")
    p.add_argument("--summary-only", action="store_true",
                   help="only rebuild summary.json in --out from the traces_<dataset>.json there")
    p.add_argument("--trws-only", action="store_true",
                   help="only run TRW-S + ICM (§2.8) into traces_trws_<dataset>.json, compared with the traces there")
    p.add_argument("--trws-budget", type=float, default=None, help="CPU s per TRW-S run (default 60 full, 2 else)")
    p.add_argument("--bench-only", action="store_true",
                   help="only run `python -m navlit.bench mapping` (full size with --full) into bench.json")


def _settings(args) -> dict:
    full = bool(args.full)
    return {"datasets": (args.datasets.split(",") if args.datasets else list(DATASETS_FULL if full else ("cave",))),
            "algorithms": [a for a in args.algorithms.split(",") if a],
            "mh_budget": args.mh_budget or (100.0 if full else 3.0),
            "budget": args.budget or (20.0 if full else 2.0),
            "duration": args.duration or (150.0 if full else 30.0),
            "seed": int(args.seed), "dd_steps": not args.no_dd_steps, "lp_check": not args.no_lp_check,
            "rerun": [a for a in args.rerun.split(",") if a],
            "trws_budget": getattr(args, "trws_budget", None),
            "reuse_stale": bool(getattr(args, "reuse_stale", False)),
            "ckpt": str(args.ckpt or config.REPO_ROOT / "_build" / "mapping_ckpt")}


def _bench(args) -> None:
    t0 = time.perf_counter()
    rows = benchmark(quick=not args.full)
    data = {"rows": rows, **{r["metric"]: r["value"] for r in rows}}
    path = write_result(args.out / "bench.json", data,
                        provenance(wall_time_s=time.perf_counter() - t0, seeds=[0], quick=not args.full))
    print(f"wrote {path}")


def run(args) -> None:
    if args.bench_only:
        return _bench(args)
    if args.summary_only:
        write_summary(args.out)
        return print(f"wrote {args.out / 'summary.json'}")
    s = _settings(args)
    if getattr(args, "trws_only", False):
        trws_experiment(s, args.out, full=bool(args.full))
        return None
    unknown = [a for a in s["algorithms"] + s["rerun"] if a not in ALGORITHMS]
    if unknown:
        raise SystemExit(f"unknown algorithms {unknown}; choose from {sorted(ALGORITHMS)}")
    run_experiment(s, args.out, full=bool(args.full))
