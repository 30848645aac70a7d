"""Running mean/std normaliser of observations and goals, as in the reference HER code.

Inputs are first clipped to ``[-clip_obs, clip_obs]`` (200), then standardised with the running
mean and ``std = sqrt(max(eps², E[x²] − E[x]²))`` (eps = 0.01) and clipped to
``[-clip, clip]`` (5). Statistics are sums over every sample seen by every worker: each worker
accumulates local sums and :meth:`Normalizer.sync` adds all workers' new sums (an all-reduce when
``torch.distributed`` is initialised), so all workers normalise identically.
"""

from __future__ import annotations

import numpy as np
import torch

from . import dist

__all__ = ["Normalizer"]


class Normalizer:
    def __init__(self, size: int, *, eps: float = 0.01, clip: float = 5.0, clip_obs: float = 200.0):
        if size < 1:
            raise ValueError(f"size must be >= 1, got {size!r}")
        if not (eps > 0 and clip > 0 and clip_obs > 0):
            raise ValueError(f"eps, clip and clip_obs must be > 0, got {eps!r}, {clip!r}, {clip_obs!r}")
        self.size, self.eps, self.clip, self.clip_obs = size, float(eps), float(clip), float(clip_obs)
        self.sum = np.zeros(size)
        self.sumsq = np.zeros(size)
        self.count = 0.0
        self._local = [np.zeros(size), np.zeros(size), 0.0]
        self.mean = np.zeros(size)
        self.std = np.ones(size)

    def update(self, x) -> None:
        """Add samples (any leading shape, last axis = size) to the local sums."""
        x = np.clip(np.asarray(x, dtype=np.float64).reshape(-1, self.size), -self.clip_obs, self.clip_obs)
        self._local[0] += x.sum(axis=0)
        self._local[1] += (x ** 2).sum(axis=0)
        self._local[2] += x.shape[0]

    def sync(self) -> None:
        """Add every worker's local sums to the totals and recompute mean and std."""
        buf = np.concatenate([self._local[0], self._local[1], [self._local[2]]])
        buf = dist.all_reduce_sum(buf)
        self.sum += buf[: self.size]
        self.sumsq += buf[self.size: 2 * self.size]
        self.count += buf[-1]
        self._local = [np.zeros(self.size), np.zeros(self.size), 0.0]
        n = max(self.count, 1.0)
        self.mean = self.sum / n
        self.std = np.sqrt(np.maximum(self.eps ** 2, self.sumsq / n - self.mean ** 2))

    def normalize(self, x) -> torch.Tensor:
        """Clip raw, standardise, clip normalised; returns a float32 tensor."""
        x = np.clip(np.asarray(x, dtype=np.float64), -self.clip_obs, self.clip_obs)
        z = np.clip((x - self.mean) / self.std, -self.clip, self.clip)
        return torch.as_tensor(z, dtype=torch.float32)

    def state_dict(self) -> dict:
        return {"sum": self.sum.copy(), "sumsq": self.sumsq.copy(), "count": self.count,
                "mean": self.mean.copy(), "std": self.std.copy()}

    def load_state_dict(self, s: dict) -> None:
        self.sum, self.sumsq, self.count = np.array(s["sum"]), np.array(s["sumsq"]), float(s["count"])
        self.mean, self.std = np.array(s["mean"]), np.array(s["std"])
        self._local = [np.zeros(self.size), np.zeros(self.size), 0.0]
