"""Chapter 3 mutual localization on rendered images: noise sweep (Fig 3.6), the 1-ft grid against
one-sided and SfM baselines (Table 3.2, Fig 3.4–3.5), 3D reconstruction (§3.5.3), blinking LEDs (§3.4).

Parts (``--part``, default all), each written to its own file:

* ``noise``  → ``noise_sweep.json``: 960 × 540 renders of random poses about 1 m apart, balls
  detected by hue, Gaussian noise σ = 0…10 px added, 2-2 solve (plain and refined).
* ``grid``   → ``grid.json``: camera p static, robot q on X ∈ {−2…2} ft × Z ∈ {5…11} ft facing p
  (heading jittered ±10°), textured room; every method of ``navlit.mutloc.sim``; the
  oracle-matched SIFT points triangulated with each pose for the reconstruction error.
* ``blink``  → ``blink.json``: hit and false-alarm rates of the difference-image tracker.

Long parts checkpoint to ``checkpoints/mutloc/`` and resume when rerun with the same arguments.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from .. import config
from ..mutloc import blink as B, geometry as G, sim
from . import provenance, write_result

FT = 0.3048
SIGMAS = tuple(float(s) for s in range(11))
GRID_X_FT = (-2, -1, 0, 1, 2)
GRID_Z_FT = (5, 6, 7, 8, 9, 10, 11)
RECON_METHODS = ("mutual", "mutual_refined", "mutual_all", "sfm_oracle", "sfm")


def add_arguments(p) -> None:
    p.add_argument("--part", choices=("all", "noise", "grid", "blink"), default="all", help="which part to run")
    p.add_argument("--trials", type=int, default=None, help="noise trials per level (default 1000 full, 100 else)")
    p.add_argument("--repeats", type=int, default=None, help="grid frames per cell (default 3 full, 1 else)")
    p.add_argument("--frames", type=int, default=None, help="blink video length (default 300 full, 90 else)")


def _checkpoint_dir(name: str) -> Path:
    d = config.REPO_ROOT / "checkpoints" / "mutloc" / name
    d.mkdir(parents=True, exist_ok=True)
    return d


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
                chunk: int = 100, checkpoint: bool = False) -> dict:
    """Fig 3.6 counterpart. Trials run in chunks of ``chunk`` (each chunk its own seed, saved
    when ``checkpoint``); returns per-σ error statistics of the plain and the refined solver."""
    per = {"plain": {"rot": [[] for _ in sigmas], "trans": [[] for _ in sigmas]},
           "refined": {"rot": [[] for _ in sigmas], "trans": [[] for _ in sigmas]}}
    detected = done = 0
    det_err = []
    n_chunks = -(-n_trials // chunk)
    ck = _checkpoint_dir("noise") if checkpoint else None
    bar = tqdm(total=n_chunks, desc="noise sweep", disable=not progress)
    for c in range(n_chunks):
        m = min(chunk, n_trials - c * chunk)
        path = ck / f"seed{seed}_chunk{c}_n{m}_s{len(sigmas)}_r{int(refine)}.json" if ck else None
        if path is not None and path.exists():
            res = json.loads(path.read_text())
        else:
            out = sim.noise_trials(m, sigmas, seed=1000 * seed + c, refine=refine)
            res = {"detected": out["detected"], "detection_err_px": out["detection_err_px"]}
            for mode, suffix in (("plain", ""), ("refined", "_refined")):
                if "rot_err_deg" + suffix in out:
                    res[mode] = {"rot": [np.asarray(r).tolist() for r in out["rot_err_deg" + suffix]],
                                 "trans": [np.asarray(t).tolist() for t in out["trans_err_m" + suffix]]}
            if path is not None:
                path.write_text(json.dumps(res))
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
    return {"levels": rows, "trials": done, "trials_all_balls_detected": detected,
            "detection_err_px_median": float(np.nanmedian(det_err)),
            "geometry": {"image": [960, 540], "f_px": 700, "split": "2-2 (diagonal balls of each robot)",
                         "ball_radius_m": 0.03, "markers_m": sim.Robot().markers.tolist(),
                         "marker_spacing_m": float(np.linalg.norm(sim.Robot().markers[0] - sim.Robot().markers[3])),
                         "distance_m": [0.8, 1.2], "bearing_deg": 12, "facing_yaw_deg": 20, "tilt_deg": 8}}


# ---------------------------------------------------------------------------------------------
# grid (Table 3.2, Fig 3.4, 3.5) and reconstruction (§3.5.3)


def grid_frame(x_ft: float, z_ft: float, rep: int, *, seed: int = 0, room=None) -> dict:
    """One grid frame: every method's errors and the reconstruction error of each pose."""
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
               checkpoint: bool = False) -> dict:
    """Every grid cell ``repeats`` times (resumable when ``checkpoint``); records and summary."""
    cells = [(x, z, r) for z in zs for x in xs for r in range(repeats)]
    ck = _checkpoint_dir("grid") / f"seed{seed}.jsonl" if checkpoint else None
    done = {}
    if ck is not None and ck.exists():
        for line in ck.read_text().splitlines():
            r = json.loads(line)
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
            with ck.open("a") as fh:
                fh.write(json.dumps(r) + "\n")
    return {"records": records, "summary": summarize_grid(records), "resumed_records": len(done),
            "setup": {"x_ft": list(xs), "z_ft": list(zs), "repeats": repeats, "f_px": 500, "image": [960, 540],
                      "camera_height_m": 0.4, "yaw_jitter_deg": 10, "room": "2.6 m wide, floor+4 walls textured"}}


def summarize_grid(records) -> dict:
    """Table 3.2 counterpart: per method median translation / rotation error and success count;
    reconstruction: per method mean (over frames) of the mean nearest-neighbour distance."""
    out = {"frames": len(records), "localization": {}, "reconstruction": {}}
    for name in sim.METHODS:
        vals = [r["methods"].get(name) for r in records]
        ok = [v for v in vals if v is not None]
        out["localization"][name] = {
            "median_trans_m": float(np.median([v["trans_m"] for v in ok])) if ok else None,
            "median_rot_deg": float(np.median([v["rot_deg"] for v in ok])) if ok else None,
            "succeeded": len(ok), "frames": len(vals)}
    for name in RECON_METHODS:
        vals = [r["reconstruction"].get(name) for r in records if r["reconstruction"]]
        ok = [v["mean_nn_m"] for v in vals if v is not None and v["mean_nn_m"] is not None
              and np.isfinite(v["mean_nn_m"])]
        out["reconstruction"][name] = {"mean_nn_m": float(np.mean(ok)) if ok else None, "frames": len(ok)}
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


def run(args) -> None:
    parts = ("noise", "grid", "blink") if args.part == "all" else (args.part,)
    for part in parts:
        t0 = time.perf_counter()
        if part == "noise":
            n = args.trials or (1000 if args.full else 100)
            data = noise_sweep(n, seed=args.seed, checkpoint=True)
            prov = provenance(wall_time_s=time.perf_counter() - t0, seeds=[args.seed], trials_per_level=n)
            path = write_result(args.out / "noise_sweep.json", data, prov)
            for row in data["levels"]:
                print(f"sigma={row['sigma_px']:4.1f}px  rot {row['plain']['rot_deg']['median']:.3f} deg  "
                      f"trans {row['plain']['trans_m']['median']:.4f} m  (refined "
                      f"{row['refined']['rot_deg']['median']:.3f} deg, {row['refined']['trans_m']['median']:.4f} m)")
        elif part == "grid":
            reps = args.repeats or (3 if args.full else 1)
            data = grid_sweep(reps, seed=args.seed, checkpoint=True)
            prov = provenance(wall_time_s=time.perf_counter() - t0, seeds=[args.seed], repeats=reps,
                              resumed_records=data["resumed_records"])
            path = write_result(args.out / "grid.json", data, prov)
            for name, v in data["summary"]["localization"].items():
                print(f"{name:15s} median trans {v['median_trans_m']} m, rot {v['median_rot_deg']} deg "
                      f"({v['succeeded']}/{v['frames']} frames)")
            for name, v in data["summary"]["reconstruction"].items():
                print(f"reconstruction {name:15s} mean NN {v['mean_nn_m']} m over {v['frames']} frames")
        else:
            n = args.frames or (300 if args.full else 90)
            data = blink_experiment(n, seed=args.seed)
            prov = provenance(wall_time_s=time.perf_counter() - t0, seeds=[args.seed], frames=n)
            path = write_result(args.out / "blink.json", data, prov)
            for row in data["operating_points"]:
                print(f"report >= {row['report_threshold']}: hit rate {row['hit_rate']:.3f}, "
                      f"false alarms/frame {row['false_alarms_per_frame']:.3f}")
        print(f"wrote {path} ({time.perf_counter() - t0:.1f} s)")
