"""The §2.7 data generator: a robot wandering a known world with a 2D laser (Stage's ``wander``).

The robot drives forward at cruise speed, turns away from obstacles closer than ``avoid_m`` in
front of it, and changes a random turn rate every couple of seconds; a move that would bring it
closer than its radius to a wall is not taken (it turns in place instead), so it never enters an
obstacle. Like Stage's ``floorplan`` model (``boundary 1``), the map's border is a wall. Each 1/``rate_hz`` s the laser reads ``n_beams`` ranges over ``fov`` by exact ray
casting (:func:`navlit.mapping.raycast.cast_rays`) plus Gaussian noise; a beam that hits nothing
within ``max_range`` reads ``max_range`` (a no-return reading).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..datasets import LaserLog, OccupancyGrid
from .raycast import cast_rays
from .worlds import with_boundary

__all__ = ["Laser", "Wander", "simulate_wander", "beam_angles", "free_space_clearance", "random_start"]


@dataclass(frozen=True)
class Laser:
    """A planar laser scanner (the Stage default the thesis used: 180 beams, 180°, 8 m)."""

    n_beams: int = 180
    fov: float = np.pi
    max_range: float = 8.0
    sigma: float = 0.03  # m, Gaussian range noise
    rate_hz: float = 10.0

    def __post_init__(self):
        if int(self.n_beams) != self.n_beams or self.n_beams < 1:
            raise ValueError(f"n_beams must be a positive integer, got {self.n_beams!r}")
        if not (0 < self.fov <= 2 * np.pi):
            raise ValueError(f"fov must be in (0, 2 pi], got {self.fov!r}")
        if not (np.isfinite(self.max_range) and self.max_range > 0):
            raise ValueError(f"max_range must be > 0, got {self.max_range!r}")
        if not (np.isfinite(self.sigma) and self.sigma >= 0):
            raise ValueError(f"sigma must be >= 0, got {self.sigma!r}")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz!r}")


@dataclass(frozen=True)
class Wander:
    """Stage-like wander behaviour (speeds in m/s and rad/s)."""

    cruise_speed: float = 0.4
    avoid_m: float = 0.8  # turn away when something is nearer than this in the front sector
    front_half_angle: float = np.pi / 5
    avoid_turn: float = 1.2
    random_turn: float = 0.5  # random turn rates are uniform in +-random_turn
    random_period_s: float = 2.0
    robot_radius: float = 0.2
    avoid_hold_s: float = 1.0  # once avoiding, keep turning the same way this long

    def __post_init__(self):
        for k in ("cruise_speed", "avoid_m", "front_half_angle", "avoid_turn", "random_period_s", "robot_radius"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{k} must be > 0, got {v!r}")


def beam_angles(laser: Laser) -> np.ndarray:
    """Bearings of the beams relative to the heading, evenly over ``fov`` (ends included)."""
    if laser.n_beams == 1:
        return np.zeros(1)
    return np.linspace(-laser.fov / 2, laser.fov / 2, laser.n_beams)


def free_space_clearance(world: OccupancyGrid) -> np.ndarray:
    """Distance (m) from each cell centre to the nearest wall or to the map border."""
    occ = np.pad(world.occupied, 1, constant_values=True)
    d = ndimage.distance_transform_edt(~occ)[1:-1, 1:-1] * world.resolution
    return d - 0.5 * world.resolution  # to the wall cell's edge, not its centre


def _safe(clear, world, xy, radius) -> bool:
    i, j = world.world_to_cell(xy)
    if not (0 <= i < clear.shape[0] and 0 <= j < clear.shape[1]):
        return False
    return clear[i, j] >= radius + 0.71 * world.resolution  # from anywhere inside the cell


def random_start(world: OccupancyGrid, radius: float, rng, min_clearance_m: float = 0.6) -> np.ndarray:
    """A random pose (x, y, theta) in the largest region with clearance >= ``min_clearance_m``."""
    clear = free_space_clearance(world)
    ok = clear >= max(min_clearance_m, radius + world.resolution)
    labels, n = ndimage.label(ok)
    if n == 0:
        raise ValueError(f"no free cell of {world.name or 'the world'} has {min_clearance_m} m clearance")
    big = 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))
    cells = np.argwhere(labels == big)
    i, j = cells[rng.integers(len(cells))]
    r = world.resolution
    return np.array([world.origin[0] + (j + 0.5) * r, world.origin[1] + (i + 0.5) * r, rng.uniform(-np.pi, np.pi)])


def simulate_wander(world: OccupancyGrid, duration_s: float = 150.0, *, laser: Laser = Laser(),
                    wander: Wander = Wander(), seed: int = 0, start=None) -> LaserLog:
    """Wander ``world`` for ``duration_s`` seconds; return the laser log with the true poses.

    At 10 Hz and 180 beams, 150 s gives 270,000 rays, the size of the thesis' runs (§2.7 says
    "2 minutes ... approximately 270,000 laser measurements", which is 12.5 Hz at 180 beams).
    """
    if not isinstance(world, OccupancyGrid):
        raise TypeError(f"world must be an OccupancyGrid, got {type(world).__name__}")
    world = with_boundary(world)
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be > 0, got {duration_s!r}")
    rng = np.random.default_rng(seed)
    clear = free_space_clearance(world)
    pose = random_start(world, wander.robot_radius, rng) if start is None else np.asarray(start, float).copy()
    if pose.shape != (3,) or not np.isfinite(pose).all():
        raise ValueError(f"start must be a finite (x, y, theta), got {start!r}")
    if not _safe(clear, world, pose[:2], wander.robot_radius):
        raise ValueError(f"start {tuple(pose)} is inside or too close to an obstacle (or off the map)")
    bearings = beam_angles(laser)
    front = np.abs(bearings) <= wander.front_half_angle
    left, right = (bearings > 0) & ~front, (bearings < 0) & ~front
    dt = 1.0 / laser.rate_hz
    n_steps = int(round(duration_s * laser.rate_hz))
    poses = np.empty((n_steps, 3))
    ranges = np.empty((n_steps, laser.n_beams))
    random_w, next_change = 0.0, 0.0
    avoid_left, avoid_dir, avoiding = 0, 1.0, False
    hold = max(1, int(round(wander.avoid_hold_s * laser.rate_hz)))
    for k in range(n_steps):
        true = cast_rays(world, np.broadcast_to(pose[:2], (laser.n_beams, 2)), pose[2] + bearings, laser.max_range)
        poses[k] = pose
        noisy = true + laser.sigma * rng.standard_normal(laser.n_beams)
        ranges[k] = np.where(true >= laser.max_range, laser.max_range, np.clip(noisy, 0.0, laser.max_range - 1e-6))
        # --- wander: avoid (turning the same way for a while), else cruise with a random turn rate
        t = k * dt
        if t >= next_change:
            random_w = rng.uniform(-wander.random_turn, wander.random_turn)
            next_change = t + wander.random_period_s
        if avoid_left == 0 and true[front].min(initial=np.inf) < wander.avoid_m:
            avoid_left = hold
            if not avoiding:  # keep turning the same way while still obstructed
                avoid_dir = 1.0 if true[left].mean() >= true[right].mean() else -1.0
        avoiding = avoid_left > 0
        if avoiding:
            avoid_left -= 1
            v, w = 0.0, avoid_dir * wander.avoid_turn
        else:
            v, w = wander.cruise_speed, random_w
        new = pose + dt * np.array([v * np.cos(pose[2]), v * np.sin(pose[2]), w])
        if not _safe(clear, world, new[:2], wander.robot_radius):  # blocked: turn away instead
            if avoid_left == 0:
                avoid_left = hold
                if not avoiding:
                    avoid_dir = 1.0 if true[left].mean() >= true[right].mean() else -1.0
                avoiding = True
            new = pose + np.array([0.0, 0.0, dt * avoid_dir * wander.avoid_turn])
        new[2] = np.arctan2(np.sin(new[2]), np.cos(new[2]))
        pose = new
    return LaserLog(poses=poses, ranges=ranges, angles=bearings, max_range=float(laser.max_range),
                    timestamps=np.arange(n_steps) * dt, name=f"{world.name or 'world'}-wander-{seed}")
