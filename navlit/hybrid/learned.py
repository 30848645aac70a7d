"""Learned control layer of the hybrid navigator (Fig 7.1, bottom): a goal-conditioned Q(s, a, g)
over Chapter 5's four actions, trained with Chapter 6's method.

What the controller sees (:func:`controller_features`): the horizon depth scan of the
first-person view (:data:`navlit.hybrid.mapping.SCAN_ROW`, the ranges of
:func:`navlit.hybrid.mapping.depth_scan`) min-pooled to :data:`N_BEAMS` beams and clipped at
:data:`SCAN_MAX` cells, and the goal in the agent's own frame (forward, right, distance, cosine
and sine of its bearing). The goal ``g`` is a position (x, y) in cells: the end of the straight
run of the planner's waypoints ahead (at most :data:`MAX_RUN` cells, :func:`straight_targets`),
reached within ``tolerance`` cells.

Training (:func:`train_controller`, Chapter 6 with a discrete-action Q in place of DDPG, §6.3):

* data: Chapter 5's maze env (:class:`navlit.nav.env.VecNavMazeEnv`, stage 5 rules, the training
  maps), driven epsilon-greedily between random waypoints 1–3 cells apart along straight open
  runs (the segments the planner hands out; :func:`segment_goals`);
* path reward ``R^P = −1`` every step (eq 6.6), **no goal reward** and no terminal state at the
  goal, so relabelled transitions reuse the stored reward (**no reward recomputation**);
* HER "future" relabelling: with probability ``relabel_p`` the goal is a position the agent
  reached 1..``max_future`` steps later on the same run;
* loss = the Bellman loss eq (6.4) with the target ``clip(−1 + γ max_a' Q_tgt(s', a', g))``
  (:func:`navlit.gcrl.losses.ddpg_target`, :func:`navlit.gcrl.losses.critic_loss`) plus the
  one-step loss eq (6.8) ``(Q(s_t, a_t, g_{t+1}) + 1)²`` with ``g_{t+1}`` the position the step
  reached (:func:`navlit.gcrl.losses.step_loss`).

:class:`LearnedController` has the interface of :class:`navlit.hybrid.control.PurePursuit`
(``act(pose, cell, waypoints, n)``) plus ``observe(obs, info)`` for the scan; it is its own
factory (``HybridAgent(controller=LearnedController.load(path))``), and
:class:`LearnedHybridAgent` is a :class:`navlit.hybrid.agent.HybridAgent` that hands the
controller each step's observation. :func:`waypoint_benchmark` measures any controller on
random waypoints (success rate, steps per waypoint).

Used in Chapter 7 (book/hybrid) and by :mod:`navlit.hybrid.protocols` (the ``hybrid-learned``
rows).
"""

from __future__ import annotations

import copy
import io
import math
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numba
import numpy as np
import torch
from torch import nn

from ..gcrl.losses import critic_loss, ddpg_target, step_loss
from .agent import HybridAgent, HybridState
from .control import check_act_inputs
from .mapping import SCAN_ROW, scan_geometry

__all__ = ["N_BEAMS", "SCAN_MAX", "MAX_RUN", "N_FEATURES", "ControllerConfig", "QNet", "LearnedController",
           "LearnedHybridAgent", "scan_ranges", "pool_scan", "controller_features", "straight_targets",
           "straight_targets_reference", "segment_goals", "segment_goals_reference", "train_controller",
           "waypoint_benchmark"]

#: beams of the pooled scan (84 image columns, min over 7 each)
N_BEAMS = 12
#: ranges are clipped here (cells)
SCAN_MAX = 3.0
#: longest straight run of waypoints used as one goal (cells)
MAX_RUN = 3
#: features: N_BEAMS beams + forward, right, distance, cos and sin of the goal's bearing
N_FEATURES = N_BEAMS + 5
_GOAL_SCALE = 3.0  # goal offsets are divided by this (cells)
_DR = np.array([-1, 0, 1, 0], np.int64)  # north, east, south, west (row, col steps)
_DC = np.array([0, 1, 0, -1], np.int64)


# ------------------------------------------------------------------------------ features
def scan_ranges(depth) -> np.ndarray:
    """Ranges (N, W) in cells along the horizon row of ``info["depth"]`` (N, H, W): the ranges of
    :func:`navlit.hybrid.mapping.depth_scan` without its sprite and goal search."""
    depth = np.asarray(depth)
    if depth.ndim != 3 or depth.shape[1] <= SCAN_ROW:
        raise ValueError(f"depth must be (N, H, W) with H > {SCAN_ROW}, got shape {depth.shape}")
    _, factor = scan_geometry(depth.shape[2])
    return depth[:, SCAN_ROW, :].astype(np.float64) * factor


def pool_scan(ranges) -> np.ndarray:
    """Min-pool ranges (N, W) to (N, :data:`N_BEAMS`) float32 in [0, 1] (range / :data:`SCAN_MAX`,
    clipped); ``W`` must be a multiple of N_BEAMS."""
    r = np.asarray(ranges, np.float64)
    if r.ndim != 2 or r.shape[1] % N_BEAMS or not np.isfinite(r).all():
        raise ValueError(f"ranges must be a finite (N, k * {N_BEAMS}) array, got shape {r.shape}")
    p = r.reshape(r.shape[0], N_BEAMS, -1).min(2)
    return (np.clip(p, 0.0, SCAN_MAX) / SCAN_MAX).astype(np.float32)


def controller_features(beams, pose, goal_xy) -> np.ndarray:
    """The controller's input (N, :data:`N_FEATURES`) float32 (module docstring).

    Parameters
    ----------
    beams : (N, N_BEAMS) pooled scan (:func:`pool_scan`).
    pose : (N, 3) (x, y, theta) in cells and radians.
    goal_xy : (N, 2) goal positions (x, y) in cells.

    Returns
    -------
    (N, N_FEATURES) float32: the beams, then the goal's forward and right offsets and distance
    (divided by 3 cells) and the cosine and sine of its bearing (1, 0 at the goal itself).
    """
    beams = np.asarray(beams, np.float32)
    pose = np.asarray(pose, np.float64)
    goal_xy = np.asarray(goal_xy, np.float64)
    N = beams.shape[0] if beams.ndim == 2 else -1
    if beams.ndim != 2 or beams.shape[1] != N_BEAMS:
        raise ValueError(f"beams must have shape (N, {N_BEAMS}), got {beams.shape}")
    if pose.shape != (N, 3) or not np.isfinite(pose).all():
        raise ValueError(f"pose must be a finite ({N}, 3) array, got shape {pose.shape}")
    if goal_xy.shape != (N, 2) or not np.isfinite(goal_xy).all():
        raise ValueError(f"goal_xy must be a finite ({N}, 2) array, got shape {goal_xy.shape}")
    return _features(beams, pose, goal_xy)


def _features(beams, pose, goal_xy):
    dx, dy = goal_xy[:, 0] - pose[:, 0], goal_xy[:, 1] - pose[:, 1]
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    fwd, right = dx * c + dy * s, -dx * s + dy * c  # theta grows to the right (action 3)
    d = np.hypot(dx, dy)
    safe = np.where(d > 1e-9, d, 1.0)
    out = np.empty((beams.shape[0], N_FEATURES), np.float32)
    out[:, :N_BEAMS] = beams
    out[:, N_BEAMS] = fwd / _GOAL_SCALE
    out[:, N_BEAMS + 1] = right / _GOAL_SCALE
    out[:, N_BEAMS + 2] = d / _GOAL_SCALE
    out[:, N_BEAMS + 3] = np.where(d > 1e-9, fwd / safe, 1.0)
    out[:, N_BEAMS + 4] = np.where(d > 1e-9, right / safe, 0.0)
    return out


# ------------------------------------------------------------------------------ targets from waypoints
@numba.njit(cache=True)
def _targets_kernel(pose, cell, waypoints, n, latched, max_run, tol, target, reached):
    for i in range(pose.shape[0]):
        r0, c0 = cell[i, 0], cell[i, 1]
        # the straight run of waypoints ahead: waypoints[0..L-1] in one direction from the cell
        L = 0
        if n[i] > 0:
            dr, dc = waypoints[i, 0, 0] - r0, waypoints[i, 0, 1] - c0
            L = 1
            if abs(dr) + abs(dc) == 1:
                while L < min(n[i], max_run) and waypoints[i, L, 0] - waypoints[i, L - 1, 0] == dr \
                        and waypoints[i, L, 1] - waypoints[i, L - 1, 1] == dc:
                    L += 1
        tr, tc = latched[i, 0], latched[i, 1]
        keep = False
        if tr >= 0:
            dist = math.sqrt((tc + 0.5 - pose[i, 0]) ** 2 + (tr + 0.5 - pose[i, 1]) ** 2)
            if dist >= tol:
                if tr == r0 and tc == c0:
                    keep = True
                for k in range(L):
                    if waypoints[i, k, 0] == tr and waypoints[i, k, 1] == tc:
                        keep = True
        if not keep:
            if L > 0:
                tr, tc = waypoints[i, L - 1, 0], waypoints[i, L - 1, 1]
            else:
                tr, tc = r0, c0
        target[i, 0], target[i, 1] = tr, tc
        dist = math.sqrt((tc + 0.5 - pose[i, 0]) ** 2 + (tr + 0.5 - pose[i, 1]) ** 2)
        reached[i] = dist < tol


def straight_targets(pose, cell, waypoints, n, latched=None, *, max_run: int = MAX_RUN,
                     tolerance: float = 0.25):
    """The goal cell of every env: the end of the straight run of waypoints ahead.

    The run is ``waypoints[0 .. L-1]`` of row ``i`` that continue the direction from ``cell`` to
    ``waypoints[0]`` (``L <= max_run``); with no waypoint the goal is the own cell. A ``latched``
    goal (from the previous step; -1 rows: none) is kept while it is not reached and is the own
    cell or on the run, so the agent finishes a corner before it turns.

    Parameters
    ----------
    pose : (N, 3) (x, y, theta); cell : (N, 2) (row, col); waypoints : (N, K, 2) cells;
        n : (N,) valid waypoints (as :func:`navlit.hybrid.control.pure_pursuit_actions`).
    latched : (N, 2) int goal cells of the previous step, or None.
    max_run : longest run (cells); tolerance : reached within this distance (cells) of the
        goal cell's centre.

    Returns
    -------
    target (N, 2) int64 goal cells and reached (N,) bool.
    """
    pose, cell, waypoints, n = check_act_inputs(pose, cell, waypoints, n)
    N = pose.shape[0]
    if latched is None:
        latched = np.full((N, 2), -1, np.int64)
    latched = np.ascontiguousarray(latched, np.int64)
    if latched.shape != (N, 2):
        raise ValueError(f"latched must have shape ({N}, 2), got {latched.shape}")
    if isinstance(max_run, bool) or int(max_run) != max_run or max_run < 1:
        raise ValueError(f"max_run must be a positive integer, got {max_run!r}")
    if not tolerance > 0:
        raise ValueError(f"tolerance must be > 0, got {tolerance!r}")
    target = np.empty((N, 2), np.int64)
    reached = np.empty(N, np.bool_)
    _targets_kernel(pose, cell, waypoints, n, latched, int(max_run), float(tolerance), target, reached)
    return target, reached


def straight_targets_reference(pose, cell, waypoints, n, latched=None, *, max_run: int = MAX_RUN,
                               tolerance: float = 0.25):
    """Plain Python :func:`straight_targets` (for tests)."""
    pose, cell, waypoints, n = (np.asarray(pose, float), np.asarray(cell, int), np.asarray(waypoints, int),
                                np.asarray(n, int))
    N = len(pose)
    latched = np.full((N, 2), -1) if latched is None else np.asarray(latched, int)
    target, reached = np.zeros((N, 2), np.int64), np.zeros(N, bool)
    for i in range(N):
        w = [tuple(x) for x in waypoints[i, :n[i]]]
        run = []
        if w:
            d = (w[0][0] - cell[i, 0], w[0][1] - cell[i, 1])
            run = [w[0]]
            if abs(d[0]) + abs(d[1]) == 1:
                for k in range(1, min(len(w), max_run)):
                    if (w[k][0] - w[k - 1][0], w[k][1] - w[k - 1][1]) != d:
                        break
                    run.append(w[k])
        t = tuple(latched[i])
        dist = lambda t: math.hypot(t[1] + 0.5 - pose[i, 0], t[0] + 0.5 - pose[i, 1])  # noqa: E731
        if not (t[0] >= 0 and dist(t) >= tolerance and (t == tuple(cell[i]) or t in run)):
            t = run[-1] if run else tuple(cell[i])
        target[i], reached[i] = t, dist(t) < tolerance
    return target, reached


# ------------------------------------------------------------------------------ training segments
@numba.njit(cache=True)
def _segment_kernel(walls, cell, avoid, u, need, max_run, out):
    H, W = walls.shape[1], walls.shape[2]
    runs = np.zeros(4, np.int64)
    for i in range(walls.shape[0]):
        if not need[i]:
            continue
        r0, c0 = cell[i, 0], cell[i, 1]
        total = 0
        for d in range(4):
            L = 0
            r, c = r0, c0
            while L < max_run:
                r, c = r + _DR[d], c + _DC[d]
                if r < 0 or r >= H or c < 0 or c >= W or walls[i, r, c] or (r == avoid[i, 0] and c == avoid[i, 1]):
                    break
                L += 1
            runs[d] = L
            total += L
        if total == 0:
            out[i, 0], out[i, 1] = r0, c0
            continue
        k = min(int(u[i] * total), total - 1)
        for d in range(4):
            if k < runs[d]:
                out[i, 0], out[i, 1] = r0 + (k + 1) * _DR[d], c0 + (k + 1) * _DC[d]
                break
            k -= runs[d]


def segment_goals(walls, cell, avoid, u, need, out, *, max_run: int = MAX_RUN) -> np.ndarray:
    """Draw new waypoint cells in place: for the envs in ``need``, a cell 1..``max_run`` cells
    from ``cell`` along a straight open run (uniform over all (direction, length) pairs, chosen by
    ``u`` in [0, 1)), never through ``avoid`` (the env's goal cell, whose touch respawns the agent);
    the own cell where no move is open.

    Parameters
    ----------
    walls : (N, H, W) bool; cell, avoid : (N, 2) int; u : (N,) uniforms; need : (N,) bool;
        out : (N, 2) int64 goal cells, updated where ``need``.

    Returns
    -------
    ``out``.
    """
    walls = np.ascontiguousarray(walls, np.bool_)
    N = walls.shape[0] if walls.ndim == 3 else -1
    if walls.ndim != 3:
        raise ValueError(f"walls must be (N, H, W), got shape {walls.shape}")
    cell = np.ascontiguousarray(cell, np.int64)
    avoid = np.ascontiguousarray(avoid, np.int64)
    u = np.ascontiguousarray(u, np.float64)
    need = np.ascontiguousarray(need, np.bool_)
    if cell.shape != (N, 2) or avoid.shape != (N, 2):
        raise ValueError(f"cell and avoid must have shape ({N}, 2), got {cell.shape}, {avoid.shape}")
    if u.shape != (N,) or need.shape != (N,) or ((u < 0) | (u >= 1)).any():
        raise ValueError(f"u must be ({N},) uniforms in [0, 1) and need ({N},) bool")
    if not (isinstance(out, np.ndarray) and out.dtype == np.int64 and out.shape == (N, 2)):
        raise ValueError(f"out must be a ({N}, 2) int64 array")
    _segment_kernel(walls, cell, avoid, u, need, int(max_run), out)
    return out


def segment_goals_reference(walls, cell, avoid, u, need, out, *, max_run: int = MAX_RUN) -> np.ndarray:
    """Plain Python :func:`segment_goals` (for tests)."""
    walls = np.asarray(walls, bool)
    for i in np.flatnonzero(need):
        pairs = []
        for d in range(4):
            r, c = cell[i]
            for L in range(1, max_run + 1):
                r, c = r + _DR[d], c + _DC[d]
                if not (0 <= r < walls.shape[1] and 0 <= c < walls.shape[2]) or walls[i, r, c] \
                        or (r, c) == tuple(avoid[i]):
                    break
                pairs.append((r, c))
        out[i] = pairs[min(int(u[i] * len(pairs)), len(pairs) - 1)] if pairs else cell[i]
    return out


# ------------------------------------------------------------------------------ the Q network
class QNet(nn.Module):
    """Q(s, a, g) for the four actions: an MLP over :func:`controller_features`."""

    def __init__(self, hidden: int = 128, layers: int = 2):
        super().__init__()
        mods, n = [], N_FEATURES
        for _ in range(layers):
            mods += [nn.Linear(n, hidden), nn.ReLU()]
            n = hidden
        mods.append(nn.Linear(n, 4))
        self.net = nn.Sequential(*mods)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


@dataclass
class ControllerConfig:
    """Hyperparameters of :func:`train_controller` (defaults: the committed controller).

    Parameters
    ----------
    total_steps : env steps of experience (all envs together).
    n_envs : envs stepped side by side; n_maps : training maps used (of Chapter 5's 1000).
    episode_steps : env episode length.
    gamma : discount; lr : Adam learning rate; batch_size : minibatch.
    updates_per_step : gradient steps per vectorised env step (after ``warmup`` env steps).
    polyak : target network averaging per update (HER's rule).
    buffer_steps : replay length per env (steps).
    relabel_p : probability of a "future" goal; max_future : furthest future step used.
    eps_start, eps_end, eps_fraction : epsilon-greedy schedule (linear over that fraction of training).
    segment_steps : a waypoint not reached in this many steps is replaced.
    tolerance : waypoint reached within this distance (cells).
    hidden, layers : the Q network.
    backward : allow action 1 (backward). Off by default: like pure pursuit, the controller then
        looks where it drives, which the mapping layer needs (driving backward into an unknown
        cell never shows that it is a wall).
    """
    total_steps: int = 240_000
    n_envs: int = 32
    n_maps: int = 1000
    episode_steps: int = 1200
    gamma: float = 0.97
    lr: float = 1e-3
    batch_size: int = 256
    updates_per_step: int = 4
    warmup: int = 4_000
    polyak: float = 0.99
    buffer_steps: int = 4_000
    relabel_p: float = 0.8
    max_future: int = 48
    eps_start: float = 1.0
    eps_end: float = 0.1
    eps_fraction: float = 0.5
    segment_steps: int = 80
    tolerance: float = 0.25
    hidden: int = 128
    layers: int = 2
    backward: bool = False

    def __post_init__(self):
        ints = ("total_steps", "n_envs", "n_maps", "episode_steps", "batch_size", "updates_per_step",
                "buffer_steps", "max_future", "segment_steps", "hidden", "layers")
        for k in ints:
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{k} must be a positive integer, got {v!r}")
        if isinstance(self.warmup, bool) or not isinstance(self.warmup, (int, np.integer)) or self.warmup < 0:
            raise ValueError(f"warmup must be an integer >= 0, got {self.warmup!r}")
        for k, lo, hi in (("gamma", 0.0, 1.0), ("polyak", 0.0, 1.0)):
            if not lo < getattr(self, k) < hi:
                raise ValueError(f"{k} must be in ({lo}, {hi}), got {getattr(self, k)!r}")
        for k in ("relabel_p", "eps_start", "eps_end", "eps_fraction"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ValueError(f"{k} must be in [0, 1], got {getattr(self, k)!r}")
        if not (self.lr > 0 and self.tolerance > 0):
            raise ValueError(f"lr and tolerance must be > 0, got {self.lr!r}, {self.tolerance!r}")
        if self.buffer_steps <= self.max_future + 1:
            raise ValueError(f"buffer_steps must exceed max_future + 1, got {self.buffer_steps!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def actions(self) -> np.ndarray:
        """The actions the controller uses."""
        return np.array([0, 1, 2, 3] if self.backward else [0, 2, 3], np.int64)

    @classmethod
    def quick(cls, **kw) -> "ControllerConfig":
        """A seconds-long configuration (tests, quick mode)."""
        base = dict(total_steps=6_000, n_envs=16, n_maps=50, warmup=1_000, buffer_steps=400, batch_size=128,
                    updates_per_step=2, hidden=64)
        return cls(**{**base, **kw})


# ------------------------------------------------------------------------------ the controller
class LearnedController:
    """Greedy controller of a trained :class:`QNet` (module docstring).

    Call ``observe(obs, info)`` before each ``act(pose, cell, waypoints, n)``, as
    :class:`LearnedHybridAgent` does. Calling the controller with an env returns a fresh copy
    that shares the network, so it is its own controller factory for
    :class:`~navlit.hybrid.agent.HybridAgent`.

    Parameters
    ----------
    net : QNet
        The Q network.
    config : ControllerConfig
        Its configuration (``tolerance`` and ``backward`` are used here).
    history : dict
        Training log (kept in the checkpoint).
    """

    name = "learned"

    def __init__(self, net: QNet, config: ControllerConfig | None = None, history: dict | None = None):
        if not isinstance(net, QNet):
            raise TypeError(f"net must be a QNet, got {type(net).__name__}")
        self.net = net.eval()
        self.config = config or ControllerConfig()
        self.history = dict(history or {})
        self.tolerance = float(self.config.tolerance)
        self._beams = None
        self._latched = None
        self._prev = None
        self.target = None

    def __call__(self, env=None) -> "LearnedController":
        c = copy.copy(self)
        c._beams = c._latched = c._prev = c.target = None
        return c

    def observe(self, obs, info) -> None:
        """Take this step's scan from ``info["depth"]``; forget goals where an episode starts or
        the agent respawned."""
        if not isinstance(info, dict) or "depth" not in info:
            raise TypeError("info must be the env's info dict (with 'depth')")
        self._beams = pool_scan(scan_ranges(info["depth"]))
        reset = np.asarray(info.get("spawned", False), bool) | np.asarray(info.get("new_episode", False), bool)
        for memory in (self._latched, self._prev):
            if memory is not None and len(memory) == len(self._beams):
                memory[reset] = -1

    def q_values(self, beams, pose, goal_xy) -> np.ndarray:
        """Q (N, 4) of every action for goal positions ``goal_xy`` (N, 2)."""
        x = torch.from_numpy(controller_features(beams, pose, goal_xy))
        with torch.no_grad():
            return self.net(x).numpy()

    def act(self, pose, cell, waypoints, n) -> np.ndarray:
        """Actions (N,) int64: greedy in Q towards :func:`straight_targets`' goal; rotate right
        (look around) where that goal is the own cell and reached."""
        pose, cell, waypoints, n = check_act_inputs(pose, cell, waypoints, n)
        N = pose.shape[0]
        if self._beams is None or len(self._beams) != N:
            raise RuntimeError("call observe(obs, info) with this step's observation before act "
                               "(LearnedHybridAgent does)")
        if self._latched is None or len(self._latched) != N:
            self._latched = np.full((N, 2), -1, np.int64)
        target, reached = straight_targets(pose, cell, waypoints, n, self._latched, tolerance=self.tolerance)
        self._latched = target
        self.target = target[:, ::-1] + 0.5
        q = self.q_values(self._beams, pose, self.target)
        q[:, np.setdiff1d(np.arange(4), self.config.actions)] = -np.inf
        if self._prev is None or len(self._prev) != N:
            self._prev = np.full(N, -1, np.int64)
        # never undo the previous step (2 <-> 3, 0 <-> 1): with position goals and deterministic
        # moves that only returns to the state before, where greedy Q errors make 2-cycles
        undo = np.where(self._prev >= 0, self._prev ^ 1, -1)
        q[np.flatnonzero(undo >= 0), undo[undo >= 0]] = -np.inf
        a = q.argmax(1).astype(np.int64)
        a[reached & (target == cell).all(1)] = 3
        self._prev = a.copy()
        self._beams = None
        return a

    # ---- checkpoints
    def to_bytes(self) -> bytes:
        """The checkpoint: network weights, config and history (torch.save)."""
        buf = io.BytesIO()
        torch.save({"format": "navlit.hybrid.learned/1", "config": self.config.to_dict(),
                    "state_dict": self.net.state_dict(), "history": self.history}, buf)
        return buf.getvalue()

    def save(self, path, prov: dict | None = None) -> Path:
        """Write the checkpoint to ``path`` (with a provenance sidecar when ``prov`` is given)."""
        from ..results import atomic_write, write_file

        return write_file(path, self.to_bytes(), prov) if prov is not None else atomic_write(path, self.to_bytes())

    @classmethod
    def load(cls, path) -> "LearnedController":
        """Read a checkpoint written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no controller checkpoint at {path}; train one with "
                                    f"`python -m navlit.experiments hybrid --train-controller`")
        d = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(d, dict) or d.get("format") != "navlit.hybrid.learned/1":
            raise ValueError(f"{path} is not a navlit.hybrid.learned controller checkpoint")
        known = {f.name for f in fields(ControllerConfig)}
        cfg = ControllerConfig(**{k: v for k, v in d["config"].items() if k in known})
        net = QNet(cfg.hidden, cfg.layers)
        net.load_state_dict(d["state_dict"])
        return cls(net, cfg, d.get("history"))


class LearnedHybridAgent(HybridAgent):
    """:class:`~navlit.hybrid.agent.HybridAgent` with a :class:`LearnedController` (or any
    controller with ``observe(obs, info)``): each step the controller first sees the observation.

    Parameters
    ----------
    controller : a :class:`LearnedController` (its own factory).
    map, name, **kw : as :class:`~navlit.hybrid.agent.HybridAgent`.
    """

    def __init__(self, controller: LearnedController, map: str = "inverse", *, name: str | None = None, **kw):
        if not isinstance(controller, LearnedController):
            raise TypeError(f"controller must be a LearnedController, got {type(controller).__name__}")
        super().__init__(map, controller=controller, name=name or ("hybrid-learned" if map == "inverse"
                                                                   else f"hybrid-{map}-learned"), **kw)

    def act(self, obs, info, state: HybridState):
        """Hand the controller the observation, then one step of the three layers."""
        if not isinstance(state, HybridState):
            raise TypeError(f"state must come from HybridAgent.initial_state, got {type(state).__name__}")
        state.controller.observe(obs, info)
        return super().act(obs, info, state)


# ------------------------------------------------------------------------------ training
def _soft_update(tgt: nn.Module, src: nn.Module, polyak: float) -> None:
    with torch.no_grad():
        for pt, p in zip(tgt.parameters(), src.parameters()):
            pt.mul_(polyak).add_(p, alpha=1.0 - polyak)


def train_controller(config: ControllerConfig | None = None, *, mazes=None, seed: int = 0, log=None):
    """Train a :class:`LearnedController` with path rewards, the one-step loss and HER relabelling
    (module docstring); one torch thread, deterministic for a seed.

    Parameters
    ----------
    config : :class:`ControllerConfig` (default: the committed controller's).
    mazes : training mazes (default: the first ``config.n_maps`` of Chapter 5's training split).
    seed : seeds the env, the exploration and the network.
    log : optional ``log(step, **metrics)`` called every 2,000 env steps.

    Returns
    -------
    The trained :class:`LearnedController`; its ``history`` holds the per-log-interval mean
    ``loss``, ``bellman``, ``step`` (loss terms), ``success`` (waypoints reached / segments
    ended) and the CPU seconds.
    """
    from ..nav.env import NavConfig, VecNavMazeEnv
    from ..nav.mazes import maze_split

    cfg = ControllerConfig() if config is None else config
    if not isinstance(cfg, ControllerConfig):
        raise TypeError(f"config must be a ControllerConfig, got {type(cfg).__name__}")
    if mazes is None:
        mazes = maze_split(n_train=cfg.n_maps)["train"]
    old_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    try:
        torch.manual_seed(seed)
        rng = np.random.default_rng(seed)
        N, L, B = cfg.n_envs, cfg.buffer_steps, cfg.batch_size
        env = VecNavMazeEnv(mazes, N, NavConfig.stage(5, episode_steps=cfg.episode_steps), seed=seed)
        net = QNet(cfg.hidden, cfg.layers)
        tgt = copy.deepcopy(net)
        for p in tgt.parameters():
            p.requires_grad_(False)
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
        # replay, per env and absolute step t (ring index t % L)
        beams_buf = np.zeros((N, L, N_BEAMS), np.float32)
        pose_buf = np.zeros((N, L, 3))
        goal_buf = np.zeros((N, L, 2))
        act_buf = np.zeros((N, L), np.int64)
        run_buf = np.zeros((N, L), np.int64)
        run = np.zeros(N, np.int64)
        obs, info = env.reset()
        goal_cell = np.zeros((N, 2), np.int64)
        segment_goals(env.walls, info["cell"], info["goal"], rng.random(N), np.ones(N, bool), goal_cell)
        seg_t = np.zeros(N, np.int64)
        n_vec = max(1, cfg.total_steps // N)
        hist = {k: [] for k in ("env_steps", "loss", "bellman", "step", "success", "q_mean", "cpu_s")}
        acc = {"loss": [], "bellman": [], "step": [], "q": []}
        reached_n = ended_n = 0
        minus1 = torch.full((B, 1), -1.0)
        allowed = cfg.actions
        mask = torch.zeros(4)
        mask[np.setdiff1d(np.arange(4), allowed)] = -float("inf")
        log_every = max(1, 2000 // N)
        for t in range(n_vec):
            j = t % L
            beams = pool_scan(scan_ranges(info["depth"]))
            pose = info["pose"]
            goal_xy = goal_cell[:, ::-1] + 0.5
            beams_buf[:, j], pose_buf[:, j], goal_buf[:, j], run_buf[:, j] = beams, pose, goal_xy, run
            frac = min(1.0, t * N / max(1.0, cfg.eps_fraction * cfg.total_steps))
            eps = cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)
            with torch.no_grad():
                a = (net(torch.from_numpy(_features(beams, pose, goal_xy))) + mask).argmax(1).numpy().astype(np.int64)
            explore = rng.random(N) < eps
            a[explore] = allowed[rng.integers(0, len(allowed), int(explore.sum()))]
            act_buf[:, j] = a
            obs, _, _, info = env.step(a)
            # ---- segments: reached, timed out, or cut by a respawn / new episode
            cut = np.asarray(info["spawned"], bool)
            run += cut
            d = np.hypot(info["pose"][:, 0] - goal_xy[:, 0], info["pose"][:, 1] - goal_xy[:, 1])
            seg_t += 1
            reached = (d < cfg.tolerance) & ~cut
            need = reached | cut | (seg_t >= cfg.segment_steps)
            reached_n += int(reached.sum())
            ended_n += int((need & ~cut).sum())
            if need.any():
                segment_goals(env.walls, info["cell"], info["goal"], rng.random(N), need, goal_cell)
                seg_t[need] = 0
            # ---- updates (the algorithm's core)
            if (t + 1) * N >= cfg.warmup and t >= 2:
                lo = max(0, t - L + 2)  # oldest absolute step whose successor is stored
                for _ in range(cfg.updates_per_step):
                    ii = rng.integers(0, N, B)
                    ts = rng.integers(lo, t, B)  # transitions ts -> ts + 1, both stored
                    j0, j1 = ts % L, (ts + 1) % L
                    valid = run_buf[ii, j1] == run_buf[ii, j0]
                    k = rng.integers(1, cfg.max_future + 1, B)
                    tf = np.minimum(ts + k, t)
                    jf = tf % L
                    fut = (rng.random(B) < cfg.relabel_p) & (run_buf[ii, jf] == run_buf[ii, j0])
                    g = np.where(fut[:, None], pose_buf[ii, jf, :2], goal_buf[ii, j0])
                    s_b, s_p = beams_buf[ii, j0], pose_buf[ii, j0]
                    n_b, n_p = beams_buf[ii, j1], pose_buf[ii, j1]
                    x = torch.from_numpy(_features(s_b, s_p, g))
                    x_next = torch.from_numpy(_features(n_b, n_p, g))
                    x_step = torch.from_numpy(_features(s_b, s_p, n_p[:, :2]))  # g_{t+1}: reached by the step
                    a_b = torch.from_numpy(act_buf[ii, j0]).unsqueeze(1)
                    m = torch.from_numpy(valid)
                    q = net(torch.cat([x, x_step])).gather(1, torch.cat([a_b, a_b]))
                    q_g, q_step = q[:B][m], q[B:][m]
                    with torch.no_grad():
                        y = ddpg_target(minus1[m], (tgt(x_next[m]) + mask).max(1, keepdim=True).values, cfg.gamma)
                    lb = critic_loss(q_g, y)  # eq (6.4), path reward -1, no goal reward
                    ls = step_loss(q_step, minus1[m])  # eq (6.8)
                    loss = lb + ls
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    _soft_update(tgt, net, cfg.polyak)
                    acc["loss"].append(loss.item())
                    acc["bellman"].append(lb.item())
                    acc["step"].append(ls.item())
                    acc["q"].append(q_g.mean().item())
            if (t + 1) % log_every == 0 or t == n_vec - 1:
                row = {"env_steps": (t + 1) * N, "success": reached_n / max(1, ended_n),
                       "cpu_s": time.process_time() - cpu0}
                for key, src in (("loss", "loss"), ("bellman", "bellman"), ("step", "step"), ("q_mean", "q")):
                    row[key] = float(np.mean(acc[src])) if acc[src] else float("nan")
                for key, v in row.items():
                    hist[key].append(v)
                if log is not None:
                    log(row["env_steps"], **{k: v for k, v in row.items() if k != "env_steps"})
                acc = {k: [] for k in acc}
                reached_n = ended_n = 0
        hist["wall_s"] = time.perf_counter() - wall0
        hist["seed"] = int(seed)
        return LearnedController(net, cfg, hist)
    finally:
        torch.set_num_threads(old_threads)


# ------------------------------------------------------------------------------ measuring
def waypoint_benchmark(controller, mazes, *, n_envs: int = 32, steps: int = 1200, seed: int = 1,
                       tolerance: float = 0.25, max_steps: int = 80) -> dict:
    """Drive ``controller`` between random waypoints (:func:`segment_goals`, 1–3 cells along
    straight open runs) in ``mazes`` (stage 5 rules) and count how many it reaches.

    The controller gets ``act(pose, cell, waypoints, n)`` with the run's cells as waypoints (and
    ``observe(obs, info)`` first, if it has one). A waypoint is reached within ``tolerance`` cells
    of its centre; it fails after ``max_steps`` steps. Segments cut by a respawn or an episode end
    are not counted.

    Parameters
    ----------
    controller : a controller factory or object (:class:`~navlit.hybrid.control.PurePursuit`,
        :class:`LearnedController`).
    mazes : list of :class:`~navlit.nav.mazes.Maze` (e.g. the unseen test maps).
    n_envs, steps : envs side by side and steps each; seed : env and waypoint seed.

    Returns
    -------
    dict: ``success_rate``, ``segments``, ``mean_steps`` (reached ones), ``steps_per_cell``
    (reached ones: steps / cells of the segment), ``cut`` (segments not counted).
    """
    from ..nav.env import NavConfig, VecNavMazeEnv

    if not hasattr(controller, "act"):
        raise TypeError(f"controller must have act(pose, cell, waypoints, n), got {type(controller).__name__}")
    if isinstance(controller, LearnedController):
        controller = controller()
    for k, v in (("n_envs", n_envs), ("steps", steps), ("max_steps", max_steps)):
        if isinstance(v, bool) or int(v) != v or v < 1:
            raise ValueError(f"{k} must be a positive integer, got {v!r}")
    if not tolerance > 0:
        raise ValueError(f"tolerance must be > 0, got {tolerance!r}")
    mazes = list(mazes)
    env = VecNavMazeEnv(mazes, n_envs, NavConfig.stage(5, episode_steps=max(steps + 1, 2)), seed=seed)
    rng = np.random.default_rng([seed, 1])
    obs, info = env.reset()
    N = n_envs
    goal = np.zeros((N, 2), np.int64)
    start = np.asarray(info["cell"]).copy()
    segment_goals(env.walls, info["cell"], info["goal"], rng.random(N), np.ones(N, bool), goal)
    seg_t = np.zeros(N, np.int64)
    ok, fail, cut_n, steps_ok, cells_ok = 0, 0, 0, [], []
    wp = np.zeros((N, MAX_RUN, 2), np.int64)
    for _ in range(steps):
        cell = np.asarray(info["cell"])
        # the straight run from the cell to the goal as waypoints
        diff = goal - cell
        length = np.abs(diff).sum(1)
        straight = (diff == 0).any(1)
        step = np.sign(diff)
        nw = np.where(straight, np.minimum(length, MAX_RUN), 0)
        for k in range(MAX_RUN):
            wp[:, k] = cell + (k + 1) * step
        nw = np.where(straight, nw, 0)
        if not straight.all():  # off the run (pushed aside): aim at the goal cell directly
            wp[~straight, 0] = goal[~straight]
            nw[~straight] = 1
        if hasattr(controller, "observe"):
            controller.observe(obs, info)
        a = controller.act(info["pose"], cell, wp, nw)
        obs, _, _, info = env.step(np.asarray(a, np.int64))
        seg_t += 1
        cut = np.asarray(info["spawned"], bool)
        d = np.hypot(info["pose"][:, 0] - goal[:, 1] - 0.5, info["pose"][:, 1] - goal[:, 0] - 0.5)
        reached = (d < tolerance) & ~cut
        failed = (seg_t >= max_steps) & ~reached & ~cut
        ok += int(reached.sum())
        fail += int(failed.sum())
        cut_n += int(cut.sum())
        for i in np.flatnonzero(reached):
            steps_ok.append(int(seg_t[i]))
            cells_ok.append(int(np.abs(goal[i] - start[i]).sum()))
        need = reached | failed | cut
        if need.any():
            segment_goals(env.walls, info["cell"], info["goal"], rng.random(N), need, goal)
            start[need] = np.asarray(info["cell"])[need]
            seg_t[need] = 0
    total = ok + fail
    cells = np.maximum(np.array(cells_ok, float), 1.0)
    return {"success_rate": ok / total if total else float("nan"), "segments": total, "reached": ok,
            "mean_steps": float(np.mean(steps_ok)) if steps_ok else float("nan"),
            "steps_per_cell": float(np.mean(np.array(steps_ok) / cells)) if steps_ok else float("nan"),
            "cut": cut_n, "tolerance": float(tolerance), "max_steps": int(max_steps)}
