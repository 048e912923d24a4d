"""Small worlds for closed-loop tests: a straight aisle with one barrel on the path; the
pose estimates a planner is handed along it."""

from __future__ import annotations

import numpy as np
import pytest

from vinescout.planning.coverage import CoveragePlan, CoverageSpec
from vinescout.sim import EpisodeConfig, PlanResult, PlanStatus, run_episode
from vinescout.world.model import BARREL_HEIGHT, BARREL_RADIUS, Circle, VineRow, World


def straight_plan(x0: float, x1: float, y: float, spacing: float = 2.0, step: float = 0.1) -> CoveragePlan:
    """A coverage plan along y = const from x0 to x1 (dense path, waypoints every ``spacing``)."""
    n = int(round((x1 - x0) / step)) + 1
    xs = np.linspace(x0, x1, n)
    path = np.column_stack([xs, np.full(n, y), np.ones(n), np.zeros(n)])
    k = max(1, int(round(spacing / step)))
    idx = np.unique(np.r_[np.arange(0, n, k), n - 1])
    return CoveragePlan(path[idx].copy(), path, idx, (), 0, 0, 0, CoverageSpec())


def aisle_world(barrels: tuple[tuple[float, float], ...] = (), length: float = 14.0) -> World:
    """Two vine rows 2.8 m apart (aisle midline y = 1.4), barrels as (x, y) centres."""
    rows = (VineRow((0.0, 0.0), (length, 0.0), 0.6), VineRow((0.0, 2.8), (length, 2.8), 0.6))
    bs = tuple(Circle(x, y, BARREL_RADIUS, BARREL_HEIGHT) for x, y in barrels)
    return World((-1.0, -1.0, length + 1.0, 3.8), rows=rows, barrels=bs, name="aisle")


@pytest.fixture
def aisle_plan() -> CoveragePlan:
    return straight_plan(0.5, 12.5, 1.4)


class PoseRecorder:
    """Flies the coverage path as planned and keeps every pose estimate it is handed."""

    name = "recorder"
    stuck_timeout_s = None

    def reset(self, mission, rng):
        self.seen = []
        return PlanResult(PlanStatus.NEW, mission.global_path, kind="global")

    def update(self, obs):
        self.seen.append((obs.t, obs.pose.x, obs.pose.y))
        return PlanResult(PlanStatus.KEEP)


def estimate_errors(config: EpisodeConfig, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """x and y errors of the estimates handed to the planner over a 12 m aisle flight."""
    rec = PoseRecorder()
    r = run_episode(aisle_world(), straight_plan(0.5, 12.5, 1.4), rec, seed=seed, config=config)
    seen = np.array(rec.seen)
    k = np.searchsorted(r.trajectory[:, 0], seen[:, 0] - 1e-9)
    return seen[:, 1] - r.trajectory[k, 1], seen[:, 2] - r.trajectory[k, 2]
