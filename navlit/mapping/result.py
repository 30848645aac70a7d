"""What every mapping algorithm returns: the map, marginals when it has them, and its trace of
(CPU seconds, energy) — the axes of Fig 2.3."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["MapResult", "CpuClock"]


@dataclass(eq=False)
class MapResult:
    """``x`` (rows, cols) bool map; ``marginals`` P(x_i = 1) or None; ``trace`` a dict of equal-length
    arrays with at least ``cpu_s`` (CPU seconds used by the algorithm, measurement excluded) and
    ``energy`` (eq 2.15 of the map at that time); ``info`` anything else worth keeping."""

    name: str
    x: np.ndarray
    trace: dict
    marginals: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    @property
    def final_energy(self) -> float:
        return float(self.trace["energy"][-1])

    @property
    def best_energy(self) -> float:
        return float(np.min(self.trace["energy"]))

    def cpu_to_reach(self, target: float) -> float | None:
        """CPU seconds until the trace's energy first is <= ``target`` (None if never)."""
        e = np.asarray(self.trace["energy"])
        hit = np.flatnonzero(e <= target)
        return float(self.trace["cpu_s"][hit[0]]) if hit.size else None

    def trace_table(self) -> dict:
        return {k: np.asarray(v).tolist() for k, v in self.trace.items()}


class CpuClock:
    """Process CPU time spent inside ``with clock:`` blocks only (so that measuring the energy
    for the trace does not count against the algorithm)."""

    def __init__(self):
        self.total = 0.0
        self._t0 = None

    def __enter__(self):
        self._t0 = time.process_time()
        return self

    def __exit__(self, *exc):
        self.total += time.process_time() - self._t0
        self._t0 = None
        return False
