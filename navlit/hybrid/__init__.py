"""Chapter 7: the hierarchical hybrid navigator the thesis proposes (Fig 7.1), built from the
book's own chapters and run in Chapter 5's mazes.

Three layers, each a separate object with a small interface (swap any of them):

* mapping (:mod:`.mapping`): an online occupancy grid from the agent's depth images and poses with
  Chapter 2's inverse sensor model (eq 2.8; or the forward model with BP), and the goal remembered
  in map coordinates once seen;
* planning (:mod:`.planning`): Dijkstra on the current map, frontier exploration while the goal is
  unknown, replanning when the map changes, waypoints;
* control (:mod:`.control`): pure pursuit to the next waypoint with Chapter 5's four actions, or
  (:mod:`.learned`) a goal-conditioned Q(s, a, g) trained with Chapter 6's method (path rewards,
  the one-step loss, HER without reward recomputation), from the first-person depth scan.

:class:`.agent.HybridAgent` follows Chapter 5's Agent protocol, so
:func:`navlit.nav.evaluate.evaluate` measures it with the metrics of §5.4.2;
:mod:`.protocols` holds the Chapter 7 experiment and benchmark.

>>> from navlit.nav.evaluate import evaluate
>>> from navlit.nav.mazes import generate_maze
>>> from navlit.nav.env import NavConfig
>>> r = evaluate(HybridAgent(), generate_maze(7, seed=3), episodes=1, config=NavConfig(episode_steps=400))
>>> r["mean"]["goal_hits"] >= 2
True
"""

from .agent import MAPS, HybridAgent, HybridState
from .control import PurePursuit, pure_pursuit_actions
from .mapping import BPMap, GoalMemory, InverseModelMap, OracleMap, cell_map, depth_scan, detect_goal
from .planning import Planner, descend, dijkstra, frontier_cells

#: names of :mod:`.learned` (imported on first use: it needs torch)
_LEARNED = ("ControllerConfig", "LearnedController", "LearnedHybridAgent", "train_controller", "waypoint_benchmark")


def __getattr__(name):
    if name in _LEARNED:
        from . import learned

        return getattr(learned, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [*_LEARNED, "HybridAgent", "HybridState", "MAPS", "PurePursuit", "pure_pursuit_actions", "BPMap", "GoalMemory",
           "InverseModelMap", "OracleMap", "cell_map", "depth_scan", "detect_goal", "Planner", "descend",
           "dijkstra", "frontier_cells"]
