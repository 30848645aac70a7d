"""Chapter 4: association throughput, and MH vs L-BFGS on the same localization energy.

* ``assoc_evals_per_s`` — (point, object, depth-sample) evaluations of the association integrand
  ``a^{ij}(λ) exp(-E_reproj/2σ²)`` per second, numba kernel, approximate transmission (eq 4.8),
  one frame pair of a synthetic sequence; also the exact transmission (eq 4.7) and the numpy
  reference on the same input, same process.
* ``mh_s_to_energy`` — seconds Metropolis–Hastings (the thesis' inference: Gaussian proposals, one
  car per step) needs to reach its final best energy on one window; ``fast_s_to_energy`` — seconds
  L-BFGS needs to reach that same energy from the same start. Both evaluate the same function,
  ``navlit.occlusion.localization.energy`` ("track+detect", float64, one thread); its gradient comes
  from the numba kernels' exact gradients for the per-(frame, car) set-up, E_track and E_detect
  (``navlit.occlusion.frame_kernel``, ``navlit.occlusion.track_kernel``; the energy terms' gradients in
  the same pass as their values) and from torch autograd for the rest (state unpacking, E_dyn, E_size).
  The L-BFGS run lasts a fraction of a second, so it is repeated (5 runs; deterministic, the same
  evaluations each time) and the median time is reported, with every run's time; the MH run is one.
  The fast optimiser minimises ``ln E`` (same minimisers; ``1/S'`` of eq 4.19 makes ``E`` span seven
  orders of magnitude from the initialisation) in the units of MH's proposal scales
  (``Layout.scales``: the same per-unknown knowledge MH is given); ``fast_plain_s_to_energy`` is
  L-BFGS on ``E`` itself, unscaled. Both optimisers are warmed up (a few steps) outside the timings.
* ``mh_over_fast_speedup_mh_scales_x<f>`` — the same ratio with MH's proposal scales multiplied by
  ``f`` = 0.25, 0.5, 2 (MH's own final energy each time; not in quick mode): whether the result
  depends on a badly tuned random walk.
"""

from __future__ import annotations

import time

import numpy as np

from . import timeit


def _association_input(seed: int = 4000, t: int = 4):
    from ..occlusion import scenes as S

    scene = S.make_road_scene(seed)
    renders = [S.render(scene, k) for k in range(t + 1)]
    tracks = S.simulate_tracks(scene, renders=renders)
    pair = S.frame_pair(scene, tracks, t)
    det = S.detect(scene, t - 1, S.car_labels(*renders[t - 1][1:]))
    go = S.given_objects(scene, t, det.car, np.random.default_rng(0))
    ok = go.pos_prev[:, 2] - np.sqrt(go.covs[:, 2, 2]) > 0.3
    R, tv = go.motions()
    return scene.K, pair.prev, pair.cur, go.pos_prev[ok], go.covs[ok], R[ok], tv[ok]


def run(quick: bool = False) -> list[dict]:
    import torch

    from ..occlusion import association as A
    from ..occlusion import localization as Lz
    from ..occlusion import scenes as S

    torch.set_num_threads(1)
    rows = []
    K, prev, cur, m, covs, R, tv = _association_input()
    n = 32
    if quick:
        prev, cur = prev[:200], cur[:200]
    evals = len(prev) * len(m) * n
    t_fast = timeit(lambda: A.association_scores(prev, cur, K, m, covs, R, tv, n=n), min_time=0.2 if quick else 1.0)
    rows.append({"metric": "assoc_evals_per_s", "value": evals / t_fast, "unit": "evals/s",
                 "case": f"{len(prev)} points x {len(m)} cars x {n} depths, approx. T (numba)"})
    t_exact = timeit(lambda: A.association_scores(prev, cur, K, m, covs, R, tv, n=n, transmission="exact"),
                     min_time=0.1, repeat=1 if quick else 3)
    rows.append({"metric": "assoc_exact_evals_per_s", "value": evals / t_exact, "unit": "evals/s",
                 "case": "exact T (4.7) per ray, numba"})
    sub = slice(0, 100 if quick else 300)
    n_ref = len(prev[sub]) * len(m) * n
    t_ref = timeit(lambda: A.association_scores_ref(prev[sub], cur[sub], K, m, covs, R, tv, n=n), min_time=0.1,
                   repeat=1 if quick else 3)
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
    # warm-up outside the timings, for both: caches, autograd and the optimisers' first calls
    Lz.metropolis_hastings(win, layout, theta0, cfg, n_iter=3, seed=1)
    Lz.lbfgs(win, layout, theta0, cfg, max_iter=3, log_energy=True, scales=layout.scales())
    _, tr_mh = Lz.metropolis_hastings(win, layout, theta0, cfg, n_iter=n_iter, seed=0)
    e_mh = float(tr_mh[-1, 1])
    mh_s = float(tr_mh[np.argmax(tr_mh[:, 1] <= e_mh), 0])

    def time_to(target=e_mh, **kw):
        _, tr = Lz.lbfgs(win, layout, theta0, cfg, max_iter=500, target=target, **kw)
        ok = bool(tr[-1, 1] <= target)
        return (float(tr[np.argmax(tr[:, 1] <= target), 0]) if ok else float("nan")), ok, len(tr)

    # L-BFGS in the units of MH's proposal scales (metres, radians, log-dimensions): the same knowledge
    runs = [time_to(log_energy=True, scales=layout.scales()) for _ in range(1 if quick else 5)]
    fast_runs = [r[0] for r in runs]
    fast_s, reached, n_fast = float(np.median(fast_runs)), all(r[1] for r in runs), runs[0][2]
    plain_s, plain_reached, n_plain = time_to(log_energy=False)
    t0 = time.perf_counter()
    _, tr_full = Lz.lbfgs(win, layout, theta0, cfg, max_iter=200)
    per_eval = (time.perf_counter() - t0) / max(len(tr_full), 1)
    case = f"{win.n_cars} cars, {win.n_frames} frames, {len(win.prev)} tracks; start energy {tr_mh[0, 1]:.4g}"
    rows += [
        {"metric": "mh_s_to_energy", "value": mh_s, "unit": "s", "case": f"{n_iter} MH steps; {case}",
         "energy": e_mh, "evaluations": int(n_iter + 1)},
        {"metric": "fast_s_to_energy", "value": fast_s, "unit": "s", "case": "L-BFGS (scipy L-BFGS-B) on ln E in MH's proposal units, exact gradient (kernels)",
         "reached": reached, "evaluations": n_fast, "runs_s": fast_runs, "statistic": f"median of {len(runs)} runs",
         "peer": "MH", "ratio": mh_s / fast_s if reached else None},
        {"metric": "mh_over_fast_speedup", "value": mh_s / fast_s if reached else float("nan"), "unit": "x",
         "target": ">= 50"},
        {"metric": "fast_plain_s_to_energy", "value": plain_s, "unit": "s", "case": "L-BFGS on E itself, unscaled",
         "reached": plain_reached, "evaluations": n_plain, "peer": "MH",
         "ratio": mh_s / plain_s if plain_reached else None},
        {"metric": "fast_final_energy", "value": float(tr_full[-1, 1]), "unit": "energy",
         "case": f"L-BFGS after {len(tr_full)} evaluations ({per_eval * 1e3:.0f} ms each incl. gradient)"},
    ]
    # is MH merely badly tuned? the same comparison with its proposal scales multiplied by f
    for f in (() if quick else (0.25, 0.5, 2.0)):
        _, tr_f = Lz.metropolis_hastings(win, layout, theta0, cfg, n_iter=n_iter, seed=0, scales=layout.scales() * f)
        e_f = float(tr_f[-1, 1])
        mh_f = float(tr_f[np.argmax(tr_f[:, 1] <= e_f), 0])
        runs_f = [time_to(target=e_f, log_energy=True, scales=layout.scales()) for _ in range(3)]
        fast_f = float(np.median([r[0] for r in runs_f]))
        rows.append({"metric": f"mh_over_fast_speedup_mh_scales_x{f:g}", "value": mh_f / fast_f, "unit": "x",
                     "case": f"MH proposal scales x {f}: final energy {e_f:.6g} after {mh_f:.2f} s; L-BFGS "
                             f"{fast_f:.3f} s (median of 3, {runs_f[0][2]} evaluations)",
                     "scale_factor": f, "energy": e_f, "mh_s": mh_f, "fast_s": fast_f})
    return rows
