"""Chapter 4: association (Table 4.2, Fig 4.5) and 3D localization (Table 4.3) on synthetic road scenes.

KITTI raw is not available here, so every number comes from seeded synthetic KITTI-like sequences
(``navlit.occlusion.scenes``; the test set is ``test_set_seeds(35)``, as many sequences as the
thesis). Per sequence:

* **association** — every ``--pair-step``-th frame pair: our model (eq 4.13 with the approximate
  transmission eq 4.8, and for comparison the exact eq 4.7 and none), the BBox heuristic, spectral
  clustering of trajectories (in the role of BM), multi-model RANSAC (in the role of RAS), opaque
  cuboids with the given parameters, and the true shapes' z-buffer (oracle). Errors are the
  fractions of foreground points (points on the given cars) wrongly associated, pooled per
  sequence, on the four subsets of Table 4.2;
* **localization** — one window of ``--window`` frames: the point-cloud cuboid fit, the
  initialisation, and L-BFGS (``--max-iter`` iterations) on the four energy combinations of Table
  4.3; Metropolis–Hastings too on the first ``--mh-windows`` windows. Errors per car (translation, dimensions, metres).

Writes ``association.json`` and ``localization.json``. Each sequence is checkpointed under
``_build/checkpoints/occlusion/``: a killed run restarted with the same command continues.
"""

from __future__ import annotations

import hashlib
import json
import time

import numpy as np
from tqdm import tqdm

from .. import config
from ..occlusion import association as A
from ..occlusion import geometry as G
from ..occlusion import localization as Lz
from ..occlusion import scenes as S
from . import provenance, write_result

SUBSETS = ("Dynamic & occluded", "Occluded", "Dynamic", "All")
ASSOC_METHODS = ("Ours", "Ours (exact T)", "Ours (no T)", "BBox", "BM", "RAS", "Cuboids", "Oracle")
LOC_METHODS = ("Point cloud fitting", "Initialization", *Lz.TERMS)
#: L-BFGS on ln E: the same minimisers as E, better conditioned while 1/S' of eq (4.19) spans orders of magnitude
LBFGS_OPTIONS = {"log_energy": True, "backend": "scipy"}


def add_arguments(p) -> None:
    p.add_argument("--sequences", type=int, default=None, help="test sequences (default 35 with --full, else 3)")
    p.add_argument("--frames", type=int, default=12, help="frames per sequence (default 12)")
    p.add_argument("--pair-step", type=int, default=None, help="use every k-th frame pair (default 2 full, 5 else)")
    p.add_argument("--window", type=int, default=5, help="frames per localization window (default 5)")
    p.add_argument("--mh-windows", type=int, default=None, help="windows also solved by MH (default 3 full, 0 else)")
    p.add_argument("--mh-iter", type=int, default=1000, help="MH iterations per window (default 1000)")
    p.add_argument("--max-iter", type=int, default=60, help="L-BFGS iterations per window (default 60)")
    p.add_argument("--part", choices=("all", "association", "localization"), default="all")


# ----------------------------------------------------------------------------- association
def subset_masks(pair) -> dict:
    """The four sets of point tracks of Table 4.2."""
    every = np.ones(len(pair.label), bool)
    return {"Dynamic & occluded": pair.dynamic & pair.occluded, "Occluded": pair.occluded,
            "Dynamic": pair.dynamic, "All": every}


def associate_pair(scene, tracks, renders, t, rng, methods=ASSOC_METHODS, bm_frames: int = 5):
    """All methods on the frame pair (t-1, t). Returns (pair, truth relative to the given cars,
    {method: (predicted car index or -1 per point, probabilities of the true hypothesis or None)}),
    or None when no car is detected at t-1."""
    pair = S.frame_pair(scene, tracks, t)
    det = S.detect(scene, t - 1, S.car_labels(*renders[t - 1][1:]))
    if len(det.car) == 0 or len(pair.label) == 0:
        return None
    go = S.given_objects(scene, t, det.car, rng)
    covs = go.covs
    ok = go.pos_prev[:, 2] - np.sqrt(covs[:, 2, 2]) > 0.3  # ellipsoid wholly in front of the camera
    cars = det.car[ok]
    if len(cars) == 0:
        return None
    truth = np.where(np.isin(pair.label, cars), pair.label, -1)
    R, tv = go.motions()
    out = {}

    def to_car(lab):
        return np.where(lab >= 0, cars[np.maximum(lab, 0)], -1)

    col = {int(c): k for k, c in enumerate(cars)}
    true_col = np.array([col.get(int(y), len(cars)) for y in truth])  # background = last column
    for name, mode in (("Ours", "approx"), ("Ours (exact T)", "exact"), ("Ours (no T)", "none")):
        if name in methods:
            s = A.association_scores(pair.prev, pair.cur, scene.K, go.pos_prev[ok], covs[ok], R[ok], tv[ok],
                                     transmission=mode)
            P = A.association_probabilities(s)
            out[name] = (to_car(A.assign(P)), P[np.arange(len(P)), true_col])
    if "BBox" in methods:
        out["BBox"] = (to_car(A.bbox_baseline(pair.prev, det.box[ok], np.linalg.norm(go.pos_prev[ok], axis=1))), None)
    if "BM" in methods:
        frames = np.arange(max(0, t - bm_frames + 1), t + 1)
        uv, valid = S.track_window(tracks, pair.track, frames)
        out["BM"] = (A.motion_segmentation_baseline(uv, valid, len(cars) + 1, truth, seed=int(rng.integers(1 << 30))),
                     None)
    if "RAS" in methods:
        out["RAS"] = (A.ransac_baseline(pair.prev, pair.cur, len(cars) + 1, truth, seed=int(rng.integers(1 << 30))),
                      None)
    if "Cuboids" in methods:
        out["Cuboids"] = (to_car(A.cuboid_baseline(pair.prev, scene.K, go.pos_prev[ok], go.dims[ok], go.yaw_prev[ok],
                                                   scene.size)), None)
    if "Oracle" in methods:
        cp, cy = S.cars_in_camera(scene, t - 1)
        off, pdims = S.car_parts(scene.car_dims[cars])
        Rc = G.yaw_matrix(cy[cars])
        parts = (cp[cars][:, None] + np.einsum("nij,nkj->nki", Rc, off)).reshape(-1, 3)
        lab = A.cuboid_baseline(pair.prev, scene.K, parts, pdims.reshape(-1, 3), np.repeat(cy[cars], 2), scene.size)
        out["Oracle"] = (to_car(np.where(lab >= 0, lab // 2, -1)), None)
    return pair, truth, out


def association_sequence(seed: int, n_frames: int, pair_step: int, methods=ASSOC_METHODS) -> dict:
    """Pooled errors of every method on every subset for one sequence."""
    scene = S.make_road_scene(seed, n_frames=n_frames)
    renders = [S.render(scene, t) for t in range(scene.n_frames)]
    tracks = S.simulate_tracks(scene, renders=renders)
    rng = np.random.default_rng(seed + 17)
    acc = {m: {s: [0.0, 0.0, 0] for s in SUBSETS} for m in methods}  # hard errors, soft errors, points
    for t in range(1, scene.n_frames, pair_step):
        res = associate_pair(scene, tracks, renders, t, rng, methods)
        if res is None:
            continue
        pair, truth, out = res
        fg = truth >= 0
        for sub, mask in subset_masks(pair).items():
            sel = fg & mask
            n = int(sel.sum())
            for m, (pred, ptrue) in out.items():
                wrong = pred[sel] != truth[sel]
                acc[m][sub][0] += float(wrong.sum())
                acc[m][sub][1] += float((1 - ptrue[sel]).sum()) if ptrue is not None else float(wrong.sum())
                acc[m][sub][2] += n
    return {"seed": seed, "cars": int(scene.n_cars), "dynamic_cars": int(scene.car_dynamic.sum()),
            "errors": {m: {s: {"hard": (v[0] / v[2]) if v[2] else None, "soft": (v[1] / v[2]) if v[2] else None,
                               "n": v[2]} for s, v in d.items()} for m, d in acc.items()}}


def summarise_association(per_seq: list) -> dict:
    """Table 4.2: mean over sequences of the per-sequence error (sequences without such points skipped)."""
    table = {}
    for m in per_seq[0]["errors"]:
        table[m] = {}
        for s in SUBSETS:
            for kind in ("hard", "soft"):
                v = [r["errors"][m][s][kind] for r in per_seq if r["errors"][m][s][kind] is not None]
                table[m].setdefault(kind, {})[s] = float(np.mean(v)) if v else None
            table[m].setdefault("sequences", {})[s] = int(sum(r["errors"][m][s]["n"] > 0 for r in per_seq))
    return table


# ----------------------------------------------------------------------------- localization
def localization_sequence(seed: int, n_frames: int, window: int, mh_iter: int = 0, cfg=Lz.EnergyConfig(),
                          t0: int = 3, max_iter: int = 100) -> dict | None:
    """Table 4.3's methods on one window of one sequence; per-car errors, energies and timings."""
    scene = S.make_road_scene(seed, n_frames=n_frames)
    renders = [S.render(scene, t) for t in range(scene.n_frames)]
    tracks = S.simulate_tracks(scene, renders=renders)
    try:
        win = Lz.make_window(scene, tracks, min(t0, scene.n_frames - window), window, renders=renders)
    except ValueError:
        return None
    th0, layout = Lz.initialise(win)
    rows = {}
    p0, _, d0 = Lz.state_to_numpy(th0, layout)
    rows["Initialization"] = Lz.localization_errors(win, p0, d0)
    pc = Lz.point_cloud_fit(win, layout, th0)
    rows["Point cloud fitting"] = Lz.localization_errors(win, pc[0], pc[2])
    energies, seconds = {}, {}
    for name in Lz.TERMS:
        c = cfg.with_terms(name)
        t_start = time.perf_counter()
        th, trace = Lz.lbfgs(win, layout, th0, c, max_iter=max_iter, **LBFGS_OPTIONS)
        seconds[name] = time.perf_counter() - t_start
        p, _, d = Lz.state_to_numpy(th, layout)
        rows[name] = Lz.localization_errors(win, p, d)
        energies[name] = [float(trace[0, 1]), float(trace[-1, 1])]
    out = {"seed": seed, "frames": win.frames.tolist(), "cars": int(win.n_cars),
           "dynamic": win.dynamic.tolist(), "occluded": win.occluded.tolist(),
           "errors": {k: {"t": v["t"].tolist(), "dim": v["dim"].tolist()} for k, v in rows.items()},
           "lbfgs_energy": energies, "lbfgs_seconds": seconds}
    if mh_iter:
        c = cfg.with_terms("track+detect")
        t_start = time.perf_counter()
        thm, trm = Lz.metropolis_hastings(win, layout, th0, c, n_iter=mh_iter, seed=seed)
        p, _, d = Lz.state_to_numpy(thm, layout)
        e = Lz.localization_errors(win, p, d)
        out["mh"] = {"t": e["t"].tolist(), "dim": e["dim"].tolist(), "seconds": time.perf_counter() - t_start,
                     "energy": [float(trm[0, 1]), float(trm[-1, 1])], "iterations": int(mh_iter),
                     "trace": trm[np.unique(np.geomspace(1, len(trm), 60).astype(int)) - 1].tolist()}
    return out


def summarise_localization(per_seq: list) -> dict:
    """Table 4.3: mean translation / dimension error per car over all cars, and over occluded cars."""
    rows = [r for r in per_seq if r is not None]
    occ = np.concatenate([r["occluded"] for r in rows]).astype(bool)
    dyn = np.concatenate([r["dynamic"] for r in rows]).astype(bool)
    table = {}
    for m in LOC_METHODS:
        t = np.concatenate([r["errors"][m]["t"] for r in rows])
        d = np.concatenate([r["errors"][m]["dim"] for r in rows])
        table[m] = {"t": float(t.mean()), "dim": float(d.mean()), "t_occluded": float(t[occ].mean()),
                    "dim_occluded": float(d[occ].mean()), "t_median": float(np.median(t))}
    mh = [r for r in rows if "mh" in r]
    if mh:
        table["MH (track+detect)"] = {"t": float(np.mean(np.concatenate([r["mh"]["t"] for r in mh]))),
                                      "dim": float(np.mean(np.concatenate([r["mh"]["dim"] for r in mh]))),
                                      "windows": len(mh)}
        table["L-BFGS on the same windows"] = {
            "t": float(np.mean(np.concatenate([r["errors"]["track+detect"]["t"] for r in mh]))),
            "dim": float(np.mean(np.concatenate([r["errors"]["track+detect"]["dim"] for r in mh]))),
            "windows": len(mh)}
    table["_counts"] = {"windows": len(rows), "cars": int(len(occ)), "occluded_cars": int(occ.sum()),
                        "dynamic_cars": int(dyn.sum())}
    return table


# ----------------------------------------------------------------------------- driver
def _checkpoint_dir(args, part: str = "association") -> "Path":
    key = {k: getattr(args, k) for k in ("frames", "pair_step", "window", "mh_windows", "mh_iter", "max_iter")}
    if part == "localization":  # the energy's settings and the optimiser are part of the result
        key = {**key, "energy": Lz.EnergyConfig().__dict__, "optimiser": LBFGS_OPTIONS}
    key = json.dumps(key, sort_keys=True, default=list)
    d = config.REPO_ROOT / "_build" / "checkpoints" / "occlusion" / hashlib.sha1(key.encode()).hexdigest()[:10]
    d.mkdir(parents=True, exist_ok=True)
    return d


def _cached(path, fn):
    if path.exists():
        return json.loads(path.read_text())
    out = fn()
    path.write_text(json.dumps(out))
    return out


def run(args) -> None:
    import torch

    torch.set_num_threads(1)
    n_seq = args.sequences or (35 if args.full else 3)
    args.pair_step = args.pair_step or (2 if args.full else 5)
    args.mh_windows = args.mh_windows if args.mh_windows is not None else (3 if args.full else 0)
    seeds = S.test_set_seeds(n_seq, base=4000 + args.seed)  # --seed 0: the test set
    ck = _checkpoint_dir(args)
    ck_loc = _checkpoint_dir(args, "localization")
    common = {"sequences": n_seq, "frames": args.frames, "synthetic": True,
              "note": "synthetic KITTI-like sequences from navlit.occlusion.scenes; KITTI raw is not used"}
    if args.part in ("all", "association"):
        t0 = time.perf_counter()
        per_seq = [_cached(ck / f"assoc_{s}.json", lambda s=s: association_sequence(s, args.frames, args.pair_step))
                   for s in tqdm(seeds, desc="association")]
        wall = time.perf_counter() - t0
        data = {**common, "pair_step": args.pair_step, "subsets": SUBSETS, "methods": ASSOC_METHODS,
                "table": summarise_association(per_seq), "per_sequence": per_seq}
        path = write_result(args.out / "association.json", data,
                            provenance(wall_time_s=wall, seeds=seeds, checkpoints=str(ck)))
        for m in ASSOC_METHODS:
            print(f"{m:16s}", "  ".join(f"{s}: {100 * (np.nan if data['table'][m]['hard'][s] is None else data['table'][m]['hard'][s]):5.1f}" for s in SUBSETS))
        print(f"wrote {path} ({wall:.0f} s)")
    if args.part in ("all", "localization"):
        t0 = time.perf_counter()
        per_seq = [_cached(ck_loc / f"loc_{s}.json",
                           lambda s=s, k=k: localization_sequence(s, args.frames, args.window,
                                                                  args.mh_iter if k < args.mh_windows else 0,
                                                                  max_iter=args.max_iter))
                   for k, s in enumerate(tqdm(seeds, desc="localization"))]
        wall = time.perf_counter() - t0
        data = {**common, "window": args.window, "methods": LOC_METHODS, "energy": Lz.EnergyConfig().__dict__,
                "lbfgs": {**LBFGS_OPTIONS, "max_iter": args.max_iter},
                "table": summarise_localization(per_seq), "per_sequence": [r for r in per_seq if r is not None]}
        path = write_result(args.out / "localization.json", data,
                            provenance(wall_time_s=wall, seeds=seeds, checkpoints=str(ck_loc)))
        for m, v in data["table"].items():
            if not m.startswith("_"):
                print(f"{m:28s} t {v['t']:.2f} m  dim {v['dim']:.2f} m")
        print(f"wrote {path} ({wall:.0f} s)")
