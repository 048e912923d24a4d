"""Local routing on the five irregular obstacles (A-E): W, S and the reactive baseline.

The paper's local-routing figure compares A* with metric W and S on five non-convex
obstacles in the 4x4 m local map, and adds a reactive baseline (Guzzi et al., 2013) that
"struggles when ... non-convex irregular obstacles fully occupy [the] FoV". W and S are
one A* query each on the fixture's map. The baseline cannot be a query: it only ever
sees one ToF row, so it is stepped from the start cell toward the goal cell in the map's
own frame (0.1 m cells, the drone at cell (20, 0) looking along +col), one HL decision
per ToF frame. Each frame is what the simulated sensor sees of the fixture's obstacle
cells, extruded into tall boxes, from the current pose: 8 zones over 45 degrees, 4 m
range, the same zone row and the same frame-to-obstacle conversion as the closed-loop
``reactive`` planner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np
from matplotlib.figure import Figure

from vinescout.geometry import Pose, wrap_angle
from vinescout.grid import GridSpec
from vinescout.planning.astar import astar, effective_branching_factor
from vinescout.planning.costs import Metric, cell_costs
from vinescout.sensing.local_fixtures import FIXTURES, Fixture
from vinescout.sensing.localmap import LocalMap, LocalMapSpec
from vinescout.sensing.tof import RayScene, ToFSensor, ToFSpec
from vinescout.sim.planners.reactive import HLParams, frame_segments, hl_velocity, make_behavior

METHODS = ("W", "S", "reactive")
OBSTACLE_HEIGHT = 2.0
"""Height (m) of the boxes the fixture cells are extruded to: above every ray of the row."""


@dataclass(frozen=True)
class ReactiveSetup:
    """How the baseline is stepped on a static fixture (SI units).

    ``params`` are the closed-loop planner's. One step per ToF frame, the drone moving at
    the commanded velocity and its yaw turning toward the motion at most
    ``max_yaw_rate`` (the loop's default). It ends within ``reach`` of the goal (the
    loop's reach rule), after ``stall_s`` below ``min_speed`` (stuck), or after
    ``max_steps``.
    """

    params: HLParams = HLParams()
    tof: ToFSpec = ToFSpec()
    altitude: float = 1.0
    max_yaw_rate: float = math.radians(200.0)
    reach: float = 0.3
    min_speed: float = 0.02
    stall_s: float = 1.0
    max_steps: int = 600
    row: int = 3


@dataclass(frozen=True, eq=False)
class MethodRun:
    """One method on one fixture.

    ``path``: (N, 2) int (row, col) cells from the start (consecutive repeats dropped;
    empty if A* found none); ``xy``: (M, 2) the same route in metres in the map's body
    frame (A*: cell centres; reactive: its positions frame by frame). ``cost``,
    ``expanded`` and ``b_star`` are A*'s (None for the reactive run, whose ``steps``
    counts its frames instead). ``end``: "reached", "no_path", "stuck" or "step_limit".
    """

    method: str
    reached: bool
    end: str
    path: np.ndarray
    xy: np.ndarray
    length_m: float
    cost: float | None = None
    expanded: int | None = None
    b_star: float | None = None
    steps: int | None = None

    def to_dict(self) -> dict:
        """JSON-ready numbers (paths as lists of [row, col])."""
        d = {"reached": self.reached, "end": self.end, "length_m": round(self.length_m, 3),
             "cells": int(len(self.path)), "path": self.path.tolist()}
        if self.cost is not None:
            d.update({"cost": round(self.cost, 3), "expanded": self.expanded, "b*": round(self.b_star, 4)})
        if self.steps is not None:
            d["steps"] = self.steps
        return d


@dataclass(frozen=True, eq=False)
class FixtureRun:
    """All methods on one fixture; ``runs`` maps "W", "S", "reactive" to their ``MethodRun``."""

    fixture: Fixture
    runs: dict[str, MethodRun]

    def to_dict(self) -> dict:
        return {"description": self.fixture.description, **{m: r.to_dict() for m, r in self.runs.items()}}


def _grid() -> GridSpec:
    return LocalMapSpec().grid


def _polyline_length(xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if len(xy) > 1 else 0.0


def _dedup(cells: np.ndarray) -> np.ndarray:
    """Cells without consecutive repeats."""
    if len(cells) < 2:
        return cells
    keep = np.r_[True, (np.diff(cells, axis=0) != 0).any(axis=1)]
    return cells[keep]


def astar_run(fx: Fixture, metric: Metric) -> MethodRun:
    """A* with ``metric`` on the fixture's map: ``cell_costs`` of the metric, start to goal cell."""
    r = astar(cell_costs(fx.classes, metric), fx.start, fx.goal)
    path = r.path if r.found else np.zeros((0, 2), dtype=np.int64)
    xy = _grid().to_metric(path) if r.found else np.zeros((0, 2))
    return MethodRun(metric, r.found, "reached" if r.found else "no_path", path, xy, _polyline_length(xy),
                     cost=r.cost, expanded=r.expanded, b_star=effective_branching_factor(r))


def obstacle_scene(obstacles: np.ndarray, grid: GridSpec | None = None, height: float = OBSTACLE_HEIGHT) -> RayScene:
    """The obstacle cells as tall square prisms in the map frame, for exact ray casting."""
    from shapely.geometry import box

    g = _grid() if grid is None else grid
    cells = np.argwhere(np.asarray(obstacles, dtype=bool))
    x0 = g.origin[0] + cells[:, 1] * g.cell
    y0 = g.origin[1] + cells[:, 0] * g.cell
    polys = [box(a, b, a + g.cell, b + g.cell) for a, b in zip(x0, y0)]
    return RayScene.from_parts(polys, [height] * len(polys))


def _turn(yaw: float, heading: float, max_step: float) -> float:
    """``yaw`` turned toward ``heading`` by at most ``max_step`` rad."""
    err = float(wrap_angle(heading - yaw))
    return yaw + max(-max_step, min(max_step, err))


def reactive_run(fx: Fixture, setup: ReactiveSetup = ReactiveSetup()) -> MethodRun:
    """Step HL from the fixture's start cell toward its goal cell on what the ToF sees.

    On a static map a stalled HL stays stalled (same pose, same frame, same answer), so
    ``stall_s`` of standing still is a local minimum, not a pause.
    """
    g = _grid()
    scene = obstacle_scene(fx.obstacles, g)
    sensor = ToFSensor(setup.tof, rng=None)
    behavior = make_behavior(setup.params, setup.tof)
    dt = setup.tof.frame_period
    p, goal = g.to_metric(fx.start).astype(float), g.to_metric(fx.goal).astype(float)
    yaw, still, end = 0.0, 0, "step_limit"
    xy = [p.copy()]
    steps = 0
    for steps in range(1, setup.max_steps + 1):
        pose = Pose(float(p[0]), float(p[1]), setup.altitude, yaw)
        seg = frame_segments(sensor.scan(scene, pose), pose, setup.tof, setup.row)
        v = hl_velocity(behavior, p, yaw, goal, seg, dt)
        speed = float(np.hypot(*v))
        still = still + 1 if speed < setup.min_speed else 0
        if speed >= setup.min_speed:
            yaw = _turn(yaw, math.atan2(v[1], v[0]), setup.max_yaw_rate * dt)
        p = p + v * dt
        xy.append(p.copy())
        if np.hypot(*(p - goal)) <= setup.reach:
            end = "reached"
            break
        if still * dt >= setup.stall_s:
            end = "stuck"
            break
    traj = np.asarray(xy)
    return MethodRun("reactive", end == "reached", end, _dedup(g.to_cell(traj)), traj, _polyline_length(traj),
                     steps=steps)


def run_fixture(fx: Fixture, setup: ReactiveSetup = ReactiveSetup()) -> FixtureRun:
    """W, S and the reactive baseline on one fixture."""
    return FixtureRun(fx, {"W": astar_run(fx, "W"), "S": astar_run(fx, "S"), "reactive": reactive_run(fx, setup)})


def run_fixtures(fixtures: Mapping[str, Callable[[], Fixture]] = FIXTURES,
                 setup: ReactiveSetup = ReactiveSetup()) -> dict[str, FixtureRun]:
    """The experiment: every fixture (default A-E, in order) with every method."""
    return {name: run_fixture(build(), setup) for name, build in fixtures.items()}


def _title(name: str, run: MethodRun) -> str:
    if run.expanded is not None:
        return f"{name} / {run.method}: {run.expanded} expanded"
    return f"{name} / {run.method}: {run.end}, {run.length_m:.1f} m"


def fixtures_figure(results: Mapping[str, FixtureRun]) -> Figure:
    """The paper's local-routing figure: one column per fixture, rows W, S, reactive."""
    from vinescout.viz.localmap import plot_local_map

    spec = LocalMapSpec()
    n = len(results)
    fig = Figure(figsize=(4.2 * n, 11.4), layout="constrained")
    for j, (name, fr) in enumerate(results.items()):
        fx = fr.fixture
        lm = LocalMap(fx.classes, spec.grid, Pose(0.0, 0.0), spec)
        for i, method in enumerate(METHODS):
            run = fr.runs[method]
            ax = fig.add_subplot(len(METHODS), n, i * n + j + 1)
            plot_local_map(lm, local_path=_cell_coords(run, spec.grid), ax=ax, destination=fx.goal,
                           global_path=[[fx.start[0], 0], [fx.start[0], fx.classes.shape[1] - 1]],
                           title=_title(name, run))
            if ax.get_legend() is not None and (i, j) != (0, n - 1):
                ax.get_legend().remove()
    return fig


def _cell_coords(run: MethodRun, grid: GridSpec) -> np.ndarray:
    """A route as (row, col) in cell units, fractional between cell centres."""
    if len(run.xy) == 0:
        return np.zeros((0, 2))
    rc = (run.xy - np.asarray(grid.origin)) / grid.cell - 0.5
    return rc[:, ::-1]
