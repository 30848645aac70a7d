"""``python -m navlit.bench <name> [--json] [--quick]``."""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from . import BENCHMARKS, format_table
from ..experiments import provenance


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m navlit.bench",
                                     description="Measure navlit against its peers, in one process.")
    parser.add_argument("name", choices=sorted(BENCHMARKS), help="which benchmark")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--quick", action="store_true", help="small sizes (seconds), for smoke tests")
    args = parser.parse_args(argv)
    mod = importlib.import_module(BENCHMARKS[args.name], __package__)
    import time

    t0 = time.perf_counter()
    rows = mod.run(quick=args.quick)
    wall = time.perf_counter() - t0
    if args.json:
        out = {r["metric"]: r["value"] for r in rows}
        out["rows"] = rows
        out["provenance"] = provenance(wall_time_s=wall, seeds=[0],
                                       command=["python", "-m", "navlit.bench", *sys.argv[1:]])
        print(json.dumps(out, indent=1))
    else:
        print(format_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
