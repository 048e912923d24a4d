"""Local replanning on the body-frame ToF map (paper "Routing" and "Simulation and onboard
implementation"): detect that the global path is blocked, pick the destination, run A*
with metric W or S, and return world-frame 4-DoF waypoints.

The planner only reads a local map (classes in a body-frame grid with the drone at the
middle of its rear edge); it knows nothing of the simulator, so it runs unchanged on
recorded or live sensor data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.ndimage import distance_transform_edt

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose, body_to_world, lookahead_yaw, world_to_body
from vinescout.grid import CellClass, GridSpec, _kernels, local_source_cell
from vinescout.planning.astar import astar
from vinescout.planning.costs import METRIC_W, CostScheme, Metric, cell_costs
from vinescout.planning.smoothing import obstacle_clearance, shortcut_path


class LocalMapLike(Protocol):
    """What the planner needs of a local map: classes on a body-frame grid at a pose."""

    classes: np.ndarray
    grid: GridSpec
    pose: Pose


@dataclass(frozen=True, eq=False)
class LocalPlan:
    """A local detour: cells in the local map and world-frame (x, y, z, yaw) waypoints."""

    cells: np.ndarray
    waypoints: np.ndarray
    cost: float
    expanded: int
    metric: Metric
    source: tuple[int, int]
    destination: tuple[int, int]


def _body_path(local_map: LocalMapLike, global_path_xy: np.ndarray) -> tuple:
    """Arguments of the compiled raster for a world polyline seen from the map's pose:
    the points (N, >=2), C-contiguous, and the body transform of ``world_to_body``."""
    xy = np.asarray(global_path_xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] < 2:
        raise VinescoutError(f"global path must be (N, 2) or (N, 4), got shape {xy.shape}")
    pose = local_map.pose
    return (np.ascontiguousarray(xy), True, float(pose.x), float(pose.y), math.cos(pose.yaw), math.sin(pose.yaw))


def global_path_cells(local_map: LocalMapLike, global_path_xy: np.ndarray) -> np.ndarray:
    """Cells of the local map that the world-frame global path runs through (unique,
    sorted): ``polyline_cells`` of the path in the body frame."""
    grid = local_map.grid
    nr, nc = (int(v) for v in grid.shape)
    args = _body_path(local_map, global_path_xy)
    if len(args[0]) == 0 or nr <= 0 or nc <= 0:
        return np.zeros((0, 2), dtype=np.int64)
    return _kernels().supercover(*args, float(grid.origin[0]), float(grid.origin[1]), float(grid.cell), nr, nc)


def path_blocked(local_map: LocalMapLike, global_path_xy: np.ndarray, *, include_safety: bool = False) -> bool:
    """Whether an obstacle (or, optionally, its safety ring) lies on the global path ahead."""
    classes = local_map.classes
    grid = local_map.grid
    if (not include_safety and isinstance(classes, np.ndarray) and classes.ndim == 2
            and classes.shape == tuple(grid.shape) and classes.dtype == np.uint8):
        args = _body_path(local_map, global_path_xy)  # the common case, in one compiled pass
        if len(args[0]) == 0:
            return False
        return bool(_kernels().classes_at_any(classes, *args, float(grid.origin[0]), float(grid.origin[1]),
                                              float(grid.cell), int(CellClass.OBSTACLE)))
    cells = global_path_cells(local_map, global_path_xy)
    if len(cells) == 0:
        return False
    cls = classes[cells[:, 0], cells[:, 1]]
    bad = cls == CellClass.OBSTACLE
    if include_safety:
        bad |= cls == CellClass.SAFETY
    return bool(bad.any())


def project_destination(local_map: LocalMapLike, target_xy: np.ndarray | tuple[float, float]) -> tuple[int, int] | None:
    """The destination cell for a world-frame target (normally the next waypoint).

    Rule: inside the map, the target's own cell; outside, the last point of the segment
    drone -> target that is still inside the map. If that cell is an obstacle or safety
    cell, the nearest (Euclidean, in cells) cell that is neither; failing that, the nearest
    non-obstacle cell. ``None`` when the map has no traversable cell at all.
    """
    grid = local_map.grid
    p = world_to_body(local_map.pose, np.asarray(target_xy, dtype=float)[:2])
    x0, x1, y0, y1 = grid.extent
    eps = 1e-6 * grid.cell
    src = grid.to_metric(local_source_cell(grid))
    if not (x0 <= p[0] < x1 and y0 <= p[1] < y1):
        d = p - src
        t = 1.0
        for k, (lo, hi) in enumerate(((x0, x1), (y0, y1))):
            if d[k] > 0:
                t = min(t, (hi - eps - src[k]) / d[k])
            elif d[k] < 0:
                t = min(t, (lo + eps - src[k]) / d[k])
        p = src + max(t, 0.0) * d
    cell = tuple(int(v) for v in grid.to_cell(p))
    cls = local_map.classes
    for blocked in (np.isin(cls, (CellClass.OBSTACLE, CellClass.SAFETY)), cls == CellClass.OBSTACLE):
        if not blocked[cell]:
            return cell
        if blocked.all():
            continue
        _, (ri, ci) = distance_transform_edt(blocked, return_indices=True)
        return (int(ri[cell]), int(ci[cell]))
    return None


def _project_destination32(local_map: LocalMapLike, target_xy: np.ndarray | tuple[float, float]) -> tuple[int, int] | None:
    """``project_destination`` in float32, as the C planner in ``onboard/`` computes it.

    Differences, all needed for a rule that float32 and C compute alike: the boundary
    margin is 1e-4 cells (1e-6 is below float32 resolution at the map's far edge), the
    cell is clamped into the map, and the nearest admissible cell is the first in row-major
    order among those at the smallest squared distance (``distance_transform_edt``'s choice
    among equal distances is its own).
    """
    f = np.float32
    grid = local_map.grid
    pose = local_map.pose
    c, s = f(math.cos(pose.yaw)), f(math.sin(pose.yaw))
    t = np.asarray(target_xy, dtype=float)[:2].astype(f)
    dx, dy = t[0] - f(pose.x), t[1] - f(pose.y)
    p = [c * dx + s * dy, -s * dx + c * dy]
    cell = f(grid.cell)
    ox, oy = f(grid.origin[0]), f(grid.origin[1])
    nr, nc = (int(v) for v in grid.shape)
    lo = (ox, oy)
    hi = (ox + f(nc) * cell, oy + f(nr) * cell)
    eps = f(1e-4) * cell
    sr, sc = local_source_cell(grid)
    src = (ox + (f(sc) + f(0.5)) * cell, oy + (f(sr) + f(0.5)) * cell)
    if not (lo[0] <= p[0] < hi[0] and lo[1] <= p[1] < hi[1]):
        d = (p[0] - src[0], p[1] - src[1])
        tt = f(1.0)
        for k in range(2):
            if d[k] > 0:
                tt = min(tt, (hi[k] - eps - src[k]) / d[k])
            elif d[k] < 0:
                tt = min(tt, (lo[k] + eps - src[k]) / d[k])
        tt = max(tt, f(0.0))
        p = [src[0] + tt * d[0], src[1] + tt * d[1]]
    col = min(max(int(math.floor((p[0] - ox) / cell)), 0), nc - 1)
    row = min(max(int(math.floor((p[1] - oy) / cell)), 0), nr - 1)
    cls = local_map.classes
    for blocked in (np.isin(cls, (CellClass.OBSTACLE, CellClass.SAFETY)), cls == CellClass.OBSTACLE):
        if not blocked[row, col]:
            return (row, col)
        rr, cc = np.nonzero(~blocked)
        if len(rr):
            k = int(np.argmin((rr - row) ** 2 + (cc - col) ** 2))
            return (int(rr[k]), int(cc[k]))
    return None


def replan(
    local_map: LocalMapLike,
    target_xy: np.ndarray | tuple[float, float],
    metric: Metric = "W",
    scheme: CostScheme = METRIC_W,
    altitude: float = 1.0,
    yaw_lookahead: int = 5,
    *,
    float32: bool = False,
    smooth: bool = False,
) -> LocalPlan | None:
    """Plan from the drone to the projected target with A* on the local map.

    The drone's own cell is made traversable (an obstacle seen within 10 cm must not stop
    it from backing off). Returns ``None`` when no route exists in the local map (the
    caller decides what to do: the paper's blockage case).

    ``float32=True``: destination and search in float32 (``_project_destination32``,
    ``astar(..., float32=True)``), the reference for the C planner in ``onboard/``; the
    waypoints are the same float64 function of the cells.

    ``smooth=True``: the waypoints follow ``planning.smoothing.shortcut_path`` of the
    cells (straight where the line of sight keeps the cost class and the clearance), not
    the 45 deg steps of the grid; ``cells`` stays A*'s own path. Not with ``float32``,
    whose waypoints are the C planner's reference.
    """
    if smooth and float32:
        raise VinescoutError("replan: smooth=True has no float32 reference (the onboard planner does not smooth)")
    costs = cell_costs(local_map.classes, metric, scheme)
    src = local_source_cell(local_map.grid)
    if not np.isfinite(costs[src]):
        costs = costs.copy()
        costs[src] = scheme.safety if metric.upper() == "W" else 0.0
    dst = _project_destination32(local_map, target_xy) if float32 else project_destination(local_map, target_xy)
    if dst is None:
        return None
    result = astar(costs, src, dst, float32=True) if float32 else astar(costs, src, dst)
    if result.path is None:
        return None
    body = local_map.grid.to_metric(result.path)
    body[0] = (0.0, 0.0)  # start at the drone, not at its cell centre
    if smooth:
        body = shortcut_path(body, local_map.grid, costs,
                             obstacle_clearance(np.asarray(local_map.classes) == CellClass.OBSTACLE))
    xy = body_to_world(local_map.pose, body)
    yaw = lookahead_yaw(xy, yaw_lookahead, current_yaw=local_map.pose.yaw)
    waypoints = np.column_stack([xy, np.full(len(xy), altitude), yaw])
    return LocalPlan(
        cells=result.path,
        waypoints=waypoints,
        cost=float(result.cost),
        expanded=int(result.expanded),
        metric=metric.upper(),
        source=src,
        destination=dst,
    )
