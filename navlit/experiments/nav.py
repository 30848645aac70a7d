"""Chapter 5 deep RL navigation: the 5-stage benchmark, unseen maps and planning maps, and an evaluation command for any maze folder.

Train (resumable: rerun the same command after a kill and it continues from the last finished
episode; a larger --steps extends a finished run) and collect:

    python -m navlit.experiments nav --full --runs stage1_m0091 stage5_n1000 --steps 500000
    python -m navlit.experiments nav --full --collect

Each run trains NavA3C+D1D2L with A2C (navlit.nav.a2c) in its own folder under --run-root and
checkpoints after every episode of its 16 envs. --collect evaluates every checkpoint found and
the scripted baselines (random, wall follower, oracle) and writes book/results/nav/ (with --full;
else _build/results/nav/): stages.json, unseen.json, planning.json, curves.json, baselines.json
and checkpoints/<run>.pt. A run whose folder is gone (and that has no copy in <run-root>/_collected)
keeps its rows and run entry from the files already in the output folder, copied verbatim and
marked "carried_over" (their origin in the provenance). Without --full and without --collect a
tiny version trains and collects.

Evaluate any agent on any folder of DeepMind Lab entity layers (prints one JSON object):

    python -m navlit.experiments nav --evaluate --agent book/results/nav/checkpoints/stage5_n1000.pt \\
        --maps mazes/ --episodes 10 --seed 0 --json

The protocols are in :mod:`navlit.nav.protocols`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..cli import add_dataclass_options, dataclass_kwargs


def add_arguments(p) -> None:
    from ..nav.a2c import A2CConfig
    from ..nav.protocols import RUN_ROOT, RUNS

    g = p.add_argument_group("training and collection")
    g.add_argument("--runs", nargs="+", default=None, metavar="NAME",
                   help=f"runs to train or collect, in this order (default all: {' '.join(RUNS)})")
    g.add_argument("--steps", type=int, default=None,
                   help="env steps to train each run to (default: each run's budget)")
    g.add_argument("--workers", type=int, default=1, help="processes per run, one torch thread each (default 1)")
    g.add_argument("--run-root", type=Path, default=RUN_ROOT, help=f"folder of the run folders (default {RUN_ROOT})")
    g.add_argument("--collect", action="store_true", help="only evaluate the checkpoints found and write the results files")
    g.add_argument("--baselines-only", action="store_true",
                   help="with --collect, evaluate only the scripted baselines (no checkpoint needed)")
    g.add_argument("--no-ablation", action="store_true",
                   help="with --collect, evaluate the trained agents on the unseen maps only under the training "
                        "condition (apples, random textures)")
    g.add_argument("--no-progress", action="store_true", help="show no tqdm bars")
    e = p.add_argument_group("evaluation of one agent on a maze folder")
    e.add_argument("--evaluate", action="store_true", help="evaluate --agent on --maps and print the metrics")
    e.add_argument("--agent", default=None,
                   help="random, wall-follower, oracle, hybrid[:inverse|bp|oracle|learned|CONTROLLER.pt] "
                        "(Chapter 7's navigator; learned = the committed learned controller) or the path "
                        "of a NavA3C+D1D2L checkpoint")
    e.add_argument("--maps", default=None,
                   help="a folder of DeepMind Lab .entityLayer files, or a glob pattern matching them")
    e.add_argument("--episodes", type=int, default=10, help="episodes per map (default 10)")
    e.add_argument("--stage", type=int, default=5, choices=[1, 2, 3, 4, 5],
                   help="whose goal and spawn rules to use, stage 5 = random goal and spawn (default 5)")
    e.add_argument("--no-apples", action="store_true", help="place no apples")
    e.add_argument("--fixed-textures", action="store_true", help="keep the maps' own wall textures")
    e.add_argument("--episode-steps", type=int, default=1200, help="episode length in steps (default 1200)")
    e.add_argument("--planning", action="store_true", help="also report the shortest-path choice rate")
    e.add_argument("--greedy", action="store_true", help="take the most likely action of a trained policy")
    e.add_argument("--json", action="store_true", help="print exactly one JSON object and nothing else on stdout")
    add_dataclass_options(p, A2CConfig, skip=("seed", "total_steps", "model"))


def _evaluate(args) -> None:
    from ..nav.protocols import evaluate_cli
    from ..results import table

    if not args.agent or not args.maps:
        raise SystemExit("nav --evaluate needs --agent (random, wall-follower, oracle or a checkpoint) and --maps")
    agent = args.agent
    try:
        if agent == "hybrid" or agent.startswith("hybrid:"):
            from ..hybrid.protocols import make_agent

            agent = make_agent(agent)
        res = evaluate_cli(agent, args.maps, args.episodes, args.seed, stage=args.stage,
                           apples=not args.no_apples, random_textures=not args.fixed_textures,
                           episode_steps=args.episode_steps, planning=args.planning, greedy=args.greedy,
                           progress=not args.no_progress and not args.json)
    except (FileNotFoundError, ValueError) as e:
        raise SystemExit(f"nav --evaluate: {e}") from None
    if args.json:
        sys.stdout.write(json.dumps(res) + "\n")
        return
    keys = list(res["mean"])
    rows = [[m["map"], m["episodes"], *[m["mean"][k] for k in keys]] for m in res["maps"]]
    rows.append(["all (mean)", res["episodes"], *[res["mean"][k] for k in keys]])
    rows.append(["all (std)", res["episodes"], *[res["std"][k] for k in keys]])
    print(table(rows, ["map", "episodes", *keys]))


def run(args) -> None:
    if args.evaluate:
        return _evaluate(args)
    from ..nav.a2c import A2CConfig
    from ..nav.protocols import collect, plan, train_run, write_curves

    try:
        specs = plan(args.full, args.runs)
    except ValueError as e:
        raise SystemExit(f"nav: {e}") from None
    names = [s.name for s in specs]
    out = Path(args.out)
    if not args.collect:
        overrides = dataclass_kwargs(args, A2CConfig)
        for spec in specs:
            res = train_run(spec, args.run_root, args.steps, workers=args.workers, progress=not args.no_progress,
                            a2c_overrides=overrides)
            h = res.history[-1] if res.history else {}
            print(f"{spec.name}: {h.get('env_steps', 0)} env steps, last return {h.get('reward', float('nan')):.2f}",
                  flush=True)
        if args.full:  # the cheap part; evaluations with --collect
            print(f"wrote {write_curves(args.run_root, out, full=True, seed=args.seed)}")
            return
    for p in collect(args.run_root, out, full=args.full, names=names if args.runs else None,
                     baselines_only=args.baselines_only, seed=args.seed, progress=not args.no_progress,
                     reuse_stale=getattr(args, "reuse_stale", False), ablation=not args.no_ablation):
        print(f"wrote {p}")
