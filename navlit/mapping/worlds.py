"""Worlds to map: the Stage bitmaps of §2.7 (through :mod:`navlit.datasets`), a seeded procedural
cave generator, and the grid that covers a real laser log.

All grids follow :class:`navlit.datasets.OccupancyGrid`: ``occupied[i, j]`` is the cell whose
lower-left corner is ``origin + resolution * (j, i)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ..datasets import LaserLog, OccupancyGrid, stage_world

__all__ = ["GridSpec", "with_boundary", "procedural_cave", "load_world", "grid_for_log", "coarsen", "clearance"]


@dataclass(frozen=True)
class GridSpec:
    """The geometry of a map without its contents: ``shape`` (rows, cols), ``resolution`` (m),
    ``origin`` (world x, y of cell (0, 0)'s lower-left corner)."""

    shape: tuple[int, int]
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)

    @property
    def n_cells(self) -> int:
        return int(self.shape[0] * self.shape[1])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) for ``imshow(..., origin="lower", extent=...)``."""
        return (self.origin[0], self.origin[0] + self.shape[1] * self.resolution,
                self.origin[1], self.origin[1] + self.shape[0] * self.resolution)

    def world_to_cell(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float)
        j = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        i = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.stack([i, j], axis=-1)


def spec_of(grid) -> GridSpec:
    """The :class:`GridSpec` of an :class:`OccupancyGrid` (or a GridSpec itself)."""
    return GridSpec(tuple(int(s) for s in grid.shape), float(grid.resolution), tuple(map(float, grid.origin)))


def with_boundary(grid: OccupancyGrid) -> OccupancyGrid:
    """The grid with its outermost ring of cells occupied (Stage's ``floorplan`` ``boundary 1``)."""
    occ = grid.occupied.copy()
    occ[[0, -1], :] = True
    occ[:, [0, -1]] = True
    return OccupancyGrid(occupied=occ, resolution=grid.resolution, origin=grid.origin, name=grid.name)


def procedural_cave(size_m: tuple[float, float] = (16.0, 16.0), resolution: float = 0.045, *,
                    fill: float = 0.42, smooth_iters: int = 4, feature_m: float = 0.5, seed: int = 0,
                    name: str = "procedural") -> OccupancyGrid:
    """A seeded cave-like world: a cellular automaton (majority smoothing of random noise) on a
    coarse lattice of ``feature_m`` cells, upsampled to ``resolution``, with border walls; free
    pockets cut off from the largest free region are filled, so the free space is connected.
    """
    w, h = (float(s) for s in size_m)
    if not (w > 0 and h > 0) or not np.isfinite([w, h]).all():
        raise ValueError(f"size_m must be two positive lengths, got {size_m!r}")
    if not (0 < resolution <= feature_m):
        raise ValueError(f"need 0 < resolution <= feature_m, got {resolution!r} and {feature_m!r}")
    if not (0 <= fill < 1):
        raise ValueError(f"fill must be in [0, 1), got {fill!r}")
    rng = np.random.default_rng(seed)
    cr, cc = max(3, int(round(h / feature_m))), max(3, int(round(w / feature_m)))
    a = rng.random((cr, cc)) < fill
    kernel = np.ones((3, 3))
    for _ in range(smooth_iters):  # 4-5 rule: a cell becomes wall with >= 5 walls among its 3x3
        a = ndimage.convolve(a.astype(np.int64), kernel, mode="constant", cval=1) >= 5
    rows, cols = int(np.ceil(h / resolution - 1e-9)), int(np.ceil(w / resolution - 1e-9))
    # bilinear upsampling of the automaton, thresholded at 1/2: smooth walls at any resolution
    field = ndimage.zoom(a.astype(float), (rows / cr, cols / cc), order=1, mode="nearest", grid_mode=True)
    occ = np.zeros((rows, cols), bool)
    occ[: field.shape[0], : field.shape[1]] = field[:rows, :cols] > 0.5
    border = max(1, int(round(0.1 / resolution)))
    occ[:border], occ[-border:], occ[:, :border], occ[:, -border:] = True, True, True, True
    labels, n = ndimage.label(~occ)
    if n == 0:
        raise ValueError("the generated world has no free space; lower `fill`")
    sizes = np.bincount(labels.ravel())[1:]
    occ |= labels != 1 + int(np.argmax(sizes))
    return OccupancyGrid(occupied=occ, resolution=float(resolution), origin=(-w / 2, -h / 2), name=name)


def load_world(name: str, resolution: float | None = None, seed: int = 0) -> OccupancyGrid:
    """A Stage world (``"cave"``, ``"hospital_section"``) or ``"procedural"`` (seeded)."""
    if name == "procedural":
        return procedural_cave(resolution=resolution or 0.045, seed=seed)
    return stage_world(name, resolution=resolution)


def coarsen(grid: OccupancyGrid, resolution: float) -> OccupancyGrid:
    """Ground truth at map resolution: a coarse cell is occupied when any fine cell it covers is
    (the rule :func:`navlit.datasets.stage_world` uses for the bitmaps)."""
    if not (np.isfinite(resolution) and resolution >= grid.resolution):
        raise ValueError(f"resolution must be >= the grid's {grid.resolution}, got {resolution!r}")
    rows, cols = grid.shape
    w, h = cols * grid.resolution, rows * grid.resolution
    nc, nr = int(np.ceil(w / resolution - 1e-9)), int(np.ceil(h / resolution - 1e-9))
    pj = np.minimum(((np.arange(cols) + 0.5) * grid.resolution) // resolution, nc - 1).astype(np.int64)
    pi = np.minimum(((np.arange(rows) + 0.5) * grid.resolution) // resolution, nr - 1).astype(np.int64)
    out = np.zeros((nr, nc), bool)
    ii, jj = np.nonzero(grid.occupied)
    out[pi[ii], pj[jj]] = True
    return OccupancyGrid(occupied=out, resolution=float(resolution), origin=grid.origin, name=grid.name)


def clearance(grid: OccupancyGrid) -> np.ndarray:
    """Distance (m) from each cell centre to the nearest occupied cell's edge (0 inside walls)."""
    d = ndimage.distance_transform_edt(~grid.occupied) * grid.resolution
    return np.maximum(d - 0.5 * grid.resolution, 0.0) * (~grid.occupied)


def grid_for_log(log: LaserLog, resolution: float, max_range: float = 8.0, margin_m: float = 0.5) -> GridSpec:
    """The smallest grid (plus ``margin_m``) holding every pose and every ray end point within
    ``max_range`` of its pose."""
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a positive number of metres, got {resolution!r}")
    p = np.asarray(log.poses, float)
    r = np.minimum(np.asarray(log.ranges, float), max_range)
    ang = p[:, 2:3] + np.asarray(log.angles)[None, :]
    ex = np.concatenate([p[:, 0], (p[:, :1] + r * np.cos(ang)).ravel()])
    ey = np.concatenate([p[:, 1], (p[:, 1:2] + r * np.sin(ang)).ravel()])
    x0, y0 = ex.min() - margin_m, ey.min() - margin_m
    cols = int(np.ceil((ex.max() + margin_m - x0) / resolution))
    rows = int(np.ceil((ey.max() + margin_m - y0) / resolution))
    return GridSpec((rows, cols), float(resolution), (float(x0), float(y0)))
