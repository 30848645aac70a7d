"""Figures of Chapter 2 (the notebooks call these; no plotting code lives in the book)."""

from __future__ import annotations

import numpy as np

from .. import viz
from ..results import table

__all__ = ["STYLE", "draw_factor_graph", "plot_rays", "plot_energy", "plot_dd_steps", "plot_map",
           "plot_map_row", "load_maps", "accuracy_table", "tiny_example", "as_record", "energy_range", "plot_energy_gap", "bench_tables",
           "TRWS_PEERS", "plot_trws", "plot_trws_bounds", "trws_numbers", "trws_table", "glue_trws_numbers"]

#: colour / line style per algorithm key (Okabe–Ito)
STYLE = {
    "inverse": dict(color=viz.COLORS["black"], marker="*", ms=11, ls="none"),
    "mh": dict(color=viz.COLORS["sky"], ls="-"),
    "mh_heat": dict(color=viz.COLORS["blue"], ls="-"),
    "bp_sum_random": dict(color=viz.COLORS["orange"], ls="-", lw=2),
    "bp_max_random": dict(color=viz.COLORS["yellow"], ls="-"),
    "bp_sum_random_edge": dict(color=viz.COLORS["orange"], ls=":"),
    "bp_sum_flooding": dict(color=viz.COLORS["purple"], ls="--"),
    "bp_sum_sequential": dict(color=viz.COLORS["vermillion"], ls="-"),
    "bp_sum_residual": dict(color=viz.COLORS["vermillion"], ls="--"),
    "dd": dict(color=viz.COLORS["green"], ls="-", lw=2),
    "dd_polyak": dict(color=viz.COLORS["green"], ls="--"),
    "dd_ls": dict(color="#005a41", ls="-", lw=2.6),  # improved DD: a darker green, heavier
    "icm": dict(color="0.45", ls="-.", lw=1.2),
}

#: the DD runs whose dual bound is drawn (dotted, in the run's colour)
DUAL_KEYS = ("dd", "dd_polyak", "dd_ls")


def draw_factor_graph(ax_grid, ax_graph, grid, graph, poses_xy, ends_xy):
    """Fig 2.1 for a tiny example: (left) the rays over the grid, their cells shaded; (right) the
    bipartite factor graph, cells as circles, rays as squares, an edge where a ray passes a cell."""
    import matplotlib.patches as mpatches

    rows, cols = graph.shape
    counts = np.bincount(graph.cell_index, minlength=graph.n_cells).reshape(rows, cols)
    viz.show_grid(ax_grid, counts > 0, extent=graph.grid.extent, cmap="Greys", vmax=4)
    x0, x1, y0, y1 = graph.grid.extent
    r = graph.grid.resolution
    for k in range(cols + 1):
        ax_grid.axvline(x0 + k * r, color="0.7", lw=0.5)
    for k in range(rows + 1):
        ax_grid.axhline(y0 + k * r, color="0.7", lw=0.5)
    colors = [viz.COLORS[c] for c in ("blue", "orange", "green", "vermillion", "purple", "sky")]
    for f in range(graph.n_factors):
        c = colors[f % len(colors)]
        ax_grid.plot([poses_xy[f][0], ends_xy[f][0]], [poses_xy[f][1], ends_xy[f][1]], color=c, lw=2)
        if graph.hit[f]:
            ax_grid.plot(*ends_xy[f], "x", color=c, ms=9, mew=2)
        last = graph.cell_index[graph.factor_ptr[f + 1] - 1]
        i, j = divmod(int(last), cols)
        if graph.hit[f]:
            ax_grid.add_patch(mpatches.Rectangle((x0 + j * r, y0 + i * r), r, r, fill=False, ec=c, lw=2))
    used = np.flatnonzero(counts.ravel())
    for c in used:
        i, j = divmod(int(c), cols)
        ax_grid.text(x0 + (j + 0.12) * r, y0 + (i + 0.78) * r, str(c), fontsize=7, color="0.3")
    ax_grid.set_title("rays and the cells they pass")
    pos_v = {int(c): (k, 0.0) for k, c in enumerate(used)}
    pos_f = {f: ((len(used) - 1) * (f + 0.5) / graph.n_factors, 1.0) for f in range(graph.n_factors)}
    for f in range(graph.n_factors):
        for e in range(graph.factor_ptr[f], graph.factor_ptr[f + 1]):
            (a, b), (c_, d) = pos_f[f], pos_v[int(graph.cell_index[e])]
            last = e == graph.factor_ptr[f + 1] - 1 and graph.hit[f]
            ax_graph.plot([a, c_], [b, d], color=colors[f % len(colors)], lw=2.2 if last else 0.9)
    for c, (a, b) in pos_v.items():
        ax_graph.plot(a, b, "o", ms=15, mfc="white", mec="k")
        ax_graph.text(a, b, str(c), ha="center", va="center", fontsize=7)
    for f, (a, b) in pos_f.items():
        ax_graph.plot(a, b, "s", ms=15, color=colors[f % len(colors)])
        ax_graph.text(a, b + 0.09, f"$f_{f + 1}$", ha="center", fontsize=10)
    ax_graph.text(-0.6, 0.0, "cells $V$", ha="right", va="center")
    ax_graph.text(-0.6, 1.0, "rays $F$", ha="right", va="center")
    ax_graph.set_xlim(-2.5, len(used))
    ax_graph.set_ylim(-0.25, 1.25)
    ax_graph.axis("off")
    ax_graph.set_title("factor graph $G = (V, F, E)$; thick edge: hit cell")


def plot_rays(ax, problem, scan: int, every: int = 6):
    """One scan of a laser log over the true map (or the observed cells of a real log)."""
    grid = problem.truth if problem.truth is not None else None
    extent = problem.grid.extent
    if grid is not None:
        viz.show_grid(ax, grid.occupied, extent=extent)
    else:
        viz.show_grid(ax, problem.graph.observed, extent=extent, cmap="Greys", vmax=4)
    p = problem.log.poses
    ax.plot(p[:, 0], p[:, 1], color=viz.COLORS["orange"], lw=0.8)
    pose = p[scan]
    rng_ = np.minimum(problem.log.ranges[scan], problem.graph.max_range)
    ang = pose[2] + problem.log.angles
    for b in range(0, ang.size, every):
        ax.plot([pose[0], pose[0] + rng_[b] * np.cos(ang[b])], [pose[1], pose[1] + rng_[b] * np.sin(ang[b])],
                color=viz.COLORS["sky"], lw=0.5)
    ax.plot(pose[0], pose[1], "o", color=viz.COLORS["vermillion"])


def _xy(rec):
    """CPU seconds and energy; for DD the best primal energy so far (the map it returns)."""
    t = np.asarray(rec["trace"]["cpu_s"], float)
    e = np.asarray(rec["trace"].get("best_energy", rec["trace"]["energy"]), float)
    return t, e


def plot_energy(ax, records: dict, keys=None, *, dual: bool = True, title: str | None = None, min_t: float = 1e-3,
                legend: bool = True, scale: float = 1e6):
    """Fig 2.3: energy (eq 2.15, PCSM) against CPU seconds, log time axis. ``records`` maps a key to
    ``{"label", "trace": {"cpu_s", "energy", ["dual"]}}`` (what the experiment writes; a
    :class:`~navlit.mapping.result.MapResult` works through :func:`as_record`)."""
    keys = [k for k in (keys or records) if k in records]
    for k in keys:
        rec = records[k]
        t, e = _xy(rec)
        style = dict(STYLE.get(k, {}))
        style.setdefault("lw", 1.4)
        if rec.get("family") == "inverse" or k == "inverse":
            ax.plot(max(t[-1], min_t), e[-1] / scale, label=rec["label"], **style)
            continue
        ax.plot(np.maximum(t, min_t), e / scale, label=rec["label"], drawstyle="steps-post", **style)
        if dual and "dual" in rec["trace"] and k in DUAL_KEYS:
            d = np.maximum.accumulate(np.asarray(rec["trace"]["dual"], float))
            ax.plot(np.maximum(t, min_t), d / scale, color=style.get("color"), ls=":", lw=1.2,
                    label=f"{rec['label']}: dual bound" if k in ("dd", "dd_ls") else None)
    ax.set_xscale("log")
    ax.set_xlabel("CPU time (s)")
    ax.set_ylabel(f"energy ($10^{{{int(np.log10(scale))}}}$ nats)")
    if title:
        ax.set_title(title)
    if legend:
        ax.legend(fontsize=7, ncol=1)


def plot_energy_gap(ax, records: dict, keys=None, *, title: str | None = None, min_t: float = 1e-3,
                    floor: float = 1e-5, legend: bool = False):
    """Fig 2.3 zoomed in: the relative excess energy ``(E - E_best) / E_best`` (log scale) against
    CPU seconds, where ``E_best`` is the lowest energy any algorithm reached on this dataset."""
    keys = [k for k in (keys or records) if k in records]
    best = min(float(np.min(_xy(records[k])[1])) for k in keys)
    for k in keys:
        rec = records[k]
        t, e = _xy(rec)
        gap = np.maximum((e - best) / best, floor)
        style = dict(STYLE.get(k, {}))
        style.setdefault("lw", 1.4)
        if k == "inverse":
            ax.plot(max(t[-1], min_t), gap[-1], label=rec["label"], **style)
        else:
            ax.plot(np.maximum(t, min_t), gap, label=rec["label"], drawstyle="steps-post", **style)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(floor * 0.8, 1.0)
    ax.set_xlabel("CPU time (s)")
    ax.set_ylabel("$(E - E_{best}) / E_{best}$")
    if title:
        ax.set_title(title)
    if legend:
        ax.legend(fontsize=7)


def energy_range(records: dict, keys=None, top: float = 1.3):
    """y-limits (in the same units as :func:`plot_energy` with scale 1e6) from the best dual bound
    (or best energy) to ``top`` times the best energy."""
    keys = [k for k in (keys or records) if k in records]
    best = min(float(np.min(_xy(records[k])[1])) for k in keys)
    duals = [float(np.max(records[k]["trace"]["dual"])) for k in keys if "dual" in records[k]["trace"]]
    low = min([best] + duals)
    return 0.98 * low / 1e6, top * best / 1e6


def as_record(result) -> dict:
    """A :class:`MapResult` in the experiment's record format (for live runs)."""
    fam = "inverse" if result.info.get("key") == "inverse" else None
    return {"label": result.name, "family": fam, "trace": {k: np.asarray(v) for k, v in result.trace.items()}}


def plot_dd_steps(ax, runs, *, scale: float = 1e6):
    """Fig 2.2: DD primal energy (best so far, solid) and dual bound (dotted) per iteration for
    several step-size rules."""
    colors = iter([viz.COLORS[c] for c in ("sky", "green", "vermillion", "purple", "orange", "blue")])
    for run in runs:
        c = STYLE["dd_ls"]["color"] if "ICM" in run["label"] else next(colors)  # improved DD: as in Fig 2.3
        it = np.arange(1, len(run["trace"]["energy"]) + 1)
        ax.plot(it, np.asarray(run["trace"]["best_energy"]) / scale, color=c, label=run["label"])
        ax.plot(it, np.maximum.accumulate(np.asarray(run["trace"]["dual"])) / scale, color=c, ls=":")
    ax.set_xlabel("iteration")
    ax.set_ylabel(f"energy ($10^{{{int(np.log10(scale))}}}$ nats)")
    ax.legend(fontsize=7)


def load_maps(path) -> dict:
    """The experiment's ``maps_<dataset>.npz``, unpacked: ``truth``, ``observed``, ``x[key]``, ``p[key]``."""
    z = np.load(path)
    shape = tuple(int(s) for s in z["shape"])
    n = shape[0] * shape[1]

    def unpack(a):
        return np.unpackbits(a)[:n].astype(bool).reshape(shape)

    out = {"shape": shape, "extent": tuple(z["extent"]), "poses": z["poses"], "observed": unpack(z["observed"]),
           "truth": unpack(z["truth"]) if "truth" in z else None, "x": {}, "p": {}}
    for k in z.files:
        if k.startswith("x__"):
            out["x"][k[3:]] = unpack(z[k])
        elif k.startswith("p__"):
            out["p"][k[3:]] = z[k].reshape(shape) / 255.0
    return out


def plot_map(ax, image, observed, extent, title=None):
    """A map (binary or P(occupied)) with unobserved cells in mid gray."""
    viz.show_grid(ax, np.where(observed, image, 0.5), extent=extent, title=title)


def plot_map_row(axes, maps: dict, keys, labels, *, show_marginals=("mh", "mh_heat")):
    """One dataset of Fig 2.4: ground truth (or, for real data, the observed cells in light gray)
    with the trajectory, then each map. MH panels show the sample average (the thesis' "expected
    state"); the others their maps."""
    axes = list(getattr(axes, "flat", axes))
    ext = maps["extent"]
    if maps["truth"] is not None:
        viz.show_grid(axes[0], maps["truth"], extent=ext, title="ground truth")
    else:
        viz.show_grid(axes[0], maps["observed"], extent=ext, vmax=4, title="observed cells")
    axes[0].plot(maps["poses"][:, 0], maps["poses"][:, 1], color=viz.COLORS["orange"], lw=0.6)
    for ax, k in zip(axes[1:], keys):
        img = maps["p"][k] if (k in show_marginals and k in maps["p"]) else maps["x"][k]
        plot_map(ax, img, maps["observed"], ext, labels.get(k, k))
    x0, y0, x1, y1 = observed_box(maps)
    for ax in axes:
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)


def observed_box(maps: dict, margin: int = 3):
    """World (x0, y0, x1, y1) of the observed cells' bounding box, plus ``margin`` cells."""
    ii, jj = np.nonzero(maps["observed"])
    h, w = maps["shape"]
    ext = maps["extent"]
    r = (ext[1] - ext[0]) / w
    i0, i1 = max(ii.min() - margin, 0), min(ii.max() + 1 + margin, h)
    j0, j1 = max(jj.min() - margin, 0), min(jj.max() + 1 + margin, w)
    return ext[0] + j0 * r, ext[2] + i0 * r, ext[0] + j1 * r, ext[2] + i1 * r


def accuracy_table(summary: dict, dataset: str, keys, labels) -> str:
    """Markdown table of accuracy, precision, recall, F1 (occupied class) and AUC per algorithm on
    one simulated dataset."""
    metrics = ("accuracy", "precision", "recall", "f1", "auc")
    rows = []
    for k in keys:
        sc = summary["datasets"][dataset]["scores"].get(k)
        if sc is None:
            continue
        rows.append([labels.get(k, k)] + ["–" if sc.get(m) is None else f"{sc[m]:.3f}" for m in metrics])
    return table(rows, ["algorithm", "accuracy", "precision", "recall", "F1", "AUC"])


def tiny_example():
    """A 5 x 7 grid of 1 m cells and four rays from two poses (Fig 2.1's example):
    returns ``(graph, starts, ends)``."""
    from ..datasets import LaserLog
    from .graph import ray_factor_graph
    from .worlds import GridSpec

    grid = GridSpec((5, 7), 1.0, (0.0, 0.0))
    poses = np.array([[0.5, 0.6, 0.35], [3.4, 0.5, 1.45]])
    angles = np.array([-0.25, 0.3])
    ranges = np.array([[5.2, 4.4], [4.1, 8.0]])  # the last one reads max range (no hit within 4.5 m)
    log = LaserLog(poses=poses, ranges=ranges, angles=angles, max_range=8.0)
    g = ray_factor_graph(log, grid, max_range=4.5)
    starts = np.repeat(poses[:, :2], 2, axis=0)
    ang = (poses[:, 2:3] + angles[None]).ravel()
    length = np.minimum(ranges.ravel(), 4.5)
    ends = starts + length[:, None] * np.c_[np.cos(ang), np.sin(ang)]
    return g, starts, ends


def bench_tables(bench: dict, labels: dict) -> tuple[str, str]:
    """Two markdown tables from ``bench.json``: the scalar metrics (value, unit, note), and per
    algorithm the CPU seconds to reach MH-with-heat-map's 100-CPU-s energy and its best energy."""
    scalars, reach, best = [], {}, {}
    for r in bench["rows"]:
        v = r["value"]
        if isinstance(v, dict):
            if r["metric"] == "cpu_s_to_mh_final_energy":
                reach, reach_note = v, r.get("note", "")
            elif r["metric"] == "best_energy":
                best = v
            continue
        val = "null" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))
        load = f" (load {r['load_avg']:.1f})" if r.get("load_avg") is not None else ""
        scalars.append([f"`{r['metric']}`", val, r["unit"], r.get("note", "") + load])
    t1 = table(scalars, ["metric", "value", "unit", "how"])
    rows_by = {r["metric"]: r for r in bench["rows"]}
    spread = rows_by.get("cpu_s_to_mh_final_energy", {}).get("spread") or {}
    speedup = rows_by.get("speedup_over_mh_heat", {}).get("value") or {}

    def rng(k):
        return f"{spread[k][0]:.3g}–{spread[k][1]:.3g}" if spread.get(k) else ""

    rows = [[labels.get(k, k), "never" if s is None else f"{s:.3g}", rng(k),
             "" if speedup.get(k) is None else f"{speedup[k]:.0f}", f"{best.get(k, float('nan')) / 1e6:.3f}"]
            for k, s in reach.items()]
    t2 = table(rows, ["algorithm", "CPU-s to reach the target (median)", "min–max", "speed-up over MH + heat map",
                      "best energy (1e6)"])
    return t1, t2

# --- book/mapping/experiments: the figure, table and quoted numbers built from the full run ---

__all__ += ["map_figure", "energy_table", "best_bp_energy", "dd_ls_lowest", "glue_energy_numbers",
            "glue_accuracy_numbers", "glue_bench_numbers"]


def map_figure(maps: dict, keys, labels: dict):
    """One dataset's row of Fig 2.4 as a 2 x 3 figure sized to the observed cells; returns it.

    Parameters
    ----------
    maps : the output of :func:`load_maps`
    keys : the five algorithm keys after the ground-truth panel (``suite.FIG_2_4``)
    labels : algorithm key -> legend label

    Used in the book's Chapter 2 experiments page (Fig 2.4).
    """
    import matplotlib.pyplot as plt

    x0, y0, x1, y1 = observed_box(maps)
    height = 12 * 2 * (y1 - y0) / (3 * (x1 - x0)) + 0.9
    fig, axes = plt.subplots(2, 3, figsize=(12, height))
    plot_map_row(axes, maps, keys, labels)
    viz.label_panels(axes)
    return fig


def best_bp_energy(algorithms: dict) -> float:
    """Lowest energy of any BP run on the PCSM among one dataset's ``algorithms`` records."""
    return min(v["best_energy"] for k, v in algorithms.items()
               if k.startswith("bp_") and v["model"] == "pcsm")


def dd_ls_lowest(algorithms: dict) -> bool:
    """True when improved DD (``dd_ls``) has the lowest PCSM energy of all ``algorithms``."""
    pcsm = [v["best_energy"] for v in algorithms.values() if v["model"] == "pcsm"]
    return algorithms["dd_ls"]["best_energy"] <= min(pcsm)


def energy_table(traces: dict, labels: dict, titles: dict, keys) -> str:
    """Markdown table beside Fig 2.3: per algorithm and dataset, the lowest energy (1e6 nats)
    and the CPU seconds to reach MH-with-heat-map's final energy ("never": not in budget)."""
    rows = []
    for k in keys:
        row = [labels[k]]
        for t in traces.values():
            rec = t["algorithms"].get(k)
            r = t["cpu_s_to_mh_heat_final_energy"].get(k)
            row += [f"{rec['best_energy'] / 1e6:.3f}" if rec else "–",
                    "never" if r is None else f"{r:.3g}"]
        rows.append(row)
    header = ["algorithm"] + [f"{titles[d]}: {c}" for d in traces
                              for c in ("best E", "CPU-s to MH+heat")]
    return table(rows, header)


def glue_energy_numbers(traces: dict, titles: dict) -> None:
    """Glue the numbers the experiments page quotes about Fig 2.3 (``map_<dataset>_...``)."""
    glue = viz.glue
    reach = {d: t["cpu_s_to_mh_heat_final_energy"] for d, t in traces.items()}
    for d, t in traces.items():
        a = t["algorithms"]
        dual = max(max(a["dd"]["trace"]["dual"]), max(a["dd_polyak"]["trace"]["dual"]))
        glue(f"map_{d}_mh_heat", f"{a['mh_heat']['final_energy'] / 1e6:.3f}")
        glue(f"map_{d}_seq_reach", f"{reach[d]['bp_sum_sequential']:.2f}")
        glue(f"map_{d}_best_bp", f"{best_bp_energy(a) / 1e6:.3f}")
        best_dd = min(a["dd"]["best_energy"], a["dd_polyak"]["best_energy"])
        glue(f"map_{d}_best_dd", f"{best_dd / 1e6:.3f}")
        glue(f"map_{d}_dual", f"{dual / 1e6:.1f}")
        ddls = reach[d]["dd_ls"]
        glue(f"map_{d}_ddls_reach", "never" if ddls is None else f"{ddls:.2f}")
        glue(f"map_{d}_best_ddls", f"{a['dd_ls']['best_energy'] / 1e6:.3f}")
    cave = traces["cave"]["algorithms"]
    glue("map_cave_bp_random", f"{cave['bp_sum_random']['best_energy'] / 1e6:.2f}")
    glue("map_cave_mh_heat2", f"{cave['mh_heat']['final_energy'] / 1e6:.2f}")
    # speed-ups over MH's *own* time to its final energy (from its trace), not over its budget
    from .protocols import reach_times

    r = {d: reach_times(t["algorithms"]) for d, t in traces.items()}
    speedup = [r[d]["speedup"]["bp_sum_sequential"] for d in traces]
    glue("map_speedup_lo", f"{min(speedup):.0f}")
    glue("map_speedup_hi", f"{max(speedup):.0f}")
    for d, t in traces.items():
        glue(f"map_{d}_mh_own", f"{r[d]['reach']['mh_heat']:.1f}")
    # MH still descending when its budget ran out: its time to its final energy is its budget, and
    # the speed-up a lower bound
    still = [titles[d] for d, t in traces.items()
             if r[d]["reach"]["mh_heat"] >= 0.99 * t["algorithms"]["mh_heat"]["cpu_s"]]
    glue("map_mh_still", " and ".join(still) if still else "none of the datasets")
    algs = [t["algorithms"] for t in traces.values()]
    mh_gap = [100 * (a["mh"]["best_energy"] / best_bp_energy(a) - 1) for a in algs]
    glue("map_mh_gap", f"{max(mh_gap):.1f}%")
    dual_gap = [100 * (1 - max(a["dd"]["trace"]["dual"]) / best_bp_energy(a)) for a in algs]
    glue("map_dual_gap_lo", f"{min(dual_gap):.0f}")
    glue("map_dual_gap_hi", f"{max(dual_gap):.0f}%")
    glue("map_dd_iters", f"{min(a['dd']['info']['iterations'] for a in algs)}")
    won = [titles[d] for d, t in traces.items() if dd_ls_lowest(t["algorithms"])]
    glue("map_ddls_lowest", "on " + " and ".join(won) if won else "on none of the datasets")


def glue_accuracy_numbers(summary: dict, dataset: str = "cave") -> None:
    """Glue F1, recall and precision of the inverse model, MH, BP and DD on ``dataset``."""
    scores = summary["datasets"][dataset]["scores"]
    for k, name in (("inverse", "inv"), ("mh", "mh"), ("bp_sum_random", "bp"), ("dd", "dd")):
        viz.glue(f"map_f1_{name}", f"{scores[k]['f1']:.3f}")
        viz.glue(f"map_recall_{name}", f"{scores[k]['recall']:.3f}")
        viz.glue(f"map_prec_{name}", f"{scores[k]['precision']:.3f}")


def glue_bench_numbers(bench: dict, provenance: dict, labels: dict) -> None:
    """Glue the benchmark numbers the experiments page quotes (``map_b_...``), and whether
    each meets its target (10 M rays/s, 10x PGMax, BP and improved DD under 4 CPU-s)."""
    glue = viz.glue
    b = {r["metric"]: r["value"] for r in bench["rows"]}
    notes = {r["metric"]: r for r in bench["rows"]}

    def meets(ok):
        return "meets" if ok else "misses"

    omp = b["raycast_rays_per_s_omp_layer"]
    glue("map_b_ray", f"{b['raycast_rays_per_cpu_s'] / 1e6:.1f}")
    glue("map_b_ray_wall", f"{b['raycast_rays_per_s'] / 1e6:.1f}")
    glue("map_b_ray_best", f"{max(notes['raycast_rays_per_s']['samples']) / 1e6:.1f}")
    glue("map_b_ray_meets", meets(b["raycast_rays_per_s"] >= 10e6))
    glue("map_b_ray_omp", "–" if omp is None else f"{omp / 1e6:.1f}")
    glue("map_b_ray_plain", f"{b['raycast_plain_loop_rays_per_cpu_s'] / 1e6:.1f}")
    glue("map_b_bp", f"{b['bp_edge_updates_per_s'] / 1e6:.0f}")
    glue("map_b_bp_sub", f"{b['navlit_edge_updates_per_s_on_pgmax_graph'] / 1e6:.0f}")
    check = notes.get("pgmax_marginal_agreement", {}).get("check") or {}
    agree = b.get("pgmax_marginal_agreement")
    glue("map_b_pg_agree", "–" if agree is None else f"{agree:.1%}")
    glue("map_b_pg_tol", f"{check.get('tol', 0.05):g}")
    glue("map_b_pg_share", f"{check.get('min_share', 0.98):.0%}")
    glue("map_b_pg_status", "the bench compares the two" if check.get("ok")
         else "the bench refuses to compare them (" + notes.get("pgmax_marginal_agreement", {}).get(
             "note", "measured before the agreement check") + ")")

    def num(v, fmt):
        return "refused" if v is None else format(v, fmt)

    glue("map_b_pg", num(b["pgmax_edge_updates_per_s"] and b["pgmax_edge_updates_per_s"] / 1e6, ".2f"))
    glue("map_b_ratio", num(b["bp_speedup_over_pgmax"], ".0f"))
    ratio_samples = notes["bp_speedup_over_pgmax"]["samples"]
    glue("map_b_ratio_worst", "–" if not ratio_samples else f"{min(ratio_samples):.0f}")
    glue("map_b_ratio_meets", meets(b["bp_speedup_over_pgmax"] is not None and b["bp_speedup_over_pgmax"] >= 10))
    glue("map_b_ratio_wall", num(b["bp_speedup_over_pgmax_wall"], ".0f"))
    glue("map_b_ratio_wall1", num(b["bp_speedup_over_pgmax_wall_1_thread"], ".0f"))
    glue("map_b_load", f"{provenance['machine']['load_avg_1m']:.1f}")
    reach = b["cpu_s_to_mh_final_energy"]
    bp_keys = [k for k in reach if k.startswith("bp_") and reach[k] is not None]
    fastest_bp = min(bp_keys, key=lambda k: reach[k])
    glue("map_b_bp_fastest", labels[fastest_bp])
    glue("map_b_bp_reach", f"{reach[fastest_bp]:.2f}")
    glue("map_b_ddls_reach", "never" if reach["dd_ls"] is None else f"{reach['dd_ls']:.2f}")
    glue("map_b_dd_reach", "does not reach it" if reach["dd"] is None
         else f"reaches it after {reach['dd']:.2f} CPU-s")
    glue("map_b_mh_target", f"{b['best_energy']['mh_heat'] / 1e6:.3f}")
    glue("map_b_mh_own", f"{reach['mh_heat']:.1f}")
    sp = b.get("speedup_over_mh_heat") or {}
    glue("map_b_bp_speedup", "–" if sp.get(fastest_bp) is None else f"{sp[fastest_bp]:.0f}")
    glue("map_b_repeats", str(len(notes["cpu_s_to_mh_final_energy"].get("samples", {}).get("mh_heat", [0]))))
    ok = reach[fastest_bp] <= 4 and reach["dd_ls"] is not None and reach["dd_ls"] <= 4
    glue("map_b_reach_meets", "meet" if ok else "miss")
    glue("map_b_never", ", ".join(labels[k] for k, v in reach.items()
                                  if v is None and k not in ("dd", "inverse")))


# ----------------------------------------------------------------------------- §2.8: TRW-S
#: the committed Fig 2.3 runs drawn beside TRW-S
TRWS_PEERS = ("mh_heat", "bp_sum_random", "bp_sum_sequential", "dd", "dd_ls")


def plot_trws(ax, records: dict, trws_rec: dict, *, title: str | None = None, legend: bool = True,
              scale: float = 1e6, min_t: float = 1e-3):
    """Energy (eq 2.15, PCSM) against CPU seconds: TRW-S + ICM (its maps' energies, best so far),
    its rounded beliefs (best so far) and its dual bound, beside the committed Fig 2.3 runs
    ``records`` of MH + heat map, BP and DD (DD's bounds dotted)."""
    plot_energy(ax, records, keys=TRWS_PEERS, title=title, legend=False, scale=scale, min_t=min_t)
    tr = trws_rec["trace"]
    t = np.maximum(np.asarray(tr["cpu_s"], float), min_t)
    k = viz.COLORS["black"]
    ax.plot(t, np.asarray(tr["best_energy"]) / scale, color=k, lw=2.2, drawstyle="steps-post",
            label=trws_rec["label"])
    ax.plot(t, np.minimum.accumulate(np.asarray(tr["rounded_energy"], float)) / scale, color=k, lw=1.0,
            ls="--", drawstyle="steps-post", label="TRW-S, rounded beliefs")
    ax.plot(t, np.maximum.accumulate(np.asarray(tr["dual"], float)) / scale, color=k, lw=1.4, ls=":",
            label="TRW-S: dual bound")
    lo = min(max(tr["dual"]), *(max(records[d]["trace"]["dual"]) for d in ("dd", "dd_ls") if d in records))
    hi = records["mh_heat"]["final_energy"]
    ax.set_ylim(0.97 * lo / scale, 1.12 * hi / scale)
    if legend:
        ax.legend(fontsize=7, ncol=1)


def plot_trws_bounds(ax, records: dict, trws_rec: dict, *, legend: bool = True, scale: float = 1e6,
                     min_t: float = 1e-3):
    """The dual bounds (best so far) of TRW-S and of the committed DD runs against CPU seconds, under
    the lowest energy any of them or MH, BP, DD found (grey line): the gap each bound leaves."""
    best = min([trws_rec["best_energy"]] + [records[k]["best_energy"] for k in TRWS_PEERS if k in records])
    runs = [(trws_rec["trace"], "TRW-S", dict(color=viz.COLORS["black"], lw=2.0))]
    runs += [(records[k]["trace"], records[k]["label"], dict(color=STYLE[k]["color"], ls=STYLE[k]["ls"], lw=1.4))
             for k in ("dd", "dd_polyak", "dd_ls") if k in records]
    for tr, label, style in runs:
        t = np.maximum(np.asarray(tr["cpu_s"], float), min_t)
        ax.plot(t, np.maximum.accumulate(np.asarray(tr["dual"], float)) / scale, label=f"{label}: dual bound",
                **style)
    ax.axhline(best / scale, color="0.5", lw=1.0, ls="--", label="lowest energy found")
    ax.set_xscale("log")
    ax.set_xlabel("CPU time (s)")
    ax.set_ylabel(f"dual bound ($10^{{{int(np.log10(scale))}}}$ nats)")
    if legend:
        ax.legend(fontsize=7)


def trws_numbers(traces: dict, trws_recs: dict) -> dict:
    """Per data set, the numbers the TRW-S section quotes, from the committed traces and
    ``traces_trws_<dataset>.json`` records: MH + heat map's final energy, the best BP energy,
    each method's CPU seconds to MH's energy, the bounds of TRW-S and DD, TRW-S's gap."""
    out = {}
    for d, rec in trws_recs.items():
        a = traces[d]["algorithms"]
        c = rec["comparison"]
        reach = c["cpu_s_to_mh_heat_final_energy"]
        dd_dual = c["dd_best_dual"]
        out[d] = {"mh_heat": c["mh_heat_final_energy"], "best_bp": best_bp_energy(a),
                  "best_any": min(v["best_energy"] for v in a.values() if v.get("model", "pcsm") == "pcsm"),
                  "trws_best": rec["best_energy"], "trws_rounded_best": rec["best_rounded_energy"],
                  "trws_dual": rec["best_dual"], "dd_dual": dd_dual, "gap": rec["relative_gap"],
                  "reach_trws": reach["trws_icm"], "reach_rounded": reach["trws_rounded"],
                  "reach_bp_seq_committed": reach.get("bp_sum_sequential"), "reach_mh_own": reach.get("mh_heat"),
                  "passes": rec["passes"], "cpu_s": rec["cpu_s"], "cpu_s_per_pass": rec["cpu_s_per_pass"],
                  "cpu_s_to_dd_dual": c["cpu_s_to_dd_best_dual"], "first_pass_cpu_s": rec["trace"]["cpu_s"][0]}
        here = c.get("same_machine", {})  # sequential BP and ICM rerun beside TRW-S (same machine)
        out[d]["reach_bp_seq"] = here.get("bp_sum_sequential", {}).get("cpu_s_to_target", reach.get("bp_sum_sequential"))
        out[d]["reach_icm"] = here.get("icm", {}).get("cpu_s_to_target", reach.get("icm"))
        out[d]["icm_best"] = here.get("icm", {}).get("best_energy", a.get("icm", {}).get("best_energy"))
    return out


def trws_table(traces: dict, trws_recs: dict, titles: dict) -> str:
    """Markdown table of the TRW-S section: energies in 1e6 nats, CPU seconds to MH + heat map's
    final energy ("never": not within the budget), bounds, TRW-S's gap."""
    n = trws_numbers(traces, trws_recs)

    def s(v, fmt):
        return "never" if v is None else format(v, fmt)

    rows = [[titles[d], f"{v['mh_heat'] / 1e6:.3f}", f"{v['best_bp'] / 1e6:.3f}", s(v["reach_bp_seq"], ".2f"),
             s(v["reach_icm"], ".2f"),
             f"{v['trws_best'] / 1e6:.3f}", s(v["reach_trws"], ".2f"), f"{v['trws_rounded_best'] / 1e6:.3f}",
             s(v["reach_rounded"], ".2f"), f"{v['trws_dual'] / 1e6:.2f}", f"{v['dd_dual'] / 1e6:.2f}",
             f"{100 * v['gap']:.1f}%", f"{v['passes']} / {v['cpu_s']:.0f}"] for d, v in n.items()]
    header = ["data set", "MH+heat E", "best BP E", "BP seq. CPU-s to MH", "ICM CPU-s to MH", "TRW-S+ICM E",
              "CPU-s to MH",
              "TRW-S rounded E", "CPU-s to MH", "TRW-S bound", "DD bound", "TRW-S gap", "passes / CPU-s"]
    return table(rows, header)


def glue_trws_numbers(traces: dict, trws_recs: dict, titles: dict, provenances: tuple | None = None) -> None:
    """Glue the TRW-S section's numbers (``map_trws_...``); ``provenances``: the provenance
    records of one committed traces file and one TRW-S file (their machines are named)."""
    glue = viz.glue
    n = trws_numbers(traces, trws_recs)
    if provenances is not None:
        glue("map_committed_machine", provenances[0]["machine"]["cpu"])
        glue("map_trws_machine", provenances[1]["machine"]["cpu"])
        glue("map_trws_load", f"{np.median([r['load_avg_1m'] for r in trws_recs.values()]):.0f}")

    def names(pred):
        got = [titles[d] for d, v in n.items() if pred(v)]
        if not got:
            return "none of the data sets"
        return got[0] if len(got) == 1 else ", ".join(got[:-1]) + " and " + got[-1]

    glue("map_trws_reached", names(lambda v: v["reach_trws"] is not None))
    glue("map_trws_rounded_reached", names(lambda v: v["reach_rounded"] is not None))
    glue("map_trws_below_bp", names(lambda v: v["trws_best"] < v["best_bp"]))
    glue("map_trws_lowest", names(lambda v: v["trws_best"] < v["best_any"]))
    glue("map_trws_bound_above_dd", names(lambda v: v["trws_dual"] > v["dd_dual"]))
    reach = [v["reach_trws"] for v in n.values() if v["reach_trws"] is not None]
    glue("map_trws_reach_lo", f"{min(reach):.1f}" if reach else "–")
    glue("map_trws_reach_hi", f"{max(reach):.1f}" if reach else "–")
    icm = [v["reach_icm"] for v in n.values()]
    glue("map_trws_icm_never", names(lambda v: v["reach_icm"] is None))
    glue("map_trws_icm_reach_lo", f"{min(r for r in icm if r is not None):.2f}" if any(icm) else "–")
    glue("map_trws_icm_reach_hi", f"{max(r for r in icm if r is not None):.2f}" if any(icm) else "–")
    bps = [v["reach_bp_seq"] for v in n.values() if v["reach_bp_seq"] is not None]
    glue("map_trws_bp_reach_lo", f"{min(bps):.2f}" if bps else "–")
    glue("map_trws_bp_reach_hi", f"{max(bps):.2f}" if bps else "–")
    slower = [v["reach_trws"] / v["reach_bp_seq"] for v in n.values()
              if v["reach_trws"] is not None and v["reach_bp_seq"]]
    glue("map_trws_slower_lo", f"{min(slower):.0f}" if slower else "–")
    glue("map_trws_slower_hi", f"{max(slower):.0f}" if slower else "–")
    gaps = [100 * v["gap"] for v in n.values()]
    glue("map_trws_gap_lo", f"{min(gaps):.1f}")
    glue("map_trws_gap_hi", f"{max(gaps):.1f}%")
    glue("map_trws_passes_lo", f"{min(v['passes'] for v in n.values())}")
    glue("map_trws_passes_hi", f"{max(v['passes'] for v in n.values())}")
    glue("map_trws_pass_cpu_lo", f"{min(v['cpu_s_per_pass'] for v in n.values()):.1f}")
    glue("map_trws_pass_cpu_hi", f"{max(v['cpu_s_per_pass'] for v in n.values()):.1f}")
    glue("map_trws_budget", f"{max(r['budget_cpu_s'] for r in trws_recs.values()):.0f}")
    probs = [traces[d]["problem"] for d in trws_recs]
    glue("map_trws_ray_cells_lo", f"{min(p['edges'] / p['rays'] for p in probs):.0f}")
    glue("map_trws_ray_cells_hi", f"{max(p['edges'] / p['rays'] for p in probs):.0f}")
    glue("map_trws_degree_lo", f"{min(p['edges'] / p['observed_cells'] for p in probs):.0f}")
    glue("map_trws_degree_hi", f"{max(p['edges'] / p['observed_cells'] for p in probs):.0f}")
    glue("map_trws_dd_cpu", f"{max(traces[d]['algorithms']['dd']['cpu_s'] for d in trws_recs):.0f}")
    rise = [100 * (r["trace"]["dual"][-1] - r["trace"]["dual"][-6]) / abs(r["trace"]["dual"][-1])
            for r in trws_recs.values() if len(r["trace"]["dual"]) > 5]
    glue("map_trws_last_rise_lo", f"{min(rise):.1f}" if rise else "–")
    glue("map_trws_last_rise_hi", f"{max(rise):.1f}%" if rise else "–")
    first = [v["reach_trws"] <= v["first_pass_cpu_s"] for v in n.values() if v["reach_trws"] is not None]
    glue("map_trws_first_pass", "within its first pass" if first and all(first) else "after a few passes")
    for d, v in n.items():
        glue(f"map_trws_{d}_best", f"{v['trws_best'] / 1e6:.3f}")
        glue(f"map_trws_{d}_icm_best", "–" if v["icm_best"] is None else f"{v['icm_best'] / 1e6:.3f}")
        glue(f"map_trws_{d}_dual", f"{v['trws_dual'] / 1e6:.1f}")
        glue(f"map_trws_{d}_dd_dual", f"{v['dd_dual'] / 1e6:.1f}")
        glue(f"map_trws_{d}_gap", f"{100 * v['gap']:.1f}%")
        glue(f"map_trws_{d}_reach", "never" if v["reach_trws"] is None else f"{v['reach_trws']:.1f}")
        dd = v["cpu_s_to_dd_dual"]
        glue(f"map_trws_{d}_to_dd_dual", "not within its budget" if dd is None else f"after {dd:.0f} CPU-s")
