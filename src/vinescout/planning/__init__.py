"""Routing: the A* kernel, cost schemes, local replanning, string pulling of its paths, the
coverage planner and the tractor's tours on the vineyard's row graph.

``astar`` is imported here (numba compiles its kernel on the first call only, not at
import). The tour solvers import OR-Tools inside the functions, so importing this package
does not load it.
"""

from vinescout.planning.astar import AStarResult, astar
from vinescout.planning.costs import METRIC_W, CostScheme, Metric, cell_costs
from vinescout.planning.coverage import CoveragePlan, CoverageSpec, plan_coverage, reorder_plan
from vinescout.planning.local import LocalPlan, path_blocked, replan
from vinescout.planning.orienteering import grid_distances, most_visits
from vinescout.planning.smoothing import obstacle_clearance, shortcut_path
from vinescout.planning.tour import FleetSolution, held_karp, solve_fleet, solve_tour, tour_length
from vinescout.planning.tractor import (
    FullPass, GraphPoints, RowGraph, TractorPlan, UnreachableHotspotError, UnreachableHotspotWarning,
    distance_matrix, full_pass, plan_tractor, point_distances, project_points, row_graph,
)

__all__ = [
    "AStarResult", "astar",
    "METRIC_W", "CostScheme", "Metric", "cell_costs",
    "CoveragePlan", "CoverageSpec", "plan_coverage", "reorder_plan",
    "LocalPlan", "path_blocked", "replan",
    "grid_distances", "most_visits",
    "obstacle_clearance", "shortcut_path",
    "FleetSolution", "held_karp", "solve_fleet", "solve_tour", "tour_length",
    "FullPass", "GraphPoints", "RowGraph", "TractorPlan", "UnreachableHotspotError", "UnreachableHotspotWarning",
    "distance_matrix", "full_pass", "plan_tractor", "point_distances", "project_points", "row_graph",
]
