"""Control layer of the hybrid navigator (Fig 7.1, bottom): from the pose to the next waypoint
with the four discrete actions of Chapter 5 (0 forward, 1 backward, 2 rotate left = theta down,
3 rotate right = theta up).

:class:`PurePursuit` (Coulter 1992) follows the polyline through the centres of the agent's cell
and of the planner's waypoint cells: the *carrot* is the point ``lookahead`` cells further along
the polyline than the agent's projection onto it; the agent drives forward while the carrot's
bearing is within ``tolerance`` of its heading, else it rotates towards it. It is the reference
controller; a learned goal-conditioned one (Chapter 6's method) would implement the same
``act(pose, cell, waypoints, n) -> actions`` interface.

Used in Chapter 7 (book/conclusion) by :class:`navlit.hybrid.agent.HybridAgent`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["PurePursuit", "pure_pursuit_actions", "check_act_inputs"]


@numba.njit(cache=True)
def _pursuit_kernel(pose, cell, waypoints, n, lookahead, tol, out, carrot):
    two_pi = 2.0 * math.pi
    K = waypoints.shape[1]
    px = np.empty(K + 1)
    py = np.empty(K + 1)
    for i in range(pose.shape[0]):
        x, y, th = pose[i, 0], pose[i, 1], pose[i, 2]
        m = n[i] + 1
        px[0], py[0] = cell[i, 1] + 0.5, cell[i, 0] + 0.5
        for k in range(n[i]):
            px[k + 1], py[k + 1] = waypoints[i, k, 1] + 0.5, waypoints[i, k, 0] + 0.5
        tx, ty = px[m - 1], py[m - 1]
        if m > 1:
            # the agent's projection onto the nearest of the polyline's segments
            best, bs, bt = 1e300, 0, 0.0
            for s in range(m - 1):
                dx, dy = px[s + 1] - px[s], py[s + 1] - py[s]
                L2 = dx * dx + dy * dy
                t = ((x - px[s]) * dx + (y - py[s]) * dy) / L2 if L2 > 0 else 0.0
                t = min(max(t, 0.0), 1.0)
                qx, qy = px[s] + t * dx, py[s] + t * dy
                d2 = (x - qx) ** 2 + (y - qy) ** 2
                if d2 < best - 1e-12:
                    best, bs, bt = d2, s, t
            # walk `lookahead` further along the polyline
            left = lookahead
            s, t = bs, bt
            tx, ty = px[m - 1], py[m - 1]
            while s < m - 1:
                dx, dy = px[s + 1] - px[s], py[s + 1] - py[s]
                seg = math.sqrt(dx * dx + dy * dy)
                rest = (1.0 - t) * seg
                if rest >= left:
                    u = t + left / seg
                    tx, ty = px[s] + u * dx, py[s] + u * dy
                    break
                left -= rest
                s, t = s + 1, 0.0
        carrot[i, 0], carrot[i, 1] = tx, ty
        d = math.sqrt((tx - x) ** 2 + (ty - y) ** 2)
        diff = (math.atan2(ty - y, tx - x) - th + math.pi) % two_pi - math.pi
        if d < 0.05:
            out[i] = 3 if m == 1 else 0  # nowhere to go: look around
        elif abs(diff) <= tol:
            out[i] = 0
        else:
            out[i] = 3 if diff > 0 else 2


def check_act_inputs(pose, cell, waypoints, n):
    """The controller inputs (every controller's ``act``), validated and made contiguous.

    Parameters
    ----------
    pose, cell, waypoints, n : as :func:`pure_pursuit_actions`.

    Returns
    -------
    ``pose`` (N, 3) float64, ``cell`` (N, 2), ``waypoints`` (N, K, 2), ``n`` (N,), int64.
    """
    pose = np.ascontiguousarray(pose, np.float64)
    if pose.ndim != 2 or pose.shape[1] != 3 or not np.isfinite(pose).all():
        raise ValueError(f"pose must be a finite (N, 3) array, got shape {pose.shape}")
    N = pose.shape[0]
    cell = np.ascontiguousarray(cell, np.int64)
    waypoints = np.ascontiguousarray(waypoints, np.int64)
    n = np.ascontiguousarray(n, np.int64)
    if cell.shape != (N, 2):
        raise ValueError(f"cell must have shape ({N}, 2), got {cell.shape}")
    if waypoints.ndim != 3 or waypoints.shape[0] != N or waypoints.shape[2] != 2:
        raise ValueError(f"waypoints must have shape ({N}, K, 2), got {waypoints.shape}")
    if n.shape != (N,) or (n < 0).any() or (n > waypoints.shape[1]).any():
        raise ValueError(f"n must be ({N},) counts in [0, {waypoints.shape[1]}], got {n!r}")
    return pose, cell, waypoints, n


def pure_pursuit_actions(pose, cell, waypoints, n, lookahead: float = 0.7, tolerance: float = 0.1):
    """Actions (N,) int64 and carrots (N, 2) of the pure-pursuit rule (module docstring).

    Parameters
    ----------
    pose : (N, 3) (x, y, theta), cells and radians.
    cell : (N, 2) int (row, col) of the agent.
    waypoints : (N, K, 2) int cells, the first ``n[i]`` of row ``i`` valid.
    n : (N,) int valid waypoints (0: drive to the own cell's centre).
    """
    pose, cell, waypoints, n = check_act_inputs(pose, cell, waypoints, n)
    N = pose.shape[0]
    if not (lookahead > 0 and tolerance > 0):
        raise ValueError(f"lookahead and tolerance must be > 0, got {lookahead!r}, {tolerance!r}")
    out = np.empty(N, np.int64)
    carrot = np.empty((N, 2))
    _pursuit_kernel(pose, cell, waypoints, n, float(lookahead), float(tolerance), out, carrot)
    return out, carrot


class PurePursuit:
    """The pure-pursuit controller (module docstring); ``tolerance`` in radians (default: a
    little more than half of Chapter 5's turn step π/16, so that a rotation can always bring the
    carrot within it)."""

    name = "pure-pursuit"

    def __init__(self, lookahead: float = 0.7, tolerance: float = 0.6 * math.pi / 16):
        if not (lookahead > 0 and tolerance > 0):
            raise ValueError(f"lookahead and tolerance must be > 0, got {lookahead!r}, {tolerance!r}")
        self.lookahead, self.tolerance = float(lookahead), float(tolerance)
        self.carrot = None

    def act(self, pose, cell, waypoints, n) -> np.ndarray:
        a, self.carrot = pure_pursuit_actions(pose, cell, waypoints, n, self.lookahead, self.tolerance)
        return a
