"""Benchmarks: ``python -m navlit.bench <name> [--json] [--quick]``.

Each benchmark is a module here with ``run(quick: bool) -> list[dict]``: rows with at least
``metric``, ``value`` and ``unit`` (and ``peer`` / ``ratio`` when navlit is compared with another
library measured in the same process). Speed is measured here, never in unit tests.
"""

from __future__ import annotations

import pkgutil
import time

__all__ = ["BENCHMARKS", "timeit", "format_table"]

#: name -> module (relative to this package); every public module here is a benchmark
BENCHMARKS: dict[str, str] = {m.name: "." + m.name for m in pkgutil.iter_modules(__path__)
                              if not m.name.startswith("_")}


def timeit(fn, *, min_time: float = 0.2, repeat: int = 3) -> float:
    """Best-of-``repeat`` seconds per call of ``fn()``; each repeat runs for >= ``min_time``."""
    fn()  # warm up (numba compilation, caches)
    best = float("inf")
    for _ in range(repeat):
        n, t0 = 0, time.perf_counter()
        while True:
            fn()
            n += 1
            dt = time.perf_counter() - t0
            if dt >= min_time:
                break
        best = min(best, dt / n)
    return best


def format_table(rows: list[dict]) -> str:
    """A plain-text table of benchmark rows."""
    if not rows:
        return "(no rows)"
    cols = list(dict.fromkeys(k for r in rows for k in r))
    cells = [[_fmt(r.get(c)) for c in cols] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
    line = "  ".join(c.ljust(w) for c, w in zip(cols, widths))
    sep = "  ".join("-" * w for w in widths)
    body = ["  ".join(v.ljust(w) for v, w in zip(row, widths)) for row in cells]
    return "\n".join([line, sep, *body])


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.3e}"
    return str(v)
