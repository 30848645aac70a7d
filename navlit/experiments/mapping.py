"""Chapter 2 occupancy grid mapping: energy vs CPU time (Fig 2.3), DD step sizes (Fig 2.2),
maps (Fig 2.4) and map accuracy, on cave, hospital section and a real CARMEN log.

Every (dataset, algorithm) run is checkpointed under ``_build/mapping_ckpt/``; a killed run
restarted with the same command skips the finished ones. At the end it writes, in ``--out``:
``traces_<dataset>.json`` (per algorithm: CPU seconds, energy, dual bound; map scores),
``maps_<dataset>.npz`` (ground truth, maps, marginals, trajectory), ``dd_steps.json`` (Fig 2.2),
``lp_check.json`` (on a cave subgraph: the LP behind DD and the exact MAP, by HiGHS, beside every
algorithm) and ``summary.json`` (accuracy table, CPU seconds to reach MH's final energy), each with a
provenance sidecar. ``--rerun KEYS`` recomputes only those algorithms (e.g. after changing them). ``--bench-only`` runs the benchmark (``navlit.bench.mapping``) into
``bench.json`` instead.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from .. import config
from ..mapping.problems import make_problem
from ..mapping.suite import ALGORITHMS, FIG_2_3
from . import SIDECAR_SUFFIX, provenance, write_result

DATASETS_FULL = ("cave", "hospital_section", "intel")
DD_STEPS = ({"step": "constant", "alpha": 5.0}, {"step": "constant", "alpha": 50.0},
            {"step": "constant", "alpha": 500.0}, {"step": "sqrt", "alpha": 200.0}, {"step": "polyak"})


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
            "ckpt": str(args.ckpt or config.REPO_ROOT / "_build" / "mapping_ckpt")}


def _downsample(trace: dict, n: int = 600) -> dict:
    """At most ~``n`` points, log-spaced in CPU time (keeps the first and last)."""
    t = np.asarray(trace["cpu_s"], float)
    if t.size <= n:
        return {k: np.asarray(v).tolist() for k, v in trace.items()}
    grid = np.geomspace(max(t[t > 0].min(initial=1e-6), 1e-6), t[-1], n)
    idx = np.unique(np.r_[0, np.searchsorted(t, grid).clip(0, t.size - 1), t.size - 1])
    return {k: np.asarray(v)[idx].tolist() for k, v in trace.items()}


def _quantize(p):
    return None if p is None else np.round(np.clip(p, 0, 1) * 255).astype(np.uint8)


def _ckpt_dir(settings, dataset) -> Path:
    key = json.dumps({k: settings[k] for k in ("mh_budget", "budget", "duration", "seed")}, sort_keys=True)
    tag = hashlib.sha1(key.encode()).hexdigest()[:10]
    d = Path(settings["ckpt"]) / f"{dataset}-{tag}"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _rerun_stamp(ckpt: Path, keys) -> Path:
    return ckpt / (".rerun-" + hashlib.sha1(",".join(sorted(keys)).encode()).hexdigest()[:10])


def _discard_for_rerun(ckpt: Path, keys) -> None:
    """Delete the checkpoints of ``keys`` written before this rerun started (its first start: a
    killed ``--rerun`` restarted with the same command keeps what it has already recomputed)."""
    if not keys:
        return
    stamp = _rerun_stamp(ckpt, keys)
    if not stamp.exists():
        stamp.write_text(repr(time.time()))
    started = float(stamp.read_text())
    for key in keys:
        for suffix in (".json", ".npz"):
            p = ckpt / f"{key}{suffix}"
            if p.exists() and p.stat().st_mtime < started:
                p.unlink()


def _run_one(problem, key, settings, ckpt: Path) -> dict:
    """Run (or load from checkpoint) one algorithm; returns its record (and saves its maps)."""
    from ..mapping.suite import run_algorithm, score

    rec_path, map_path = ckpt / f"{key}.json", ckpt / f"{key}.npz"
    if rec_path.exists() and map_path.exists():
        return json.loads(rec_path.read_text())
    alg = ALGORITHMS[key]
    budget = settings["mh_budget"] if alg.family == "mh" else settings["budget"]
    t0 = time.perf_counter()
    res = run_algorithm(key, problem.graph, cpu_budget_s=budget, seed=settings["seed"])
    wall = time.perf_counter() - t0
    rec = {"key": key, "label": res.name, "family": alg.family, "model": alg.model,
           "trace": _downsample(res.trace), "final_energy": res.final_energy, "best_energy": res.best_energy,
           "pcsm_energy": res.info.get("pcsm_energy"), "cpu_s": float(res.trace["cpu_s"][-1]), "wall_s": wall,
           "load_avg_1m": os.getloadavg()[0],
           "info": {k: v for k, v in res.info.items() if np.isscalar(v) or v is None}}
    if problem.truth is not None:
        rec["scores"] = score(res, problem.truth.occupied, problem.graph.observed)
    np.savez_compressed(map_path, x=np.packbits(res.x), marginals=_quantize(res.marginals)
                        if res.marginals is not None else np.zeros(0, np.uint8))
    rec_path.write_text(json.dumps(rec))
    return rec


def _write_npz(path: Path, prov: dict, **arrays) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)
    Path(str(path) + SIDECAR_SUFFIX).write_text(json.dumps(prov, indent=1) + "\n")
    return path


def _bench(args) -> None:
    from ..bench import mapping as bench

    t0 = time.perf_counter()
    rows = bench.run(quick=not args.full)
    data = {"rows": rows, **{r["metric"]: r["value"] for r in rows}}
    path = write_result(args.out / "bench.json", data,
                        provenance(wall_time_s=time.perf_counter() - t0, seeds=[0], quick=not args.full))
    print(f"wrote {path}")


def run(args) -> None:
    if args.bench_only:
        return _bench(args)
    s = _settings(args)
    unknown = [a for a in s["algorithms"] + s["rerun"] if a not in ALGORITHMS]
    if unknown:
        raise SystemExit(f"unknown algorithms {unknown}; choose from {sorted(ALGORITHMS)}")
    t_start = time.perf_counter()
    summary = {"settings": s, "datasets": {}}
    jobs = [(d, a) for d in s["datasets"] for a in s["algorithms"]]
    bar = tqdm(total=len(jobs) + (len(DD_STEPS) if s["dd_steps"] else 0) + s["lp_check"], desc="mapping", file=None)
    for dataset in s["datasets"]:
        t_ds = time.perf_counter()
        problem = make_problem(dataset, duration_s=s["duration"], seed=s["seed"])
        g = problem.graph
        ckpt = _ckpt_dir(s, dataset)
        _discard_for_rerun(ckpt, s["rerun"])
        records = {}
        for key in s["algorithms"]:
            bar.set_postfix_str(f"{dataset}/{key}")
            records[key] = _run_one(problem, key, s, ckpt)
            bar.update()
        info = {"dataset": dataset, "rays": g.n_factors, "edges": g.n_edges, "cells": g.n_cells,
                "grid_shape": list(g.shape), "resolution": g.grid.resolution, "observed_cells": int(g.observed.sum()),
                "hit_fraction": float(g.hit.mean()), "max_range": g.max_range, "scans": int(problem.log.poses.shape[0])}
        from ..mapping.factors import PiecewiseConstant, energy

        if problem.truth is not None:
            info["truth_energy"] = energy(g, PiecewiseConstant(), problem.truth.occupied)
        info["all_free_energy"] = energy(g, PiecewiseConstant(), np.zeros(g.shape, bool))
        # CPU seconds each algorithm needs to reach the final energy of MH + heat map
        target = records.get("mh_heat", {}).get("final_energy")
        reach = {}
        for key, rec in records.items():
            if rec["model"] != "pcsm" or target is None:
                continue
            tr = rec["trace"]
            e, c = np.asarray(tr.get("best_energy", tr["energy"]), float), np.asarray(tr["cpu_s"], float)
            hit = np.flatnonzero(e <= target)
            reach[key] = float(c[hit[0]]) if hit.size else None
        # every final map polished by ICM (exact single-flip descent on eq 2.15): how much of each
        # algorithm's result a greedy polish would add (the primal heuristic of improved DD)
        from ..mapping.local import LocalSearch

        polish = LocalSearch(g, PiecewiseConstant())
        polished = {}
        for key, rec in records.items():
            x = np.unpackbits(np.load(ckpt / f"{key}.npz")["x"])[:g.n_cells].astype(np.uint8)
            polished[key] = polish(x)[0]
            rec["polished_pcsm_energy"] = polished[key]
        data = {"problem": info, "algorithms": records, "cpu_s_to_mh_heat_final_energy": reach,
                "icm_polished_pcsm_energy": polished}
        prov = provenance(wall_time_s=time.perf_counter() - t_ds, seeds=[s["seed"]], settings=s)
        write_result(args.out / f"traces_{dataset}.json", data, prov)
        arrays = {"observed": np.packbits(g.observed), "shape": np.array(g.shape), "extent": np.array(g.grid.extent),
                  "poses": problem.log.poses[::2].astype(np.float32)}
        if problem.truth is not None:
            arrays["truth"] = np.packbits(problem.truth.occupied)
        for key in s["algorithms"]:
            z = np.load(ckpt / f"{key}.npz")
            arrays[f"x__{key}"] = z["x"]
            if z["marginals"].size:
                arrays[f"p__{key}"] = z["marginals"]
        _write_npz(args.out / f"maps_{dataset}.npz", prov, **arrays)
        summary["datasets"][dataset] = {"problem": info, "reach": reach,
                                        "scores": {k: r.get("scores") for k, r in records.items()},
                                        "final_energy": {k: r["final_energy"] for k, r in records.items()},
                                        "best_energy": {k: r["best_energy"] for k, r in records.items()},
                                        "polished_pcsm_energy": polished,
                                        "pcsm_energy": {k: r["pcsm_energy"] for k, r in records.items()}}
    if s["dd_steps"]:
        summary["dd_steps"] = _dd_steps(args, s, bar)
    if s["lp_check"]:
        summary["lp_check"] = _lp_check(args, s, bar)
    bar.close()
    write_result(args.out / "summary.json", summary,
                 provenance(wall_time_s=time.perf_counter() - t_start, seeds=[s["seed"]], settings=s))
    for dataset in set(s["datasets"]) | ({"cave"} if s["lp_check"] else set()):  # rerun complete: a later --rerun recomputes
        _rerun_stamp(_ckpt_dir(s, dataset), s["rerun"]).unlink(missing_ok=True)
    for d, v in summary["datasets"].items():
        print(d, "best energy", {k: (round(e) if e is not None else None) for k, e in v["best_energy"].items()})
    print(f"wrote {args.out} ({time.perf_counter() - t_start:.0f} s)")


LP_STRIDE = {True: 100, False: 400}  # every k-th ray of the cave run (full / quick)
LP_KEYS = ("inverse", "mh_heat", "icm", "bp_sum_random", "bp_sum_flooding", "bp_sum_sequential", "bp_max_random",
           "dd", "dd_polyak", "dd_ls")


def _lp_check(args, s, bar) -> str:
    """On a subgraph of the cave run (every ``LP_STRIDE``-th ray): the LP that DD's dual solves
    and the exact MAP (HiGHS), beside every algorithm's best energy and DD's dual bound."""
    from ..mapping.factors import PiecewiseConstant, factor_tables
    from ..mapping.lp import local_polytope_lp
    from ..mapping.suite import run_algorithm

    stride = LP_STRIDE[bool(args.full)]
    ckpt = _ckpt_dir(s, "cave")
    path = ckpt / f"lp_check_{stride}.json"
    rerun = sorted(set(s["rerun"]) & set(LP_KEYS))
    if rerun:  # an algorithm of the check is rerun: so is the check (once per rerun, as above)
        stamp = _rerun_stamp(ckpt, s["rerun"])
        if not stamp.exists():
            stamp.write_text(repr(time.time()))
        if path.exists() and path.stat().st_mtime < float(stamp.read_text()):
            path.unlink()
    t0 = time.perf_counter()
    if not path.exists():
        problem = make_problem("cave", duration_s=s["duration"], seed=s["seed"])
        sub = problem.graph.subgraph(np.arange(0, problem.graph.n_factors, stride))
        tables = factor_tables(sub, PiecewiseConstant())
        w = time.perf_counter()
        relax = local_polytope_lp(sub, tables)
        lp_s = time.perf_counter() - w
        w = time.perf_counter()
        exact = local_polytope_lp(sub, tables, integral=True, time_limit=1800.0)
        milp_s = time.perf_counter() - w
        budget = 10.0 if args.full else 1.0
        algs = {}
        for key in LP_KEYS:
            res = run_algorithm(key, sub, cpu_budget_s=4 * budget if key == "mh_heat" else budget, seed=s["seed"])
            algs[key] = {"label": res.name, "best_energy": res.best_energy, "cpu_s": float(res.trace["cpu_s"][-1]),
                         "trace": _downsample(res.trace, 200), "best_dual": res.info.get("best_dual"),
                         "iterations": res.info.get("iterations")}
        lpd = {"stride": stride, "rays": sub.n_factors, "edges": sub.n_edges, "observed_cells": int(sub.observed.sum()),
               "lp_value": relax.value, "lp_status": relax.message, "lp_wall_s": lp_s,
               "lp_fractional_cells": int(((relax.marginals > 1e-6) & (relax.marginals < 1 - 1e-6)).sum()),
               "map_energy": exact.value, "map_bound": exact.bound, "map_optimal": exact.optimal,
               "map_status": exact.message, "map_wall_s": milp_s, "budget_cpu_s": budget, "algorithms": algs,
               "load_avg_1m": os.getloadavg()[0]}
        path.write_text(json.dumps(lpd))
    bar.update()
    write_result(args.out / "lp_check.json", json.loads(path.read_text()),
                 provenance(wall_time_s=time.perf_counter() - t0, seeds=[s["seed"]], settings=s))
    return "lp_check.json"


def _dd_steps(args, s, bar) -> str:
    """Fig 2.2: DD on cave with several step sizes."""
    from ..mapping.dd import dual_decomposition
    from ..mapping.factors import PiecewiseConstant

    problem = make_problem("cave", duration_s=s["duration"], seed=s["seed"])
    ckpt = _ckpt_dir(s, "cave")
    runs = []
    t0 = time.perf_counter()
    for kw in DD_STEPS:
        name = "dd_steps_" + "_".join(f"{k}{v}" for k, v in kw.items())
        path = ckpt / f"{name}.json"
        if not path.exists():
            res = dual_decomposition(problem.graph, PiecewiseConstant(), cpu_budget_s=s["budget"], max_iters=1_000_000, **kw)
            rec = {"label": res.name, "kwargs": kw, "trace": _downsample(res.trace), "iterations": res.info["iterations"],
                   "best_energy": res.best_energy, "best_dual": res.info["best_dual"], "load_avg_1m": os.getloadavg()[0]}
            path.write_text(json.dumps(rec))
        runs.append(json.loads(path.read_text()))
        bar.update()
    write_result(args.out / "dd_steps.json", {"dataset": "cave", "runs": runs},
                 provenance(wall_time_s=time.perf_counter() - t0, seeds=[s["seed"]], settings=s))
    return "dd_steps.json"
