"""Chapter 2: occupancy grid mapping on higher-order factor graphs.

Data to map (:mod:`.worlds`, :mod:`.simulate`, :mod:`.problems`) → exact ray traversal
(:mod:`.raycast`) → the factor graph of eq (2.12) in CSR form (:mod:`.graph`) → forward sensor
models as pattern factors, eq (2.27)–(2.35), and the energy (2.15) (:mod:`.factors`) →
inference: the inverse-model baseline (:mod:`.inverse`, eq 2.8), Metropolis–Hastings (:mod:`.mh`,
Alg 1), belief propagation (:mod:`.bp`, eq 2.19–2.23) and dual decomposition (:mod:`.dd`, Alg 2;
with the ICM primal heuristic of :mod:`.local`; :mod:`.lp` solves its LP, and small MAPs, exactly),
and §2.8's TRW-S with its dual bound (:mod:`.trws`) →
scores (:mod:`.metrics`) and figures (:mod:`.plots`). :mod:`.suite` runs any of them by name.

>>> from navlit import mapping
>>> world = mapping.procedural_cave((6.0, 6.0), resolution=0.1, seed=1)
>>> log = mapping.simulate_wander(world, duration_s=2.0, seed=1)
>>> graph = mapping.ray_factor_graph(log, mapping.GridSpec((30, 30), 0.2, world.origin))
>>> res = mapping.belief_propagation(graph, mapping.PiecewiseConstant(), schedule="sequential")
>>> res.final_energy < mapping.energy(graph, mapping.PiecewiseConstant(), 0 * res.x)
True
"""

from .bp import belief_propagation
from .dd import dual_decomposition
from .factors import FactorTables, Gaussian, PiecewiseConstant, energy, factor_energies, factor_tables
from .graph import RayFactorGraph, graph_from_cell_lists, ray_factor_graph
from .inverse import inverse_log_odds, inverse_sensor_model
from .local import icm, local_search
from .lp import local_polytope_lp
from .metrics import map_scores, occupancy_auc
from .mh import metropolis_hastings
from .problems import MappingProblem, make_problem
from .raycast import cast_rays, trace_rays
from .result import MapResult
from .simulate import Laser, Wander, simulate_wander
from . import trws  # the module (its function: ``mapping.trws.trws``)
from .worlds import GridSpec, coarsen, grid_for_log, procedural_cave, with_boundary

__all__ = [
    "belief_propagation", "dual_decomposition", "metropolis_hastings", "inverse_sensor_model", "inverse_log_odds",
    "icm", "local_search", "local_polytope_lp",
    "PiecewiseConstant", "Gaussian", "FactorTables", "factor_tables", "energy", "factor_energies",
    "RayFactorGraph", "ray_factor_graph", "graph_from_cell_lists", "map_scores", "occupancy_auc",
    "MappingProblem", "make_problem", "cast_rays", "trace_rays", "MapResult", "Laser", "Wander",
    "simulate_wander", "GridSpec", "coarsen", "grid_for_log", "procedural_cave", "with_boundary",
]
