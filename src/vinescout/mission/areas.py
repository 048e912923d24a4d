"""The field split into areas, one battery's exploration each.

A drone flying 1 m above ground under a 1.8 m canopy changes aisle only where the rows
are interrupted, so an area never spans two blocks: each block of rows (found from the
geometry, ``world.vineyard.find_blocks``) is one area when its coverage flight fits the
exploring budget (the paper's 25 blocks of 40 x 40 m), and is otherwise cut across the
rows into bands of whole aisles, as few as fit. Every area carries its own coverage plan,
checked against the budget; an area that still does not fit (a single aisle longer than
a battery) is kept and reported, never silently shortened.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.planning.coverage import (CoverageBudgetWarning, CoveragePlan, CoverageSpec, plan_coverage,
                                         vineyard_aisles)
from vinescout.world.model import World
from vinescout.world.vineyard import block_world, find_blocks

MAX_AREAS = 2000
"""Most areas one mission splits a field into (the 200 x 200 m vineyard has 25)."""


class AreaError(VinescoutError):
    """A field that cannot be split into areas a drone can explore."""


@dataclass(frozen=True, eq=False)
class Area:
    """One drone's area: its static sub-world, the field's row indices in it, its
    coverage flight, and what the planner noted (budget overrun, unseen rows)."""

    index: int
    name: str
    world: World
    rows: tuple[int, ...]
    block: int
    plan: CoveragePlan
    notes: tuple[str, ...] = ()

    @property
    def rect(self) -> tuple[float, float, float, float]:
        return self.world.bounds

    def summary(self) -> dict:
        return {"area": self.index, "name": self.name, "block": self.block, "rows": len(self.rows),
                "bounds": [round(v, 3) for v in self.rect], "coverage": self.plan.summary(),
                "notes": list(self.notes)}


def _plan(world: World, spec: CoverageSpec) -> tuple[CoveragePlan, list[str]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CoverageBudgetWarning)
        plan = plan_coverage(world, spec)
    notes = [str(w.message) for w in caught if issubclass(w.category, CoverageBudgetWarning)]
    return plan, notes + list(plan.notes)


def _bands(rows: tuple[int, ...], k: int) -> list[tuple[int, ...]]:
    """``rows`` (ordered across) cut into ``k`` bands of consecutive rows, sizes within one
    of each other."""
    n = len(rows)
    cuts = np.round(np.linspace(0, n, k + 1)).astype(int)
    return [rows[a:b] for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def _check_aisles_per_pass(world: World, blocks: list[World], spec: CoverageSpec) -> None:
    """Refuse an ``aisles_per_pass`` above the aisle count of every block: it could not be
    flown as asked anywhere (a plan flies a block's first aisle and its last, whatever k)."""
    most = max(1 + max(a.index for a in vineyard_aisles(w, turn_margin=spec.turn_margin,
                                                         boundary_margin=spec.boundary_margin)) for w in blocks)
    if spec.aisles_per_pass > most:
        raise AreaError(f"aisles_per_pass {spec.aisles_per_pass} is more than the aisles of any block of "
                        f"{world.name!r} (the most: {most}): give 1 to {most}")


def split_areas(world: World, spec: CoverageSpec = CoverageSpec(), *, max_bands: int = 64) -> list[Area]:
    """One area per block, or bands of a block's rows where one flight does not fit
    ``spec.exploring_budget``. Raises ``AreaError`` for a field without rows."""
    if not world.rows:
        raise AreaError(f"field {world.name!r} has no vine rows: there is nothing to explore along "
                        "(draw rows, or let vinescout fill the field: vineyard_in_field)")
    blocks = find_blocks(world)
    subs = [block_world(world, rows, name=f"{world.name}-block{b}") for b, rows in enumerate(blocks)]
    _check_aisles_per_pass(world, subs, spec)
    areas: list[Area] = []
    for b, (rows, sub) in enumerate(zip(blocks, subs)):
        plan, notes = _plan(sub, spec)
        pieces = [(rows, sub, plan, notes)]
        if plan.flight_time > spec.exploring_budget:
            k = max(2, math.ceil(plan.flight_time / spec.exploring_budget))
            while k <= min(max_bands, len(rows)):
                pieces = []
                for j, band in enumerate(_bands(rows, k)):
                    bw = block_world(world, band, name=f"{world.name}-block{b}-band{j}")
                    bp, bn = _plan(bw, spec)
                    pieces.append((band, bw, bp, bn))
                if all(p[2].flight_time <= spec.exploring_budget for p in pieces):
                    break
                k += 1
        for rows_i, w_i, p_i, n_i in pieces:
            if len(areas) >= MAX_AREAS:
                raise AreaError(f"field {world.name!r} needs more than MAX_AREAS ({MAX_AREAS}) areas; split it "
                                "or raise vinescout.mission.areas.MAX_AREAS")
            areas.append(Area(len(areas), w_i.name, w_i, tuple(int(r) for r in rows_i), b, p_i, tuple(n_i)))
    return areas


def area_of_points(areas: list[Area], xy: np.ndarray) -> np.ndarray:
    """For each point the index of the first area whose bounds hold it, -1 for none (an
    alley)."""
    p = np.asarray(xy, dtype=float).reshape(-1, 2)
    out = np.full(len(p), -1, dtype=np.int64)
    for a in areas:
        x0, y0, x1, y1 = a.rect
        inside = (out < 0) & (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
        out[inside] = a.index
    return out
