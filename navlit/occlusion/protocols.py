"""Chapter 4 experiment protocols: association (Table 4.2, Fig 4.5) and 3D localization
(Table 4.3) on synthetic road scenes, and the benchmark (association throughput, MH vs L-BFGS).

``python -m navlit.experiments occlusion`` and ``python -m navlit.bench occlusion`` are thin
command lines over these functions; the notebooks call them at small sizes and read what the
long runs wrote. Per-sequence results are checkpointed with :class:`navlit.results.Checkpoint`
(:func:`checkpoint`; the same folder names as before), each record stamped with the version of
the code it depends on (:data:`CODE`); records of another version are refused unless ``reuse_stale``.
"""

from __future__ import annotations

import time

import numpy as np

from .. import config
from ..results import Checkpoint, timer
from . import association as A
from . import association_ransac as AR
from . import geometry as G
from . import localization as Lz
from . import scenes as S

SUBSETS = ("Dynamic & occluded", "Occluded", "Dynamic", "All")
ASSOC_METHODS = ("Ours", "Ours (exact T)", "Ours (no T)", "BBox", "BM", "RAS", "RAS (2 frames)", "Cuboids", "Oracle")
#: errors of the "given" 3D cars (:func:`navlit.occlusion.scenes.given_objects`'s arguments) per setting:
#: ``"navlit"`` — small errors (3 % of the distance in depth); ``"detector"`` — the thesis' detector
#: error: its given cars come from [129], whose estimates are off by 5.61 m in translation and 3.23 m
#: in dimensions per car (Table 4.3, "Initialization by [129]", occluded tracks; cars at ~20 m, §4.5.2).
#: The detector setting scales the navlit errors (depth and lateral by 8.3, dimensions by 22) until the
#: mean error of the given cars on validation sequences 100–107 is about those two numbers
#: (:func:`given_errors`: 5.7 m and 3.2 m; yaw and velocity errors unchanged, the thesis gives none).
GIVEN_NOISE = {
    "navlit": {"depth_rel": 0.03, "lateral": 0.15, "dims_sd": 0.12, "yaw_sd": 0.05, "vel_sd": 0.4},
    "detector": {"depth_rel": 0.25, "lateral": 1.25, "dims_sd": 2.6, "yaw_sd": 0.05, "vel_sd": 0.4},
}
#: the thesis' errors of its given cars (Table 4.3, "Initialization by [129]"), metres per car
THESIS_GIVEN_ERROR = {"t": 5.61, "dim": 3.23}
LOC_METHODS = ("Point cloud fitting", "Initialization", *Lz.TERMS)
#: L-BFGS on ln E: the same minimisers as E, better conditioned while 1/S' of eq (4.19) spans orders of
#: magnitude; in the units of MH's proposals (``Layout.scales``: metres, radians, log-dimensions). Unscaled,
#: the first step on a window whose start has E ≈ 1e263 overshoots by kilometres and the line search gives
#: up after ~13 evaluations (windows 4002, 4015 of the test set)
LBFGS_OPTIONS = {"log_energy": True, "backend": "scipy", "units": "Layout.scales"}


def optimise(win, layout, theta0, cfg, max_iter: int = 60):
    """Table 4.3's optimiser: :func:`~navlit.occlusion.lbfgs.lbfgs` with :data:`LBFGS_OPTIONS` from
    ``theta0``. Returns the state and the trace ``(seconds, best energy)`` per evaluation."""
    opts = {k: v for k, v in LBFGS_OPTIONS.items() if k != "units"}
    return Lz.lbfgs(win, layout, theta0, cfg, max_iter=max_iter, scales=layout.scales(), **opts)


# ----------------------------------------------------------------------------- association
def subset_masks(pair) -> dict:
    """The four sets of point tracks of Table 4.2."""
    every = np.ones(len(pair.label), bool)
    return {"Dynamic & occluded": pair.dynamic & pair.occluded, "Occluded": pair.occluded,
            "Dynamic": pair.dynamic, "All": every}


def given_for_pair(scene, t, det, rng, given: str = "navlit"):
    """The given cars of the pair (t-1, t) in setting ``given`` (:data:`GIVEN_NOISE`): the
    :class:`~navlit.occlusion.scenes.GivenObjects` and the mask of those wholly in front of the camera."""
    if given not in GIVEN_NOISE:
        raise ValueError(f"given must be one of {sorted(GIVEN_NOISE)}, got {given!r}")
    go = S.given_objects(scene, t, det.car, rng, **GIVEN_NOISE[given])
    ok = go.pos_prev[:, 2] - np.sqrt(go.covs[:, 2, 2]) > 0.3  # ellipsoid wholly in front of the camera
    return go, ok


def given_errors(seeds, given: str = "navlit", n_frames: int = 12, pair_step: int = 2, seed: int = 0) -> dict:
    """Mean error per given car of setting ``given`` over the frame pairs of ``seeds`` that the
    association uses (every detected car at t-1): translation ``t`` (m, centre at t-1) and
    dimensions ``dim`` (m, norm of the (l, w, h) difference), as Table 4.3 measures them; ``n`` cars.

    Parameters
    ----------
    seeds : iterable of int
        Sequences (:func:`~navlit.occlusion.scenes.make_road_scene`).
    given : str
        A key of :data:`GIVEN_NOISE`.
    n_frames, pair_step : int
        As in :func:`association_sequence`.
    seed : int
        Seed of the errors' random stream.

    Returns
    -------
    dict
        ``{"t": float, "dim": float, "n": int}``.
    """
    if given not in GIVEN_NOISE:
        raise ValueError(f"given must be one of {sorted(GIVEN_NOISE)}, got {given!r}")
    rng = np.random.default_rng(seed)
    te, de = [], []
    for s in seeds:
        scene = S.make_road_scene(int(s), n_frames=n_frames)
        for t in range(1, scene.n_frames, pair_step):
            labels = S.car_labels(*S.render(scene, t - 1)[1:])
            det = S.detect(scene, t - 1, labels)
            if len(det.car) == 0:
                continue
            go = S.given_objects(scene, t, det.car, rng, **GIVEN_NOISE[given])
            p0, _ = S.cars_in_camera(scene, t - 1)
            te.append(np.linalg.norm(go.pos_prev - p0[det.car], axis=1))
            de.append(np.linalg.norm(go.dims - scene.car_dims[det.car], axis=1))
    if not te:
        raise ValueError("no detected car in these sequences")
    te, de = np.concatenate(te), np.concatenate(de)
    return {"t": float(te.mean()), "dim": float(de.mean()), "n": int(len(te))}


def associate_pair(scene, tracks, renders, t, rng, methods=ASSOC_METHODS, bm_frames: int = 5,
                   given: str = "navlit", ras_options=None):
    """All methods on the frame pair (t-1, t). Returns (pair, truth relative to the given cars,
    {method: (predicted car index or -1 per point, probabilities of the true hypothesis or None)}),
    or None when no car is detected at t-1. ``given`` picks the errors of the given cars
    (:data:`GIVEN_NOISE`); ``ras_options`` override :data:`~navlit.occlusion.association_ransac.RAS_DEFAULTS`.
    The random stream does not depend on ``methods``.

    Used in §4.4.1 and Fig 4.6 (book/occlusion/association).
    """
    pair = S.frame_pair(scene, tracks, t)
    det = S.detect(scene, t - 1, S.car_labels(*renders[t - 1][1:]))
    if len(det.car) == 0 or len(pair.label) == 0:
        return None
    go, ok = given_for_pair(scene, t, det, rng, given)
    covs = go.covs
    cars = det.car[ok]
    if len(cars) == 0:
        return None
    bm_seed, ras_seed = int(rng.integers(1 << 30)), int(rng.integers(1 << 30))  # drawn whatever the methods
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
    frames = np.arange(max(0, t - bm_frames + 1), t + 1)
    if "BM" in methods or "RAS" in methods:
        uv, valid = S.track_window(tracks, pair.track, frames)
    if "BM" in methods:
        out["BM"] = (A.motion_segmentation_baseline(uv, valid, len(cars) + 1, truth, seed=bm_seed), None)
    if "RAS" in methods:  # the same window of frames as BM
        out["RAS"] = (AR.multiframe_ransac_baseline(uv, valid, scene.K, len(cars) + 1, truth, seed=ras_seed,
                                                    **(ras_options or {})), None)
    if "RAS (2 frames)" in methods:  # the two-frame stand-in of earlier versions
        out["RAS (2 frames)"] = (A.ransac_baseline(pair.prev, pair.cur, len(cars) + 1, truth, seed=ras_seed), None)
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


def association_sequence(seed: int, n_frames: int, pair_step: int, methods=ASSOC_METHODS, given: str = "navlit",
                         ras_options=None) -> dict:
    """Pooled errors of every method on every subset for one sequence, with the given cars of
    setting ``given`` (:data:`GIVEN_NOISE`).

    Used in §4.4.1, Table 4.2 and Fig 4.5 (book/occlusion/association).
    """
    scene = S.make_road_scene(seed, n_frames=n_frames)
    renders = [S.render(scene, t) for t in range(scene.n_frames)]
    tracks = S.simulate_tracks(scene, renders=renders)
    rng = np.random.default_rng(seed + 17)
    acc = {m: {s: [0.0, 0.0, 0] for s in SUBSETS} for m in methods}  # hard errors, soft errors, points
    for t in range(1, scene.n_frames, pair_step):
        res = associate_pair(scene, tracks, renders, t, rng, methods, given=given, ras_options=ras_options)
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
        th, trace = optimise(win, layout, th0, c, max_iter)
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


# ----------------------------------------------------------------------------- checkpoints
#: where :func:`checkpoint` keeps one folder per setting
CHECKPOINTS = config.REPO_ROOT / "_build" / "checkpoints" / "occlusion"
#: the modules the checkpointed records depend on (with what they import: :func:`navlit.results.code_files`)
CODE = ("navlit.occlusion.protocols",)


def checkpoint(settings: dict, part: str = "association", root=None, *, reuse_stale: bool = False) -> Checkpoint:
    """The checkpoint folder of one part for ``settings`` (frames, pair_step, window, mh_windows,
    mh_iter, max_iter; for the association also ``given``, a key of :data:`GIVEN_NOISE`): ``<root>/<tag>`` (``root`` default :data:`CHECKPOINTS`), the tag a hash of
    the settings and, for the localization, of the energy's settings and the optimiser (part of
    the result). One record per
    sequence: ``assoc_<seed>`` / ``loc_<seed>``, stamped with the version of :data:`CODE`; records of
    another version are refused unless ``reuse_stale``."""
    key = {k: settings[k] for k in ("frames", "pair_step", "window", "mh_windows", "mh_iter", "max_iter")}
    if part == "association":
        given = settings.get("given", "navlit")
        key = {**key, "given": GIVEN_NOISE[given], "ras": AR.RAS_DEFAULTS}
    if part == "localization":
        key = {**key, "energy": Lz.EnergyConfig().__dict__, "optimiser": LBFGS_OPTIONS}
    return Checkpoint(CHECKPOINTS if root is None else root, key, code=CODE, reuse_stale=reuse_stale)


# ----------------------------------------------------------------------------- benchmark
def _association_input(seed: int = 4000, t: int = 4):
    scene = S.make_road_scene(seed)
    renders = [S.render(scene, k) for k in range(t + 1)]
    tracks = S.simulate_tracks(scene, renders=renders)
    pair = S.frame_pair(scene, tracks, t)
    det = S.detect(scene, t - 1, S.car_labels(*renders[t - 1][1:]))
    go = S.given_objects(scene, t, det.car, np.random.default_rng(0))
    ok = go.pos_prev[:, 2] - np.sqrt(go.covs[:, 2, 2]) > 0.3
    R, tv = go.motions()
    return scene.K, pair.prev, pair.cur, go.pos_prev[ok], go.covs[ok], R[ok], tv[ok]


def benchmark(quick: bool = False) -> list[dict]:
    """Chapter 4: association throughput, and MH vs L-BFGS on the same localization energy.

    * ``assoc_evals_per_s`` — (point, object, depth-sample) evaluations of the association integrand
      ``a^{ij}(λ) exp(-E_reproj/2σ²)`` per second, numba kernel, approximate transmission (eq 4.8),
      one frame pair of a synthetic sequence; also the exact transmission (eq 4.7) and the numpy
      reference on the same input, same process.
    * ``mh_s_to_energy`` — seconds Metropolis–Hastings (the thesis' inference: Gaussian proposals, one
      car per step) needs to reach its final best energy on one window, with the incremental ΔE of
      :class:`~navlit.occlusion.delta_energy.IncrementalEnergy` (only the moved car's terms; the same
      trace as full evaluations); ``fast_s_to_energy`` — seconds L-BFGS needs to reach that same energy
      from the same start. Both evaluate the same function (``navlit.occlusion.fast_energy``,
      "track+detect", float64, one thread; L-BFGS with the kernels' exact gradient). L-BFGS minimises
      ``ln E`` in the units of MH's proposal scales (``Layout.scales``: the same per-unknown knowledge
      MH is given); ``fast_plain_s_to_energy`` is L-BFGS on ``E`` itself, unscaled. Both optimisers
      are warmed up outside the timings. The L-BFGS run is repeated (5 runs, median).
    * ``mh_evaluations`` / ``lbfgs_evaluations`` — energy evaluations each needs to that energy (an MH
      evaluation is one ΔE; an L-BFGS one is E and its gradient).
    * ``mh_cpu_s_to_energy``, ``fast_cpu_s_to_energy``, ``mh_over_fast_cpu_speedup`` — the same in CPU
      time of the calling thread (``time.thread_time`` of runs stopped at the target: MH is deterministic,
      so its run is repeated up to the step that reached its best), which a loaded machine changes far
      less than wall time; every computation runs in that thread (numba kernels, numpy, scipy's
      L-BFGS-B), while process time would add the idle spinning of BLAS worker threads (0.18 s of
      0.40 s for L-BFGS on a loaded machine); ``mh_full_cpu_s_to_energy``: MH recomputing the whole energy per proposal.
    * ``mh_over_fast_speedup_mh_scales_x<f>`` — the CPU-time ratio with MH's proposal scales multiplied
      by ``f`` = 0.25, 0.5, 2 (MH's own final energy each time; not in quick mode): whether the result
      depends on a badly tuned random walk.

    Timings: :func:`navlit.results.timer` (wall clock, the fastest of three repeats). Used by
    ``python -m navlit.bench occlusion`` (``book/results/occlusion/bench.json``, read in §4.5.2).
    """
    import torch

    torch.set_num_threads(1)
    rows = []
    K, prev, cur, m, covs, R, tv = _association_input()
    n = 32
    if quick:
        prev, cur = prev[:200], cur[:200]
    evals = len(prev) * len(m) * n
    t_fast = timer(lambda: A.association_scores(prev, cur, K, m, covs, R, tv, n=n), min_time=0.2 if quick else 1.0).min
    rows.append({"metric": "assoc_evals_per_s", "value": evals / t_fast, "unit": "evals/s",
                 "case": f"{len(prev)} points x {len(m)} cars x {n} depths, approx. T (numba)"})
    t_exact = timer(lambda: A.association_scores(prev, cur, K, m, covs, R, tv, n=n, transmission="exact"),
                    min_time=0.1).min
    rows.append({"metric": "assoc_exact_evals_per_s", "value": evals / t_exact, "unit": "evals/s",
                 "case": "exact T (4.7) per ray, numba"})
    sub = slice(0, 100 if quick else 300)
    n_ref = len(prev[sub]) * len(m) * n
    t_ref = timer(lambda: A.association_scores_ref(prev[sub], cur[sub], K, m, covs, R, tv, n=n), min_time=0.1).min
    rows.append({"metric": "assoc_numpy_ref_evals_per_s", "value": n_ref / t_ref, "unit": "evals/s",
                 "peer": "numpy reference", "ratio": (evals / t_fast) / (n_ref / t_ref)})

    # MH vs L-BFGS, same energy, same start
    scene = S.make_road_scene(4000)
    renders = [S.render(scene, k) for k in range(scene.n_frames)]
    tracks = S.simulate_tracks(scene, n_points=500 if quick else 1500, renders=renders)
    win = Lz.make_window(scene, tracks, 3, 3 if quick else 5, renders=renders)
    theta0, layout = Lz.initialise(win)
    cfg = Lz.EnergyConfig()
    n_iter = 150 if quick else 3000
    # warm-up outside the timings, for both: caches, compilation and the optimisers' first calls
    for inc in (True, False):
        Lz.metropolis_hastings(win, layout, theta0, cfg, n_iter=3, seed=1, incremental=inc)
    Lz.lbfgs(win, layout, theta0, cfg, max_iter=3, log_energy=True, scales=layout.scales())
    st = {}
    _, tr_mh = Lz.metropolis_hastings(win, layout, theta0, cfg, n_iter=n_iter, seed=0, stats=st)
    e_mh = float(tr_mh[-1, 1])
    k_mh = int(np.argmax(tr_mh[:, 1] <= e_mh))  # the step that reached MH's final best energy
    mh_s = float(tr_mh[k_mh, 0])

    def cpu_mh(incremental, scales=None):
        """CPU seconds (this thread's, ``time.thread_time``) of the deterministic MH run stopped at step ``k_mh``."""
        t = time.thread_time()
        _, tr = Lz.metropolis_hastings(win, layout, theta0, cfg, n_iter=k_mh, seed=0, incremental=incremental,
                                       scales=scales)
        assert float(tr[-1, 1]) == e_mh or scales is not None
        return time.thread_time() - t

    mh_cpu = cpu_mh(True)
    mh_full_cpu = cpu_mh(False)

    def time_to(target=e_mh, **kw):
        t = time.thread_time()
        _, tr = Lz.lbfgs(win, layout, theta0, cfg, max_iter=500, target=target, **kw)
        cpu = time.thread_time() - t  # the run stops at the target
        ok = bool(tr[-1, 1] <= target)
        k = int(np.argmax(tr[:, 1] <= target))
        return (float(tr[k, 0]) if ok else float("nan")), ok, (k + 1 if ok else len(tr)), (cpu if ok else float("nan"))

    # L-BFGS in the units of MH's proposal scales (metres, radians, log-dimensions): the same knowledge
    runs = [time_to(log_energy=True, scales=layout.scales()) for _ in range(1 if quick else 5)]
    fast_runs = [r[0] for r in runs]
    fast_cpu_runs = [r[3] for r in runs]
    fast_s, reached, n_fast = float(np.median(fast_runs)), all(r[1] for r in runs), runs[0][2]
    fast_cpu = float(np.median(fast_cpu_runs))
    plain_s, plain_reached, n_plain, plain_cpu = time_to(log_energy=False)
    t0 = time.perf_counter()
    _, tr_full = Lz.lbfgs(win, layout, theta0, cfg, max_iter=200)
    per_eval = (time.perf_counter() - t0) / max(len(tr_full), 1)
    case = f"{win.n_cars} cars, {win.n_frames} frames, {len(win.prev)} tracks; start energy {tr_mh[0, 1]:.4g}"
    rows_share = st["rows_evaluated"] / max(st["rows_total"], 1)
    rows += [
        {"metric": "mh_s_to_energy", "value": mh_s, "unit": "s",
         "case": f"{n_iter} MH steps, incremental ΔE (the moved car's terms); {case}",
         "energy": e_mh, "evaluations": k_mh + 1, "track_rows_share": rows_share},
        {"metric": "mh_evaluations", "value": k_mh + 1, "unit": "evaluations",
         "case": f"MH energy evaluations (one ΔE per step, the start included) to its final best energy; "
                 f"each recomputes {100 * rows_share:.0f} % of E_track's rows and all of E_detect"},
        {"metric": "mh_cpu_s_to_energy", "value": mh_cpu, "unit": "CPU s",
         "case": f"CPU time (thread) of the same MH run stopped at step {k_mh}, incremental ΔE"},
        {"metric": "mh_full_cpu_s_to_energy", "value": mh_full_cpu, "unit": "CPU s",
         "case": "the same run with the whole energy recomputed for every proposal (same trace)",
         "peer": "MH incremental", "ratio": mh_full_cpu / mh_cpu},
        {"metric": "fast_s_to_energy", "value": fast_s, "unit": "s", "case": "L-BFGS (scipy L-BFGS-B) on ln E in MH's proposal units, exact gradient (kernels)",
         "reached": reached, "evaluations": n_fast, "runs_s": fast_runs, "statistic": f"median of {len(runs)} runs",
         "peer": "MH", "ratio": mh_s / fast_s if reached else None},
        {"metric": "lbfgs_evaluations", "value": n_fast, "unit": "evaluations",
         "case": "L-BFGS energy + gradient evaluations to MH's final best energy", "peer": "MH",
         "ratio": (k_mh + 1) / n_fast if reached else None},
        {"metric": "fast_cpu_s_to_energy", "value": fast_cpu, "unit": "CPU s", "runs_cpu_s": fast_cpu_runs,
         "case": "CPU time (thread) of the L-BFGS run stopped at MH's final energy (median of the runs)",
         "peer": "MH incremental", "ratio": mh_cpu / fast_cpu if reached else None},
        {"metric": "mh_over_fast_cpu_speedup", "value": mh_cpu / fast_cpu if reached else float("nan"), "unit": "x",
         "case": "CPU time of the calling thread (time.thread_time; robust to a loaded machine), MH with incremental ΔE vs L-BFGS"},
        {"metric": "mh_over_fast_speedup", "value": mh_s / fast_s if reached else float("nan"), "unit": "x",
         "case": "wall clock, MH with incremental ΔE vs L-BFGS"},
        {"metric": "fast_plain_s_to_energy", "value": plain_s, "unit": "s", "case": "L-BFGS on E itself, unscaled",
         "reached": plain_reached, "evaluations": n_plain, "cpu_s": plain_cpu, "peer": "MH",
         "ratio": mh_s / plain_s if plain_reached else None},
        {"metric": "fast_final_energy", "value": float(tr_full[-1, 1]), "unit": "energy",
         "case": f"L-BFGS after {len(tr_full)} evaluations ({per_eval * 1e3:.0f} ms each incl. gradient)"},
    ]
    # is MH merely badly tuned? the same comparison with its proposal scales multiplied by f
    for f in (() if quick else (0.25, 0.5, 2.0)):
        _, tr_f = Lz.metropolis_hastings(win, layout, theta0, cfg, n_iter=n_iter, seed=0, scales=layout.scales() * f)
        e_f = float(tr_f[-1, 1])
        k_f = int(np.argmax(tr_f[:, 1] <= e_f))
        t = time.thread_time()
        Lz.metropolis_hastings(win, layout, theta0, cfg, n_iter=k_f, seed=0, scales=layout.scales() * f)
        mh_f_cpu = time.thread_time() - t
        runs_f = [time_to(target=e_f, log_energy=True, scales=layout.scales()) for _ in range(3)]
        fast_f_cpu = float(np.median([r[3] for r in runs_f]))
        rows.append({"metric": f"mh_over_fast_speedup_mh_scales_x{f:g}", "value": mh_f_cpu / fast_f_cpu, "unit": "x",
                     "case": f"MH proposal scales x {f}: final energy {e_f:.6g} after {k_f + 1} evaluations, "
                             f"{mh_f_cpu:.2f} CPU s; L-BFGS {fast_f_cpu:.3f} CPU s (median of 3, {runs_f[0][2]} "
                             f"evaluations); CPU-time ratio",
                     "scale_factor": f, "energy": e_f, "mh_cpu_s": mh_f_cpu, "fast_cpu_s": fast_f_cpu,
                     "mh_evaluations": k_f + 1, "lbfgs_evaluations": runs_f[0][2]})
    return rows
