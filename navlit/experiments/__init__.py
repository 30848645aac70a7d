"""Long experiments that write ``book/results/`` with provenance.

``python -m navlit.experiments <name> [--full] [--out DIR] [--seed N]`` runs one. Each result
file is written by :func:`write_result`, which adds a JSON sidecar ``<file>.provenance.json``:
command line, git commit, date, wall time, CPU, navlit version, seeds. Notebooks read only
files that exist (a test checks it). Every module in this package that defines
``add_arguments(parser)`` and ``run(args)`` is an experiment named after the module.
"""

from __future__ import annotations

import datetime as _dt
import json
import pkgutil
import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np

from .. import __version__, config

__all__ = ["EXPERIMENTS", "write_result", "read_result", "provenance", "SIDECAR_SUFFIX",
           "REQUIRED_PROVENANCE"]

#: name -> module (relative to this package) holding ``add_arguments`` and ``run``
EXPERIMENTS: dict[str, str] = {m.name: "." + m.name for m in pkgutil.iter_modules(__path__)
                               if not m.name.startswith("_")}

SIDECAR_SUFFIX = ".provenance.json"
REQUIRED_PROVENANCE = ("command", "git_commit", "date", "wall_time_s", "machine", "navlit_version", "seeds")


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=config.REPO_ROOT, capture_output=True,
                             text=True, timeout=10)
        commit = out.stdout.strip() if out.returncode == 0 else ""
        if len(commit) != 40:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=config.REPO_ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def provenance(*, wall_time_s: float, seeds, command: list[str] | None = None, **extra) -> dict:
    """The provenance record stored beside every result file."""
    return {
        "command": " ".join(command if command is not None else [Path(sys.executable).name, "-m",
                                                                  "navlit.experiments", *sys.argv[1:]]),
        "git_commit": _git_commit(),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "wall_time_s": round(float(wall_time_s), 3),
        "machine": {"cpu": _cpu_name(), "cores": os.cpu_count(), "platform": platform.platform(),
                    "python": platform.python_version(),
                    "load_avg_1m": round(os.getloadavg()[0], 2)},  # other work on the machine
        "navlit_version": __version__,
        "seeds": list(np.atleast_1d(seeds).tolist()),
        **extra,
    }


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if np.isfinite(f) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def write_result(path, data: dict, prov: dict) -> Path:
    """Write ``data`` as JSON to ``path`` and ``prov`` to ``path + '.provenance.json'``."""
    missing = [k for k in REQUIRED_PROVENANCE if k not in prov]
    if missing:
        raise ValueError(f"provenance lacks {missing}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_jsonable(data), indent=1) + "\n")
    Path(str(path) + SIDECAR_SUFFIX).write_text(json.dumps(_jsonable(prov), indent=1) + "\n")
    return path


def read_result(chapter: str, name: str) -> tuple[dict, dict]:
    """Load a committed result and its provenance: ``(data, provenance)``."""
    path = config.results_path(chapter, name)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist; run `python -m navlit.experiments {chapter} --full`")
    return json.loads(path.read_text()), json.loads(Path(str(path) + SIDECAR_SUFFIX).read_text())
