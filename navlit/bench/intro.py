"""Chapter 1 grid world: histogram-filter and value-iteration throughput."""

from __future__ import annotations

import numpy as np

from .. import intro as I
from . import timeit


def run(quick: bool = False) -> list[dict]:
    shape = (40, 60) if quick else (200, 300)
    occ = I.make_gridworld(shape, n_obstacles=shape[0] // 2, seed=0)
    sensor, motion = I.SensorModel(), I.MotionModel()
    ranges = I.expected_ranges(occ, sensor.max_range)
    loglik = I.log_range_likelihood(sensor)
    free = ~occ
    b = free / free.sum()
    z = np.array([3, 4, 5, 6])
    n_cells = occ.size
    t_filter = timeit(lambda: I.correct(I.predict(b, occ, 1, motion), z, loglik, ranges, free))
    V = np.zeros(occ.shape)
    t_sweep = timeit(lambda: I._q_values(V, occ, motion, 0.98).max(axis=0))
    return [
        {"metric": "filter_cell_updates_per_s", "value": n_cells / t_filter, "unit": "cells/s",
         "grid": f"{shape[0]}x{shape[1]}"},
        {"metric": "value_iteration_cell_backups_per_s", "value": n_cells / t_sweep, "unit": "cells/s",
         "grid": f"{shape[0]}x{shape[1]}"},
    ]
