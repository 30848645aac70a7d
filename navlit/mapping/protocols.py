"""Chapter 2 experiment protocols: energy vs CPU time (Fig 2.3), DD step sizes (Fig 2.2), maps
(Fig 2.4), map accuracy, the LP check, and the benchmark against PGMax.

``python -m navlit.experiments mapping`` and ``python -m navlit.bench mapping`` are thin command
lines over :func:`run_experiment` and :func:`benchmark`; the notebooks read what they write.
Every (dataset, algorithm) run is checkpointed (:class:`navlit.results.Checkpoint`) in
``<ckpt>/<dataset>-<tag>/``, the tag a hash of the budgets, wander duration and seed (the same
folder names as before the checkpoints moved to ``navlit.results``); every record is stamped with
the version of the code it depends on (:data:`CODE`), and records of another version are refused
unless ``settings["reuse_stale"]``.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import types
from pathlib import Path

import numba
import numpy as np

from ..config import progress_bar as tqdm
from ..results import Checkpoint, atomic_write, provenance, timer, write_arrays, write_result
from .dd import dual_decomposition
from .factors import PiecewiseConstant, energy, factor_tables
from .local import LocalSearch
from .lp import local_polytope_lp
from .problems import make_problem
from .suite import ALGORITHMS, FIG_2_3, run_algorithm, score
from .trws import trws

__all__ = ["CODE", "DATASETS_FULL", "DD_STEPS", "LP_STRIDE", "LP_KEYS", "FIG_2_3", "checkpoint", "downsample", "run_one",
           "run_experiment", "dd_steps", "lp_check", "benchmark", "reach_times", "summary_entry", "warm_up",
           "summary_from_results", "write_summary", "peer_agreement", "TRWS_BUDGET", "PEERS_HERE", "trws_record",
           "trws_experiment"]

DATASETS_FULL = ("cave", "hospital_section", "intel")
#: the modules the checkpointed records depend on (with what they import: :func:`navlit.results.code_files`)
CODE = ("navlit.mapping.protocols",)
DD_STEPS = ({"step": "constant", "alpha": 5.0}, {"step": "constant", "alpha": 50.0},
            {"step": "constant", "alpha": 500.0}, {"step": "sqrt", "alpha": 200.0}, {"step": "polyak"})


def downsample(trace: dict, n: int = 600) -> dict:
    """At most ~``n`` points, log-spaced in CPU time (keeps the first and last)."""
    t = np.asarray(trace["cpu_s"], float)
    if t.size <= n:
        return {k: np.asarray(v).tolist() for k, v in trace.items()}
    grid = np.geomspace(max(t[t > 0].min(initial=1e-6), 1e-6), t[-1], n)
    idx = np.unique(np.r_[0, np.searchsorted(t, grid).clip(0, t.size - 1), t.size - 1])
    return {k: np.asarray(v)[idx].tolist() for k, v in trace.items()}


def _quantize(p):
    return None if p is None else np.round(np.clip(p, 0, 1) * 255).astype(np.uint8)


def _rerun_stamp(ckpt: Path, keys) -> Path:
    return ckpt / (".rerun-" + hashlib.sha1(",".join(sorted(keys)).encode()).hexdigest()[:10])


def _discard_for_rerun(ckpt: Path, keys) -> None:
    """Delete the checkpoints of ``keys`` written before this rerun started (its first start: a
    killed ``--rerun`` restarted with the same command keeps what it has already recomputed)."""
    if not keys:
        return
    stamp = _rerun_stamp(ckpt, keys)
    if not stamp.exists():
        atomic_write(stamp, repr(time.time()))
    started = float(stamp.read_text())
    for key in keys:
        for suffix in (".json", ".npz"):
            p = ckpt / f"{key}{suffix}"
            if p.exists() and p.stat().st_mtime < started:
                p.unlink()


def checkpoint(settings: dict, dataset: str) -> Checkpoint:
    """The checkpoint folder of one data set: ``<settings["ckpt"]>/<dataset>-<tag>``, the tag a
    hash of the settings the runs depend on (budgets, wander duration, seed); records stamped with
    the version of :data:`CODE`, others refused unless ``settings.get("reuse_stale")``."""
    key = {k: settings[k] for k in ("mh_budget", "budget", "duration", "seed")}
    return Checkpoint(settings["ckpt"], key, prefix=f"{dataset}-", code=CODE,
                      reuse_stale=bool(settings.get("reuse_stale", False)))


def warm_up(key: str, graph) -> None:
    """Run algorithm ``key`` briefly on every 50th ray of ``graph``, so that numba compilation and
    cache loading are done before a timed run (they once made ``dd_ls``'s time to target swing 10x)."""
    run_algorithm(key, graph.subgraph(np.arange(0, graph.n_factors, 50)), cpu_budget_s=0.05)


def run_one(problem, key, settings, ckpt: Checkpoint) -> dict:
    """Run (or load from checkpoint) one algorithm; returns its record (and saves its maps)."""
    rec = ckpt.load(key)
    if rec is not None and ckpt.load_arrays(key) is not None:
        return rec
    alg = ALGORITHMS[key]
    budget = settings["mh_budget"] if alg.family == "mh" else settings["budget"]
    warm_up(key, problem.graph)  # numba compilation / cache loading stays out of the trace
    t0 = time.perf_counter()
    res = run_algorithm(key, problem.graph, cpu_budget_s=budget, seed=settings["seed"])
    wall = time.perf_counter() - t0
    rec = {"key": key, "label": res.name, "family": alg.family, "model": alg.model,
           "trace": downsample(res.trace), "final_energy": res.final_energy, "best_energy": res.best_energy,
           "pcsm_energy": res.info.get("pcsm_energy"), "cpu_s": float(res.trace["cpu_s"][-1]), "wall_s": wall,
           "load_avg_1m": os.getloadavg()[0],
           "info": {k: v for k, v in res.info.items() if np.isscalar(v) or v is None}}
    if problem.truth is not None:
        rec["scores"] = score(res, problem.truth.occupied, problem.graph.observed)
    ckpt.save_arrays(key, x=np.packbits(res.x), marginals=_quantize(res.marginals)
                     if res.marginals is not None else np.zeros(0, np.uint8))
    ckpt.save(key, rec)
    return rec


def run_experiment(s: dict, out, *, full: bool) -> dict:
    """The Chapter 2 experiment (Fig 2.2–2.4, accuracy tables) for settings ``s`` (see
    ``navlit.experiments.mapping``): every (dataset, algorithm) run, checkpointed; writes
    ``traces_<dataset>.json``, ``maps_<dataset>.npz``, ``dd_steps.json``, ``lp_check.json`` and
    ``summary.json`` with provenance into ``out``; returns the summary."""
    unknown = [a for a in s["algorithms"] + s["rerun"] if a not in ALGORITHMS]
    if unknown:
        raise ValueError(f"unknown algorithms {unknown}; choose from {sorted(ALGORITHMS)}")
    out = Path(out)
    t_start = time.perf_counter()
    summary = {"settings": s, "datasets": {}}
    ck_summary = {}
    jobs = [(d, a) for d in s["datasets"] for a in s["algorithms"]]
    bar = tqdm(total=len(jobs) + (len(DD_STEPS) if s["dd_steps"] else 0) + s["lp_check"], desc="mapping", file=None)
    for dataset in s["datasets"]:
        t_ds = time.perf_counter()
        problem = make_problem(dataset, duration_s=s["duration"], seed=s["seed"])
        g = problem.graph
        ckpt = checkpoint(s, dataset)
        _discard_for_rerun(ckpt.folder, s["rerun"])
        records = {}
        for key in s["algorithms"]:
            bar.set_postfix_str(f"{dataset}/{key}")
            records[key] = run_one(problem, key, s, ckpt)
            bar.update()
        info = {"dataset": dataset, "rays": g.n_factors, "edges": g.n_edges, "cells": g.n_cells,
                "grid_shape": list(g.shape), "resolution": g.grid.resolution, "observed_cells": int(g.observed.sum()),
                "hit_fraction": float(g.hit.mean()), "max_range": g.max_range, "scans": int(problem.log.poses.shape[0])}
        if problem.truth is not None:
            info["truth_energy"] = energy(g, PiecewiseConstant(), problem.truth.occupied)
        info["all_free_energy"] = energy(g, PiecewiseConstant(), np.zeros(g.shape, bool))
        reach = reach_times(records)["reach"]
        # every final map polished by ICM (exact single-flip descent on eq 2.15): how much of each
        # algorithm's result a greedy polish would add (the primal heuristic of improved DD)
        polish = LocalSearch(g, PiecewiseConstant())
        polished = {}
        for key, rec in records.items():
            x = np.unpackbits(ckpt.load_arrays(key)["x"])[:g.n_cells].astype(np.uint8)
            polished[key] = polish(x)[0]
            rec["polished_pcsm_energy"] = polished[key]
        data = {"problem": info, "algorithms": records, "cpu_s_to_mh_heat_final_energy": reach,
                "icm_polished_pcsm_energy": polished}
        ck_summary[dataset] = ckpt.summary()
        prov = provenance(wall_time_s=time.perf_counter() - t_ds, seeds=[s["seed"]], settings=s,
                          checkpoints=ckpt.summary())
        write_result(out / f"traces_{dataset}.json", data, prov)
        arrays = {"observed": np.packbits(g.observed), "shape": np.array(g.shape), "extent": np.array(g.grid.extent),
                  "poses": problem.log.poses[::2].astype(np.float32)}
        if problem.truth is not None:
            arrays["truth"] = np.packbits(problem.truth.occupied)
        for key in s["algorithms"]:
            z = ckpt.load_arrays(key)
            arrays[f"x__{key}"] = z["x"]
            if z["marginals"].size:
                arrays[f"p__{key}"] = z["marginals"]
        write_arrays(out / f"maps_{dataset}.npz", arrays, prov)
        summary["datasets"][dataset] = summary_entry(data)
    if s["dd_steps"]:
        summary["dd_steps"] = dd_steps(out, s, bar, ck_summary)
    if s["lp_check"]:
        summary["lp_check"] = lp_check(out, s, bar, full=full, ck_summary=ck_summary)
    bar.close()
    write_result(out / "summary.json", summary,
                 provenance(wall_time_s=time.perf_counter() - t_start, seeds=[s["seed"]], settings=s,
                            checkpoints=ck_summary))
    for dataset in set(s["datasets"]) | ({"cave"} if s["lp_check"] else set()):  # rerun complete: a later --rerun recomputes
        _rerun_stamp(checkpoint(s, dataset).folder, s["rerun"]).unlink(missing_ok=True)
    for d, v in summary["datasets"].items():
        print(d, "best energy", {k: (round(e) if e is not None else None) for k, e in v["best_energy"].items()})
    print(f"wrote {out} ({time.perf_counter() - t_start:.0f} s)")
    return summary


def reach_times(records: dict, target_key: str = "mh_heat") -> dict:
    """CPU seconds each PCSM algorithm needs to reach the final energy of ``target_key`` (MH + heat
    map), from the records' traces (first trace point whose best-so-far energy is <= the target;
    None = never within its budget), and each one's speed-up over MH: ``reach[target_key] /
    reach[key]``, MH's *own* time to its final energy (from its trace, not its budget) over the
    algorithm's. Returns ``{"target": E, "reach": {...}, "speedup": {...}}``."""
    target = records.get(target_key, {}).get("final_energy")
    reach = {}
    for key, rec in records.items():
        if rec["model"] != "pcsm" or target is None:
            continue
        tr = rec["trace"]
        e, c = np.asarray(tr.get("best_energy", tr["energy"]), float), np.asarray(tr["cpu_s"], float)
        hit = np.flatnonzero(e <= target)
        reach[key] = float(c[hit[0]]) if hit.size else None
    own = reach.get(target_key)
    speedup = {k: (own / v if own is not None and v else None) for k, v in reach.items() if k != target_key}
    return {"target": target, "reach": reach, "speedup": speedup}


def summary_entry(traces: dict) -> dict:
    """The ``summary.json`` entry of one data set, computed from its ``traces_<dataset>.json``
    payload only (so the committed summary can be checked against the committed traces)."""
    recs = traces["algorithms"]
    r = reach_times(recs)
    return {"problem": traces["problem"], "mh_heat_target_energy": r["target"], "reach": r["reach"],
            "speedup_over_mh_heat": r["speedup"],
            "mh_heat_cpu_s_budget": recs.get("mh_heat", {}).get("cpu_s"),
            "scores": {k: v.get("scores") for k, v in recs.items()},
            "final_energy": {k: v["final_energy"] for k, v in recs.items()},
            "best_energy": {k: v["best_energy"] for k, v in recs.items()},
            "polished_pcsm_energy": traces.get("icm_polished_pcsm_energy", {}),
            "pcsm_energy": {k: v["pcsm_energy"] for k, v in recs.items()}}


def summary_from_results(folder, datasets=DATASETS_FULL) -> dict:
    """``summary.json``'s data sets rebuilt from the ``traces_<dataset>.json`` files in ``folder``
    (``python -m navlit.experiments mapping --full --summary-only``)."""
    import json

    folder = Path(folder)
    return {d: summary_entry(json.loads((folder / f"traces_{d}.json").read_text()))
            for d in datasets if (folder / f"traces_{d}.json").exists()}


def write_summary(folder, settings: dict | None = None) -> dict:
    """Rewrite ``folder/summary.json`` from the traces there (keeps its settings and the names of
    the other result files); returns the summary."""
    import json

    t0 = time.perf_counter()
    folder = Path(folder)
    old = json.loads((folder / "summary.json").read_text()) if (folder / "summary.json").exists() else {}
    summary = {"settings": settings or old.get("settings", {}), "datasets": summary_from_results(folder)}
    for k in ("dd_steps", "lp_check"):
        if (folder / f"{k}.json").exists():
            summary[k] = f"{k}.json"
    write_result(folder / "summary.json", summary,
                 provenance(wall_time_s=time.perf_counter() - t0, seeds=[summary["settings"].get("seed", 0)],
                            settings=summary["settings"], rebuilt_from=sorted(
                                f"traces_{d}.json" for d in summary["datasets"])))
    return summary


#: TRW-S's CPU budget per data set in seconds (full / quick)
TRWS_BUDGET = {True: 60.0, False: 2.0}


def trws_record(problem, budget: float, *, icm: bool = True, committed: dict | None = None) -> dict:
    """Run TRW-S (:func:`navlit.mapping.trws.trws`, rounded beliefs polished by ICM when ``icm``) on
    ``problem`` for ``budget`` CPU seconds, after a warm-up on every 50th ray (numba compilation
    and cache loading stay out of the trace); return its record.

    Parameters
    ----------
    problem : MappingProblem
        The data set (its factor graph is solved with the PCSM, eq 2.28).
    budget : float
        CPU seconds of the timed run.
    icm : bool
        Polish every rounded map by ICM inside the timed loop.
    committed : dict, optional
        The data set's committed Fig 2.3 traces (``traces_<dataset>.json``): MH + heat map's final
        energy is then the target, and the record compares TRW-S with MH, BP and DD there.

    Returns
    -------
    dict
        ``trace`` (CPU seconds, energy, rounded energy, best energy, dual bound after each pass),
        ``best_energy``, ``best_dual``, ``gap`` and ``relative_gap`` (to the best energy), ``passes``,
        map ``scores`` (simulated data sets) and, with ``committed``, ``comparison``.
    """
    g = problem.graph
    model = PiecewiseConstant()
    trws(g.subgraph(np.arange(0, g.n_factors, 50)), model, max_iters=3, icm=icm)
    t0, c0 = time.perf_counter(), time.process_time()
    res = trws(g, model, max_iters=1_000_000, cpu_budget_s=budget, icm=icm)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    tr = {k: np.asarray(v, float) for k, v in res.trace.items()}
    best_dual = float(res.info["best_dual"])
    rec = {"label": res.name, "icm": icm, "budget_cpu_s": budget, "passes": res.info["iterations"],
           "best_energy": res.best_energy, "best_rounded_energy": float(tr["rounded_energy"].min()),
           "best_dual": best_dual, "gap": res.best_energy - best_dual,
           "relative_gap": (res.best_energy - best_dual) / abs(res.best_energy),
           "cpu_s": float(tr["cpu_s"][-1]), "cpu_s_per_pass": float(tr["cpu_s"][-1] / len(tr["cpu_s"])),
           "wall_s": wall, "process_cpu_s": cpu, "load_avg_1m": os.getloadavg()[0],
           "trace": {k: v.tolist() for k, v in tr.items()},
           "problem": {"rays": g.n_factors, "edges": g.n_edges, "observed_cells": int(g.observed.sum())}}
    if problem.truth is not None:
        rec["scores"] = score(res, problem.truth.occupied, g.observed)
    if committed is not None:
        recs = committed["algorithms"]
        target = recs["mh_heat"]["final_energy"]

        def reach(values):
            hit = np.flatnonzero(np.minimum.accumulate(values) <= target)
            return float(tr["cpu_s"][hit[0]]) if hit.size else None

        def first_pass_below(bound):
            hit = np.flatnonzero(tr["dual"] >= bound)
            return float(tr["cpu_s"][hit[0]]) if hit.size else None

        dd_dual = max(float(recs[k]["info"]["best_dual"]) for k in ("dd", "dd_polyak", "dd_ls") if k in recs)
        bp = {k: recs[k]["best_energy"] for k in ("bp_sum_random", "bp_sum_sequential") if k in recs}
        rec["comparison"] = {
            "mh_heat_final_energy": target,
            "cpu_s_to_mh_heat_final_energy": {"trws_icm": reach(tr["best_energy"]),
                                              "trws_rounded": reach(tr["rounded_energy"]),
                                              **committed["cpu_s_to_mh_heat_final_energy"]},
            "bp_best_energy": bp, "dd_best_dual": dd_dual,
            "cpu_s_to_dd_best_dual": first_pass_below(dd_dual),
            "dual_gap_to_mh_heat": (target - best_dual) / abs(target),
            "dual_gap_to_best_bp": (min(bp.values()) - best_dual) / abs(min(bp.values())) if bp else None}
    return rec


#: the committed runs rerun beside TRW-S (on the machine that runs it), with their CPU budgets
PEERS_HERE = {"bp_sum_sequential": 5.0, "icm": 5.0}


def _peers_here(problem, target: float, seed: int) -> dict:
    """Rerun the fast peers of :data:`PEERS_HERE` (warmed up) on ``problem``: each one's CPU seconds
    to ``target`` (None: not within its budget), best energy, CPU seconds and the load."""
    out = {}
    for key, budget in PEERS_HERE.items():
        warm_up(key, problem.graph)
        res = run_algorithm(key, problem.graph, cpu_budget_s=budget, seed=seed)
        out[key] = {"label": res.name, "cpu_s_to_target": res.cpu_to_reach(target), "best_energy": res.best_energy,
                    "cpu_s": float(res.trace["cpu_s"][-1]), "load_avg_1m": os.getloadavg()[0]}
    return out


def trws_experiment(s: dict, out, *, full: bool) -> dict:
    """§2.8: TRW-S on every data set of ``s["datasets"]`` for ``s["trws_budget"]`` CPU seconds each
    (checkpointed per data set), compared with the committed Fig 2.3 traces
    (``traces_<dataset>.json`` in ``out``, read, not rewritten). Writes
    ``traces_trws_<dataset>.json`` with provenance into ``out``; returns ``{dataset: record}``. The
    committed runs may come from another machine: sequential BP and ICM (:data:`PEERS_HERE`) are
    rerun beside TRW-S, into ``comparison["same_machine"]``."""
    out = Path(out)
    budget = float(s.get("trws_budget") or TRWS_BUDGET[bool(full)])
    records = {}
    for dataset in s["datasets"]:
        t0 = time.perf_counter()
        ck = Checkpoint(s["ckpt"], {"trws_budget": budget, "duration": s["duration"], "seed": s["seed"]},
                        prefix=f"{dataset}-trws-", code=("navlit.mapping.trws",),
                        reuse_stale=bool(s.get("reuse_stale", False)))
        committed_path = out / f"traces_{dataset}.json"
        committed = json.loads(committed_path.read_text()) if committed_path.exists() else None

        def compute():
            problem = make_problem(dataset, duration_s=s["duration"], seed=s["seed"])
            return trws_record(problem, budget, committed=committed)

        rec = ck.cached("trws_icm", compute)
        rec["dataset"] = dataset
        if committed is not None:
            # the committed Fig 2.3 runs may come from another machine: BP (sequential) and ICM,
            # which reach MH's energy within seconds, are rerun here, beside TRW-S's record
            target = committed["algorithms"]["mh_heat"]["final_energy"]
            rec["comparison"]["same_machine"] = ck.cached(
                "peers_here", lambda: _peers_here(make_problem(dataset, duration_s=s["duration"], seed=s["seed"]),
                                                  target, s["seed"]))
        records[dataset] = rec
        prov = provenance(wall_time_s=time.perf_counter() - t0, seeds=[s["seed"]], settings={**s, "trws_budget": budget},
                          checkpoints=ck.summary(), compared_with=committed_path.name if committed else None)
        write_result(out / f"traces_trws_{dataset}.json", rec, prov)
        print(dataset, f"TRW-S + ICM: best energy {rec['best_energy']:.6g}, bound {rec['best_dual']:.6g}, "
              f"{rec['passes']} passes in {rec['cpu_s']:.1f} CPU-s")
    return records


LP_STRIDE = {True: 100, False: 400}  # every k-th ray of the cave run (full / quick)
LP_KEYS = ("inverse", "mh_heat", "icm", "bp_sum_random", "bp_sum_flooding", "bp_sum_sequential", "bp_max_random",
           "dd", "dd_polyak", "dd_ls")


def lp_check(out, s, bar, *, full: bool, ck_summary: dict | None = None) -> str:
    """On a subgraph of the cave run (every ``LP_STRIDE``-th ray): the LP that DD's dual solves
    and the exact MAP (HiGHS), beside every algorithm's best energy and DD's dual bound."""
    stride = LP_STRIDE[bool(full)]
    ckpt = checkpoint(s, "cave")
    name = f"lp_check_{stride}"
    path = ckpt.path(name)
    rerun = sorted(set(s["rerun"]) & set(LP_KEYS))
    if rerun:  # an algorithm of the check is rerun: so is the check (once per rerun, as above)
        stamp = _rerun_stamp(ckpt.folder, s["rerun"])
        if not stamp.exists():
            atomic_write(stamp, repr(time.time()))
        if path.exists() and path.stat().st_mtime < float(stamp.read_text()):
            path.unlink()
    t0 = time.perf_counter()
    lpd = ckpt.load(name)
    if lpd is None:
        problem = make_problem("cave", duration_s=s["duration"], seed=s["seed"])
        sub = problem.graph.subgraph(np.arange(0, problem.graph.n_factors, stride))
        tables = factor_tables(sub, PiecewiseConstant())
        w = time.perf_counter()
        relax = local_polytope_lp(sub, tables)
        lp_s = time.perf_counter() - w
        w = time.perf_counter()
        exact = local_polytope_lp(sub, tables, integral=True, time_limit=1800.0)
        milp_s = time.perf_counter() - w
        budget = 10.0 if full else 1.0
        algs = {}
        for key in LP_KEYS:
            res = run_algorithm(key, sub, cpu_budget_s=4 * budget if key == "mh_heat" else budget, seed=s["seed"])
            algs[key] = {"label": res.name, "best_energy": res.best_energy, "cpu_s": float(res.trace["cpu_s"][-1]),
                         "trace": downsample(res.trace, 200), "best_dual": res.info.get("best_dual"),
                         "iterations": res.info.get("iterations")}
        lpd = {"stride": stride, "rays": sub.n_factors, "edges": sub.n_edges, "observed_cells": int(sub.observed.sum()),
               "lp_value": relax.value, "lp_status": relax.message, "lp_wall_s": lp_s,
               "lp_fractional_cells": int(((relax.marginals > 1e-6) & (relax.marginals < 1 - 1e-6)).sum()),
               "map_energy": exact.value, "map_bound": exact.bound, "map_optimal": exact.optimal,
               "map_status": exact.message, "map_wall_s": milp_s, "budget_cpu_s": budget, "algorithms": algs,
               "load_avg_1m": os.getloadavg()[0]}
        ckpt.save(name, lpd)
        lpd = ckpt.load(name)  # as read back (JSON), like a resumed run
    bar.update()
    if ck_summary is not None:
        ck_summary["cave_lp_check"] = ckpt.summary()
    write_result(Path(out) / "lp_check.json", lpd,
                 provenance(wall_time_s=time.perf_counter() - t0, seeds=[s["seed"]], settings=s,
                            checkpoints=ckpt.summary()))
    return "lp_check.json"


def dd_steps(out, s, bar, ck_summary: dict | None = None) -> str:
    """Fig 2.2: DD on cave with several step sizes (``DD_STEPS``), checkpointed; writes ``dd_steps.json``."""
    problem = make_problem("cave", duration_s=s["duration"], seed=s["seed"])
    ckpt = checkpoint(s, "cave")
    runs = []
    t0 = time.perf_counter()
    for kw in DD_STEPS:
        name = "dd_steps_" + "_".join(f"{k}{v}" for k, v in kw.items())
        rec = ckpt.load(name)
        if rec is None:
            res = dual_decomposition(problem.graph, PiecewiseConstant(), cpu_budget_s=s["budget"], max_iters=1_000_000, **kw)
            rec = {"label": res.name, "kwargs": kw, "trace": downsample(res.trace), "iterations": res.info["iterations"],
                   "best_energy": res.best_energy, "best_dual": res.info["best_dual"], "load_avg_1m": os.getloadavg()[0]}
            ckpt.save(name, rec)
            rec = ckpt.load(name)
        runs.append(rec)
        bar.update()
    if ck_summary is not None:
        ck_summary["cave_dd_steps"] = ckpt.summary()
    write_result(Path(out) / "dd_steps.json", {"dataset": "cave", "runs": runs},
                 provenance(wall_time_s=time.perf_counter() - t0, seeds=[s["seed"]], settings=s,
                            checkpoints=ckpt.summary()))
    return "dd_steps.json"


# ------------------------------------------------------------------------------------- benchmark
PGMAX_SUBSAMPLE = 10  # PGMax gets every 10th ray of the cave run (building its graph is slow)
REPEATS = 5  # interleaved navlit / PGMax measurements (the machine is shared): median and spread
REACH_REPEATS = 3  # warmed-up runs of each algorithm to MH's energy: median and spread


#: a peer's marginal P(x_i = 1) "agrees" with navlit's when they differ by at most this much ...
PEER_TOLERANCE = 0.05
#: ... and a speed ratio against the peer is printed only when its messages are all finite and at
#: least this share of the observed cells agree (neither BP has converged on ~0.5% of the cells:
#: navlit after n and 2n sweeps differs there by more than the tolerance)
PEER_MIN_SHARE = 0.98


def peer_agreement(peer_messages, peer_marginals, navlit_marginals, observed, *, tol: float = PEER_TOLERANCE,
                   min_share: float = PEER_MIN_SHARE) -> dict:
    """Whether a peer's BP output may be compared with navlit's (the refusal rule of every bench).

    Parameters
    ----------
    peer_messages : every message the peer computed (any shape).
    peer_marginals, navlit_marginals : P(x_i = 1) per cell after the same number of sweeps.
    observed : bool mask of the cells the comparison counts (cells on at least one ray).
    tol, min_share : a cell agrees when ``|P_peer - P_navlit| <= tol``; the comparison is allowed
        when all messages and marginals are finite and ``agreement >= min_share``.

    Returns
    -------
    dict: ``ok``, ``agreement`` (share of observed cells that agree; a NaN cell disagrees),
    ``finite_messages`` (share), ``max_abs_diff``, ``tol``, ``min_share``, ``reason`` (None when ok).
    """
    msgs = np.asarray(peer_messages, float).ravel()
    p, q = np.asarray(peer_marginals, float), np.asarray(navlit_marginals, float)
    observed = np.asarray(observed, bool)
    if not (p.shape == q.shape == observed.shape):
        raise ValueError(f"marginals and observed must have one shape, got {p.shape}, {q.shape}, {observed.shape}")
    if not observed.any():
        raise ValueError("observed must select at least one cell")
    d = np.abs(p - q)[observed]
    finite = float(np.isfinite(msgs).mean()) if msgs.size else 1.0
    agreement = float(np.mean(d <= tol))  # NaN <= tol is False: a NaN marginal disagrees
    out = {"agreement": agreement, "finite_messages": finite,
           "max_abs_diff": float(np.max(d)) if np.isfinite(d).all() else float("nan"), "tol": tol,
           "min_share": min_share, "reason": None}
    if finite < 1.0:
        out["reason"] = f"{1 - finite:.1%} of the peer's messages are not finite"
    elif not np.isfinite(p[observed]).all():
        out["reason"] = "the peer's marginals are not finite"
    elif agreement < min_share:
        out["reason"] = (f"the peer's marginals agree with navlit's (|dP| <= {tol:g}) on {agreement:.1%} of the "
                         f"observed cells, below {min_share:.0%}")
    out["ok"] = out["reason"] is None
    return out


def _pgmax_graph(graph, model):
    """PGMax factor graph of the PCSM ray factors (see module docstring)."""
    import jax

    if not hasattr(jax.lib, "xla_bridge"):  # PGMax 0.6.1 calls a function jax 0.4.30+ moved
        import jax.extend

        jax.lib.xla_bridge = types.SimpleNamespace(get_backend=jax.extend.backend.get_backend)
    import pgmax.factor.logical as pgmax_logical
    from pgmax import fgraph, fgroup, vgroup

    # PGMax's OR-factor update (Zhou et al. 2023, App. C.3) sets log(exp(a) - exp(b)) to -inf when
    # a - b < 1e-4; at temperature 1 (sum-product) nothing then bounds it from below, a message to a
    # parent becomes [0, +inf], and normalising it gives NaN (16% of the messages after 5 sweeps
    # on this graph, all of them by sweep 10, with any jax release and in float64 too). PGMax's own
    # remedy, the lower bound it applies below TEMPERATURE_STABILITY_THRE (0.5), is switched on for
    # every temperature: the messages stay finite and the marginals agree with navlit's (checked by
    # :func:`peer_agreement` before any ratio is printed).
    pgmax_logical.TEMPERATURE_STABILITY_THRE = max(pgmax_logical.TEMPERATURE_STABILITY_THRE, 1.5)

    cells = vgroup.NDVarArray(num_states=2, shape=(graph.n_cells,))
    aux = vgroup.NDVarArray(num_states=2, shape=(graph.n_factors,))
    fg = fgraph.FactorGraph(variable_groups=[cells, aux])
    ors, pairs, hit_unary, aux_unary = [], [], [], []
    ptr, ci = graph.factor_ptr, graph.cell_index
    for f in range(graph.n_factors):
        cs = ci[ptr[f]:ptr[f + 1]]
        if graph.hit[f] and cs.size == 1:
            hit_unary.append([cells[int(cs[0])]])
        elif graph.hit[f]:
            ors.append([cells[int(c)] for c in cs[:-1]] + [aux[f]])
            pairs.append([aux[f], cells[int(cs[-1])]])
        else:
            ors.append([cells[int(c)] for c in cs] + [aux[f]])
            aux_unary.append([aux[f]])
    m = model
    fg.add_factors(fgroup.ORFactorGroup(variables_for_factors=ors))
    cfg2 = np.array([[0, 0], [0, 1], [1, 0], [1, 1]])  # (aux = any earlier cell occupied, hit cell)
    fg.add_factors(fgroup.EnumFactorGroup(variables_for_factors=pairs, factor_configs=cfg2,
                                          log_potentials=-np.array([m.theta_free, m.theta_hit, m.theta_other, m.theta_other])))
    cfg1 = np.array([[0], [1]])
    if hit_unary:
        fg.add_factors(fgroup.EnumFactorGroup(variables_for_factors=hit_unary, factor_configs=cfg1,
                                              log_potentials=-np.array([m.theta_free, m.theta_hit])))
    if aux_unary:
        fg.add_factors(fgroup.EnumFactorGroup(variables_for_factors=aux_unary, factor_configs=cfg1,
                                              log_potentials=-np.array([m.theta_hit, m.theta_other])))
    return fg, cells


def _pgmax_runner(graph, model, n_iters):
    """A function that runs PGMax flooding BP once and returns (edge updates per CPU second, per wall
    second, marginals P(x=1), factor-to-variable messages); compiled before it is returned."""
    import jax
    from pgmax import infer

    fg, cells = _pgmax_graph(graph, model)
    bp = infer.BP(fg.bp_state, temperature=1.0)
    arrs = bp.init()
    jax.block_until_ready(bp.run(arrs, num_iters=n_iters, damping=0.5).ftov_msgs)  # compile

    def once():
        w, c = time.perf_counter(), time.process_time()
        out = bp.run(arrs, num_iters=n_iters, damping=0.5)
        jax.block_until_ready(out.ftov_msgs)
        cpu, wall = time.process_time() - c, time.perf_counter() - w
        marg = np.asarray(infer.get_marginals(bp.get_beliefs(out))[cells])[:, 1]
        return n_iters * graph.n_edges / cpu, n_iters * graph.n_edges / wall, marg, np.asarray(out.ftov_msgs)

    return once


def benchmark(quick: bool = False) -> list[dict]:
    """Chapter 2 mapping: ray casting, BP message throughput against PGMax, and CPU seconds to reach
    the energy Metropolis–Hastings (with heat map) reaches in 100 CPU-s, all on the cave run
    (150 s wander, 270,000 rays, 0.18 m cells, 8 m range).

    PGMax (optional peer: ``pip install --no-deps pgmax==0.6.1`` next to jax) runs sum-product BP on the
    same ray factors, each encoded as an OR factor over the cells before the hit cell feeding an
    auxiliary variable, plus a 2x2 factor between the auxiliary variable and the hit cell (a max-range
    ray: an OR over all its cells and a unary factor on the auxiliary). Both run flooding sweeps with
    damping 0.5; edge updates count the ray graph's edges once per sweep, per CPU second of the process
    (all its threads: XLA may use both cores, navlit uses one). The two are measured in turns, several
    times, in the same process, each warmed up (compiled) first: the table gives medians, the rows'
    ``samples`` every measurement. **No ratio against PGMax is printed** (its rows are None with the
    reason) unless every message PGMax computed is finite and its marginals agree with navlit's
    after the same sweeps (:func:`peer_agreement`: ``|dP| <= PEER_TOLERANCE`` on at least
    ``PEER_MIN_SHARE`` of the observed cells), reported as ``pgmax_marginal_agreement``.

    Times to MH's energy are CPU seconds (the machine's load makes wall time meaningless), each
    algorithm warmed up on a small subgraph first, medians of ``REACH_REPEATS`` runs with their
    spread; ``speedup_over_mh_heat`` divides MH's own time to its final energy (from its trace, not
    its budget) by each method's.

    Ray casting is ``cast_rays`` on the run's rays with numba's default thread count, wall clock and
    per CPU second, under numba's workqueue threading layer (set here unless ``NUMBA_THREADING_LAYER``
    is given): with the OpenMP layer, whose idle workers sleep, a parallel region costs milliseconds
    on a machine whose cores other sessions keep busy; the OpenMP rate is measured beside it in a
    child process.

    Used by ``python -m navlit.bench mapping`` and ``python -m navlit.experiments mapping --bench-only``
    (``book/results/mapping/bench.json``, shown in the Chapter 2 experiments page).
    """
    from . import bp as B, raycast
    from .worlds import coarsen

    # numba's threading layer is chosen at the first parallel launch of the process (here, below):
    # the OpenMP layer's idle workers sleep, and on this shared machine waking them costs ~12 ms per
    # parallel region (other sessions' processes hold the cores), more than a whole ray-casting call;
    # the workqueue layer's cost ~0.02 ms. An explicit NUMBA_THREADING_LAYER is respected.
    if "NUMBA_THREADING_LAYER" not in os.environ:
        numba.config.THREADING_LAYER = "workqueue"
    duration = 20.0 if quick else 150.0
    mh_budget = 4.0 if quick else 100.0
    fast_budget = 3.0 if quick else 8.0
    load0 = os.getloadavg()[0]
    problem = make_problem("cave", duration_s=duration)
    g, log = problem.graph, problem.log
    model = PiecewiseConstant()
    tables = factor_tables(g, model)
    rows = []

    # --- ray casting on the 0.18 m map grid: the cave run's rays, first hit within 8 m
    grid018 = coarsen(problem.world, 0.18)
    starts = np.repeat(log.poses[:, :2], log.angles.size, axis=0)
    ang = (log.poses[:, 2:3] + log.angles[None]).ravel()
    n_rays = starts.shape[0]
    raycast.cast_rays(grid018, starts, ang, 8.0)  # compile / load the cache
    walls, cpus, loads = [], [], []
    for _ in range(3 if quick else 5):  # repeated: the machine is shared (median, and the best)
        loads.append(os.getloadavg()[0])
        n_calls = 0
        w, c = time.perf_counter(), time.process_time()
        while n_calls < 3 or time.perf_counter() - w < 0.5:
            ranges = raycast.cast_rays(grid018, starts, ang, 8.0)
            n_calls += 1
        walls.append(n_calls * n_rays / (time.perf_counter() - w))
        cpus.append(n_calls * n_rays / (time.process_time() - c))
    threads, layer = numba.get_num_threads(), numba.threading_layer()
    rows.append({"metric": "raycast_rays_per_s", "value": float(np.median(walls)), "unit": "rays/s",
                 "samples": walls, "load_avg": float(np.median(loads)), "load_avgs": loads,
                 "note": f"cast_rays on {n_rays} rays, 0.18 m cells, 8 m, first hit, {threads} threads (numba's "
                         f"default; {layer} threading layer), wall clock, median of {len(walls)} (best "
                         f"{max(walls):.3g}); shared machine: "
                         f"load avg (1 min) {min(loads):.1f}-{max(loads):.1f} on 2 cores"})
    rows.append({"metric": "raycast_rays_per_cpu_s", "value": float(np.median(cpus)), "unit": "rays/CPU-s",
                 "samples": cpus,
                 "note": f"the same calls per CPU second of the process (all threads; mean range "
                         f"{ranges.mean():.2f} m), median (best {max(cpus):.3g})"})
    omp = _ray_rate_other_layer("omp", duration, 3 if quick else 5) if layer != "omp" else None
    rows.append({"metric": "raycast_rays_per_s_omp_layer", "value": None if omp is None else omp["wall"],
                 "unit": "rays/s", "samples": None if omp is None else omp["walls"],
                 "note": "the same, measured in a child process with numba's OpenMP threading layer, median"
                         + ("" if omp is None else f" ({omp['cpu']:.3g} rays/CPU-s); load avg {omp['load']:.1f}")})
    u0, v0, a0, _, res = raycast.ray_geometry(grid018, starts, ang)
    out = np.empty(u0.shape[0])
    occ = np.ascontiguousarray(grid018.occupied)
    raycast._cast_kernel_serial(occ, u0, v0, a0, 8.0 / res, out)
    c = time.process_time()
    for _ in range(3):
        raycast._cast_kernel_serial(occ, u0, v0, a0, 8.0 / res, out)
    rows.append({"metric": "raycast_plain_loop_rays_per_cpu_s", "value": 3 * n_rays / (time.process_time() - c),
                 "unit": "rays/CPU-s", "note": "the plain one-thread loop (bounds-checked DDA, branchy start-up) "
                                               "that cast_rays uses below PARALLEL_MIN_RAYS rays"})
    lengths = np.minimum(log.ranges.ravel(), 8.0)
    t_trace = timer(lambda: raycast.trace_rays(g.grid, starts, ang, lengths), min_time=0.5)
    rows.append({"metric": "trace_rays_per_s", "value": starts.shape[0] / t_trace.median, "unit": "rays/s",
                 "min": starts.shape[0] / t_trace.max, "max": starts.shape[0] / t_trace.min,
                 "note": f"all cells of each measured ray into CSR (factor graph build), {numba.get_num_threads()} "
                         "threads; median of 3 repeats (min-max)"})

    # --- BP message throughput (sum-product, PCSM closed form), full cave graph
    def sweeps(graph, tab, n, parallel, fused=True):
        st = B.BPState(graph, "sum")
        rng = np.random.default_rng(0)
        B.bp_sweep(graph, tab, st, "sum", "flooding", rng, 0.5, parallel=parallel, fused=fused)  # warm up
        w, c = time.perf_counter(), time.process_time()
        for _ in range(n):
            B.bp_sweep(graph, tab, st, "sum", "flooding", rng, 0.5, parallel=parallel, fused=fused)
        return n * graph.n_edges / (time.perf_counter() - w), n * graph.n_edges / (time.process_time() - c), st

    # Rates per CPU second (process time, all threads): robust to the other work on this shared
    # machine; wall-clock rates are reported beside them.
    n_sw = 3 if quick else 10
    wall_par, _, _ = sweeps(g, tables, n_sw, True)
    wall_1, cpu_1, _ = sweeps(g, tables, n_sw, False)
    rows.append({"metric": "bp_edge_updates_per_s", "value": cpu_1, "unit": "edges/CPU-s",
                 "note": f"sum-product flooding, 1 thread; {g.n_edges} edges", "load_avg": os.getloadavg()[0]})
    rows.append({"metric": "bp_edge_updates_per_wall_s_2_threads", "value": wall_par, "unit": "edges/s",
                 "note": "same, parallel over factors, wall clock (shared machine)"})
    rows.append({"metric": "bp_sequential_edge_updates_per_s", "value": _seq_rate(g, tables, B, 2 if quick else 5),
                 "unit": "edges/CPU-s", "note": "sequential (Gauss-Seidel) schedule, 1 thread"})

    # --- PGMax on every PGMAX_SUBSAMPLE-th ray, navlit on the same subgraph, same sweeps, same
    # process; REPEATS interleaved measurements (the machine is shared): median and spread of each
    sub = g.subgraph(np.arange(0, g.n_factors, PGMAX_SUBSAMPLE * (5 if quick else 1)))
    sub_tab = factor_tables(sub, model)
    n_it = 10 if quick else 30
    reps = 3 if quick else REPEATS
    ours, ours2, generic, peer, peer_wall, loads, finite = [], [], [], [], [], [], []
    try:
        pgmax_once = _pgmax_runner(sub, model, n_it)
        err = None
    except Exception as exc:  # the peer is optional: report why it is missing
        pgmax_once, err = None, exc
    sweeps(sub, sub_tab, 1, True)  # warm up the parallel and unfused kernels too
    sweeps(sub, sub_tab, 1, False, fused=False)
    marg = msgs = None
    for _ in range(reps):
        loads.append(os.getloadavg()[0])
        w1, c1, _ = sweeps(sub, sub_tab, n_it, False)
        w2, _, _ = sweeps(sub, sub_tab, n_it, True)
        generic.append(sweeps(sub, sub_tab, n_it, False, fused=False)[1])
        ours.append((c1, w1))
        ours2.append(w2)
        if pgmax_once is not None:
            pc, pw, marg, msgs = pgmax_once()
            peer.append(pc)
            peer_wall.append(pw)
            finite.append(float(np.isfinite(msgs).mean()))
    ours_cpu = np.array([o[0] for o in ours])
    ours_wall = np.array([o[1] for o in ours])
    ours_wall2 = np.array(ours2)
    load_note = f"load avg (1 min) {min(loads):.1f}-{max(loads):.1f} on 2 cores"

    def navlit_marginals(n):  # exactly n flooding sweeps from the initial messages, as PGMax's run
        st = B.BPState(sub, "sum")
        rng = np.random.default_rng(0)
        for _ in range(n):
            B.bp_sweep(sub, sub_tab, st, "sum", "flooding", rng, 0.5, parallel=False)
        return 1 / (1 + np.exp(-np.clip(st.L, -700, 700)))

    seen = sub.degree > 0
    check = None
    if pgmax_once is not None:
        peer, peer_wall = np.array(peer), np.array(peer_wall)
        ours_marg = navlit_marginals(n_it)
        # every repeat's messages must be finite, the last repeat's marginals must agree
        check = peer_agreement(msgs if min(finite) == 1.0 else np.array([np.nan]), marg, ours_marg, seen)
        check["finite_messages"] = min(finite)
        self_share = float(np.mean(np.abs(ours_marg - navlit_marginals(2 * n_it))[seen] <= PEER_TOLERANCE))
        note = (f"{sub.n_edges} edges ({sub.n_factors} rays), {n_it} flooding sweeps, median of {reps} "
                f"({peer.min():.3g}-{peer.max():.3g}); wall clock {np.median(peer_wall):.3g} edges/s; {load_note}")
        peer_cpu = float(np.median(peer))
        refuse = None if check["ok"] else f"refused: {check['reason']}"
    else:
        peer_cpu = None
        note = f"PGMax unavailable ({type(err).__name__}: {err})"
        refuse = note
    rows.append({"metric": "pgmax_marginal_agreement", "value": None if check is None else check["agreement"],
                 "unit": "share of observed cells", "check": check,
                 "note": refuse or (f"P(x=1) after {n_it} sweeps within {PEER_TOLERANCE:g} of navlit's on "
                                    f"{check['agreement']:.2%} of {int(seen.sum())} observed cells (required >= "
                                    f"{PEER_MIN_SHARE:.0%}; max |dP| {check['max_abs_diff']:.2g}); all messages finite "
                                    f"in all {reps} runs; for scale, navlit after {n_it} and {2 * n_it} sweeps "
                                    f"agrees on {self_share:.2%} (loopy BP oscillates on a few cells)")})
    ok = check is not None and check["ok"]
    rows.append({"metric": "pgmax_edge_updates_per_s", "value": peer_cpu if ok else None, "unit": "edges/CPU-s",
                 "note": note if ok else (refuse + f" ({note})" if pgmax_once is not None else note),
                 "peer": "pgmax 0.6.1", "samples": peer.tolist() if ok else None,
                 "load_avg": float(np.median(loads)), "load_avgs": loads})
    rows.append({"metric": "navlit_edge_updates_per_s_on_pgmax_graph", "value": float(np.median(ours_cpu)),
                 "unit": "edges/CPU-s", "samples": ours_cpu.tolist(),
                 "note": f"navlit on the same subgraph, same sweeps, 1 thread, warmed up, median of {reps} "
                         f"({ours_cpu.min():.3g}-{ours_cpu.max():.3g}); wall clock {np.median(ours_wall):.3g} edges/s"})
    rows.append({"metric": "navlit_unfused_edge_updates_per_s_on_pgmax_graph", "value": float(np.median(generic)),
                 "unit": "edges/CPU-s", "samples": list(map(float, generic)),
                 "note": "the same with the generic (unfused) message path: the kernel before the fused PCSM sweeps"})

    def ratio_row(metric, num, den, note):
        if not ok:
            return {"metric": metric, "value": None, "unit": "x", "samples": None, "note": refuse}
        r = np.asarray(num) / np.asarray(den)  # interleaved pairs
        return {"metric": metric, "value": float(np.median(r)), "unit": "x", "samples": r.tolist(),
                "note": note + f", median over {r.size} interleaved pairs ({r.min():.3g}-{r.max():.3g})"}

    rows.append(ratio_row("bp_speedup_over_pgmax", ours_cpu, peer,
                          "per CPU second (navlit 1 thread, PGMax all its threads); target >= 10"))
    rows.append(ratio_row("bp_speedup_over_pgmax_wall_1_thread", ours_wall, peer_wall,
                          "wall clock, navlit on 1 thread against PGMax on all its threads"))
    rows.append({**ratio_row("bp_speedup_over_pgmax_wall", ours_wall2, peer_wall,
                             f"wall clock, both on 2 threads (navlit {np.median(ours_wall2):.3g} edges/s); "
                             f"shared machine, {load_note}"), "load_avg": os.getloadavg()[0]})

    # --- CPU seconds to reach the energy MH + heat map has after mh_budget CPU-s, each method's
    # own time (MH's from its trace, not its budget); every algorithm warmed up (numba compilation
    # or cache loading) on a small subgraph first; REACH_REPEATS runs each, median and spread
    keys = ("mh", "inverse", "bp_sum_random", "bp_sum_sequential", "bp_sum_residual", "bp_sum_flooding",
            "bp_max_random", "dd", "dd_polyak", "dd_ls", "icm")
    for key in ("mh_heat",) + keys:
        warm_up(key, g)
    n_rep = REACH_REPEATS
    mh = run_algorithm("mh_heat", g, cpu_budget_s=mh_budget)
    target = mh.final_energy
    samples = {"mh_heat": [mh.cpu_to_reach(target)]}
    finals = {"mh_heat": mh.final_energy}
    for key in ("mh_heat",) + keys:
        first = key != "mh_heat"
        while len(samples.get(key, [])) < n_rep:
            if first:
                budget = mh_budget if key == "mh" else fast_budget
            else:  # a repeat only has to reach the target again (same seed, same moves)
                budget = min(mh_budget if key in ("mh", "mh_heat") else fast_budget, 1.5 * samples[key][0] + 1.0)
            res = run_algorithm(key, g, cpu_budget_s=budget)
            samples.setdefault(key, []).append(res.cpu_to_reach(target))
            if first:
                finals[key] = res.best_energy
                first = False
            if samples[key][0] is None:
                break  # not reached within the budget: no repeats
    reach, spread = {}, {}
    for key, v in samples.items():
        got = [x for x in v if x is not None]
        reach[key] = float(np.median(got)) if len(got) == len(v) else None
        spread[key] = [float(min(got)), float(max(got))] if reach[key] is not None else None
    own = reach["mh_heat"]
    speedup = {k: (own / v if own is not None and v else None) for k, v in reach.items() if k != "mh_heat"}
    clock = "CPU seconds of the process (time.process_time): the machine's load makes wall time meaningless"
    rows.append({"metric": "cpu_s_to_mh_final_energy", "value": reach, "unit": "CPU-s", "spread": spread,
                 "samples": samples,
                 "note": f"target = MH + heat map energy after {mh_budget:g} CPU-s = {target:.6g}, which that run "
                         f"reached after {samples['mh_heat'][0]:.3g} CPU-s; median of {n_rep} warmed-up runs each "
                         f"(spread: min-max); BP/DD budget {fast_budget:g} CPU-s; None = not reached; target "
                         f"<= 4 CPU-s for BP and DD; {clock}",
                 "load_avg": os.getloadavg()[0]})
    rows.append({"metric": "speedup_over_mh_heat", "value": speedup, "unit": "x",
                 "note": "MH + heat map's own CPU time to its final energy over each method's CPU time to that "
                         "energy (medians)"})
    rows.append({"metric": "best_energy", "value": finals, "unit": "nats (PCSM)", "note": "within each run's budget"})
    return rows


def _seq_rate(g, tables, B, n):
    st = B.BPState(g, "sum")
    rng = np.random.default_rng(0)
    B.bp_sweep(g, tables, st, "sum", "sequential", rng)
    c = time.process_time()
    for _ in range(n):
        B.bp_sweep(g, tables, st, "sum", "sequential", rng)
    return n * g.n_edges / (time.process_time() - c)


_CHILD = """
import json, os, sys, time
import numpy as np
from navlit.mapping import raycast
from navlit.mapping.problems import make_problem
from navlit.mapping.worlds import coarsen
p = make_problem("cave", duration_s=float(sys.argv[1]))
grid = coarsen(p.world, 0.18)
starts = np.repeat(p.log.poses[:, :2], p.log.angles.size, axis=0)
ang = (p.log.poses[:, 2:3] + p.log.angles[None]).ravel()
raycast.cast_rays(grid, starts, ang, 8.0)
walls, cpus = [], []
for _ in range(int(sys.argv[2])):
    n, w, c = 0, time.perf_counter(), time.process_time()
    while n < 3 or time.perf_counter() - w < 0.5:
        raycast.cast_rays(grid, starts, ang, 8.0)
        n += 1
    walls.append(n * len(ang) / (time.perf_counter() - w))
    cpus.append(n * len(ang) / (time.process_time() - c))
print(json.dumps({"wall": float(np.median(walls)), "cpu": float(np.median(cpus)), "walls": walls,
                  "load": os.getloadavg()[0]}))
"""


def _ray_rate_other_layer(layer, duration, repeats):
    """The ray-casting rate in a child process with numba threading layer ``layer`` (None on failure)."""
    import json
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_THREADING_LAYER=layer)
    try:
        out = subprocess.run([sys.executable, "-c", _CHILD, str(duration), str(repeats)], env=env, check=True,
                             capture_output=True, text=True, timeout=600)
        return json.loads(out.stdout.strip().splitlines()[-1])
    except (subprocess.SubprocessError, ValueError, IndexError):
        return None
