"""Chapter 7 hierarchical hybrid navigator (map + planner + controller) against Chapter 5's agents on the unseen and planning maps.

    python -m navlit.experiments hybrid --full [--train-controller] [--agents ... --add]

evaluates the hybrid (inverse-model map, pure pursuit), its ablations (the BP map; the oracle map;
the learned goal-conditioned controller of Chapter 6's method in place of pure pursuit), the wall
follower and the BFS oracle on Chapter 5's 100 unseen maps (stage 5 rules, the same episodes as
Chapter 5's unseen.json) and on the Square / Wrench / Goal planning maps (100 episodes each), and
writes ``book/results/hybrid/{unseen,planning,targets}.json`` with provenance sidecars (without
--full: small sizes under _build/results/hybrid/). ``--train-controller`` first trains the learned
controller and writes ``controller.pt`` and ``controller.json``; ``--add`` evaluates only the
``--agents`` given and keeps the other rows. The protocols are in :mod:`navlit.hybrid.protocols`.
"""

from __future__ import annotations

import sys

from ..hybrid.protocols import AGENTS, run_experiment


def add_arguments(p) -> None:
    p.add_argument("--agents", nargs="+", choices=sorted(AGENTS), default=None,
                   help="Agents to evaluate (default: all of them).")
    p.add_argument("--nav-checkpoint", default=None,
                   help="Also evaluate this NavA3C+D1D2L checkpoint file of Chapter 5.")
    p.add_argument("--planning-episodes", type=int, default=None,
                   help="Episodes per planning map (default 100 with --full, else 2).")
    p.add_argument("--controller", default=None,
                   help="Learned-controller checkpoint of the hybrid-learned rows (default: OUT/controller.pt "
                        "if it exists, else book/results/hybrid/controller.pt).")
    p.add_argument("--train-controller", action="store_true",
                   help="First train the learned controller (Chapter 6's method; about 3 CPU-minutes with "
                        "--full, seconds without) and write OUT/controller.pt and OUT/controller.json.")
    p.add_argument("--add", action="store_true",
                   help="Keep the rows of the agents not evaluated now from the existing result files.")
    p.add_argument("--no-progress", action="store_true", help="Show no progress bars.")


def run(args) -> None:
    paths = run_experiment(args.out, full=args.full, seed=args.seed, agents=args.agents,
                           nav_checkpoint=args.nav_checkpoint, progress=not args.no_progress,
                           planning_episodes=args.planning_episodes, controller=args.controller,
                           train_controller=args.train_controller, add=args.add,
                           command=["python", "-m", "navlit.experiments", *sys.argv[1:]])
    for p in paths:
        print(f"wrote {p}")
