"""Figures of Chapter 6: learning curves (Fig 6.2–6.5 counterparts) and the tabular world."""

from __future__ import annotations

import numpy as np

from .. import viz
from ..results import Table, table

__all__ = ["METHOD_STYLE", "curves", "plot_curves", "fetch_figure", "first_epoch_reaching", "summary_rows",
           "plot_values", "plot_tabular_progress", "reward_count_table", "plot_relabelling"]

#: the thesis' colours: ours red, HER blue, FWRL green
METHOD_STYLE = {
    "ours": dict(color=viz.COLORS["vermillion"], label="ours (path reward + step loss)"),
    "her": dict(color=viz.COLORS["blue"], label="HER"),
    "fwrl": dict(color=viz.COLORS["green"], label="FWRL"),
    "ours-nostep": dict(color=viz.COLORS["orange"], label="ours without step loss"),
    "ours-goalrew": dict(color=viz.COLORS["purple"], label="ours + goal reward"),
}


def curves(result: dict, metric: str, x: str = "epoch"):
    """Per-epoch ``(x_mean, mean, lo, hi, n_seeds)`` of ``metric`` over the seeds of one results
    file, up to the last epoch that some seed reached (``lo``/``hi``: min and max over seeds)."""
    runs = [r["history"] for r in result["runs"] if r["history"]]
    if not runs:
        raise ValueError("the result holds no finished epoch")
    n = max(len(h) for h in runs)
    xs, m, lo, hi, k = (np.full(n, np.nan) for _ in range(5))
    for e in range(n):
        vals = [h[e][metric] for h in runs if len(h) > e]
        xv = [h[e][x] for h in runs if len(h) > e]
        xs[e], m[e], lo[e], hi[e], k[e] = np.mean(xv), np.mean(vals), np.min(vals), np.max(vals), len(vals)
    return xs, m, lo, hi, k


def plot_curves(ax, results: dict, metric: str, x: str = "epoch", *, styles=None, label_suffix=""):
    """Mean over seeds (line) and min–max band for each ``{method: result}``. Where seeds ran
    different numbers of epochs, the line is solid while every seed contributes and dotted
    beyond (fewer seeds), so a jump in the mean there is not read as learning."""
    styles = styles or METHOD_STYLE
    for key, res in results.items():
        st = dict(styles.get(key, {}))
        xs, m, lo, hi, k = curves(res, metric, x)
        n_seeds = int(k.max())
        st["label"] = f"{st.get('label', key)}{label_suffix} ({n_seeds} seed{'s' if n_seeds > 1 else ''})"
        full = int(np.sum(k == n_seeds))  # k is non-increasing: seeds only drop out at the end
        ax.plot(xs[:full], m[:full], **st)
        if full < len(xs):
            rest = {**st, "ls": ":", "label": None}
            ax.plot(xs[full - 1:], m[full - 1:], **rest)
        if n_seeds > 1:
            ax.fill_between(xs, lo, hi, color=st.get("color"), alpha=0.2, lw=0)
    ax.set_xlabel({"epoch": "epoch", "reward_computations": "reward computations (counted)",
                   "thesis_formula": "reward computations (one minibatch per cycle)"}[x])
    ax.set_ylabel({"success_rate": "success rate", "distance": "distance to goal (m)"}[metric])
    if x != "epoch":
        ax.set_xscale("log")


def fetch_figure(results_by_task: dict, *, x_counts: str = "reward_computations"):
    """Fig 6.2 panels for each task, as a 2 × 2 block: success (top) and distance to the goal
    (bottom) against epochs (left) and reward computations (right); tasks stacked."""
    import matplotlib.pyplot as plt

    n = len(results_by_task)
    fig, axes = plt.subplots(2 * n, 2, figsize=(10, 6.0 * n), squeeze=False)
    for k, (task, results) in enumerate(results_by_task.items()):
        block = axes[2 * k: 2 * k + 2]
        for ax, (metric, x) in zip(block.flat, [("success_rate", "epoch"), ("success_rate", x_counts),
                                                ("distance", "epoch"), ("distance", x_counts)]):
            plot_curves(ax, results, metric, x)
            ax.set_title(task)
            if metric == "success_rate":
                ax.set_ylim(-0.02, 1.02)
            else:
                ax.set_yscale("log")
        block[0, 0].legend(loc="lower right")
    viz.label_panels(axes)
    fig.tight_layout()
    return fig


def first_epoch_reaching(history: list[dict], level: float = 0.9, key: str = "success_rate"):
    """The first record whose ``key`` is ≥ ``level`` (None if never)."""
    return next((h for h in history if h[key] >= level), None)


def summary_rows(results: dict, level: float = 0.9) -> list[dict]:
    """For each method and seed: epochs done, first epoch at ``level`` success, counted and
    formula reward computations there, final success and distance."""
    rows = []
    for key, res in results.items():
        for r in res["runs"]:
            h = r["history"]
            hit = first_epoch_reaching(h, level)
            rows.append({"method": key, "seed": r["seed"], "epochs": f"{r['epochs_done']}/{r['epochs_planned']}",
                         "first ≥ %.1f" % level: hit["epoch"] if hit else None,
                         "rewards there": hit["reward_computations"] if hit else None,
                         "formula there": hit["thesis_formula"] if hit else None,
                         "final success": h[-1]["success_rate"] if h else None,
                         "final dist. (m)": h[-1]["distance"] if h else None,
                         "hours": h[-1]["wall_s"] / 3600 if h else None})
    return rows


def reward_count_table(results: dict) -> list[dict]:
    """Counted vs formula reward computations per epoch (first seed, last epoch done)."""
    rows = []
    for key, res in results.items():
        h = res["runs"][0]["history"]
        if not h:
            continue
        e = h[-1]
        rows.append({"method": key, "epochs": e["epoch"], "rollout rewards": e["rollout_rewards"],
                     "relabel rewards": e["relabel_rewards"], "counted": e["reward_computations"],
                     "thesis formula": e["thesis_formula"],
                     "counted / formula": e["reward_computations"] / e["thesis_formula"]})
    return rows


#: method key -> the name the book's text uses
METHOD_NAMES = {"her": "HER", "ours": "ours", "fwrl": "FWRL"}


def seed_phrase(result: dict, level: float = 0.9) -> str:
    """One clause per seed of a committed run: the first epoch at ``level`` success (or that it
    never got there), the final success, distance and reward computations.

    Used in the book's Chapter 6 Fetch page (FetchPush, Fig 6.2).
    """
    out = []
    for run in result["runs"]:
        h = run["history"]
        last = h[-1]
        first = first_epoch_reaching(h, level)
        reached = (f"{level:g} first at epoch {first['epoch']}" if first
                   else f"not {level:g} within {last['epoch']} epochs")
        out.append(f"seed {run['seed']}: {reached}, {last['success_rate']:.2f} at epoch "
                   f"{last['epoch']} ({1000 * last['distance']:.0f} mm, "
                   f"{last['reward_computations']:,} reward computations)")
    return "; ".join(out)


def task_sentence(task: str, results: dict, thesis: dict, level: float = 0.9) -> str:
    """A Markdown sentence on one task's committed runs (first seed of each method): final and
    best success, the first epoch at ``level``, distance, reward computations, and the thesis'
    number ``thesis[(task, method)]`` (a string, or an entry of :data:`THESIS_LOGS`).

    Used in the book's Chapter 6 Fetch page (FetchPickAndPlace, FetchSlide, HandReach).
    """
    parts = []
    for m, r in results.items():
        h = r["runs"][0]["history"]
        last = h[-1]
        best = max(h, key=lambda e: e["success_rate"])
        first = first_epoch_reaching(h, level)
        at = f", {level:g} first at epoch {first['epoch']}" if first else ""
        parts.append(f"{METHOD_NAMES.get(m, m)} after {last['epoch']} epochs: success "
                     f"{last['success_rate']:.2f} (best {best['success_rate']:.2f} at epoch "
                     f"{best['epoch']}{at}), {1000 * last['distance']:.0f} mm from the goal, "
                     f"{last['reward_computations']:,} reward computations "
                     f"(thesis, 50 epochs: {_thesis_text(thesis.get((task, m)))})")
    return f"**{task}** — " + "; ".join(parts) + "."


__all__ += ["METHOD_NAMES", "seed_phrase", "task_sentence"]


# ------------------------------------------------------------------ against the thesis' scale
#: the thesis' training logs (6 workers, 1 cm threshold, 50 epochs) per (task, method):
#: ``first_0p9`` the first epoch at 0.9 test success (None: the log stays below 0.9; absent: not
#: known), ``final`` the success at epoch 50 and ``best`` the highest success (None: not known),
#: ``text`` how the book quotes it
THESIS_LOGS = {
    ("FetchReach", "ours"): {"first_0p9": 6, "final": None, "best": None, "text": "0.9 at epoch 6"},
    ("FetchReach", "her"): {"first_0p9": 7, "final": None, "best": None, "text": "0.9 at epoch 7"},
    ("FetchPush", "ours"): {"first_0p9": 25, "final": 0.99, "best": None, "text": "0.9 at 25, final 0.99"},
    ("FetchPush", "her"): {"first_0p9": 14, "final": 0.975, "best": None, "text": "0.9 at 14, final 0.975"},
    ("FetchPickAndPlace", "ours"): {"first_0p9": 29, "final": None, "best": None, "text": "0.9 at epoch 29"},
    ("FetchPickAndPlace", "her"): {"first_0p9": None, "final": None, "best": 0.80, "text": "max 0.80"},
    ("FetchSlide", "ours"): {"first_0p9": None, "final": None, "best": 0.18, "text": "max <= 0.18"},
    ("FetchSlide", "her"): {"first_0p9": None, "final": None, "best": 0.18, "text": "max <= 0.18"},
    ("HandReach", "ours"): {"final": 0.45, "best": None, "text": "0.45"},
    ("HandReach", "her"): {"final": 0.77, "best": None, "text": "0.77"},
}
#: the thesis' scale of each run (§6.5.2: 50 epochs; issue 18: 3 seeds)
THESIS_EPOCHS, THESIS_SEEDS = 50, 3
#: the per-epoch reward counters every epoch record of a results file must hold (the x-axis)
REWARD_COUNTERS = ("reward_computations", "rollout_rewards", "relabel_rewards")


def _thesis_text(entry) -> str:
    if entry is None:
        return "n/a"
    return entry["text"] if isinstance(entry, dict) else str(entry)


def reward_count_coverage(result: dict) -> tuple[int, int]:
    """``(epochs with every counter of REWARD_COUNTERS, epochs)`` over all seeds of a results file."""
    hists = [h for r in result["runs"] for h in r["history"]]
    return sum(all(k in h for k in REWARD_COUNTERS) for h in hists), len(hists)


def is_thesis_scale(result: dict, epochs: int = THESIS_EPOCHS, seeds: int = THESIS_SEEDS) -> bool:
    """Whether a results file holds at least ``seeds`` seeds, each with ``epochs`` epochs done."""
    done = [r["epochs_done"] for r in result["runs"]]
    return len(done) >= seeds and min(done) >= epochs


def scale_rows(results_by_task: dict, epochs: int = THESIS_EPOCHS, seeds: int = THESIS_SEEDS) -> list[dict]:
    """One row per results file ``{task: {method: result}}``: seeds and epochs done against the
    thesis' ``seeds`` × ``epochs``, whether it falls short of that ("partial") or stopped before
    its own planned epochs ("unfinished"), and whether every epoch record holds the reward counters
    (:data:`REWARD_COUNTERS`; a file without them is reported, nothing is filled in).

    Used in the book's Chapter 6 Fetch page (the list of partial runs, issue 18).
    """
    rows = []
    for task, results in results_by_task.items():
        for m, res in results.items():
            have, n = reward_count_coverage(res)
            rows.append({"task": task, "method": m, "seeds": ", ".join(str(r["seed"]) for r in res["runs"]),
                         "epochs done": ", ".join(str(r["epochs_done"]) for r in res["runs"]),
                         "thesis scale": f"{seeds} × {epochs}",
                         "partial": "no" if is_thesis_scale(res, epochs, seeds) else "yes",
                         "unfinished": "yes" if res.get("partial") else "no",
                         "reward counts per epoch": (f"all {n} epochs" if have == n
                                                     else f"missing in {n - have} of {n} epochs")})
    return rows


def partial_sentence(results_by_task: dict, epochs: int = THESIS_EPOCHS, seeds: int = THESIS_SEEDS) -> str:
    """A Markdown sentence listing the results files below the thesis' scale, with their seeds
    and epochs (or saying that none is).

    Used in the book's Chapter 6 Fetch page.
    """
    short, full = [], 0
    for task, results in results_by_task.items():
        for m, res in results.items():
            if is_thesis_scale(res, epochs, seeds):
                full += 1
                continue
            runs = res["runs"]
            ep = sorted({r["epochs_done"] for r in runs})
            ep_txt = f"{ep[0]}" if len(ep) == 1 else f"{ep[0]}–{ep[-1]}"
            short.append(f"{task} {METHOD_NAMES.get(m, m)} ({len(runs)} seed{'s' if len(runs) > 1 else ''}, "
                         f"{ep_txt} epochs)")
    if not short:
        return f"Every run shown has the thesis' scale ({seeds} seeds × {epochs} epochs)."
    return (f"{len(short)} of {len(short) + full} results files are below the thesis' scale of {seeds} seeds × "
            f"{epochs} epochs: " + ", ".join(short) + ".")


def seed_rows(results_by_task: dict, thesis: dict | None = None, level: float = 0.9) -> list[dict]:
    """Per task, method and seed: epochs done of planned, the first epoch at ``level`` test
    success ("never": not within the epochs done) and the final success; after the seeds of each
    (task, method) a "mean" row: the mean first epoch over the seeds that reached ``level`` (and
    how many did), the mean success at the last epoch every seed reached, and the thesis'
    first epoch and final success from ``thesis`` (default :data:`THESIS_LOGS`).

    Used in the book's Chapter 6 Fetch page (the table of Fig 6.2–6.3).
    """
    thesis = THESIS_LOGS if thesis is None else thesis
    key = f"first ≥ {level:g}"
    rows = []
    for task, results in results_by_task.items():
        for m, res in results.items():
            runs = [r for r in res["runs"] if r["history"]]
            firsts = []
            for r in runs:
                hit = first_epoch_reaching(r["history"], level)
                firsts.append(hit["epoch"] if hit else None)
                rows.append({"task": task, "method": m, "seed": str(r["seed"]),
                             "epochs": f"{r['epochs_done']}/{r['epochs_planned']}",
                             key: hit["epoch"] if hit else "never",
                             "final success": r["history"][-1]["success_rate"],
                             f"thesis {key}": "", "thesis final": ""})
            if not runs:
                continue
            common = min(len(r["history"]) for r in runs)
            reached = [f for f in firsts if f is not None]
            th = thesis.get((task, m))
            th_first = th.get("first_0p9", "n/a") if isinstance(th, dict) else _thesis_text(th)
            th = th if isinstance(th, dict) else {}
            rows.append({"task": task, "method": m, "seed": f"mean of {len(runs)}",
                         "epochs": f"at {common}",
                         key: (f"{np.mean(reached):.1f} ({len(reached)} of {len(runs)})" if reached else "never"),
                         "final success": float(np.mean([r["history"][common - 1]["success_rate"] for r in runs])),
                         f"thesis {key}": "never" if th_first is None else th_first,
                         "thesis final": (th.get("final") if th.get("final") is not None else
                                          f"max {th['best']:g}" if th.get("best") is not None else "n/a")})
    return rows


__all__ += ["THESIS_LOGS", "THESIS_EPOCHS", "THESIS_SEEDS", "REWARD_COUNTERS", "reward_count_coverage",
            "is_thesis_scale", "scale_rows", "partial_sentence", "seed_rows"]


# ------------------------------------------------------------------------------------- scaling
def scaling_rows(scaling: dict) -> list[dict]:
    """The table of ``scaling.json`` (:func:`navlit.gcrl.protocols.scaling`): per task and
    process count, the sizes, the cycles timed, wall and CPU seconds, CPU seconds per process
    and per cycle, and the machine's load when the setting started.

    Used in the book's Chapter 6 Fetch page (the scaling note).
    """
    rows = []
    for r in scaling["rows"]:
        cycles = r["n_epochs"] * r["n_cycles"]
        rows.append({"task": r["task"], "processes": r["processes"],
                     "envs × batch per process": f"{r['n_envs_per_process']} × {r['batch_per_process']}",
                     "cycles timed": f"{r['n_epochs']} × {r['n_cycles']} (epoch: {r['full_epoch_cycles']})",
                     "wall (s)": r["wall_s"], "CPU (s)": r["cpu_s"],
                     "CPU per process (s)": ", ".join(f"{c:.0f}" for c in r["cpu_s_per_process"]),
                     "CPU per cycle (s)": r["cpu_s"] / cycles, "load before": r["load_avg_1m_before"]})
    return rows


def scaling_summary(scaling: dict, task: str) -> dict:
    """For ``task`` in ``scaling.json``, from the shortest runs timed with both 1 and 2
    processes: ``cpu_ratio`` (CPU seconds with 2 processes over 1: the cost of splitting the
    work), ``speedup`` (wall seconds with 1 process over 2), CPU and wall seconds per cycle with 1
    and 2 processes; ``cpu_per_cycle_by_length`` (2 processes, one-epoch runs: cycles timed ->
    CPU seconds per cycle, test rollouts and set-up included), and ``epoch_cpu_s``, the CPU
    seconds of an epoch of ``full_epoch_cycles`` cycles at the longest such run's rate
    (``epoch_cpu_cycles``: its length).

    Used in the book's Chapter 6 Fetch page (the scaling note).
    """
    rows = [r for r in scaling["rows"] if r["task"] == task]
    cyc = lambda r: r["n_epochs"] * r["n_cycles"]  # noqa: E731
    both = sorted({cyc(r) for r in rows if r["processes"] == 1} & {cyc(r) for r in rows if r["processes"] == 2})
    if not both:
        raise ValueError(f"scaling.json holds no 1- and 2-process rows of {task!r} of the same length")
    one, two = (next(r for r in rows if r["processes"] == p and cyc(r) == both[0]) for p in (1, 2))
    by_len = {cyc(r): r["cpu_s"] / cyc(r) for r in rows if r["processes"] == 2 and r["n_epochs"] == 1}
    longest = max(by_len)
    return {"cpu_ratio": two["cpu_s"] / one["cpu_s"], "speedup": one["wall_s"] / two["wall_s"],
            "cpu_per_cycle_1": one["cpu_s"] / both[0], "cpu_per_cycle_2": two["cpu_s"] / both[0],
            "wall_per_cycle_1": one["wall_s"] / both[0], "wall_per_cycle_2": two["wall_s"] / both[0],
            "full_epoch_cycles": two["full_epoch_cycles"], "cpu_per_cycle_by_length": by_len,
            "epoch_cpu_cycles": longest, "epoch_cpu_s": by_len[longest] * two["full_epoch_cycles"]}


def epoch_wall(results: list[dict]) -> float:
    """Mean training seconds per epoch over every run of the given results files (the
    ``wall_s`` of each run's last epoch over its epochs: rank 0's clock, test rollouts included)."""
    tot, n = 0.0, 0
    for res in results:
        for r in res["runs"]:
            if r["history"]:
                tot += r["history"][-1]["wall_s"]
                n += len(r["history"])
    if not n:
        raise ValueError("the results hold no finished epoch")
    return tot / n


__all__ += ["scaling_rows", "scaling_summary", "epoch_wall"]


def ablation_epoch(ablation: dict) -> int:
    """The last epoch every ablation run (methods ``ours-*``) reached: where Fig 6.4 compares."""
    return min(run["epochs_done"] for m, r in ablation.items() if m.startswith("ours-")
               for run in r["runs"])


def ablation_rows(task: str, ablation: dict, epoch: int) -> list[dict]:
    """Per method, the mean over seeds at ``epoch`` of success, distance (mm) and reward
    computations (methods without a run that long are left out).

    Used in the book's Chapter 6 Fetch page (the table beside Fig 6.4).
    """
    rows = []
    for m, r in ablation.items():
        vals = [run["history"][epoch - 1] for run in r["runs"] if run["epochs_done"] >= epoch]
        if not vals:
            continue
        rows.append({"task": task, "method": m, "epoch": epoch, "seeds": len(vals),
                     "success": float(np.mean([v["success_rate"] for v in vals])),
                     "distance (mm)": 1000 * float(np.mean([v["distance"] for v in vals])),
                     "reward computations": int(np.mean([v["reward_computations"] for v in vals]))})
    return rows


__all__ += ["ablation_epoch", "ablation_rows"]


# ------------------------------------------------------------------------------------- tabular
def plot_values(axes, world, tables: dict, goal: int, *, vmin=None):
    """``max_a Q[s, a, goal]`` on the map for each ``{title: Q}``; −∞ (unreachable) is white."""
    goal_cell = world.cells[goal]
    finite = [Q.max(axis=1)[:, goal] for Q in tables.values()]
    lo = vmin if vmin is not None else min(np.min(v[np.isfinite(v)]) for v in finite if np.isfinite(v).any())
    for ax, (title, Q) in zip(np.atleast_1d(axes).flat, tables.items()):
        img = np.full(world.occupied.shape, np.nan)
        v = Q.max(axis=1)[:, goal]
        img[world.cells[:, 0], world.cells[:, 1]] = np.where(np.isfinite(v), v, np.nan)
        ax.imshow(np.where(world.occupied, 1.0, np.nan), cmap="gray_r", vmin=0, vmax=1.5, origin="lower")
        im = ax.imshow(img, origin="lower", cmap="viridis", vmin=lo, vmax=0, interpolation="nearest")
        ax.plot(goal_cell[1], goal_cell[0], "*", ms=14, color=viz.COLORS["vermillion"], mec="white")
        ax.set_title(title)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.grid(False)
    return im


def plot_tabular_progress(ax, sweeps, success: dict, *, ylabel="greedy policy reaches the goal"):
    styles = {"goal-reward": dict(color=viz.COLORS["blue"], label="Q-learning, goal reward (HER)"),
              "path-step": dict(color=viz.COLORS["vermillion"], lw=1.0, ms=5, mfc="none",
                                label="path reward + one-step loss (ours)"),
              "path-nostep": dict(color=viz.COLORS["orange"], ls="--", label="path reward, no step loss"),
              "fwrl": dict(color=viz.COLORS["green"], label="Floyd–Warshall RL")}
    for mode, vals in success.items():
        ax.plot(sweeps, vals, **{"marker": "o", "ms": 3, "lw": 2.5, **styles[mode]})
    ax.set_xlabel("sweeps over the experience")
    ax.set_ylabel(ylabel)
    ax.set_ylim(-0.02, 1.02)
    ax.legend(loc="center right")


def plot_relabelling(ax, episode: dict, batch, *, dims=(0, 1)):
    """One stored episode (achieved goals as a path, desired goal as a star) and the goals a
    HER minibatch trained on: relabelled ones (dots on the path, joined to the transition's own
    position) and original ones (at the star)."""
    i, j = dims
    ag, g = episode["ag"][0], episode["g"][0, 0]
    ax.plot(ag[:, i], ag[:, j], "-", color=viz.COLORS["black"], lw=1, label="achieved goals $g_t$ of the episode")
    ax.plot(ag[0, i], ag[0, j], "o", color=viz.COLORS["black"], ms=5)
    ax.plot(g[i], g[j], "*", ms=16, color=viz.COLORS["vermillion"], label="desired goal $g_e$")
    rel = batch.relabelled
    for a, b in zip(batch.ag[rel], batch.g[rel]):
        ax.annotate("", xy=(b[i], b[j]), xytext=(a[i], a[j]),
                    arrowprops=dict(arrowstyle="->", color=viz.COLORS["sky"], lw=0.8, alpha=0.7))
    ax.plot(batch.g[rel, i], batch.g[rel, j], ".", color=viz.COLORS["blue"], ms=7,
            label=f"relabelled goal $g_{{t+f}}$ ({rel.sum()} of {len(rel)})")
    ax.set_xlabel(f"achieved goal coordinate {i} (m)")
    ax.set_ylabel(f"achieved goal coordinate {j} (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=8)


def bench_time_vs_her(bench: dict, seed_suffix: str = "") -> str:
    """``bench.json`` in words: ours against HER, wall time of the training loop to 0.9 test
    success on FetchReach for one seed (``seed_suffix`` "" for seed 0, "_seed1", ...)."""
    her, ours = bench.get(f"her_s_to_0p9{seed_suffix}"), bench.get(f"ours_s_to_0p9{seed_suffix}")
    if her is None or ours is None:
        return "not comparable (a run did not reach 0.9)"
    if abs(ours / her - 1) < 0.01:
        return f"about as long ({ours:.0f} s against {her:.0f} s)"
    word = "longer" if ours > her else "shorter"
    return f"{abs(ours / her - 1):.0%} {word} ({ours:.0f} s against {her:.0f} s)"


def bench_epochs_vs_her(bench: dict, seed_suffix: str = "") -> str:
    """The epochs to 0.9 of HER and ours on one seed, from the rows of ``bench.json``."""
    rows = {row["metric"]: row for row in bench["rows"]}
    her = rows[f"her_s_to_0p9{seed_suffix}"]["epochs"]
    ours = rows[f"ours_s_to_0p9{seed_suffix}"]["epochs"]
    return f"both {her}" if her == ours else f"HER {her}, ours {ours}"
