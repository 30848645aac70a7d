"""Figures and tables of Chapter 7: the architecture (:func:`architecture_figure`, the counterpart
of Fig 7.1), one episode of the hybrid navigator with the map being built, the plan and the path
(:func:`run_snapshots` records, :func:`plot_snapshots` draws), and the results tables
(:func:`unseen_table`, :func:`planning_table`) over whatever agent rows the result files hold.

Used in Chapter 7 (book/hybrid/index).
"""

from __future__ import annotations

import numpy as np

from .agent import HybridAgent

__all__ = ["run_snapshots", "plot_snapshots", "architecture_figure", "layer_names", "agent_label", "unseen_table",
           "planning_table", "results_sentence", "success_rate"]


def run_snapshots(maze, at=(40, 150, 600), *, seed: int = 0, config=None, agent=None) -> list[dict]:
    """Run one episode on ``maze`` and keep, at the steps ``at``: the cell map (H, W) int8, the
    remembered goal cell, the planner's waypoints, the path so far (k, 2) xy, the true goal.

    Raises ValueError when a step of ``at`` is not inside the episode."""
    from ..nav.env import NavConfig, VecNavMazeEnv

    at = sorted(int(t) for t in at)
    if not at or at[0] < 0:
        raise ValueError(f"at must be steps >= 0 of the episode, got {at}")
    cfg = config or NavConfig(episode_steps=at[-1] + 1)
    if at[-1] >= cfg.episode_steps:
        raise ValueError(f"at must be steps in [0, {cfg.episode_steps}), got {at}")
    env = VecNavMazeEnv(maze, 1, cfg, seed=seed)
    agent = agent or HybridAgent()
    obs, info = env.reset()
    state = agent.initial_state(env)
    path, out = [info["pose"][0, :2].copy()], []
    for t in range(at[-1] + 1):
        a, state = agent.act(obs, info, state)
        if t in at:
            out.append({"step": t, "cells": state.map.cells[0].copy(), "goal_memory": state.goal.cell[0].copy(),
                        "waypoints": state.planner.waypoints[0, :state.planner.n[0]].copy(),
                        "mode": int(state.planner.mode[0]), "path": np.array(path), "goal": env.goal[0].copy(),
                        "pose": info["pose"][0].copy()})
        obs, _, _, info = env.step(a)
        path.append(np.where(info["spawned"][0], np.nan, info["pose"][0, :2]))
        if info["spawned"][0]:
            path.append(info["pose"][0, :2].copy())
    return out


def plot_snapshots(snaps, axes=None):
    """Map (unknown grey, free white, wall black), path (blue), plan (orange), goal (star) per snapshot."""
    import matplotlib.pyplot as plt

    if axes is None:
        _, axes = plt.subplots(1, len(snaps), figsize=(3.2 * len(snaps), 3.4))
    axes = np.atleast_1d(axes)
    for ax, s in zip(axes, snaps):
        img = np.choose(s["cells"] + 1, [0.6, 1.0, 0.0]).astype(float)
        H, W = img.shape
        # origin given explicitly: the book's style draws images with origin "lower"
        ax.imshow(img, cmap="gray", vmin=0, vmax=1, extent=(0, W, H, 0), origin="upper")
        ax.grid(False)
        p = s["path"]
        ax.plot(p[:, 0], p[:, 1], color="#0072B2", lw=1.2, label="path")
        if len(s["waypoints"]):
            w = np.vstack([s["pose"][None, :2], s["waypoints"][:, ::-1] + 0.5])
            ax.plot(w[:, 0], w[:, 1], color="#E69F00", lw=2, label="plan")
        g = s["goal"]
        ax.plot(g[1] + 0.5, g[0] + 0.5, "*", color="#D55E00", ms=12, label="goal")
        known = "goal known" if s["goal_memory"][0] >= 0 else "exploring"
        ax.set_title(f"step {s['step']}: {known}")
        ax.set_xticks([])
        ax.set_yticks([])
    axes[-1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    return axes


def layer_names(agent=None) -> dict:
    """The navlit classes of the three layers of ``agent`` (a :class:`~.agent.HybridAgent`;
    default: the inverse-model hybrid): ``{"map": ..., "planner": ..., "controller": ...}``."""
    from .mapping import BPMap, InverseModelMap, OracleMap

    agent = agent if agent is not None else HybridAgent()
    if not isinstance(agent, HybridAgent):
        raise TypeError(f"agent must be a HybridAgent, got {type(agent).__name__}")
    maps = {"inverse": InverseModelMap, "bp": BPMap, "oracle": OracleMap}
    ctrl = agent.controller
    ctrl_name = "PurePursuit" if ctrl is None else getattr(ctrl, "__name__", type(ctrl).__name__)
    return {"map": maps[agent.map_kind].__name__, "planner": "Planner", "controller": ctrl_name}


def architecture_figure(agent=None, ax=None):
    """Counterpart of Fig 7.1: the hierarchical hybrid, classical mapping and planning above a
    low-level controller, with the navlit class of each layer (:func:`layer_names`) and what
    flows between the layers and the maze world. Returns the axes."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyBboxPatch

    from .. import viz

    names = layer_names(agent)
    if ax is None:
        _, ax = plt.subplots(figsize=(8.6, 4.6))
    c = viz.COLORS
    boxes = {  # name: (x, y, w, h, colour, title, detail)
        "map": (0.05, 0.70, 0.40, 0.22, c["blue"], "Mapping (classical)",
                f"{names['map']}: occupancy grid from depth\n+ pose, eq (2.8); GoalMemory"),
        "plan": (0.05, 0.39, 0.40, 0.22, c["blue"], "Planning (classical)",
                 f"{names['planner']}: Dijkstra to the goal,\nfrontiers while it is unknown"),
        "ctrl": (0.05, 0.08, 0.40, 0.22, c["vermillion"], "Control (low level)",
                 f"{names['controller']}: pose -> next waypoint,\n4 discrete actions"),
        "env": (0.68, 0.08, 0.28, 0.84, c["black"], "Maze world (Ch 5)",
                "VecNavMazeEnv:\n84 x 84 RGB-D image,\npose, reward"),
    }
    for x, y, w, h, col, title, detail in boxes.values():
        ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.01", fc="white", ec=col, lw=2))
        ax.text(x + w / 2, y + h - 0.045, title, ha="center", va="top", fontsize=10, weight="bold", color=col)
        ax.text(x + w / 2, y + (0.03 if h < 0.5 else h / 2 - 0.06), detail, ha="center", va="bottom",
                fontsize=8.2)

    def arrow(a, b, label, dy=0.0, ha="left"):
        ax.annotate("", xy=b, xytext=a, arrowprops=dict(arrowstyle="->", lw=1.4, color="0.25"))
        x = (a[0] + b[0]) / 2 if ha == "center" else a[0] + 0.012
        ax.text(x, (a[1] + b[1]) / 2 + dy, label, fontsize=8, color="0.25", ha=ha, va="center")

    arrow((0.25, 0.70), (0.25, 0.61), "cell map (wall / free / unknown), goal cell")
    arrow((0.25, 0.39), (0.25, 0.30), "waypoints")
    arrow((0.68, 0.81), (0.46, 0.81), "depth row, RGB, pose", dy=0.035, ha="center")
    arrow((0.68, 0.14), (0.46, 0.14), "pose", dy=-0.035, ha="center")
    arrow((0.46, 0.23), (0.68, 0.23), "action", dy=0.035, ha="center")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.axis("off")
    return ax


def agent_label(row: dict) -> str:
    """A row's agent name, with the number of training maps for a trained (NavA3C) row."""
    name = row.get("agent", "?")
    if row.get("kind") == "trained" and row.get("n_train_maps"):
        name += f" ({row['n_train_maps']} maps)"
    return name


def _pm(row, key, digits=2):
    m = (row.get("mean") or {}).get(key)
    if m is None or not np.isfinite(m):
        return "–"
    s = (row.get("std") or {}).get(key)
    return f"{m:.{digits}f}" + (f" ± {s:.{digits}f}" if s is not None and np.isfinite(s) else "")


def success_rate(row: dict) -> float | None:
    """Share of the episodes that reach the goal at least once ("success within the episode"),
    from the per-map rows of one evaluation row; None where a map has more than one episode (its
    mean goal hits do not say how many episodes hit) or the row has no per-map data."""
    maps = row.get("maps") or []
    if not maps or any(m.get("episodes") != 1 for m in maps):
        return None
    return float(np.mean([(m.get("mean") or {}).get("goal_hits", 0.0) >= 1 for m in maps]))


def unseen_table(rows) -> list[dict]:
    """One table row per agent on the unseen maps (mean ± standard deviation over the episodes):
    reward, goal hits, Latency 1:>1, Distance-inefficiency, and the success within the episode
    (:func:`success_rate`, %)."""
    out = []
    for r in rows:
        sr = success_rate(r)
        out.append({"agent": agent_label(r), "kind": r.get("kind", ""), "reward": _pm(r, "reward", 1),
                    "goal hits": _pm(r, "goal_hits", 1), "Latency 1:>1": _pm(r, "latency_1_gt_1"),
                    "Distance-ineff.": _pm(r, "distance_inefficiency"),
                    "success %": None if sr is None else f"{100 * sr:.0f}",
                    "episodes": (r.get("n") or {}).get("reward")})
    return out


def planning_table(rows) -> list[dict]:
    """One table row per agent on the planning maps: the shortest-path choice rate (%) on each map
    and its mean over the maps, and the goal hits per episode averaged over the maps."""
    maps = list(dict.fromkeys(r.get("planning_map") for r in rows if r.get("planning_map")))
    out = {}
    for r in rows:
        key = agent_label(r)
        rec = out.setdefault(key, {"agent": key, "kind": r.get("kind", ""), **{m: None for m in maps}, "_hits": []})
        v = (r.get("mean") or {}).get("shortest_path_choice")
        rec[r.get("planning_map")] = None if v is None else 100.0 * v
        hits = (r.get("mean") or {}).get("goal_hits")
        if hits is not None:
            rec["_hits"].append(hits)
    table = []
    for rec in out.values():
        vals = [rec[m] for m in maps if rec[m] is not None]
        hits = rec.pop("_hits")
        rec["mean %"] = float(np.mean(vals)) if vals else None
        rec["goal hits"] = float(np.mean(hits)) if hits else None
        table.append({k: (f"{v:.1f}" if isinstance(v, float) else v) for k, v in rec.items()})
    return table


def results_sentence(unseen_rows, planning_rows) -> str:
    """The sentence of the Chapter 7 page that reads the results tables: the hybrid's three
    target metrics against Chapter 5's NavA3C+D1D2L (computed from the rows; missing rows are
    said to be missing)."""
    from .claims import NotMeasured, hybrid_targets, nava3c_row, pick_row

    main = {t["metric"]: t for t in hybrid_targets(unseen_rows, planning_rows)}
    try:
        hyb = pick_row(unseen_rows, "hybrid")["mean"]
    except NotMeasured:
        return "The result files hold no hybrid row on the unseen maps yet."
    out = (f"The hybrid's Latency 1:>1 is {main['latency_1_gt_1']['detail']} and its Distance-inefficiency "
           f"{main['distance_inefficiency']['detail']} on the unseen maps, with {hyb['goal_hits']:.1f} goal hits "
           f"per episode")
    try:
        nav = nava3c_row(unseen_rows)
        m = nav["mean"]
        f2 = {k: "–" if m.get(k) is None else f"{m[k]:.2f}" for k in ("latency_1_gt_1", "distance_inefficiency")}
        out += (f"; NavA3C+D1D2L ({nav.get('n_train_maps')} training maps) has {f2['latency_1_gt_1']} and "
                f"{f2['distance_inefficiency']} with {m['goal_hits']:.1f} goal hits")
    except NotMeasured:
        out += "; the files hold no NavA3C+D1D2L row"
    return out + (f". On the planning maps the hybrid takes the shortest route in "
                  f"{main['shortest_path_choice']['detail']} of the episodes.")
