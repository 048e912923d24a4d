"""Any-angle shortcuts of an A* grid path that keep its cost class and its clearance.

An 8-connected A* path turns in multiples of 45 deg, and under metric W (a fixed entry
cost per cell, whatever the step length) a diagonal staircase is cheaper per metre than a
straight line at a shallow angle, so W's detours zigzag. A drone that flies such a path
slows for every bend: the tracker caps the speed by the cosine of each turn and stops
moving while the heading is far from the direction of travel. String pulling (the
post-smoothing of Theta*-style planners) replaces runs of the path by straight segments
where the line of sight allows, and so removes the bends the grid put there.

The rule for a shortcut from point ``i`` to point ``j`` is conservative on two counts:

* class: every cell the segment crosses (exact supercover) costs no more than the
  dearest cell of the path from ``i`` to ``j``: a detour through cells seen free stays
  in cells seen free, and one that kept out of a safety ring does not cut through it;
* clearance: every crossed cell is at least as far from the nearest obstacle cell as the
  closest cell of the path from ``i`` to ``j``: a shortcut never brings the drone nearer
  an obstacle than A* did (a corner around a barrel is not cut).

The result starts and ends where the path does, crosses no obstacle and never enters a
class the path did not, and is resampled at a fixed step, so that the yaw look-ahead and
the tracker see the same point density as on an unsmoothed path.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import distance_transform_edt

from vinescout.errors import VinescoutError
from vinescout.grid import GridSpec, polyline_cells

MAX_SHORTCUT_POINTS = 400
"""Longest run of path points one shortcut may replace (40 m at 0.1 m): bounds the work on
a long base-station route; a longer straight run is made of several shortcuts."""


def obstacle_clearance(obstacle: np.ndarray) -> np.ndarray:
    """Distance in cells from each cell to the nearest obstacle cell (0 on obstacles;
    ``inf`` everywhere when there is none)."""
    obstacle = np.asarray(obstacle, dtype=bool)
    if not obstacle.any():
        return np.full(obstacle.shape, np.inf)
    return distance_transform_edt(~obstacle)


def shortcut_path(points: np.ndarray, grid: GridSpec, costs: np.ndarray, clearance: np.ndarray,
                  step: float | None = None) -> np.ndarray:
    """String-pull a metric polyline (N, 2) on ``grid`` (see the module docstring).

    ``costs`` holds each cell's entry cost (``inf`` = obstacle), ``clearance`` each cell's
    distance to the nearest obstacle (``obstacle_clearance``); both have ``grid.shape``.
    Points off the grid are kept as they are (no shortcut starts or ends at them). Returns
    the shortened polyline resampled every ``step`` metres (default: the grid's cell), with
    the first and last points exactly those given.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise VinescoutError(f"shortcut_path: points must be (N, 2), got shape {pts.shape}")
    costs = np.asarray(costs, dtype=float)
    clearance = np.asarray(clearance, dtype=float)
    if costs.shape != tuple(grid.shape) or clearance.shape != tuple(grid.shape):
        raise VinescoutError(f"shortcut_path: costs {costs.shape} and clearance {clearance.shape} must have the "
                             f"grid's shape {tuple(grid.shape)}")
    step = grid.cell if step is None else float(step)
    if not (np.isfinite(step) and step > 0):
        raise VinescoutError(f"shortcut_path: step must be a finite number > 0, got {step!r}")
    if len(pts) < 3:
        return pts.copy()
    cells = grid.to_cell(pts)
    on = grid.contains(cells)
    pc = np.full(len(pts), np.inf)
    pk = np.full(len(pts), -np.inf)
    pc[on] = costs[cells[on, 0], cells[on, 1]]
    pk[on] = clearance[cells[on, 0], cells[on, 1]]
    keep = [0]
    i = 0
    n = len(pts)
    while i < n - 1:
        best = i + 1
        dearest, closest = pc[i], pk[i]
        for j in range(i + 1, min(n, i + 1 + MAX_SHORTCUT_POINTS)):
            dearest, closest = max(dearest, pc[j]), min(closest, pk[j])
            if not (on[i] and on[j]):
                break
            line = polyline_cells(grid, pts[[i, j]])
            lc = costs[line[:, 0], line[:, 1]]
            if not (np.all(np.isfinite(lc)) and lc.max() <= dearest
                    and clearance[line[:, 0], line[:, 1]].min() >= closest):
                break
            best = j
        keep.append(best)
        i = best
    return resample_polyline(pts[keep], step)


def resample_polyline(points: np.ndarray, step: float) -> np.ndarray:
    """Points every at most ``step`` metres along the polyline, its vertices included."""
    pts = np.asarray(points, dtype=float)
    out = [pts[:1]]
    for a, b in zip(pts[:-1], pts[1:]):
        k = max(1, int(np.ceil(np.hypot(*(b - a)) / step - 1e-9)))
        out.append(a + np.linspace(0.0, 1.0, k + 1)[1:, None] * (b - a))
    return np.concatenate(out)
