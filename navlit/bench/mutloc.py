"""Chapter 3 mutual localization: µs per solve (batched and single call) against OpenCV's P3P and
PoseLib's p3p / gp3p, and numerical stability over many noise-free random rigs.

Instances (``navlit.mutloc.geometry.random_rigs``): camera q 1–4 m in front of camera p (within
25° of its axis) looking back at it (within 20°); markers uniform in a 0.6 × 0.6 × 0.3 m box
around each camera; 960 × 540 images, f = 700 px. Speed is compared on the same P3P (0-3)
problems, where the peers apply; the thesis' 2-1 split has no peer. Stability: the rotation
error (eq 3.31, radians) of the candidate closest to the truth; a *failure* is an instance where
no candidate is within 1e-6 of the truth (max abs difference of R and t).

Clock: the machine is shared, so every speed is measured in CPU time of this thread
(``time.thread_time``, best of three repeats), which other processes do not inflate; the
wall-clock equivalents (``navlit.bench.timeit``) are reported beside them as ``*_wall``.

PoseLib is optional (``pip install poselib``); without it its rows say so.
"""

from __future__ import annotations

import time

import numpy as np

from .. import mutloc as M
from ..mutloc.geometry import random_rigs
from . import timeit


def cpu_timeit(fn, *, min_time: float = 0.2, repeat: int = 3) -> float:
    """Best-of-``repeat`` thread CPU seconds per call of ``fn()`` (each repeat ≥ ``min_time``)."""
    fn()
    best = float("inf")
    for _ in range(repeat):
        n, t0 = 0, time.thread_time()
        while True:
            fn()
            n += 1
            dt = time.thread_time() - t0
            if dt >= min_time:
                break
        best = min(best, dt / n)
    return best


def _args(r, i=None):
    keys = ("pts_q", "pts_p", "uv_p", "uv_q")
    if i is None:
        return tuple(r[k] for k in keys) + (r["K_p"], r["K_q"])
    return tuple(r[k][i] for k in keys) + (r["K_p"], r["K_q"])


def _closest(R_all, t_all, R, t):
    """Per instance: (rotation error in rad, max abs error) of the closest candidate."""
    with np.errstate(invalid="ignore"):
        dR = np.abs(R_all - R[:, None]).max(axis=(2, 3))
        dt = np.abs(t_all - t[:, None]).max(axis=2)
        d = np.where(np.isfinite(dR + dt), np.maximum(dR, dt), np.inf)
    k = np.argmin(d, axis=1)
    idx = np.arange(len(R))
    ang = np.radians(M.rotation_error_deg(R, np.where(np.isfinite(d[idx, k])[:, None, None], R_all[idx, k], np.eye(3))))
    ang = np.where(np.isfinite(d[idx, k]), ang, np.pi)
    return ang, d[idx, k]


def stability(r) -> dict:
    """Accuracy of :func:`navlit.mutloc.solve_batch` on noise-free instances ``r``."""
    sol = M.solve_batch(*_args(r))
    ang, d = _closest(sol.R, sol.t, r["R"], r["t"])
    le = np.log10(np.maximum(ang, 1e-17))
    return {"median": float(np.median(le)), "p99": float(np.percentile(le, 99)), "failures": int((d >= 1e-6).sum()),
            "n": len(ang), "candidates_mean": float(sol.count.mean())}


def stability_errors(n: int, seed: int = 0, splits=((2, 1), (1, 2), (2, 2), (3, 0))) -> dict:
    """Rotation error (rad) of the closest candidate on ``n`` noise-free instances per split."""
    rng = np.random.default_rng(seed)
    out = {}
    for n_q, n_p in splits:
        r = random_rigs(rng, n, n_q, n_p)
        sol = M.solve_batch(*_args(r))
        out[M.split_name(n_q, n_p)] = _closest(sol.R, sol.t, r["R"], r["t"])[0]
    return out


def split_accuracy(n_rigs: int, seed: int = 0,
                   splits=((2, 1), (1, 2), (3, 0), (0, 3), (2, 2), (3, 2), (4, 4), (5, 5))) -> str:
    """Markdown table: for every split, the worst (over ``n_rigs`` noise-free random rigs) error of
    the candidate closest to the truth, through :func:`navlit.mutloc.solve`."""
    rng = np.random.default_rng(seed)
    lines = ["| split | method | worst error of the closest candidate (max abs, R and t) |", "|---|---|---|"]
    for n_q, n_p in splits:
        worst = 0.0
        for _ in range(n_rigs):
            g = M.random_rig(rng, n_q, n_p)
            worst = max(worst, min(max(np.abs(c.R - g.R).max(), np.abs(c.t - g.t).max()) for c in M.solve(*g.args)))
        method = "triples + essential (3.30)" if n_q + n_p >= 5 else "triples"
        lines.append(f"| {M.split_name(n_q, n_p)} | {method} | {worst:.1e} |")
    return "\n".join(lines)


def _pose_err(c, R, t):
    return max(np.abs(c.R - R).max(), np.abs(c.t - t).max())


def essential_accuracy(n_rigs: int, seed: int = 0, splits=((2, 3), (3, 2), (1, 4), (5, 0), (3, 3), (4, 3))) -> str:
    """Markdown table: the essential-matrix path (3.30) on ``n_rigs`` noise-free rigs per split —
    median and worst error of the closest candidate without and with the Newton polish of the
    five-point solutions, and the median time of one :func:`navlit.mutloc.solve_essential` call."""
    rng = np.random.default_rng(seed)
    lines = ["| split | five-point alone: median / worst | polished: median / worst | ms per call |",
             "|---|---|---|---|"]
    for n_q, n_p in splits:
        raw, pol, ms = [], [], []
        for _ in range(n_rigs):
            g = M.random_rig(rng, n_q, n_p)
            c0 = M.solve_essential(*g.args, polish=False)
            t0 = time.perf_counter()
            c1 = M.solve_essential(*g.args)
            ms.append(1e3 * (time.perf_counter() - t0))
            raw.append(min((_pose_err(c, g.R, g.t) for c in c0), default=np.inf))
            pol.append(min((_pose_err(c, g.R, g.t) for c in c1), default=np.inf))
        lines.append(f"| {M.split_name(n_q, n_p)} | {np.median(raw):.1e} / {np.max(raw):.1e} | "
                     f"{np.median(pol):.1e} / {np.max(pol):.1e} | {np.median(ms):.2f} |")
    return "\n".join(lines)


METHODS_5PLUS = ("triples", "essential", "auto")


def essential_vs_triples(n_rigs: int, sigma: float = 1.0, seed: int = 0,
                         splits=((2, 3), (3, 2), (1, 4), (3, 3), (4, 4))) -> dict:
    """Rotation (°) and translation (cm) errors over ``n_rigs`` rigs per split with Gaussian pixel
    noise ``sigma``, of :func:`navlit.mutloc.solve` with ``method="triples"``, ``"essential"``
    (eq 3.30 alone) and ``"auto"`` (both pooled, the default): ``{split: {method: {"rot": [...],
    "trans": [...]}}}``, the same rigs and noise for every method."""
    rng = np.random.default_rng(seed)
    out = {}
    for n_q, n_p in splits:
        e = {m: {"rot": [], "trans": []} for m in METHODS_5PLUS}
        for _ in range(n_rigs):
            g = M.random_rig(rng, n_q, n_p)
            uv_p = g.uv_p + rng.normal(scale=sigma, size=g.uv_p.shape)
            uv_q = g.uv_q + rng.normal(scale=sigma, size=g.uv_q.shape)
            for m in METHODS_5PLUS:
                try:
                    c = M.solve(g.pts_q, g.pts_p, uv_p, uv_q, g.K_p, g.K_q, method=m)[0]
                    r, t = M.rotation_error_deg(g.R, c.R), 100 * M.translation_error(g.t, c.t)
                except M.NoValidRootError:
                    r, t = np.nan, np.nan
                e[m]["rot"].append(float(r))
                e[m]["trans"].append(float(t))
        out[M.split_name(n_q, n_p)] = e
    return out


def essential_table(res: dict) -> str:
    """Markdown table of :func:`essential_vs_triples`: mean / median per split and method."""
    head = (["split"] + [f"{m}: rotation (°)" for m in METHODS_5PLUS] + [f"{m}: translation (cm)" for m in METHODS_5PLUS])
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for split, e in res.items():
        cells = [f"{np.nanmean(e[m][k]):.2f} / {np.nanmedian(e[m][k]):.2f}" for k in ("rot", "trans") for m in METHODS_5PLUS]
        lines.append(f"| {split} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def pooled_ratio(res: dict, method: str, key: str = "rot") -> float:
    """Mean error of ``method`` over all splits of :func:`essential_vs_triples`, relative to the
    triples' mean on the same rigs."""
    a = np.concatenate([e[method][key] for e in res.values()])
    b = np.concatenate([e["triples"][key] for e in res.values()])
    return float(np.nanmean(a) / np.nanmean(b))


def markdown(rows, metrics=None) -> str:
    """Benchmark rows as a Markdown table (metric, value, unit, peer/notes)."""
    lines = ["| metric | value | unit | notes |", "|---|---|---|---|"]
    for r in rows:
        if metrics is not None and r["metric"] not in metrics:
            continue
        v = r["value"]
        v = "–" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))
        note = r.get("peer") or r.get("mode") or r.get("note") or r.get("split") or ""
        lines.append(f"| `{r['metric']}` | {v} | {r['unit']} | {note} |")
    return "\n".join(lines)


def _peer_stability(solve_one, r, n) -> dict:
    """Stability of a per-call peer returning a list of (R, t) in our convention."""
    angs, fails = [], 0
    for i in range(n):
        cands = solve_one(i)
        if not cands:
            angs.append(np.pi)
            fails += 1
            continue
        R_all = np.array([c[0] for c in cands])[None]
        t_all = np.array([c[1] for c in cands])[None]
        a, d = _closest(R_all, t_all, r["R"][i:i + 1], r["t"][i:i + 1])
        angs.append(a[0])
        fails += int(d[0] >= 1e-6)
    le = np.log10(np.maximum(np.array(angs), 1e-17))
    return {"median": float(np.median(le)), "p99": float(np.percentile(le, 99)), "failures": fails, "n": n}


def run(quick: bool = False) -> list[dict]:
    rng = np.random.default_rng(0)
    n_stab = 2_000 if quick else 100_000
    n_peer = 300 if quick else 10_000
    n_time = 2_000 if quick else 20_000
    min_time = 0.05 if quick else 0.3
    rows = []

    # --- speed: the thesis' 2-1 split, batched and one call at a time
    r21 = random_rigs(rng, n_time, 2, 1)
    t_batch = cpu_timeit(lambda: M.solve_batch(*_args(r21)), min_time=min_time) / n_time
    t_batch_wall = timeit(lambda: M.solve_batch(*_args(r21)), min_time=min_time) / n_time
    t_single = cpu_timeit(lambda: M.solve(*_args(r21, 0)), min_time=min_time)
    rows.append({"metric": "navlit_us_per_solve", "value": 1e6 * t_batch, "unit": "us", "split": "2-1",
                 "mode": "solve_batch"})
    rows.append({"metric": "navlit_us_per_solve_wall", "value": 1e6 * t_batch_wall, "unit": "us", "split": "2-1",
                 "mode": "solve_batch, wall clock"})
    rows.append({"metric": "navlit_single_call_us_per_solve", "value": 1e6 * t_single, "unit": "us", "split": "2-1",
                 "mode": "solve(), one call from Python"})
    r22 = random_rigs(rng, n_time, 2, 2)
    t22 = cpu_timeit(lambda: M.solve_batch(*_args(r22)), min_time=min_time) / n_time
    rows.append({"metric": "navlit_2_2_us_per_solve", "value": 1e6 * t22, "unit": "us", "split": "2-2",
                 "mode": "solve_batch, 4 triples"})

    # --- speed: P3P (0-3 in the thesis' labels), ours vs peers on the same problems
    r30 = random_rigs(rng, n_time, 3, 0)
    t_p3p = cpu_timeit(lambda: M.solve_batch(*_args(r30)), min_time=min_time) / n_time
    rows.append({"metric": "navlit_p3p_us_per_solve", "value": 1e6 * t_p3p, "unit": "us", "split": "3-0",
                 "mode": "solve_batch"})
    import cv2

    obj = np.ascontiguousarray(r30["pts_q"])
    img = np.ascontiguousarray(r30["uv_p"])
    K = r30["K_p"]
    k = [0]

    def cv2_call():
        i = k[0] = (k[0] + 1) % n_time
        cv2.solveP3P(obj[i], img[i], K, None, flags=cv2.SOLVEPNP_P3P)

    t_cv = cpu_timeit(cv2_call, min_time=min_time)
    t_cv_wall = timeit(cv2_call, min_time=min_time)
    rows.append({"metric": "cv2_p3p_us_per_solve", "value": 1e6 * t_cv, "unit": "us", "split": "3-0",
                 "peer": f"cv2.solveP3P {cv2.__version__}", "ratio": t_cv / t_batch})
    rows.append({"metric": "cv2_p3p_us_per_solve_wall", "value": 1e6 * t_cv_wall, "unit": "us", "split": "3-0",
                 "peer": f"cv2.solveP3P {cv2.__version__}, wall clock"})
    rows.append({"metric": "speedup_vs_cv2_p3p", "value": t_cv / t_batch, "unit": "x",
                 "note": "cv2.solveP3P per call / navlit solve_batch (2-1) per solve"})
    rows.append({"metric": "speedup_p3p_vs_cv2_p3p", "value": t_cv / t_p3p, "unit": "x",
                 "note": "same P3P problems: cv2.solveP3P per call / navlit solve_batch per solve"})

    bear = M.bearings(img, K)
    try:
        import poselib
    except ImportError:
        poselib = None
        for name in ("poselib_p3p_us_per_solve", "poselib_gp3p_us_per_solve"):
            rows.append({"metric": name, "value": None, "unit": "us", "peer": "poselib not installed"})
    if poselib is not None:
        zeros = np.zeros((3, 3))

        def pl_p3p():
            i = k[0] = (k[0] + 1) % n_time
            poselib.p3p(bear[i], obj[i])

        def pl_gp3p():
            i = k[0] = (k[0] + 1) % n_time
            poselib.gp3p(zeros, bear[i], obj[i])

        for name, fn in (("poselib_p3p_us_per_solve", pl_p3p), ("poselib_gp3p_us_per_solve", pl_gp3p)):
            tt = cpu_timeit(fn, min_time=min_time)
            rows.append({"metric": name, "value": 1e6 * tt, "unit": "us", "split": "3-0",
                         "peer": f"poselib {getattr(poselib, '__version__', '?')}", "ratio": tt / t_p3p})

    # --- stability over noise-free instances
    t0 = time.perf_counter()
    for (n_q, n_p), suffix in (((2, 1), ""), ((1, 2), "_1_2"), ((2, 2), "_2_2"), ((3, 0), "_p3p")):
        r = random_rigs(rng, n_stab, n_q, n_p)
        s = stability(r)
        rows.append({"metric": f"median_log10_rot_err{suffix}", "value": s["median"], "unit": "log10 rad",
                     "split": M.split_name(n_q, n_p), "instances": s["n"], "p99": s["p99"]})
        rows.append({"metric": f"p99_log10_rot_err{suffix}", "value": s["p99"], "unit": "log10 rad",
                     "split": M.split_name(n_q, n_p), "instances": s["n"]})
        rows.append({"metric": f"failures{suffix}", "value": s["failures"], "unit": "instances",
                     "split": M.split_name(n_q, n_p), "instances": s["n"]})
        if (n_q, n_p) == (3, 0):
            r_p3p = r

    # peers' stability on the first n_peer of the same P3P instances
    obj, img = r_p3p["pts_q"], r_p3p["uv_p"]

    def cv2_one(i):
        n, rv, tv = cv2.solveP3P(obj[i], img[i], K, None, flags=cv2.SOLVEPNP_P3P)
        return [M.invert(cv2.Rodrigues(a)[0], b.ravel()) for a, b in zip(rv, tv)]

    s = _peer_stability(cv2_one, r_p3p, n_peer)
    rows.append({"metric": "cv2_p3p_median_log10_rot_err", "value": s["median"], "unit": "log10 rad",
                 "instances": s["n"], "p99": s["p99"]})
    rows.append({"metric": "cv2_p3p_failures", "value": s["failures"], "unit": "instances", "instances": s["n"]})
    if poselib is not None:
        bear = M.bearings(img, K)

        def pl_one(i):
            return [M.invert(c.R, c.t) for c in poselib.p3p(bear[i], obj[i])]

        s = _peer_stability(pl_one, r_p3p, n_peer)
        rows.append({"metric": "poselib_p3p_median_log10_rot_err", "value": s["median"], "unit": "log10 rad",
                     "instances": s["n"], "p99": s["p99"]})
        rows.append({"metric": "poselib_p3p_failures", "value": s["failures"], "unit": "instances",
                     "instances": s["n"]})
    # --- the essential-matrix path (3.30) on the thesis' five-marker example (2-3, eq 3.27)
    n_ess = 200 if quick else 5_000
    r23 = random_rigs(rng, n_ess, 2, 3)
    angs, fails = [], 0
    for i in range(n_ess):
        cands = M.solve_essential(*_args(r23, i))
        if not cands:
            angs.append(np.pi)
            fails += 1
            continue
        a, d = _closest(np.array([c.R for c in cands])[None], np.array([c.t for c in cands])[None],
                        r23["R"][i:i + 1], r23["t"][i:i + 1])
        angs.append(a[0])
        fails += int(d[0] >= 1e-6)
    le = np.log10(np.maximum(np.array(angs), 1e-17))
    rows.append({"metric": "median_log10_rot_err_essential", "value": float(np.median(le)), "unit": "log10 rad",
                 "split": "2-3", "instances": n_ess, "p99": float(np.percentile(le, 99)), "mode": "five-point, eq (3.30)"})
    rows.append({"metric": "failures_essential", "value": fails, "unit": "instances", "split": "2-3",
                 "instances": n_ess})
    t_ess = cpu_timeit(lambda: M.solve_essential(*_args(r23, 0)), min_time=min_time)
    rows.append({"metric": "essential_us_per_solve", "value": 1e6 * t_ess, "unit": "us", "split": "2-3",
                 "mode": "solve_essential(), one call (cv2 five-point)"})
    rows.append({"metric": "stability_wall_s", "value": time.perf_counter() - t0, "unit": "s"})
    return rows
