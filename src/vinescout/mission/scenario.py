"""A planning scenario: a vineyard, its coverage flight, and unexpected barrels.

The global planner knows only the static layout (rows, posts); barrels are placed
afterwards, off every waypoint and keeping each next waypoint reachable, as in the
paper's waypoint experiment. This is the built-in default job of the ``vinescout`` CLI.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.planning.coverage import CoverageBudgetWarning, CoveragePlan, CoverageSpec, plan_coverage
from vinescout.world.barrels import PASSAGE_MARGIN, barrel_count, passage_margin_problem, place_barrels
from vinescout.world.model import BARREL_AREA, World
from vinescout.world.vineyard import generate_vineyard


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything that determines a scenario (written beside its results)."""

    env: str = "env3"
    barrel_percent: float = 2.0
    seed: int = 0
    coverage: CoverageSpec = field(default_factory=CoverageSpec)
    passage_margin: float = PASSAGE_MARGIN
    """Room each side of the drone that the path the barrels must leave keeps (m;
    ``world.barrels.PASSAGE_MARGIN``; 0: a gap the body fits is enough)."""

    def __post_init__(self) -> None:
        def real(v) -> bool:
            return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

        problems = []
        if not (isinstance(self.seed, (int, np.integer)) and not isinstance(self.seed, bool) and self.seed >= 0):
            problems.append(f"seed must be a whole number >= 0, got {self.seed!r}")
        if not (real(self.barrel_percent) and 0 <= self.barrel_percent < 100):
            problems.append(f"barrel_percent must be a number in [0, 100), got {self.barrel_percent!r}")
        problems += filter(None, [passage_margin_problem(self.passage_margin)])
        if problems:
            raise VinescoutError("scenario: " + "; ".join(problems))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True, eq=False)
class Scenario:
    config: ScenarioConfig
    world: World
    plan: CoveragePlan
    warnings: tuple[str, ...] = ()

    def summary(self) -> dict:
        return {
            "world": self.world.name,
            "size_m": [round(self.world.width, 3), round(self.world.height, 3)],
            "rows": len(self.world.rows),
            "row_spacing_m": self.world.row_spacing,
            "barrels": len(self.world.barrels),
            # the share they cover, in 1 m^2 barrels as asked (a given world's own barrels too)
            "barrel_percent": round(100.0 * len(self.world.barrels) * BARREL_AREA / self.world.area, 3),
            "coverage": self.plan.summary(),
            "warnings": list(self.warnings),
        }


def build_scenario(config: ScenarioConfig = ScenarioConfig(), world: World | None = None) -> Scenario:
    """Generate (or take) the static world, plan its coverage, then place the barrels.

    A given world keeps its own barrels when ``barrel_percent`` is 0; otherwise they are
    replaced by random ones.
    """
    static = generate_vineyard(config.env) if world is None else world.with_barrels(())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CoverageBudgetWarning)
        plan = plan_coverage(static, config.coverage)
    notes = [str(w.message) for w in caught if issubclass(w.category, CoverageBudgetWarning)]
    notes += list(plan.notes)
    if barrel_count(static, config.barrel_percent) > 0:
        rng = np.random.default_rng(config.seed)
        full = place_barrels(static, config.barrel_percent, plan.waypoints[:, :2], rng,
                             passage_margin=config.passage_margin)
    else:  # keep the barrels a given world already has
        full = static if world is None else world
    return Scenario(config=config, world=full, plan=plan, warnings=tuple(notes))
