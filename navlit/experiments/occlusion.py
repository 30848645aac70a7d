"""Chapter 4: association (Table 4.2, Fig 4.5) and 3D localization (Table 4.3) on synthetic road scenes.

The protocols are in :mod:`navlit.occlusion.protocols`.

KITTI raw is not available here, so every number comes from seeded synthetic KITTI-like sequences
(``navlit.occlusion.scenes``; the test set is ``test_set_seeds(35)``, as many sequences as the
thesis). Per sequence:

* **association** — every ``--pair-step``-th frame pair: our model (eq 4.13 with the approximate
  transmission eq 4.8, and for comparison the exact eq 4.7 and none), the BBox heuristic, spectral
  clustering of trajectories (in the role of BM), multi-frame sequential RANSAC of rigid motions
  (in the role of RAS; :mod:`navlit.occlusion.association_ransac`) and the earlier two-frame
  version, opaque cuboids with the given parameters, and the true shapes' z-buffer (oracle).
  Errors are the fractions of foreground points (points on the given cars) wrongly associated,
  pooled per sequence, on the four subsets of Table 4.2. ``--given`` picks the errors of the given
  cars (:data:`navlit.occlusion.protocols.GIVEN_NOISE`): ``navlit`` (small) writes
  ``association.json``, ``detector`` (the thesis' detector error, Table 4.3) writes
  ``association_detector.json``; ``both`` (default) writes both;
* **localization** — one window of ``--window`` frames: the point-cloud cuboid fit, the
  initialisation, and L-BFGS (``--max-iter`` iterations) on the four energy combinations of Table
  4.3; Metropolis–Hastings too on the first ``--mh-windows`` windows. Errors per car (translation, dimensions, metres).

Writes ``association.json``, ``association_detector.json`` and ``localization.json``. Each sequence is checkpointed under
``_build/checkpoints/occlusion/``: a killed run restarted with the same command continues;
records written by another version of the code are refused unless ``--reuse-stale`` (the
provenance records how many records were resumed, and from which code version).
"""

from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from ..occlusion import scenes as S
from ..occlusion.localization import EnergyConfig
from ..occlusion.association_ransac import RAS_DEFAULTS
from ..occlusion.protocols import (ASSOC_METHODS, GIVEN_NOISE, THESIS_GIVEN_ERROR, LBFGS_OPTIONS, given_errors, LOC_METHODS, SUBSETS,  # noqa: F401
                                   associate_pair, association_sequence, checkpoint, localization_sequence,
                                   subset_masks, summarise_association, summarise_localization)
from ..results import provenance, write_result


def add_arguments(p) -> None:
    p.add_argument("--sequences", type=int, default=None, help="test sequences (default 35 with --full, else 3)")
    p.add_argument("--frames", type=int, default=12, help="frames per sequence (default 12)")
    p.add_argument("--pair-step", type=int, default=None, help="use every k-th frame pair (default 2 full, 5 else)")
    p.add_argument("--window", type=int, default=5, help="frames per localization window (default 5)")
    p.add_argument("--mh-windows", type=int, default=None, help="windows also solved by MH (default 3 full, 0 else)")
    p.add_argument("--mh-iter", type=int, default=1000, help="MH iterations per window (default 1000)")
    p.add_argument("--max-iter", type=int, default=60, help="L-BFGS iterations per window (default 60)")
    p.add_argument("--part", choices=("all", "association", "localization"), default="all",
                   help="which part to run (default all)")
    p.add_argument("--given", choices=("both", *GIVEN_NOISE), default="both",
                   help="errors of the given cars for the association: navlit (association.json), detector "
                        "(the thesis' detector error, association_detector.json) or both (default)")


def run(args) -> None:
    import torch

    torch.set_num_threads(1)
    n_seq = args.sequences or (35 if args.full else 3)
    args.pair_step = args.pair_step or (2 if args.full else 5)
    args.mh_windows = args.mh_windows if args.mh_windows is not None else (3 if args.full else 0)
    seeds = S.test_set_seeds(n_seq, base=4000 + args.seed)  # --seed 0: the test set
    settings = {k: getattr(args, k) for k in ("frames", "pair_step", "window", "mh_windows", "mh_iter", "max_iter")}
    ck_loc = checkpoint(settings, "localization", reuse_stale=args.reuse_stale)
    common = {"sequences": n_seq, "frames": args.frames, "synthetic": True,
              "note": "synthetic KITTI-like sequences from navlit.occlusion.scenes; KITTI raw is not used"}
    givens = tuple(GIVEN_NOISE) if args.given == "both" else (args.given,)
    for given in (givens if args.part in ("all", "association") else ()):
        ck = checkpoint({**settings, "given": given}, reuse_stale=args.reuse_stale)
        t0, c0 = time.perf_counter(), time.process_time()
        per_seq = [ck.cached(f"assoc_{s}", lambda s=s: association_sequence(s, args.frames, args.pair_step,
                                                                             given=given))
                   for s in tqdm(seeds, desc=f"association ({given})")]
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        data = {**common, "pair_step": args.pair_step, "subsets": SUBSETS, "methods": ASSOC_METHODS,
                "given": given, "given_noise": GIVEN_NOISE[given], "ras": RAS_DEFAULTS,
                "given_error_test": given_errors(seeds, given, args.frames, args.pair_step),
                "thesis_given_error": THESIS_GIVEN_ERROR,
                "table": summarise_association(per_seq), "per_sequence": per_seq}
        name = "association.json" if given == "navlit" else f"association_{given}.json"
        path = write_result(args.out / name, data,
                            provenance(wall_time_s=wall, cpu_time_s=cpu, seeds=seeds, checkpoints=ck.summary()))
        for m in ASSOC_METHODS:
            print(f"{m:16s}", "  ".join(f"{s}: {100 * (np.nan if data['table'][m]['hard'][s] is None else data['table'][m]['hard'][s]):5.1f}" for s in SUBSETS))
        print(f"wrote {path} ({wall:.0f} s)")
    if args.part in ("all", "localization"):
        t0 = time.perf_counter()
        per_seq = [ck_loc.cached(f"loc_{s}",
                                 lambda s=s, k=k: localization_sequence(s, args.frames, args.window,
                                                                        args.mh_iter if k < args.mh_windows else 0,
                                                                        max_iter=args.max_iter))
                   for k, s in enumerate(tqdm(seeds, desc="localization"))]
        wall = time.perf_counter() - t0
        data = {**common, "window": args.window, "methods": LOC_METHODS, "energy": EnergyConfig().__dict__,
                "lbfgs": {**LBFGS_OPTIONS, "max_iter": args.max_iter},
                "table": summarise_localization(per_seq), "per_sequence": [r for r in per_seq if r is not None]}
        path = write_result(args.out / "localization.json", data,
                            provenance(wall_time_s=wall, seeds=seeds, checkpoints=ck_loc.summary()))
        for m, v in data["table"].items():
            if not m.startswith("_"):
                print(f"{m:28s} t {v['t']:.2f} m  dim {v['dim']:.2f} m")
        print(f"wrote {path} ({wall:.0f} s)")
