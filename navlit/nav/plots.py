"""Figures, tables and computed sentences of Chapter 5 (the book's ``nav`` pages).

The pages show the calls that teach (build an env, run an agent, evaluate it); everything that
only draws or formats lives here:

* :func:`record_episode` — run one agent in one maze and keep frames, depth, poses, actions,
  rewards and top views (Fig 5.1, Fig 5.7);
* :func:`show_trajectory` (Fig 5.1), :func:`show_mazes` (Fig 5.3), :func:`show_attention`
  (Fig 5.7), :func:`plot_stages` (Fig 5.4), :func:`plot_training_maps` (Fig 5.5),
  :func:`plot_learning_curves` (Fig A.1);
* :func:`layer_rows` (Fig 5.2 as a table, read from the model object), :func:`stage_rows`
  (§5.4.1), :func:`metric_rows` (§5.4.2 summaries as ``mean ± std``), :class:`Table`;
* :func:`planning_paths`, :func:`plot_planning_paths`, :func:`planning_path_rows`,
  :func:`planning_paths_sentence` (Fig 5.6) — the trips of an agent on the Square / Wrench / Goal
  maps with their route choices;
* :func:`bench_rows`, :func:`bench_sentence` — ``bench.json`` (``python -m navlit.bench nav``)
  as a table and in words, with the CPU-time rates and the load beside the wall-clock ones;
* :func:`exploitation_verdict` — the chapter's question as a computed answer: does an agent
  exploit a map (Latency 1:>1 above 1, Distance-inefficiency near the oracle's)?

Used in Chapter 5 (``book/nav/``).
"""

from __future__ import annotations

import math

import numpy as np

from .. import viz
from ..results import Table, table
from .env import ACTIONS, STAGES, NavConfig, VecNavMazeEnv
from .metrics import METRICS

__all__ = ["METRIC_LABELS", "AGENT_STYLE", "record_episode", "top_view", "show_trajectory",
           "show_mazes", "show_attention", "maze_stats", "draw_network", "layer_rows", "stage_rows",
           "metric_rows", "mean_std", "sem", "stage1_map_rows", "stage1_map_sentence", "plot_stages", "plot_training_maps", "plot_learning_curves",
           "plot_history", "exploitation_verdict", "verdict_sentence", "verdict_report", "THESIS_PLANNING",
           "RESULT_FILES", "THESIS_STEPS", "load_results", "stage_label", "condition_label",
           "find_checkpoint", "placeholder", "central_share", "status_sentence", "stage_sentences",
           "planning_sentence", "run_rows", "stage_panels", "unseen_curves", "planning_rows",
           "ROUTE_STYLE", "planning_paths", "plot_planning_paths", "planning_path_rows",
           "planning_paths_sentence", "bench_rows", "bench_sentence"]

#: Axis / column labels of the §5.4.2 metrics (and the §5.5.1 choice rate).
METRIC_LABELS = {"reward": "reward", "goal_hits": "goal hits", "latency_1_gt_1": "Latency 1:>1",
                 "distance_inefficiency": "Distance-inefficiency",
                 "shortest_path_choice": "shortest-path choice"}

#: Colours of the agents in every figure (Okabe–Ito).
AGENT_STYLE = {
    "NavA3C+D1D2L": dict(color=viz.COLORS["vermillion"], label="NavA3C+D1D2L (ours)"),
    "random": dict(color=viz.COLORS["sky"], label="random"),
    "wall-follower": dict(color=viz.COLORS["blue"], label="wall follower"),
    "oracle": dict(color=viz.COLORS["green"], label="oracle (knows the map)"),
}

#: The thesis' shortest-path choice rates on the planning maps (§5.5.1, 100 episodes each),
#: as (mean, std) fractions.
THESIS_PLANNING = {"square": (0.504, 0.128), "wrench": (0.329, 0.251), "goal": (0.426, 0.351)}


# ------------------------------------------------------------------------------ one recorded episode
def record_episode(agent, maze, config: NavConfig | None = None, steps: int | None = None, seed: int = 0,
                   agent_seed: int | None = None) -> dict:
    """Run ``agent`` (an :class:`~navlit.nav.agents.Agent`) alone in ``maze`` and keep everything.

    Parameters
    ----------
    agent : scripted or trained agent (``initial_state`` / ``act``).
    maze : the :class:`~navlit.nav.mazes.Maze`.
    config : :class:`~navlit.nav.env.NavConfig` (default stage 4: random goal and spawn, this map).
    steps : number of steps (default ``config.episode_steps``; at most one episode).
    seed : env seed.
    agent_seed : the agent's seed (default ``seed``).

    Returns
    -------
    dict of arrays: ``frames`` (T, 84, 84, 3) uint8 — the observation before action t; ``depth``
    (T, 84, 84); ``pose`` (T, 3); ``actions`` (T,); ``rewards`` (T,) received for action t;
    ``goal_hit`` (T,) bool; ``spawned`` (T,) bool (obs t follows a (re)spawn); ``apples`` (T,)
    list of (k, 2) apple positions (x, y) still there; ``goal`` (2,) cell; ``maze``. Top views
    come from :func:`top_view`.
    """
    config = NavConfig.stage(4) if config is None else config
    T = config.episode_steps if steps is None else int(steps)
    if not 1 <= T <= config.episode_steps:
        raise ValueError(f"steps must lie in 1..{config.episode_steps} (one episode), got {steps!r}")
    env = VecNavMazeEnv([maze], 1, config.replace(static_map=True), seed=seed)
    obs, info = env.reset()
    state = agent.initial_state(env, seed if agent_seed is None else agent_seed)
    out = {k: [] for k in ("frames", "depth", "pose", "actions", "rewards", "goal_hit", "spawned")}
    apples = []
    for t in range(T):
        out["frames"].append(obs[0])
        out["depth"].append(info["depth"][0])
        out["pose"].append(info["pose"][0])
        out["spawned"].append(bool(info["spawned"][0]))
        sp = env._sprites[0]  # the env's sprite slots: kind 0 = an apple still there
        apples.append(sp[sp[:, 2] == 0.0][:, :2].copy())
        a, state = agent.act(obs, info, state)
        obs, r, _, info = env.step(a)
        out["actions"].append(int(a[0]))
        out["rewards"].append(float(r[0]))
        out["goal_hit"].append(bool(info["goal_hit"][0]))
    rec = {k: np.asarray(v) for k, v in out.items()}
    rec["frames"] = rec["frames"].astype(np.uint8)
    rec.update(apples=apples, goal=env.goal[0], maze=maze)
    return rec


def top_view(rec: dict, t: int, scale: int = 16) -> np.ndarray:
    """Top view (Fig 5.1, top row) of step ``t`` of a :func:`record_episode` record: the maze,
    the goal (orange), the apples still there (green), the agent (black, red heading) and its
    path since the last (re)spawn (blue)."""
    from .render import top_down

    T = len(rec["pose"])
    if not 0 <= int(t) < T:
        raise ValueError(f"t must lie in 0..{T - 1}, got {t!r}")
    t = int(t)
    since = int(np.flatnonzero(rec["spawned"][:t + 1])[-1])
    path = rec["pose"][since:t + 1]
    return top_down(rec["maze"], pose=rec["pose"][t], goal=rec["goal"], apples=rec["apples"][t],
                    path=path if len(path) > 1 else None, scale=scale)


def _image(ax, img, title=None, **kw):
    ax.imshow(img, origin="upper", interpolation="nearest", **kw)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)
    if title:
        ax.set_title(title, fontsize=9)


def show_trajectory(rec: dict, steps, depth: bool = True, max_depth: float = 6.0):
    """Fig 5.1: top view (goal orange, agent black with its red heading, path blue) above the
    first-person view the agent gets, and (``depth``) the depth that D1/D2 learn to predict.
    ``rec`` from :func:`record_episode`. Returns the figure."""
    import matplotlib.pyplot as plt

    steps = [int(t) for t in steps]
    rows = 3 if depth else 2
    fig, axes = plt.subplots(rows, len(steps), figsize=(1.9 * len(steps), 1.95 * rows), squeeze=False)
    for k, t in enumerate(steps):
        _image(axes[0, k], top_view(rec, t), f"step {t}")
        _image(axes[1, k], rec["frames"][t])
        if depth:
            _image(axes[2, k], rec["depth"][t], cmap="magma_r", vmin=0, vmax=max_depth)
    for r, name in enumerate(["top view", "first person", "depth"][:rows]):
        axes[r, 0].set_ylabel(name)
    if depth:
        cax = axes[2, -1].inset_axes([1.06, 0.0, 0.07, 1.0])
        fig.colorbar(axes[2, -1].images[0], cax=cax, label="depth (cells)")
    return fig


def show_mazes(mazes, titles=None, cols: int = 5, scale: int = 8):
    """Fig 5.3: the top views of ``mazes`` (goal orange; the spawn cell a black dot)."""
    import matplotlib.pyplot as plt

    from .render import top_down

    mazes = list(mazes)
    rows = math.ceil(len(mazes) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(1.8 * cols, 1.9 * rows), squeeze=False)
    for ax in axes.flat[len(mazes):]:
        ax.axis("off")
    for k, (ax, m) in enumerate(zip(axes.flat, mazes)):
        _image(ax, top_down(m, scale=scale), None if titles is None else titles[k])
        ax.plot((m.spawns[:, 1] + 0.5) * scale - 0.5, (m.spawns[:, 0] + 0.5) * scale - 0.5, "o",
                color=viz.COLORS["black"], ms=4)
    return fig


def show_attention(frames, attention, steps, titles=None, heat: bool = True):
    """Fig 5.7: frames (top row), the frames masked by their attention maps (second row, the
    thesis' soft mask) and, with ``heat``, the attention maps themselves (third row, 0–1)."""
    import matplotlib.pyplot as plt

    from .attention import soft_mask

    steps = list(steps)
    rows = 3 if heat else 2
    fig, axes = plt.subplots(rows, len(steps), figsize=(1.9 * len(steps), 2.0 * rows), squeeze=False)
    for k, t in enumerate(steps):
        _image(axes[0, k], frames[t], f"step {t}" if titles is None else titles[k])
        _image(axes[1, k], soft_mask(frames[t], attention[t]))
        if heat:
            _image(axes[2, k], attention[t], cmap="magma", vmin=0.0, vmax=1.0)
    axes[0, 0].set_ylabel("input image")
    axes[1, 0].set_ylabel("attention mask")
    if heat:
        axes[2, 0].set_ylabel("attention")
        cax = axes[2, -1].inset_axes([1.06, 0.0, 0.07, 1.0])
        fig.colorbar(axes[2, -1].images[0], cax=cax)
    return fig


# ------------------------------------------------------------------------------ tables
def maze_stats(mazes) -> dict:
    """Size statistics of a maze set (Appendix A): mean and std of the open cells and of the
    loops, the independent cycles of the graph of 4-neighbour open cells (edges − cells +
    connected components; a perfect DFS maze has none)."""
    opens, loops = [], []
    for m in mazes:
        free = ~np.asarray(m.walls, bool)
        edges = int((free[1:, :] & free[:-1, :]).sum() + (free[:, 1:] & free[:, :-1]).sum())
        n_comp = _components(free)
        opens.append(int(free.sum()))
        loops.append(edges - int(free.sum()) + n_comp)
    o, lp = np.array(opens, float), np.array(loops, float)
    if not len(o):
        raise ValueError("mazes is empty")
    return {"mazes": len(o), "open cells": float(o.mean()), "open cells std": float(o.std()),
            "loops": float(lp.mean()), "loops std": float(lp.std()), "loops median": float(np.median(lp))}


def _components(free: np.ndarray) -> int:
    """Connected components of the 4-neighbour open cells (flood fill)."""
    seen = np.zeros_like(free)
    H, W = free.shape
    n = 0
    for r0, c0 in np.argwhere(free):
        if seen[r0, c0]:
            continue
        n += 1
        stack = [(r0, c0)]
        seen[r0, c0] = True
        while stack:
            r, c = stack.pop()
            for nr, nc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if 0 <= nr < H and 0 <= nc < W and free[nr, nc] and not seen[nr, nc]:
                    seen[nr, nc] = True
                    stack.append((nr, nc))
    return n


def _shape(x) -> tuple:
    if isinstance(x, (tuple, list)):
        return _shape(x[0])
    return tuple(x.shape[1:])


def layer_rows(model) -> list[dict]:
    """Fig 5.2 as a table, read from the model: one row per layer with its input and output
    sizes (one forward step on a dummy batch) and its number of parameters."""
    import torch

    names = {"conv.0": "encoder conv 1", "conv.2": "encoder conv 2", "fc": "encoder fc → f_t",
             "lstm1": "LSTM 1 [f_t, r_{t−1}]", "lstm2": "LSTM 2 [f_t, h1_t, a_{t−1}]", "pi": "policy π",
             "v": "value V", "d1.0": "D1 hidden (from f_t)", "d1.2": "D1 depth logits",
             "d2.0": "D2 hidden (from h2_t)", "d2.2": "D2 depth logits", "loop.0": "L hidden (from h2_t)",
             "loop.2": "L loop-closure logit"}
    shapes, hooks = {}, []
    mods = dict(model.named_modules())
    for key in names:
        if key not in mods:
            raise ValueError(f"the model has no layer {key!r}: not a NavA3C+D1D2L?")
        hooks.append(mods[key].register_forward_hook(
            lambda m, i, o, key=key: shapes.__setitem__(key, (_shape(i), _shape(o)))))
    c = model.config
    try:
        with torch.no_grad():
            model.step(torch.zeros(1, c.height, c.width, 3, dtype=torch.uint8), torch.zeros(1),
                       torch.zeros(1, dtype=torch.long), model.initial_state(1))
    finally:
        for h in hooks:
            h.remove()

    def fmt(s):
        if len(s) == 3:  # conv: (C, H, W) -> H×W×C as in the thesis
            return f"{s[1]}×{s[2]}×{s[0]}"
        return "×".join(str(v) for v in s)

    rows = []
    for key, label in names.items():
        m = mods[key]
        i, o = shapes[key]
        kind = type(m).__name__
        if kind == "Conv2d":
            kind = f"Conv2d {m.out_channels}×{m.kernel_size[0]}×{m.kernel_size[1]}, stride {m.stride[0]}"
        rows.append({"layer": label, "type": kind, "input": fmt(i), "output": fmt(o),
                     "parameters": int(sum(p.numel() for p in m.parameters()))})
    return rows


def draw_network(model):
    """Fig 5.2 as a block diagram, with the sizes of ``model`` (a NavA3C): image → conv encoder →
    f_t → LSTM 1 (with r_{t−1}) → LSTM 2 (with f_t and a_{t−1}) → π, V, D2, L; D1 from f_t."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyBboxPatch

    c = model.config
    n_depth = f"{c.depth_cells}×{c.depth_bins}"
    boxes = {  # name: (x, y, text, colour)
        "img": (0.0, 1.0, f"$I_t$\n{c.height}×{c.width}×3", "sky"),
        "conv": (1.35, 1.0, "conv 16, 8×8/4\nconv 32, 4×4/2", "blue"),
        "fc": (2.7, 1.0, f"fc {c.encoder}\n$f_t$", "blue"),
        "r": (2.7, 2.25, "$r_{t-1}$", "yellow"),
        "lstm1": (4.05, 1.8, f"LSTM 1\n{c.lstm1}", "purple"),
        "a": (4.05, 0.0, "$a_{t-1}$ (one-hot)", "yellow"),
        "lstm2": (5.4, 1.0, f"LSTM 2\n{c.lstm2}", "purple"),
        "pi": (6.9, 2.25, f"π ({c.n_actions})", "vermillion"),
        "v": (6.9, 1.5, "V", "vermillion"),
        "d2": (6.9, 0.75, f"$D_2$ ({n_depth})", "green"),
        "l": (6.9, 0.0, "L (loop)", "green"),
        "d1": (2.7, -0.25, f"$D_1$ ({n_depth})", "green"),
    }
    edges = [("img", "conv"), ("conv", "fc"), ("fc", "lstm1"), ("r", "lstm1"), ("fc", "lstm2"),
             ("lstm1", "lstm2"), ("a", "lstm2"), ("lstm2", "pi"), ("lstm2", "v"), ("lstm2", "d2"),
             ("lstm2", "l"), ("fc", "d1")]
    fig, ax = plt.subplots(figsize=(9.5, 3.4))
    w, h = 1.05, 0.52
    for name, (x, y, text, col) in boxes.items():
        ax.add_patch(FancyBboxPatch((x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.03",
                                    fc=viz.COLORS[col], alpha=0.35, ec="0.2"))
        ax.text(x, y, text, ha="center", va="center", fontsize=8)
    for a, b in edges:
        (xa, ya), (xb, yb) = boxes[a][:2], boxes[b][:2]
        if a == "fc" and b == "d1":
            start, end = (xa, ya - h / 2), (xb, yb + h / 2)
        elif abs(xb - xa) < 1e-9:
            start, end = (xa, ya + np.sign(yb - ya) * h / 2), (xb, yb - np.sign(yb - ya) * h / 2)
        else:
            start, end = (xa + w / 2, ya), (xb - w / 2, yb)
        ax.annotate("", xy=end, xytext=start, arrowprops=dict(arrowstyle="->", color="0.25", lw=1.0))
    ax.set_xlim(-0.7, 7.6)
    ax.set_ylim(-0.7, 2.7)
    ax.axis("off")
    return fig


def stage_rows() -> list[dict]:
    """The 5 stages of §5.4.1 (:data:`navlit.nav.env.STAGES`) as table rows."""
    word = {True: "static", False: "random"}
    return [{"stage": k, "goal": word[s["static_goal"]], "spawn": word[s["static_spawn"]],
             "map": word[s["static_map"]], "gym id": f"navlit/NavMaze-Stage{k}-v0"} for k, s in STAGES.items()]


def mean_std(summary: dict, key: str, digits: int = 2, scale: float = 1.0) -> str:
    """``"m ± s"`` of ``summary["mean"][key]`` / ``summary["std"][key]`` (an evaluation dict);
    "–" where undefined (None/NaN).

    >>> mean_std({"mean": {"reward": 12.345, "goal_hits": None}, "std": {"reward": 1.5}}, "reward", 1)
    '12.3 ± 1.5'
    >>> mean_std({"mean": {"goal_hits": None}, "std": {}}, "goal_hits")
    '–'
    """
    m, s = summary["mean"].get(key), summary["std"].get(key)
    if m is None or not np.isfinite(m):
        return "–"
    return f"{m * scale:.{digits}f} ± {(s or 0.0) * scale:.{digits}f}"


def metric_rows(results: dict, keys=METRICS, extra: dict | None = None) -> list[dict]:
    """One row per ``{name: evaluation dict}`` (:func:`navlit.nav.evaluate.evaluate`) with
    ``mean ± std`` of every metric and, for the two-hit metrics, how many episodes define them."""
    rows = []
    for name, r in results.items():
        row = {"agent": name, "episodes": r.get("episodes")}
        for k in keys:
            row[METRIC_LABELS.get(k, k)] = mean_std(r, k)
        n = r.get("n", {})
        if "latency_1_gt_1" in keys and "latency_1_gt_1" in n:
            row["episodes with ≥ 2 hits"] = n["latency_1_gt_1"]
        if extra and name in extra:
            row.update(extra[name])
        rows.append(row)
    return rows


# ------------------------------------------------------------------------------ figures of the runs
def _style(name: str) -> dict:
    return dict(AGENT_STYLE.get(name, dict(color=viz.COLORS["purple"], label=name)))


def _defined(summary: dict, key: str, min_n: int) -> bool:
    n = (summary.get("n") or {}).get(key)
    return n is None or key not in ("latency_1_gt_1", "distance_inefficiency") or int(n) >= min_n


def sem(summary: dict, key: str) -> float:
    """Standard error of the mean of one metric of an evaluation dict: std / √n (population std,
    n = episodes where the metric is defined; 0 where undefined). For a metric that is never
    negative, mean − sem ≥ 0 (the population std of n values ≥ 0 is at most mean·√(n−1)), so
    error bars of ± sem stay in range where ± std need not (Latency 1:>1, goal hits)."""
    s = _num(summary["std"].get(key), 0.0)
    n = (summary.get("n") or {}).get(key)
    n = int(n) if n is not None else int(summary.get("episodes") or 1)
    return s / np.sqrt(n) if n > 0 and np.isfinite(s) else 0.0


def plot_stages(per_stage: dict, keys=METRICS, min_n: int = 3):
    """Fig 5.4: for every stage (rows of panels) and metric (columns), the mean over the episodes
    on each map ± its standard error (:func:`sem`; one group of horizontal bars per map id, one bar
    per agent).

    Parameters
    ----------
    per_stage : ``{stage label: {agent: {map label: summary with "mean", "std"}}}``
        (:func:`stage_panels`).
    min_n : Latency 1:>1 and Distance-inefficiency are drawn only where at least ``min_n``
        episodes on the map hit the goal twice (the random agent rarely does).
    """
    import matplotlib.pyplot as plt

    stages = list(per_stage)
    if not stages:
        raise ValueError("per_stage is empty: no stage results to plot")
    maps_of = {s: list(dict.fromkeys(m for a in per_stage[s].values() for m in a)) for s in stages}
    heights = [max(1, len(maps_of[s])) * 0.55 + 0.5 for s in stages]
    fig, axes = plt.subplots(len(stages), len(keys), figsize=(2.7 * len(keys), sum(heights) + 1.0),
                             squeeze=False, gridspec_kw={"height_ratios": heights}, sharex="col",
                             layout="constrained")
    seen = {}
    for i, s in enumerate(stages):
        maps, agents = maps_of[s], list(per_stage[s])
        y = np.arange(len(maps))
        h = 0.8 / max(1, len(agents))
        for j, k in enumerate(keys):
            ax = axes[i, j]
            for a_i, agent in enumerate(agents):
                st = _style(agent)
                by_map = per_stage[s][agent]
                m = np.array([_num(by_map[mp]["mean"].get(k)) if mp in by_map and _defined(by_map[mp], k, min_n)
                              else np.nan for mp in maps])
                e = np.array([sem(by_map[mp], k) if mp in by_map else 0.0 for mp in maps])
                yy = y - 0.4 + h * (a_i + 0.5)
                bars = ax.barh(yy, np.nan_to_num(m), xerr=np.where(np.isfinite(m), e, 0), height=h * 0.9,
                               color=st["color"], error_kw=dict(lw=0.7, capsize=1.2), label=st["label"])
                seen.setdefault(st["label"], bars)
            if k in ("latency_1_gt_1", "distance_inefficiency"):
                ax.axvline(1.0, color="0.4", lw=0.8, ls=":")
            ax.set_yticks(y)
            ax.set_yticklabels(maps if j == 0 else [], fontsize=7)
            ax.set_ylim(len(maps) - 0.5, -0.5)
            if i == 0:
                ax.set_title(METRIC_LABELS.get(k, k), pad=16)
        axes[i, 0].annotate(str(s), xy=(0, 1.03), xycoords="axes fraction", ha="left", va="bottom",
                            fontsize=8, fontweight="bold")
    fig.legend(list(seen.values()), list(seen), loc="outside lower center", ncol=len(seen), fontsize=8)
    return fig


def _num(v, default=float("nan")) -> float:
    return default if v is None else float(v)


def plot_training_maps(curves: dict, references: dict | None = None, keys=METRICS):
    """Fig 5.5: each metric (mean over the episodes on the unseen maps ± its standard error,
    :func:`sem`) against the number of training maps, one line per condition.

    Parameters
    ----------
    curves : ``{condition label: {n_maps: evaluation dict}}``.
    references : ``{agent name: evaluation dict}`` drawn as horizontal lines, optional.
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(keys), figsize=(3.0 * len(keys), 3.4), squeeze=False, layout="constrained")
    colors = [viz.COLORS[c] for c in ("vermillion", "purple", "orange", "black", "yellow")]
    for j, k in enumerate(keys):
        ax = axes[0, j]
        for c, (cond, by_n) in enumerate(curves.items()):
            ns = sorted(by_n)
            m = np.array([_num(by_n[n]["mean"].get(k)) for n in ns])
            e = np.array([sem(by_n[n], k) for n in ns])
            off = 1.0 + 0.04 * (c - (len(curves) - 1) / 2)  # small horizontal offsets (log axis)
            ax.errorbar(np.array(ns) * off, m, yerr=e, marker="o", ms=4, capsize=2, lw=1.2,
                        color=colors[c % len(colors)], label=cond)
        for name, ref in (references or {}).items():
            v = _num(ref["mean"].get(k))
            if np.isfinite(v):
                rs = _style(name)
                ax.axhline(v, color=rs["color"], ls="--", lw=1.0, label=rs["label"])
        ns_all = sorted({n for by_n in curves.values() for n in by_n}) or [1, 1000]
        ax.set_xscale("log")
        ax.set_xlim(ns_all[0] / 1.8, ns_all[-1] * 1.8)
        ax.set_xticks(ns_all)
        ax.set_xticklabels([str(n) for n in ns_all])
        ax.minorticks_off()
        ax.set_xlabel("training maps")
        ax.set_title(METRIC_LABELS.get(k, k))
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=min(4, len(labels)), fontsize=8)
    return fig


def plot_learning_curves(ax, histories: dict, key: str = "reward", x: str = "env_steps", smooth: int = 1):
    """Fig A.1: per-episode training ``key`` (mean over the envs of an episode) against env steps,
    one line per ``{label: history}`` (the ``history`` lists of :func:`navlit.nav.a2c.train`);
    ``smooth`` > 1 draws a running mean over that many episodes."""
    colors = [viz.COLORS[c] for c in ("sky", "blue", "green", "orange", "vermillion", "purple", "black")]
    for c, (label, hist) in enumerate(histories.items()):
        if not hist:
            continue
        xs = np.array([h[x] for h in hist], float)
        ys = np.array([h[key] for h in hist], float)
        if smooth > 1 and len(ys) >= smooth:
            ys = np.convolve(ys, np.ones(smooth) / smooth, mode="valid")
            xs = xs[smooth - 1:]
        ax.plot(xs, ys, color=colors[c % len(colors)], label=label)
    ax.set_xlabel({"env_steps": "environment steps", "episode": "episode"}.get(x, x))
    ax.set_ylabel({"reward": "training reward per episode", "goal_hits": "goal hits per episode"}.get(key, key))
    return ax


# ------------------------------------------------------------------------------ the committed results
#: The results files of ``python -m navlit.experiments nav --collect`` (``book/results/nav/``).
RESULT_FILES = ("stages.json", "unseen.json", "planning.json", "curves.json", "baselines.json")
#: The thesis' training budget (App. A: "a maximum of 10^8 iterations").
THESIS_STEPS = 100_000_000
#: Labels of the apples / texture evaluation conditions of Fig 5.5.
_COND_LABELS = {(True, True): "apples, random textures (as trained)", (False, True): "no apples",
                (True, False): "fixed textures", (False, False): "no apples, fixed textures"}
_STAGE_WORDS = {1: "static goal, static spawn", 2: "static goal, random spawn", 3: "random goal, static spawn",
                4: "random goal, random spawn", 5: "random maze"}


def load_results(names=RESULT_FILES, quick_fallback: bool | None = None) -> dict:
    """The Chapter 5 results files that exist: ``{name: (data, provenance, source)}``.

    ``source`` is ``"committed"`` for ``book/results/nav/<name>`` (read with
    :func:`navlit.results.read_result`); in quick mode (``quick_fallback``, default
    ``config.QUICK``), a file missing there is taken from ``_build/results/nav/`` — the tiny
    files of ``python -m navlit.experiments nav`` without ``--full``, ``source = "quick"``,
    which say nothing about learning. Files found nowhere are left out.
    """
    import json
    from pathlib import Path

    from .. import config
    from ..results import SIDECAR_SUFFIX, read_result

    quick_fallback = config.QUICK if quick_fallback is None else bool(quick_fallback)
    out = {}
    for name in names:
        if config.results_path("nav", name).exists():
            data, prov = read_result("nav", name)
            out[name] = (data, prov, "committed")
            continue
        q = Path(config.REPO_ROOT) / "_build" / "results" / "nav" / name
        side = Path(str(q) + SIDECAR_SUFFIX)
        if quick_fallback and q.exists() and side.exists():
            try:
                out[name] = (json.loads(q.read_text()), json.loads(side.read_text()), "quick")
            except ValueError:  # a file being rewritten right now
                continue
    return out


def find_checkpoint(runs=("stage5_n1000", "stage5_n500", "stage5_n100", "stage5_n10", "stage5_n1"),
                    quick_fallback: bool | None = None):
    """The first of ``runs`` whose checkpoint exists: ``(path, run, source)`` — committed
    (``book/results/nav/checkpoints/<run>.pt``), else in quick mode the quick-mode one under
    ``_build/results/nav/checkpoints``; ``(None, None, None)`` when there is none."""
    from pathlib import Path

    from .. import config

    quick_fallback = config.QUICK if quick_fallback is None else bool(quick_fallback)
    for source, root in (("committed", config.results_path("nav", "checkpoints")),
                         ("quick", Path(config.REPO_ROOT) / "_build" / "results" / "nav" / "checkpoints")):
        if source == "quick" and not quick_fallback:
            continue
        for run in runs:
            p = Path(root) / f"{run}.pt"
            if p.exists():
                return p, run, source
    return None, None, None


def stage_label(stage: int, n_train_maps: int | None = None) -> str:
    """``"stage 4: random goal, random spawn"``; stage 5 with its number of training maps."""
    s = f"stage {stage}: {_STAGE_WORDS[int(stage)]}"
    if int(stage) == 5 and n_train_maps:
        s += f" ({n_train_maps} training maps)"
    return s


def condition_label(cond: dict) -> str:
    """Label of an evaluation condition ``{"apples", "random_textures"}`` (Fig 5.5)."""
    return _COND_LABELS[(bool(cond["apples"]), bool(cond["random_textures"]))]


def _map_label(name: str) -> str:
    tail = str(name).rsplit("-", 1)[-1]
    return f"map {int(tail)}" if tail.isdigit() else str(name)


def run_rows(curves: dict) -> list[dict]:
    """One row per planned run of ``curves.json``: its stage, training maps, env steps done
    against its budget and against the thesis' 10^8, wall time, speed and status."""
    rows = []
    for name, r in curves["runs"].items():
        done, budget = int(r["env_steps"]), int(r["budget_steps"])
        status = "not started" if done == 0 else ("partial" if done < budget else "done")
        rows.append({"run": name, "stage": r["stage"], "training maps": r["n_train_maps"], "env steps": done,
                     "budget": budget, "% of budget": 100.0 * done / budget if budget else None,
                     "% of 1e8": 100.0 * done / THESIS_STEPS, "hours": r["wall_s"] / 3600.0,
                     "steps/s": r.get("steps_per_s"), "status": status})
    return rows


def stage_panels(stages: dict) -> dict:
    """Group ``stages.json`` for :func:`plot_stages`: ``{stage label: {agent: {map label:
    summary}}}``, agents in the order trained, random, wall follower, oracle. Stages 1–4: each run
    on its own map; stage 5: the run with the most training maps on each static map (the thesis'
    "Rnd. Maze" row); the baselines on the same maps with the same rules."""
    out: dict = {}
    order = {"NavA3C+D1D2L": 0, "random": 1, "wall-follower": 2, "oracle": 3}
    n5 = max((r["n_train_maps"] or 0 for r in stages["rows"] if r["kind"] == "trained" and r["stage"] == 5),
             default=None)
    rows = sorted(stages["rows"], key=lambda r: (r["stage"], order.get(r["agent"], 9)))
    owner: dict = {}  # (stage, agent, maps) -> the first run shown under the agent's own name
    for r in rows:
        label = stage_label(r["stage"], n5 if r["stage"] == 5 else None)
        agent = r["agent"]
        if r["kind"] == "trained":
            first = owner.setdefault((r["stage"], agent, tuple(m["map"] for m in r["maps"])), r["run"])
            if first != r["run"]:  # a second run of the same stage on the same map (another learning rate, ...)
                agent = f"{agent} [{r['run']}]"
        maps = out.setdefault(label, {}).setdefault(agent, {})
        for m in r["maps"]:
            maps[_map_label(m["map"])] = m
    return out


def stage1_map_rows(stages: dict, keys=("reward", "goal_hits", "distance_inefficiency")) -> list[dict]:
    """Stage 1 (static goal and spawn) on each static map with a trained run, from ``stages.json``:
    ours (the first run on the map; a second one, e.g. another learning rate, is left out), the
    wall follower and the oracle on the same map, ``mean ± std`` over the episodes, in run order."""
    rows = [r for r in stages["rows"] if r["stage"] == 1 and r["eval_set"] == "train_map"]
    base = {(r["agent"], r["maps"][0]["map"]): r for r in rows if r["kind"] == "baseline"}
    out, seen = [], set()
    for r in (r for r in rows if r["kind"] == "trained"):
        mp = r["maps"][0]["map"]
        if mp in seen:
            continue
        seen.add(mp)
        row = {"map": _map_label(mp), "run": r["run"], "env steps": r["env_steps"]}
        for who, agent in (("ours", None), ("wall follower", "wall-follower"), ("oracle", "oracle")):
            src = r if agent is None else base.get((agent, mp))
            for k in keys:
                row[f"{who}: {METRIC_LABELS.get(k, k)}"] = mean_std(src, k) if src else "–"
        out.append(row)
    return out


def stage1_map_sentence(stages: dict) -> str:
    """How stage 1 went over the static maps: the mean goal hits per episode of ours, the wall
    follower and the oracle over the maps with a trained run, and on how many maps ours has more
    goal hits than the wall follower and at least half the oracle's."""
    rows = [r for r in stages["rows"] if r["stage"] == 1 and r["eval_set"] == "train_map"]
    base = {(r["agent"], r["maps"][0]["map"]): r for r in rows if r["kind"] == "baseline"}
    ours = {}
    for r in rows:
        if r["kind"] == "trained":
            ours.setdefault(r["maps"][0]["map"], r)
    trios = [(_num(r["mean"]["goal_hits"]), _num(base[("wall-follower", mp)]["mean"]["goal_hits"]),
              _num(base[("oracle", mp)]["mean"]["goal_hits"]))
             for mp, r in ours.items() if ("wall-follower", mp) in base and ("oracle", mp) in base]
    if not trios:
        return "No stage-1 run has been evaluated next to the wall follower and the oracle yet."
    g = np.array(trios)
    beat, half = int((g[:, 0] > g[:, 1]).sum()), int((g[:, 0] >= 0.5 * g[:, 2]).sum())
    steps = sorted({int(r["env_steps"]) for r in ours.values()})
    span = f"{steps[0]:,}" if len(steps) == 1 else f"{steps[0]:,}–{steps[-1]:,}"
    return (f"Stage 1 on {len(g)} static maps ({span} env steps per run): ours hits the goal "
            f"{g[:, 0].mean():.1f} times per episode on average over the maps, the wall follower "
            f"{g[:, 1].mean():.1f}, the oracle {g[:, 2].mean():.1f}; ours has more goal hits than the wall "
            f"follower on {beat} of the {len(g)} maps and at least half the oracle's on {half}.")


def unseen_curves(unseen: dict) -> tuple[dict, dict]:
    """Group ``unseen.json`` for :func:`plot_training_maps`: ``({condition label: {n_train_maps:
    row}}, {baseline: row under the training condition})``."""
    curves, refs = {}, {}
    for r in unseen["rows"]:
        if r["kind"] == "trained":
            curves.setdefault(condition_label(r["condition"]), {})[int(r["n_train_maps"])] = r
        elif r["condition"]["apples"] and r["condition"]["random_textures"]:
            refs[r["agent"]] = r
    first = _COND_LABELS[(True, True)]
    return dict(sorted(curves.items(), key=lambda kv: kv[0] != first)), refs


def _pct(summary: dict, key: str = "shortest_path_choice") -> str:
    m, s = summary["mean"].get(key), summary["std"].get(key)
    if m is None or not np.isfinite(m):
        return "–"
    return f"{100 * m:.1f} ± {100 * (s or 0.0):.1f} %"


def planning_rows(planning: dict) -> list[dict]:
    """§5.5.1 table from ``planning.json``: per map, the thesis' shortest-path choice rate beside
    ours (every trained run) and the scripted agents', as ``mean ± std %`` over the episodes with
    a decided choice (their number in brackets)."""
    thesis = planning.get("thesis") or {k: {"mean": m, "std": s} for k, (m, s) in THESIS_PLANNING.items()}
    rows = []
    for pm in planning["maps"]:
        t = thesis.get(pm)
        row = {"map": pm, "thesis (1000 maps)": f"{100 * t['mean']:.1f} ± {100 * t['std']:.1f} %" if t else "–"}
        sel = [r for r in planning["rows"] if r.get("planning_map") == pm]
        sel.sort(key=lambda r: (r["kind"] != "trained", -(r["n_train_maps"] or 0)))
        for r in sel:
            col = (f"ours ({r['n_train_maps']} maps)" if r["kind"] == "trained"
                   else AGENT_STYLE.get(r["agent"], {}).get("label", r["agent"]).split(" (")[0])
            row[col] = f"{_pct(r)} ({r['n'].get('shortest_path_choice', 0)})"
        rows.append(row)
    return rows


def placeholder(text: str, figsize=(7.0, 1.2)):
    """A small figure that says what is missing (a page reads whatever results exist)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=figsize)
    ax.axis("off")
    ax.text(0.5, 0.5, text, ha="center", va="center", fontsize=10, wrap=True)
    return fig


def central_share(attention, frac: float = 1 / 3) -> np.ndarray:
    """Fraction of each attention map's mass (T, H, W) in the central ``frac`` of the image
    columns (Fig 5.7: "a small band in the middle of the image"); ``frac`` for a uniform map.

    >>> float(central_share(np.ones((1, 84, 84)))[0]) == 1 / 3
    True
    """
    a = np.asarray(attention, np.float64)
    if a.ndim != 3:
        raise ValueError(f"attention must be (T, H, W), got shape {a.shape}")
    if not 0.0 < frac <= 1.0:
        raise ValueError(f"frac must lie in (0, 1], got {frac!r}")
    W = a.shape[2]
    lo = int(round(W * (1 - frac) / 2))
    hi = W - lo
    tot = a.sum(axis=(1, 2))
    mid = a[:, :, lo:hi].sum(axis=(1, 2))
    return np.where(tot > 0, mid / np.where(tot > 0, tot, 1.0), np.nan)


def _fmt(v, digits: int = 2) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def status_sentence(found: dict, curves: dict | None) -> str:
    """Which results files the page found (and where), and how far every planned run trained."""
    from .. import config

    parts = []
    com = [n for n, v in found.items() if v[2] == "committed"]
    qk = [n for n, v in found.items() if v[2] == "quick"]
    miss = [n for n in RESULT_FILES if n not in found]
    if com:
        parts.append("Committed results (`book/results/nav/`): " + ", ".join(f"`{n}`" for n in com) + ".")
    if qk:
        parts.append("Quick-mode files of tiny runs (`_build/results/nav/`, shown only to exercise "
                     "this page; they say nothing about learning): " + ", ".join(f"`{n}`" for n in qk) + ".")
    if miss:
        parts.append("Not there yet: " + ", ".join(f"`{n}`" for n in miss) + " — the parts of the page "
                     "that need them say so.")
    if curves is not None:
        rows = run_rows(curves)
        done = [r["run"] for r in rows if r["status"] == "done"]
        part = [f"{r['run']} ({r['env steps']:,} of {r['budget']:,} steps)" for r in rows if r["status"] == "partial"]
        none = [r["run"] for r in rows if r["status"] == "not started"]
        if done:
            parts.append("Runs that reached their budget: " + ", ".join(done) + ".")
        if part:
            parts.append("Partial runs (still training when collected): " + ", ".join(part) + ".")
        if none:
            parts.append("Planned runs with no checkpoint yet: " + ", ".join(none) + ".")
        most = max((r["env steps"] for r in rows), default=0)
        parts.append(f"The longest run has {most:,} env steps, {100 * most / THESIS_STEPS:.2g} % of the "
                     "thesis' budget of 10^8 (App. A).")
    elif config.QUICK:
        parts.append("No run list (`curves.json`) was found.")
    return " ".join(parts)


def stage_sentences(per_stage: dict) -> str:
    """One sentence per stage of Fig 5.4: every trained run's mean reward, goal hits, Latency
    1:>1 and Distance-inefficiency over its maps, then the wall follower's and the oracle's."""
    keys = ("reward", "goal_hits", "latency_1_gt_1", "distance_inefficiency")
    digits = (1, 1, 2, 2)

    def avg(maps, key):
        vals = [_num(m["mean"].get(key)) for m in maps.values()]
        vals = [v for v in vals if np.isfinite(v)]
        return float(np.mean(vals)) if vals else float("nan")

    def four(maps):
        return " / ".join(_fmt(avg(maps, k), d) for k, d in zip(keys, digits))

    out = []
    for label, agents in per_stage.items():
        head = label[0].upper() + label[1:]
        refs = "; ".join(f"{AGENT_STYLE[a]['label'].split(' (')[0]} {four(agents[a])}"
                         for a in ("wall-follower", "oracle") if a in agents)
        trained = [a for a in agents if a.startswith("NavA3C+D1D2L")]
        if not trained:
            out.append(f"*{head}*: no trained run collected yet ({refs}).")
            continue
        ours = "; ".join(("ours" if a == "NavA3C+D1D2L" else "ours " + a[len("NavA3C+D1D2L "):])
                         + f" {four(agents[a])}" for a in trained)
        out.append(f"*{head}*: {ours}; {refs}.")
    if not out:
        return "No stage results yet."
    return ("Means over each stage's maps, as reward / goal hits / Latency 1:>1 / "
            "Distance-inefficiency (n/a: too few episodes with two goal hits).\n\n" + "\n\n".join(out))


def planning_sentence(planning: dict) -> str:
    """The §5.5.1 comparison in words: ours (the run with the most training maps) against the
    thesis and against chance (50 %) on each planning map."""
    thesis = planning.get("thesis") or {}
    trained = [r for r in planning["rows"] if r["kind"] == "trained"]
    wall = {r.get("planning_map"): r for r in planning["rows"] if r["agent"] == "wall-follower"}
    wf = ", ".join(f"{_pct(wall[pm])} on the {pm} map" for pm in planning["maps"] if pm in wall)
    wf = (f" The left-hand wall follower, which has no map and always turns the same way at a "
          f"junction, scores {wf}.") if wf else ""
    orc = {r.get("planning_map"): r for r in planning["rows"] if r["agent"] == "oracle"}
    oc = ", ".join(f"{_pct(orc[pm])} on the {pm} map" for pm in planning["maps"] if pm in orc)
    wf += f" The BFS oracle, which plans on the true map, scores {oc}." if oc else ""
    if not trained:
        return ("No trained stage-5 agent has been evaluated on the planning maps yet; the table "
                "shows the thesis' numbers and the scripted agents only." + wf)
    n = max(r["n_train_maps"] or 0 for r in trained)
    parts = []
    for pm in planning["maps"]:
        r = next((r for r in trained if r.get("planning_map") == pm and r["n_train_maps"] == n), None)
        if r is None:
            continue
        m, sd = r["mean"].get("shortest_path_choice"), r["std"].get("shortest_path_choice")
        k = r["n"].get("shortest_path_choice", 0)
        t = thesis.get(pm, {})
        if m is None:
            parts.append(f"on the {pm} map no episode of ours made a decided choice")
            continue
        parts.append(f"on the {pm} map ours takes the shorter route {100 * m:.1f} ± {100 * (sd or 0):.1f} % of "
                     f"the time ({k} episodes; thesis {100 * t.get('mean', float('nan')):.1f} %)")
    return (f"Trained on {n} maps, " + "; ".join(parts) + ". A planner would score 100 %, a coin 50 %."
            + wf)


def plot_history(ax, history: list[dict], keys, labels=None, x: str = "env_steps", ylabel: str | None = None):
    """Several logged quantities of one training ``history`` (:func:`navlit.nav.a2c.train`)
    against env steps, one colour each (the live run's losses)."""
    colors = [viz.COLORS[c] for c in ("blue", "orange", "green", "vermillion", "purple", "sky")]
    labels = list(keys) if labels is None else list(labels)
    xs = np.array([h[x] for h in history], float)
    for c, (k, lab) in enumerate(zip(keys, labels)):
        ax.plot(xs, [h[k] for h in history], marker="o", ms=3, color=colors[c % len(colors)], label=lab)
    ax.set_xlabel({"env_steps": "environment steps", "episode": "episode"}.get(x, x))
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    return ax


# ------------------------------------------------------------------------------ the verdict
def _ci(summary: dict, key: str) -> tuple[float, float, int]:
    """(mean, std, n) of one metric of an evaluation dict (n: episodes where it is defined)."""
    m = _num(summary["mean"].get(key))
    s = _num(summary["std"].get(key), 0.0)
    n = int((summary.get("n") or {}).get(key) or 0)
    return m, s, n


def exploitation_verdict(agent: dict, wall_follower: dict, oracle: dict) -> dict:
    """Does an agent exploit its knowledge of the map on these mazes (§5.4.2, §5.5)?

    Two tests on evaluation dicts (:func:`navlit.nav.evaluate.evaluate`):

    * **Latency 1:>1 above the wall follower's** — the thesis reads Latency 1:>1 > 1 as map
      exploitation, but a mean of ratios is above 1 even for an agent without memory (the left-hand
      wall follower's is), so the agent's mean must exceed the wall follower's by more than two
      standard errors of the difference, √(s_a²/n_a + s_w²/n_w), over the episodes with ≥ 2 hits.
    * **Distance-inefficiency closer to the oracle than to the wall follower** — the agent's
      mean lies below the midpoint of the two references' means (the map-less wall follower sets
      the "no map" level, the BFS oracle the "perfect map" level).

    Returns
    -------
    dict with ``latency``, ``latency_n``, ``latency_wall``, ``latency_oracle`` (means),
    ``latency_margin`` (agent − wall follower, in standard errors), ``latency_above_1`` (mean
    − 2 standard errors > 1), ``latency_beats_wall`` (bool, or None when fewer than two episodes
    define it for either agent), ``ineff`` / ``ineff_wall`` / ``ineff_oracle``,
    ``ineff_near_oracle`` (bool or None), ``decided`` (both tests defined) and ``exploits``
    (both tests true).
    """
    lat, s_a, n_a = _ci(agent, "latency_1_gt_1")
    lat_w, s_w, n_w = _ci(wall_follower, "latency_1_gt_1")
    beats = margin = above = None
    if n_a >= 2 and np.isfinite(lat):
        above = bool(lat - 2.0 * s_a / math.sqrt(n_a) > 1.0)
        if n_w >= 2 and np.isfinite(lat_w):
            se = math.sqrt(s_a ** 2 / n_a + s_w ** 2 / n_w)
            margin = (lat - lat_w) / se if se > 0 else (math.inf if lat > lat_w else -math.inf)
            beats = bool(margin > 2.0)
    ine = _num(agent["mean"].get("distance_inefficiency"))
    ine_w = _num(wall_follower["mean"].get("distance_inefficiency"))
    ine_o = _num(oracle["mean"].get("distance_inefficiency"))
    near = None
    if np.isfinite(ine) and np.isfinite(ine_w) and np.isfinite(ine_o):
        near = bool(ine < 0.5 * (ine_w + ine_o))
    return {"latency": lat, "latency_n": n_a, "latency_above_1": above, "latency_beats_wall": beats,
            "latency_margin": margin, "latency_wall": lat_w,
            "latency_oracle": _num(oracle["mean"].get("latency_1_gt_1")),
            "ineff": ine, "ineff_wall": ine_w, "ineff_oracle": ine_o, "ineff_near_oracle": near,
            "decided": beats is not None and near is not None, "exploits": bool(beats and near)}


def verdict_sentence(v: dict, what: str = "Our agent") -> str:
    """The answer of :func:`exploitation_verdict` as one plain sentence about ``what``."""
    if v["latency_beats_wall"] is None:
        lat = (f"{what} reached the goal twice in too few episodes ({v['latency_n']}) to compare its "
               "Latency 1:>1 with the wall follower's")
    else:
        lat = (f"{what} has a Latency 1:>1 of {v['latency']:.2f} over {v['latency_n']} episodes "
               f"(wall follower {v['latency_wall']:.2f}, oracle {v['latency_oracle']:.2f}), "
               + ("clearly above" if v["latency_beats_wall"] else "not clearly above")
               + " the wall follower's")
    if v["ineff_near_oracle"] is None:
        ine = "its Distance-inefficiency is undefined"
    else:
        ine = (f"its Distance-inefficiency is {v['ineff']:.2f}, against {v['ineff_wall']:.2f} for "
               f"the wall follower and {v['ineff_oracle']:.2f} for the oracle, "
               + ("closer to the oracle" if v["ineff_near_oracle"] else "closer to the wall follower"))
    if v["exploits"]:
        end = "it exploits the map"
    elif v.get("decided", True):
        end = "there is no evidence that it exploits a map"
    else:
        end = "these episodes cannot decide whether it exploits a map"
    return f"{lat}; {ine}: {end}."


def verdict_report(verdicts: dict, source: str = "committed", partial: bool = False,
                   stages: dict | None = None) -> str:
    """The page's answer in Markdown: one :func:`verdict_sentence` per stage-5 run
    (``{n_train_maps: exploitation_verdict(...)}`` on the unseen maps), the overall verdict, where
    the numbers come from, and — for contrast, as in the thesis — the stage 3/4 runs of
    ``stages.json`` on their own training map."""
    lines = []
    if verdicts:
        lines = [f"* **{n} training maps** — " + verdict_sentence(v, "The agent") for n, v in verdicts.items()]
        yes = [str(n) for n, v in verdicts.items() if v["exploits"]]
        if yes:
            end = f"the agents trained on {', '.join(yes)} maps pass both tests."
        elif any(v["decided"] for v in verdicts.values()):
            end = ("none of our stage-5 agents passes both tests on unseen mazes: as in the thesis, there "
                   "is no evidence of map exploitation.")
        else:
            end = "these runs cannot decide it (too few episodes with two goal hits)."
        lines.append("\n**Verdict on unseen maps:** " + end)
        if source != "committed":
            lines.append("\n(Read from quick-mode files of tiny runs: not results.)")
        elif partial:
            lines.append("\n(Read from partial runs, still short of their budgets.)")
    else:
        lines.append("No trained stage-5 agent has been evaluated on the unseen maps yet, so the verdict "
                     "cannot be computed here.")
    for r in (stages or {"rows": []})["rows"]:
        if r["kind"] != "trained" or r["stage"] not in (3, 4):
            continue
        base = {b["agent"]: b for b in stages["rows"] if b["kind"] == "baseline" and b["stage"] == r["stage"]}
        if "wall-follower" in base and "oracle" in base:
            v = exploitation_verdict(r, base["wall-follower"], base["oracle"])
            lines.append(f"\n*For comparison, on its own training map ({r['run']}, random goal):* "
                         + verdict_sentence(v, "the agent"))
    return "\n".join(lines)


def action_names(actions) -> list[str]:
    """Names of action indices (:data:`navlit.nav.env.ACTIONS`)."""
    return [ACTIONS[int(a)] for a in np.asarray(actions).reshape(-1)]


# ------------------------------------------------------------------------------ Fig 5.6: paths on the planning maps
#: Colours of a trip's route on the planning maps (Fig 5.6).
ROUTE_STYLE = {1: dict(color=viz.COLORS["blue"], label="shortest route"),
               0: dict(color=viz.COLORS["vermillion"], label="longer route"),
               -1: dict(color="0.55", label="undecided")}


def planning_paths(agent, maze, episodes: int = 1, config: NavConfig | None = None, seed: int = 0) -> dict:
    """Fig 5.6 data: the trips of ``agent`` on a planning map (§5.5.1), each with its route choice.

    Runs ``episodes`` episodes side by side (:func:`navlit.nav.evaluate.run_episodes`, episode
    ``e`` with env seed ``SeedSequence(seed).spawn(episodes)[e]``) and cuts each into trips, from
    every (re)spawn to the next goal hit or the episode's end (:func:`navlit.nav.metrics.trips`);
    each trip's choice is that of :func:`navlit.nav.metrics.trip_choice`, so the counts are the
    ones behind the shortest-path choice rate of ``planning.json``.

    Parameters
    ----------
    agent : an :class:`~navlit.nav.agents.Agent` or a scripted agent's name.
    maze : the planning :class:`~navlit.nav.mazes.Maze` (:func:`navlit.nav.mazes.planning_maps`).
    episodes : episodes run.
    config : :class:`~navlit.nav.env.NavConfig`; default stage 1's rules (the goal and spawn of
        the map file, as in the planning evaluation) with 1200-step episodes.
    seed : seed of the episodes; the agent's seed is derived from it.

    Returns
    -------
    dict with ``maze``, ``agent`` (its name), ``episodes``, ``steps`` (per episode), ``trips``: a
    list of dicts ``episode``, ``trip`` (0 = the exploration trip before the first goal hit),
    ``xy`` (n, 2) float positions (x, y) in cells from the spawn on, ``reached`` (ended at the
    goal), ``choice`` (1 shortest route, 0 the longer one, -1 undecided); and the counts over the
    trips after the first goal hit: ``shortest`` and ``decided`` (choice 0 or 1).
    """
    from .agents import make_agent
    from .evaluate import run_episodes
    from .mazes import Maze
    from .metrics import choice_markers, trip_choice, trips

    if isinstance(agent, str):
        agent = make_agent(agent)
    if not (hasattr(agent, "initial_state") and hasattr(agent, "act")):
        raise TypeError(f"agent must have initial_state(env, seed) and act(obs, info, state), "
                        f"got {type(agent).__name__}")
    if not isinstance(maze, Maze):
        raise TypeError(f"maze must be a Maze, got {type(maze).__name__}")
    if isinstance(episodes, bool) or int(episodes) != episodes or episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {episodes!r}")
    config = NavConfig.stage(1) if config is None else config
    if not isinstance(config, NavConfig):
        raise TypeError(f"config must be a NavConfig, got {type(config).__name__}")
    episodes = int(episodes)
    seeds = np.random.SeedSequence(int(seed)).spawn(episodes)
    agent_seed = int(np.random.SeedSequence([int(seed), 0]).generate_state(1, np.uint32)[0])
    traces = run_episodes(agent, [maze] * episodes, config, seeds, agent_seed)
    out, shortest, decided = [], 0, 0
    for e, tr in enumerate(traces):
        xy = np.asarray(tr.xy, np.float64)
        markers: dict = {}
        start = 0
        for k, ((cells, reached), spawn) in enumerate(zip(trips(tr), tr.spawns)):
            key = (int(spawn[0]), int(spawn[1]))
            if key not in markers:
                markers[key] = choice_markers(tr.walls, key, tr.goal)
            choice = trip_choice(cells, reached, *markers[key])
            out.append({"episode": e, "trip": k, "xy": xy[start:start + len(cells)], "reached": bool(reached),
                        "choice": int(choice)})
            start += len(cells)
            if k >= 1 and choice >= 0:
                decided += 1
                shortest += choice
    return {"maze": maze, "agent": getattr(agent, "name", type(agent).__name__), "episodes": episodes,
            "steps": int(config.episode_steps), "trips": out, "shortest": shortest, "decided": decided}


def plot_planning_paths(paths: dict, after_first_hit: bool = True, scale: int = 12, alpha: float = 0.45):
    """Fig 5.6: the paths of each agent (columns) on each planning map (rows), overlaid on the top
    view: blue the trips that took the shortest route, vermillion the longer one, grey
    undecided; the goal orange, the spawn a black dot.

    Parameters
    ----------
    paths : ``{map name: {agent label: planning_paths(...) dict}}``.
    after_first_hit : draw only the trips after the first goal hit (the exploitation phase, where
        an agent with a map would take the shortest route); else every trip.
    scale : pixels per cell of the top view.
    alpha : opacity of each path.

    Returns
    -------
    the figure; each panel's title gives shortest / decided trips after the first hit.
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    from .render import top_down

    if not paths or not all(paths.values()):
        raise ValueError("paths must map each map name to a non-empty {agent: planning_paths(...)} dict")
    maps = list(paths)
    agents = list(dict.fromkeys(a for by_agent in paths.values() for a in by_agent))
    fig, axes = plt.subplots(len(maps), len(agents), figsize=(2.3 * len(agents), 2.45 * len(maps)),
                             squeeze=False, layout="constrained")
    for i, pm in enumerate(maps):
        for j, name in enumerate(agents):
            ax = axes[i, j]
            p = paths[pm].get(name)
            if p is None:
                ax.axis("off")
                continue
            m = p["maze"]
            _image(ax, top_down(m, scale=scale))
            for trip in p["trips"]:
                if (after_first_hit and trip["trip"] == 0) or len(trip["xy"]) < 2:
                    continue
                xy = trip["xy"] * scale - 0.5
                ax.plot(xy[:, 0], xy[:, 1], color=ROUTE_STYLE[trip["choice"]]["color"], lw=0.9, alpha=alpha)
            ax.plot((m.spawns[:, 1] + 0.5) * scale - 0.5, (m.spawns[:, 0] + 0.5) * scale - 0.5, "o",
                    color=viz.COLORS["black"], ms=4)
            n_trips = sum(1 for t in p["trips"] if t["trip"] >= 1)
            ax.set_title(f"{_style(name)['label'].split(' (')[0]}\n{p['shortest']}/{p['decided']} shortest"
                         f" ({n_trips} trips)", fontsize=8)
        axes[i, 0].set_ylabel(pm)
    handles = [Line2D([], [], color=s["color"], lw=1.5, label=s["label"]) for s in ROUTE_STYLE.values()]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8)
    return fig


def planning_path_rows(paths: dict) -> list[dict]:
    """One row per map and agent of :func:`plot_planning_paths`' input: episodes, trips after the
    first goal hit, how many of them were decided and how many took the shortest route."""
    rows = []
    for pm, by_agent in paths.items():
        for name, p in by_agent.items():
            later = [t for t in p["trips"] if t["trip"] >= 1]
            rows.append({"map": pm, "agent": name, "episodes": p["episodes"], "steps": p["steps"],
                         "trips after the first hit": len(later), "decided": p["decided"],
                         "shortest": p["shortest"],
                         "shortest %": 100.0 * p["shortest"] / p["decided"] if p["decided"] else None})
    return rows


def planning_paths_sentence(paths: dict, who: str, planning: dict | None = None) -> str:
    """Fig 5.6 in words: per agent, how many of the decided trips after the first goal hit took
    the shortest route on each map (the figure's episodes), and — where ``planning`` (the
    ``planning.json`` data) holds the trained run — its rate over all that file's episodes, as
    the thesis' caption sets one episode beside the 100-episode rate. ``who`` names the trained
    model shown."""
    if not paths:
        raise ValueError("paths is empty")
    any_p = next(iter(next(iter(paths.values())).values()))
    n_ep = any_p["episodes"]
    eps = "this episode" if n_ep == 1 else f"these {n_ep} episodes"
    head = (f"In {eps} of {any_p['steps']} steps per map (NavA3C+D1D2L: {who}), the trips after the "
            "first goal hit took the shortest route")
    agents = list(dict.fromkeys(a for by_agent in paths.values() for a in by_agent))
    parts = []
    for name in agents:
        counts = []
        for pm, by_agent in paths.items():
            p = by_agent.get(name)
            if p is None:
                continue
            pct = f", {100 * p['shortest'] / p['decided']:.0f} %" if p["decided"] else ""
            counts.append(f"{p['shortest']} of {p['decided']} on the {pm} map{pct}")
        parts.append(f"{_style(name)['label'].split(' (')[0]}: " + "; ".join(counts))
    text = head + " (decided trips) — " + ". ".join(parts) + "."
    trained = [r for r in (planning or {}).get("rows", []) if r.get("kind") == "trained"]
    if trained:
        n = max(r["n_train_maps"] or 0 for r in trained)
        rates = [f"{_pct(r)} on the {r['planning_map']} map" for pm in paths for r in trained
                 if r.get("planning_map") == pm and r["n_train_maps"] == n]
        if rates:
            text += (f" Over the {planning.get('episodes')} episodes per map of `planning.json`, the agent "
                     f"trained on {n} maps chose the shortest route " + ", ".join(rates) + " (table above).")
    return text


# ------------------------------------------------------------------------------ the speed of the world and the trainers
_BENCH_LABELS = {"env_fps": "one env (NavMazeEnv)", "vec_env_fps": "vectorised env (VecNavMazeEnv)",
                 "train_steps_per_s": "A2C training, all cores", "train_steps_per_s_1_worker": "A2C training, 1 worker",
                 "a3c_steps_per_s": "A3C training, all cores", "vizdoom_fps": "ViZDoom (peer)",
                 "miniworld_fps": "MiniWorld (peer)"}


def bench_rows(bench: dict) -> list[dict]:
    """The measured rows of ``bench.json`` (``python -m navlit.bench nav --save``) as a table: the
    wall-clock rate (median), its CPU-time rate, the load average it ran under and the setup, or
    why a row could not be measured."""
    rows = []
    for r in bench["rows"]:
        if r["metric"] not in _BENCH_LABELS:
            continue
        v, c = r.get("value"), r.get("cpu_rate")
        rows.append({"what": _BENCH_LABELS[r["metric"]], "key": r["metric"],
                     "wall-clock rate": "–" if v is None else f"{v:,.0f}",
                     "per CPU second": "–" if c is None else f"{c:,.0f}", "unit": r["unit"],
                     "load (1 min)": r.get("load_avg_1m"),
                     "setup": r.get("setup") or r.get("status", "")})
    return rows


def _target(ok) -> str:
    return {True: "meets", False: "misses", None: "cannot be checked against"}[ok]


def bench_sentence(bench: dict, prov: dict) -> str:
    """``bench.json`` in words: where and under which load it was measured, the env's frames/s
    against its 20,000 target and the peers (5× the fastest; also the back-to-back pairs with
    ViZDoom, which see the same load), the training env-steps/s against the 1,000 target, and A2C
    against A3C (which trainer is faster here, and which the book uses)."""
    r = {row["metric"]: row for row in bench["rows"]}
    mach = prov.get("machine", {})
    loads = [row.get("load_avg_1m") for row in bench["rows"] if row.get("load_avg_1m") is not None]
    load = (f"{min(loads):.1f}–{max(loads):.1f}" if loads and min(loads) != max(loads)
            else f"{loads[0]:.1f}" if loads else str(mach.get("load_avg_1m", "?")))

    def rate(key, unit=""):
        row = r.get(key) or {}
        if row.get("value") is None:
            return row.get("status", "not measured")
        c = row.get("cpu_rate")
        return (f"{row['value']:,.0f}{unit} wall clock" + (f" ({c:,.0f} per CPU second)" if c else ""))

    busy = bool(loads) and max(loads) >= float(mach.get("cores") or 1)  # at least one other busy process per core
    parts = [f"Measured on {prov.get('date', '?')[:10]} on {mach.get('cores', '?')} cores ({mach.get('cpu', '?')}) "
             f"at a load average of {load}"
             + (" — other jobs shared the cores, so the wall-clock rates are lower than on an idle machine and the "
                "per-CPU-second rates are the steadier numbers." if busy else
                ", i.e. on an otherwise idle machine.")]
    env = r.get("env_fps", {})
    t_env = env.get("target", 20_000)
    cpu_ok = None if env.get("cpu_rate") is None else env["cpu_rate"] >= t_env
    parts.append(f"One environment renders 84×84 RGB and depth and steps at {rate('env_fps', ' frames/s')}: it "
                 f"{_target(env.get('meets_target'))} the {t_env:,} frames/s target on the wall clock and "
                 f"{_target(cpu_ok)} it per CPU second. The vectorised env does {rate('vec_env_fps', ' env-steps/s')} "
                 "on one core.")
    peers = []
    for key, name in (("vizdoom_fps", "ViZDoom"), ("miniworld_fps", "MiniWorld")):
        row = r.get(key)
        if row is None:
            continue
        if row.get("value") is None:
            peers.append(f"{name} is {row.get('status', 'not available')}")
        else:
            peers.append(f"{name} runs at {rate(key, ' frames/s')}")
    if peers:
        parts.append("Peers in the same process, headless, one core: " + "; ".join(peers) + "."
                     + (" ViZDoom runs as two processes, its engine and this client, and its per-CPU-second "
                        "rate counts both." if (r.get("vizdoom_fps") or {}).get("value") else ""))
    ratio = r.get("ratio_vs_fastest_peer", {})
    if ratio.get("value") is not None:
        cr = ratio.get("cpu_ratio")
        tgt = ratio.get("target", 5)
        parts.append(f"navlit is {ratio['value']:.1f}× the fastest peer ({ratio['peer']}) on the wall clock"
                     + (f" and {cr:.1f}× per CPU second" if cr else "") + f": it {_target(ratio['value'] >= tgt)}"
                     f" the {tgt:.0f}× target on the wall clock"
                     + (f" and {_target(cr >= tgt)} it per CPU second." if cr else "."))
    elif ratio:
        parts.append(f"The ratio to the peers is {ratio.get('status', 'not available')}.")
    inter = r.get("ratio_interleaved_vizdoom", {})
    if inter.get("value") is not None:
        tgt, cr = inter.get("target", 5), inter.get("cpu_ratio")
        parts.append(f"Timed in {inter.get('repeats')} back-to-back pairs on the same core, so that both see the "
                     f"same load, navlit is {inter['value']:.1f}× ViZDoom on the wall clock (pairs "
                     f"{inter['min']:.1f}–{inter['max']:.1f}×)" + (f" and {cr:.1f}× per CPU second" if cr else "")
                     + f": it {_target(inter['value'] >= tgt)} the {tgt:.0f}× target on the wall clock"
                     + (f" and {_target(cr >= tgt)} it per CPU second." if cr else "."))
        if cr and cr > 1.2 * inter["value"]:
            parts.append(f"In those pairs ViZDoom's chunks got {cr / inter['value']:.1f}× the share of the core that "
                         "ours got (its engine and client wake each other every frame, which the scheduler of a "
                         "loaded core probably favours over a process that computes without pause), so on this "
                         "machine the wall-clock ratio measures how the core is shared more than the work per frame.")
    elif inter:
        parts.append(f"The back-to-back comparison with ViZDoom is {inter.get('status', 'not available')}.")
    tr = r.get("train_steps_per_s", {})
    t_tr = tr.get("target", 1_000)
    tr_cpu_ok = None if tr.get("cpu_rate") is None else tr["cpu_rate"] * (mach.get("cores") or 1) >= t_tr
    parts.append(f"End-to-end A2C training (rollout with rendering, network, losses, Adam) runs at "
                 f"{rate('train_steps_per_s', ' env-steps/s')}: it {_target(tr.get('meets_target'))} the {t_tr:,} "
                 f"target on the wall clock; per CPU second times the {mach.get('cores', '?')} cores (the rate on "
                 f"idle cores) it {_target(tr_cpu_ok)} it.")
    a3 = r.get("a3c_steps_per_s", {})
    if a3.get("value") is not None and tr.get("value") is not None:
        faster = "A2C" if tr["value"] >= a3["value"] else "A3C"
        k = max(tr["value"], a3["value"]) / min(tr["value"], a3["value"])
        cpu_a2, cpu_a3 = tr.get("cpu_rate"), a3.get("cpu_rate")
        cpu = (f", and {cpu_a2:,.0f} against {cpu_a3:,.0f} env-steps per CPU second" if cpu_a2 and cpu_a3 else "")
        spread = float(tr.get("spread_pct") or 0.0) / 100.0
        if k - 1.0 <= spread:  # the difference is inside the spread of A2C's own timings
            verdict = (f"the two are about as fast here: {k:.2f}× apart on the wall clock, within the "
                       f"{100 * spread:.0f} % spread of A2C's timings{cpu}; the book trains with A2C, which is "
                       "the trainer that resumes a killed run bit for bit.")
        else:
            verdict = (f"{faster} is {k:.1f}× faster here on the wall clock{cpu}; the book trains with A2C, which "
                       + ("is also" if faster == "A2C" else "is not faster but is") + " the trainer that resumes "
                       "a killed run bit for bit.")
        parts.append(f"The asynchronous A3C trainer does {rate('a3c_steps_per_s', ' env-steps/s')} on the same envs and "
                     "cores, so " + verdict)
    return " ".join(parts)
