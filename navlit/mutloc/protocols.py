"""Chapter 3 experiment protocols: the noise sweep (Fig 3.6), the 1-ft grid against one-sided and
SfM baselines (Table 3.2, Fig 3.4–3.5), 3D reconstruction (§3.5.3), blinking LEDs (§3.4), the
accuracy tables of §3.3 and the benchmark against OpenCV and PoseLib.

``python -m navlit.experiments mutloc`` and ``python -m navlit.bench mutloc`` are thin command
lines over these functions; the notebooks call them at small sizes and read what the long runs
wrote. Long parts checkpoint to ``checkpoints/mutloc/`` (:class:`navlit.results.Checkpoint`;
same file names as before) and resume when rerun with the same arguments; every record is
stamped with the version of the code it depends on (:data:`CODE`), and records of another
version are refused unless ``reuse_stale``.
"""

from __future__ import annotations

import time

import numpy as np

from .. import config
from ..config import progress_bar as tqdm
from ..results import Checkpoint, table, timer
from . import blink as B, geometry as G, sim
from .essential import solve_essential
from .geometry import bearings, invert, random_rig, random_rigs, rotation_error_deg, translation_error
from .solver import NoValidRootError, solve, solve_batch, split_name

FT = 0.3048
SIGMAS = tuple(float(s) for s in range(11))
GRID_X_FT = (-2, -1, 0, 1, 2)
GRID_Z_FT = (5, 6, 7, 8, 9, 10, 11)
RECON_METHODS = ("mutual", "mutual_refined", "mutual_all", "sfm_oracle", "sfm")


#: where the long parts keep their checkpoints (``noise/`` chunks, ``grid/seed<N>.jsonl``)
CHECKPOINTS = config.REPO_ROOT / "checkpoints" / "mutloc"
#: the modules the checkpointed records depend on (with what they import: :func:`navlit.results.code_files`)
CODE = ("navlit.mutloc.protocols",)


def _checkpoint(name: str, reuse_stale: bool = False) -> Checkpoint:
    """The checkpoint folder of one part, ``CHECKPOINTS/<name>/`` (the settings are in the record
    names), its records stamped with the version of :data:`CODE`."""
    return Checkpoint(CHECKPOINTS / name, code=CODE, reuse_stale=reuse_stale)


def _stats(a) -> dict:
    a = np.asarray(a, float)
    ok = np.isfinite(a)
    if not ok.any():
        return {"median": None, "p25": None, "p75": None, "n": 0}
    return {"median": float(np.median(a[ok])), "p25": float(np.percentile(a[ok], 25)),
            "p75": float(np.percentile(a[ok], 75)), "n": int(ok.sum())}


# ---------------------------------------------------------------------------------------------
# noise sweep (Fig 3.6)


def noise_sweep(n_trials: int, sigmas=SIGMAS, *, seed: int = 0, refine: bool = True, progress: bool = True,
                chunk: int = 100, checkpoint: bool = False, reuse_stale: bool = False) -> dict:
    """Fig 3.6 counterpart. Trials run in chunks of ``chunk`` (each chunk its own seed, saved
    when ``checkpoint``; chunks of another code version refused unless ``reuse_stale``); returns
    per-σ error statistics of the plain and the refined solver, and with ``checkpoint`` the
    checkpoint's :meth:`~navlit.results.Checkpoint.summary` as ``"checkpoint"`` (for the provenance).

    Used in §3.5.2 and Fig 3.6 (book/mutloc/experiments).
    """
    per = {"plain": {"rot": [[] for _ in sigmas], "trans": [[] for _ in sigmas]},
           "refined": {"rot": [[] for _ in sigmas], "trans": [[] for _ in sigmas]}}
    detected = done = 0
    det_err = []
    n_chunks = -(-n_trials // chunk)
    ck = _checkpoint("noise", reuse_stale) if checkpoint else None
    bar = tqdm(total=n_chunks, desc="noise sweep", disable=not progress)
    for c in range(n_chunks):
        m = min(chunk, n_trials - c * chunk)
        name = f"seed{seed}_chunk{c}_n{m}_s{len(sigmas)}_r{int(refine)}"
        res = ck.load(name) if ck is not None else None
        if res is None:
            out = sim.noise_trials(m, sigmas, seed=1000 * seed + c, refine=refine)
            res = {"detected": out["detected"], "detection_err_px": out["detection_err_px"]}
            for mode, suffix in (("plain", ""), ("refined", "_refined")):
                if "rot_err_deg" + suffix in out:
                    res[mode] = {"rot": [np.asarray(r).tolist() for r in out["rot_err_deg" + suffix]],
                                 "trans": [np.asarray(t).tolist() for t in out["trans_err_m" + suffix]]}
            if ck is not None:
                ck.save(name, res)
        for mode in res:
            if mode in per:
                for k in range(len(sigmas)):
                    per[mode]["rot"][k] += res[mode]["rot"][k]
                    per[mode]["trans"][k] += res[mode]["trans"][k]
        detected += res["detected"]
        det_err.append(res["detection_err_px"])
        done += m
        bar.update()
    bar.close()
    rows = []
    for k, s in enumerate(sigmas):
        row = {"sigma_px": float(s)}
        for mode in per:
            if per[mode]["rot"][k]:
                row[mode] = {"rot_deg": _stats(per[mode]["rot"][k]), "trans_m": _stats(per[mode]["trans"][k]),
                             "no_root": int(np.sum(~np.isfinite(per[mode]["rot"][k])))}
        rows.append(row)
    extra = {"checkpoint": ck.summary()} if ck is not None else {}
    return {**extra, "levels": rows, "trials": done, "trials_all_balls_detected": detected,
            "detection_err_px_median": float(np.nanmedian(det_err)),
            "geometry": {"image": [960, 540], "f_px": 700, "split": "2-2 (diagonal balls of each robot)",
                         "ball_radius_m": 0.03, "markers_m": sim.Robot().markers.tolist(),
                         "marker_spacing_m": float(np.linalg.norm(sim.Robot().markers[0] - sim.Robot().markers[3])),
                         "distance_m": [0.8, 1.2], "bearing_deg": 12, "facing_yaw_deg": 20, "tilt_deg": 8}}


# ---------------------------------------------------------------------------------------------
# grid (Table 3.2, Fig 3.4, 3.5) and reconstruction (§3.5.3)


def grid_frame(x_ft: float, z_ft: float, rep: int, *, seed: int = 0, room=None) -> dict:
    """One grid frame: every method's errors and the reconstruction error of each pose.

    Used in §3.5.1, Table 3.2 and Fig 3.4–3.5 (book/mutloc/experiments).
    """
    rng = np.random.default_rng([seed, int(x_ft * 10) + 100, int(z_ft * 10), rep])
    yaw = float(rng.uniform(-10, 10))
    robot_p, robot_q = sim.Robot(aruco_id=1), sim.Robot(aruco_id=2)
    room = room or sim.make_room(seed)
    f = sim.frame_at(x_ft * FT, z_ft * FT, room=room, yaw_deg=yaw, seed=int(rng.integers(2**31)),
                     robot_p=robot_p, robot_q=robot_q)
    est, oracle, n_sift = sim.estimate_all(f, robot_p, robot_q, seed=int(rng.integers(2**31)))
    rec = {"x_ft": x_ft, "z_ft": z_ft, "rep": rep, "yaw_deg": yaw, "baseline_m": float(np.linalg.norm(f.t)),
           "balls_detected_p": int(np.isfinite(f.uv_p).all(1).sum()),
           "balls_detected_q": int(np.isfinite(f.uv_q).all(1).sum()),
           "sift_matches": n_sift, "oracle_matches": int(len(oracle[0])), "methods": {}, "reconstruction": {}}
    for name, pose in est.items():
        rec["methods"][name] = None if pose is None else {
            "trans_m": float(G.translation_error(f.t, pose[1])), "rot_deg": float(G.rotation_error_deg(f.R, pose[0]))}
    if len(oracle[0]) >= 10:
        cloud = sim.ground_truth_cloud(f)
        for name in RECON_METHODS:
            if est.get(name) is None:
                rec["reconstruction"][name] = None
                continue
            X = sim.triangulate(*oracle, f.cam_p.K, f.cam_q.K, *est[name])
            front = X[:, 2] > 0
            err, kept = sim.reconstruction_error(X[front], cloud)
            rec["reconstruction"][name] = {"mean_nn_m": err, "kept": kept, "points": int(len(X))}
    return rec


def grid_sweep(repeats: int, *, xs=GRID_X_FT, zs=GRID_Z_FT, seed: int = 0, progress: bool = True,
               checkpoint: bool = False, reuse_stale: bool = False) -> dict:
    """Every grid cell ``repeats`` times (resumable when ``checkpoint``; records of another code
    version refused unless ``reuse_stale``); records and summary, and with ``checkpoint`` the
    checkpoint's :meth:`~navlit.results.Checkpoint.summary` as ``"checkpoint"`` (for the provenance)."""
    cells = [(x, z, r) for z in zs for x in xs for r in range(repeats)]
    ck = _checkpoint("grid", reuse_stale) if checkpoint else None
    done = {}
    if ck is not None:
        for r in ck.records(f"seed{seed}"):
            done[(r["x_ft"], r["z_ft"], r["rep"])] = r
    room = sim.make_room(seed)
    records = []
    for cell in tqdm(cells, desc="grid", disable=not progress):
        if cell in done:
            records.append(done[cell])
            continue
        r = grid_frame(*cell, seed=seed, room=room)
        records.append(r)
        if ck is not None:
            ck.append(f"seed{seed}", r)
    extra = {"checkpoint": ck.summary()} if ck is not None else {}
    return {**extra, "records": records, "summary": summarize_grid(records),
            "setup": {"x_ft": list(xs), "z_ft": list(zs), "repeats": repeats, "f_px": 500, "image": [960, 540],
                      "camera_height_m": 0.4, "yaw_jitter_deg": 10, "room": "2.6 m wide, floor+4 walls textured"}}


def _median_with_failures(values):
    """Median over all frames, a failed frame (None) counted as worse than any pose; None when
    half or more of the frames failed (the median is then a failure)."""
    a = np.sort([np.inf if v is None else float(v) for v in values])
    if not len(a):
        return None
    m = float(np.median(a))
    return m if np.isfinite(m) else None


def summarize_grid(records) -> dict:
    """Table 3.2 counterpart: per method the median translation / rotation error over *all*
    frames — a frame where the method gave no pose counts as worse than any pose, so failures
    raise the median instead of leaving it — the median over the frames with a pose
    (``*_succeeded``) and the counts; reconstruction: per method mean (over frames) of the mean
    nearest-neighbour distance, with the number of frames where it failed."""
    out = {"frames": len(records), "median_over": "all frames; a frame without a pose counts as worse than any pose",
           "localization": {}, "reconstruction": {}}
    for name in sim.METHODS:
        vals = [r["methods"].get(name) for r in records]
        ok = [v for v in vals if v is not None]
        out["localization"][name] = {
            "median_trans_m": _median_with_failures([None if v is None else v["trans_m"] for v in vals]),
            "median_rot_deg": _median_with_failures([None if v is None else v["rot_deg"] for v in vals]),
            "median_trans_m_succeeded": float(np.median([v["trans_m"] for v in ok])) if ok else None,
            "median_rot_deg_succeeded": float(np.median([v["rot_deg"] for v in ok])) if ok else None,
            "succeeded": len(ok), "failed": len(vals) - len(ok), "frames": len(vals)}
    for name in RECON_METHODS:
        vals = [r["reconstruction"].get(name) for r in records if r["reconstruction"]]
        ok = [v["mean_nn_m"] for v in vals if v is not None and v["mean_nn_m"] is not None
              and np.isfinite(v["mean_nn_m"])]
        out["reconstruction"][name] = {"mean_nn_m": float(np.mean(ok)) if ok else None, "frames": len(ok),
                                       "failed": len(vals) - len(ok)}
    return out


# ---------------------------------------------------------------------------------------------
# blinking LEDs (§3.4)


def blink_experiment(n_frames: int, *, seed: int = 0, reports=(0.5, 0.6, 0.7, 0.8)) -> dict:
    """Render the LED video once and score the tracker at several report thresholds."""
    video = B.blink_video(n_frames, seed=seed)
    rows = []
    for rep in reports:
        s = B.score(video, B.track_video(video, B.BlinkTracker(report=rep)))
        rows.append({"report_threshold": rep, **s})
    return {"operating_points": rows, "default": rows[list(reports).index(0.6)] if 0.6 in reports else rows[0],
            "video": {"frames": n_frames, "fps": video.fps, "period_frames": video.period, "size": [480, 270],
                      "leds": 2, "difference_threshold": 60}}


# ---------------------------------------------------------------------------------------------
# accuracy tables (§3.3) and the benchmark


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
    ang = np.radians(rotation_error_deg(R, np.where(np.isfinite(d[idx, k])[:, None, None], R_all[idx, k], np.eye(3))))
    ang = np.where(np.isfinite(d[idx, k]), ang, np.pi)
    return ang, d[idx, k]


def stability(r) -> dict:
    """Accuracy of :func:`navlit.mutloc.solve_batch` on noise-free instances ``r``."""
    sol = solve_batch(*_args(r))
    ang, d = _closest(sol.R, sol.t, r["R"], r["t"])
    le = np.log10(np.maximum(ang, 1e-17))
    return {"median": float(np.median(le)), "p99": float(np.percentile(le, 99)), "failures": int((d >= 1e-6).sum()),
            "n": len(ang), "candidates_mean": float(sol.count.mean())}


def stability_errors(n: int, seed: int = 0, splits=((2, 1), (1, 2), (2, 2), (3, 0))) -> dict:
    """Rotation error (rad) of the closest candidate on ``n`` noise-free instances per split.

    Used in the speed and stability section (book/mutloc/index).
    """
    rng = np.random.default_rng(seed)
    out = {}
    for n_q, n_p in splits:
        r = random_rigs(rng, n, n_q, n_p)
        sol = solve_batch(*_args(r))
        out[split_name(n_q, n_p)] = _closest(sol.R, sol.t, r["R"], r["t"])[0]
    return out


def split_accuracy(n_rigs: int, seed: int = 0,
                   splits=((2, 1), (1, 2), (3, 0), (0, 3), (2, 2), (3, 2), (4, 4), (5, 5))) -> str:
    """Markdown table: for every split, the worst (over ``n_rigs`` noise-free random rigs) error of
    the candidate closest to the truth, through :func:`navlit.mutloc.solve`.

    Used in §3.3.5–3.3.6 (book/mutloc/index).
    """
    rng = np.random.default_rng(seed)
    rows = []
    for n_q, n_p in splits:
        worst = 0.0
        for _ in range(n_rigs):
            g = random_rig(rng, n_q, n_p)
            worst = max(worst, min(max(np.abs(c.R - g.R).max(), np.abs(c.t - g.t).max()) for c in solve(*g.args)))
        method = "triples + essential (3.30)" if n_q + n_p >= 5 else "triples"
        rows.append([split_name(n_q, n_p), method, f"{worst:.1e}"])
    return table(rows, ["split", "method", "worst error of the closest candidate (max abs, R and t)"])


def _pose_err(c, R, t):
    return max(np.abs(c.R - R).max(), np.abs(c.t - t).max())


def essential_accuracy(n_rigs: int, seed: int = 0, splits=((2, 3), (3, 2), (1, 4), (5, 0), (3, 3), (4, 3))) -> str:
    """Markdown table: the essential-matrix path (3.30) on ``n_rigs`` noise-free rigs per split —
    median and worst error of the closest candidate without and with the Newton polish of the
    five-point solutions, and the median time of one :func:`navlit.mutloc.solve_essential` call."""
    rng = np.random.default_rng(seed)
    rows = []
    for n_q, n_p in splits:
        raw, pol, ms = [], [], []
        for _ in range(n_rigs):
            g = random_rig(rng, n_q, n_p)
            c0 = solve_essential(*g.args, polish=False)
            t0 = time.perf_counter()
            c1 = solve_essential(*g.args)
            ms.append(1e3 * (time.perf_counter() - t0))
            raw.append(min((_pose_err(c, g.R, g.t) for c in c0), default=np.inf))
            pol.append(min((_pose_err(c, g.R, g.t) for c in c1), default=np.inf))
        rows.append([split_name(n_q, n_p), f"{np.median(raw):.1e} / {np.max(raw):.1e}",
                     f"{np.median(pol):.1e} / {np.max(pol):.1e}", f"{np.median(ms):.2f}"])
    return table(rows, ["split", "five-point alone: median / worst", "polished: median / worst", "ms per call"])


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
            g = random_rig(rng, n_q, n_p)
            uv_p = g.uv_p + rng.normal(scale=sigma, size=g.uv_p.shape)
            uv_q = g.uv_q + rng.normal(scale=sigma, size=g.uv_q.shape)
            for m in METHODS_5PLUS:
                try:
                    c = solve(g.pts_q, g.pts_p, uv_p, uv_q, g.K_p, g.K_q, method=m)[0]
                    r, t = rotation_error_deg(g.R, c.R), 100 * translation_error(g.t, c.t)
                except NoValidRootError:
                    r, t = np.nan, np.nan
                e[m]["rot"].append(float(r))
                e[m]["trans"].append(float(t))
        out[split_name(n_q, n_p)] = e
    return out


def essential_table(res: dict) -> str:
    """Markdown table of :func:`essential_vs_triples`: mean / median per split and method."""
    head = (["split"] + [f"{m}: rotation (°)" for m in METHODS_5PLUS] + [f"{m}: translation (cm)" for m in METHODS_5PLUS])
    rows = [[split] + [f"{np.nanmean(e[m][k]):.2f} / {np.nanmedian(e[m][k]):.2f}" for k in ("rot", "trans")
                       for m in METHODS_5PLUS] for split, e in res.items()]
    return table(rows, head)


def pooled_ratio(res: dict, method: str, key: str = "rot") -> float:
    """Mean error of ``method`` over all splits of :func:`essential_vs_triples`, relative to the
    triples' mean on the same rigs."""
    a = np.concatenate([e[method][key] for e in res.values()])
    b = np.concatenate([e["triples"][key] for e in res.values()])
    return float(np.nanmean(a) / np.nanmean(b))


def markdown(rows, metrics=None) -> str:
    """Benchmark rows (of :func:`benchmark`) as a Markdown table: metric, value, unit, notes
    (peer, mode, note or split); only ``metrics`` when given."""
    out = []
    for r in rows:
        if metrics is not None and r["metric"] not in metrics:
            continue
        v = r["value"]
        out.append([f"`{r['metric']}`", "–" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v)),
                    r["unit"], r.get("peer") or r.get("mode") or r.get("note") or r.get("split") or ""])
    return table(out, ["metric", "value", "unit", "notes"])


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


#: a peer agrees with navlit on a problem when the candidates closest to each other differ by at
#: most this much (max abs difference of R and t) and every output of the peer is finite
AGREE_TOL = 1e-6
#: one-problem calls per clock reading in the single-call rows of :func:`benchmark`
SINGLE_BLOCK = 100

#: the share of the timed problems a peer must agree on before a speed ratio against it is printed
AGREE_MIN = 0.99


def _agreement(peer_cands, sol, idx) -> float:
    """Share of problems ``idx`` where the peer's candidates (lists of (R, t), our convention) are
    all finite and one of them is within :data:`AGREE_TOL` of one of navlit's (``sol``, a
    :class:`~navlit.mutloc.solver.BatchSolution`)."""
    ok = 0
    for k, i in enumerate(idx):
        cands = peer_cands[k]
        if not cands or not all(np.isfinite(R).all() and np.isfinite(t).all() for R, t in cands):
            continue
        best = np.inf
        for R, t in cands:
            for j in range(sol.count[i]):
                best = min(best, max(np.abs(sol.R[i, j] - R).max(), np.abs(sol.t[i, j] - t).max()))
        ok += best <= AGREE_TOL
    return ok / max(len(idx), 1)


def _timing_row(metric, tm, scale, **extra) -> dict:
    """A speed row from a :class:`~navlit.results.Timing`: the median of the repeats, with their
    min and max (the spread), in µs per solve (``scale`` solves per call)."""
    f = 1e6 / scale
    return {"metric": metric, "value": f * tm.median, "unit": "us", "min": f * tm.min, "max": f * tm.max,
            "repeats": tm.repeats, "clock": tm.clock, **extra}


def benchmark(quick: bool = False) -> list[dict]:
    """Chapter 3 mutual localization: µs per solve against OpenCV's P3P and PoseLib's p3p, like for
    like, and numerical stability over many noise-free random rigs.

    Instances (``navlit.mutloc.geometry.random_rigs``): camera q 1–4 m in front of camera p (within
    25° of its axis) looking back at it (within 20°); markers uniform in a 0.6 × 0.6 × 0.3 m box
    around each camera; 960 × 540 images, f = 700 px.

    Speed, two comparisons kept apart:

    * *single call* — one Python call solves one problem: ``navlit.mutloc.solve`` (2-1 and P3P),
      ``cv2.solveP3P``, ``poselib.p3p`` (``*_single_us_per_solve``);
    * *batched* — many problems in one go: ``navlit.mutloc.solve_batch`` over N problems, the
      peers (which have no batch call) looped over the same N problems in the same process
      (``*_batch_us_per_solve``).

    Ratios are taken on the same P3P (0-3) problems only (the thesis' 2-1 split has no peer), and
    only when the peer agrees with navlit on at least :data:`AGREE_MIN` of the timed problems
    (finite output, a candidate within :data:`AGREE_TOL` of one of ours); the agreement is
    reported (``*_agreement``), and a ratio against a peer that does not agree is ``None``.

    Clock: the machine is shared, so every speed is CPU time of this thread (``time.thread_time``:
    :func:`navlit.results.timer` with ``clock="cpu"``), which other processes do not inflate;
    each is the median of three repeats after a warm-up call (compilation, caches), with the
    repeats' min and max; the wall-clock equivalents are reported beside them (``*_wall``).
    Single calls are timed :data:`SINGLE_BLOCK` at a time (still one problem per call, each
    through the same ``lambda i: f(*args[i])`` for navlit and the peers): reading the thread
    clock costs ~1 µs here, which timing every call alone added to every single-call row.

    Stability: the rotation error (eq 3.31, radians) of the candidate closest to the truth; a
    *failure* is an instance where no candidate is within 1e-6 of the truth.

    PoseLib is optional (``pip install poselib``); without it its rows say so.

    Used by ``python -m navlit.bench mutloc`` and, at its quick size, in §3.3 of the book.
    """
    rng = np.random.default_rng(0)
    n_stab = 2_000 if quick else 100_000
    n_peer = 300 if quick else 10_000
    n_time = 2_000 if quick else 20_000
    n_check = min(n_time, 2_000)
    min_time = 0.05 if quick else 0.3
    rows = []

    def timed(fn, scale, metric, **extra):
        tm = timer(fn, min_time=min_time, clock="cpu")
        wall = timer(fn, min_time=min_time)
        rows.append(_timing_row(metric, tm, scale, **extra))
        rows.append(_timing_row(metric + "_wall", wall, scale, **{**extra, "mode": extra.get("mode", "") + ", wall clock"}))
        return tm.median / scale

    # --- the thesis' 2-1 and 2-2 splits (no peer)
    r21 = random_rigs(rng, n_time, 2, 1)
    r22 = random_rigs(rng, n_time, 2, 2)
    it = [0]
    single_mode = f"one call from Python ({SINGLE_BLOCK} calls per clock reading)"

    def singles(raw):
        """SINGLE_BLOCK consecutive one-problem calls ``raw(i)``, cycling through the problems."""
        def block():
            i0 = it[0] if it[0] + SINGLE_BLOCK <= n_time else 0
            it[0] = i0 + SINGLE_BLOCK
            for i in range(i0, i0 + SINGLE_BLOCK):
                raw(i)
        return block

    def one(r):
        # every call's arguments made beforehand (for the peers too): the timed part is the call
        calls = [_args(r, i) for i in range(n_time)]
        return singles(lambda i: solve(*calls[i]))

    timed(one(r21), SINGLE_BLOCK, "navlit_single_us_per_solve", split="2-1", mode="solve(), " + single_mode)
    timed(one(r22), SINGLE_BLOCK, "navlit_single_2_2_us_per_solve", split="2-2", mode="solve(), " + single_mode)
    timed(lambda: solve_batch(*_args(r21)), n_time, "navlit_batch_us_per_solve", split="2-1",
          mode=f"solve_batch over {n_time} problems")
    timed(lambda: solve_batch(*_args(r22)), n_time, "navlit_batch_2_2_us_per_solve", split="2-2",
          mode=f"solve_batch over {n_time} problems, 4 triples")

    # --- P3P (0-3 in the thesis' labels): navlit and the peers on the same problems
    import cv2

    r30 = random_rigs(rng, n_time, 3, 0)
    obj = np.ascontiguousarray(r30["pts_q"])
    img = np.ascontiguousarray(r30["uv_p"])
    K = r30["K_p"]
    bear = bearings(img, K)
    sol30 = solve_batch(*_args(r30))
    check = np.arange(n_check)
    t_nav_single = timed(one(r30), SINGLE_BLOCK, "navlit_single_p3p_us_per_solve", split="3-0",
                         mode="solve(), " + single_mode)
    t_nav_batch = timed(lambda: solve_batch(*_args(r30)), n_time, "navlit_batch_p3p_us_per_solve", split="3-0",
                        mode=f"solve_batch over {n_time} problems")

    def cv2_one(i):
        n, rv, tv = cv2.solveP3P(obj[i], img[i], K, None, flags=cv2.SOLVEPNP_P3P)
        return [invert(cv2.Rodrigues(a)[0], b.ravel()) for a, b in zip(rv, tv)]

    try:
        import poselib
    except ImportError:
        poselib = None

    def pl_one(i):
        return [invert(c.R, c.t) for c in poselib.p3p(bear[i], obj[i])]

    cv2_calls = [(obj[i], img[i], K, None) for i in range(n_time)]
    peers = [("cv2", f"cv2.solveP3P {cv2.__version__}", cv2_one,
              lambda i: cv2.solveP3P(*cv2_calls[i], flags=cv2.SOLVEPNP_P3P))]
    if poselib is not None:
        pl_calls = [(bear[i], obj[i]) for i in range(n_time)]
        peers.append(("poselib", f"poselib.p3p {getattr(poselib, '__version__', '?')}", pl_one,
                      lambda i: poselib.p3p(*pl_calls[i])))
    else:
        for key in ("poselib_single_us_per_solve", "poselib_batch_us_per_solve"):
            rows.append({"metric": key, "value": None, "unit": "us", "peer": "poselib not installed"})
    for name, label, convert, raw in peers:
        agree = _agreement([convert(i) for i in check], sol30, check)
        rows.append({"metric": f"{name}_agreement", "value": agree, "unit": "fraction", "peer": label,
                     "instances": n_check, "note": f"finite, a candidate within {AGREE_TOL:g} of navlit's"})

        def peer_loop(raw=raw):
            for i in range(n_time):
                raw(i)

        ts = timed(singles(raw), SINGLE_BLOCK, f"{name}_single_us_per_solve", split="3-0", peer=label,
                   mode=single_mode)
        tb = timed(peer_loop, n_time, f"{name}_batch_us_per_solve", split="3-0", peer=label,
                   mode=f"looped over the same {n_time} problems in this process")
        ok = agree >= AGREE_MIN
        why = None if ok else f"not printed: {name} agrees on {agree:.1%} < {AGREE_MIN:.0%} of the problems"
        rows.append({"metric": f"speedup_single_p3p_vs_{name}", "value": ts / t_nav_single if ok else None,
                     "unit": "x", "note": why or f"{label} one call / navlit solve() one call, same P3P problems"})
        rows.append({"metric": f"speedup_batch_p3p_vs_{name}", "value": tb / t_nav_batch if ok else None,
                     "unit": "x", "note": why or f"{label} looped / navlit solve_batch, per solve, same P3P problems"})

    # --- stability over noise-free instances
    t0 = time.perf_counter()
    for (n_q, n_p), suffix in (((2, 1), ""), ((1, 2), "_1_2"), ((2, 2), "_2_2"), ((3, 0), "_p3p")):
        r = random_rigs(rng, n_stab, n_q, n_p)
        s = stability(r)
        rows.append({"metric": f"median_log10_rot_err{suffix}", "value": s["median"], "unit": "log10 rad",
                     "split": split_name(n_q, n_p), "instances": s["n"], "p99": s["p99"]})
        rows.append({"metric": f"p99_log10_rot_err{suffix}", "value": s["p99"], "unit": "log10 rad",
                     "split": split_name(n_q, n_p), "instances": s["n"]})
        rows.append({"metric": f"failures{suffix}", "value": s["failures"], "unit": "instances",
                     "split": split_name(n_q, n_p), "instances": s["n"]})
        if (n_q, n_p) == (3, 0):
            r_p3p = r

    # peers' stability on the first n_peer of the same P3P instances
    obj, img = r_p3p["pts_q"], r_p3p["uv_p"]

    def cv2_one(i):
        n, rv, tv = cv2.solveP3P(obj[i], img[i], K, None, flags=cv2.SOLVEPNP_P3P)
        return [invert(cv2.Rodrigues(a)[0], b.ravel()) for a, b in zip(rv, tv)]

    s = _peer_stability(cv2_one, r_p3p, n_peer)
    rows.append({"metric": "cv2_p3p_median_log10_rot_err", "value": s["median"], "unit": "log10 rad",
                 "instances": s["n"], "p99": s["p99"]})
    rows.append({"metric": "cv2_p3p_failures", "value": s["failures"], "unit": "instances", "instances": s["n"]})
    if poselib is not None:
        bear = bearings(img, K)

        def pl_one(i):
            return [invert(c.R, c.t) for c in poselib.p3p(bear[i], obj[i])]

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
        cands = solve_essential(*_args(r23, i))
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
    rows.append(_timing_row("essential_us_per_solve", timer(lambda: solve_essential(*_args(r23, 0)), min_time=min_time,
                                                            clock="cpu"), 1,
                            split="2-3", mode="solve_essential(), one call (cv2 five-point)"))
    rows.append({"metric": "stability_wall_s", "value": time.perf_counter() - t0, "unit": "s"})
    return rows
