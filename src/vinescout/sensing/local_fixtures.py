"""Five 40x40 local maps with irregular, non-convex obstacles, after the paper's figure.

The paper shows five obstacles (A-E) in the 4x4 m local map on which it compares metric W
with metric S and times A* on board (figures ``paths_obstacle`` and ``time_a_star``); the
picture is not available, so these are five plausible stand-ins of the kind it describes:
non-uniform, non-convex, some filling most of the sensor's field of view. They are what
tests and benchmarks plan on, so they are built deterministically from plain geometry.

Body-frame convention (docs/architecture.md): the drone sits in cell (20, 0) — row 20, col 0 — looking
toward increasing col; the destination is on the far edge. Every map carries the classes
of paper Table 2: obstacle; safety (within 2 cells, Chebyshev, of an obstacle); the global
path (the straight row-20 line, where not obstacle or safety); free (inside the ToF's 45
degree field of view, +-22.5 degrees about +col, up to 4 m, and in line of sight); unknown
everywhere else. On every fixture the straight global path is blocked by the obstacle.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.grid import CellClass, safety_ring

SIZE = 40
START = (20, 0)
FOV_DEG = 45.0
RANGE_CELLS = 40.0
SAFETY_CELLS = 2


@dataclass(frozen=True, eq=False)
class Fixture:
    """A local map to plan on: ``classes`` is a (40, 40) uint8 ``CellClass`` array."""

    name: str
    description: str
    classes: np.ndarray
    start: tuple[int, int]
    goal: tuple[int, int]

    @property
    def obstacles(self) -> np.ndarray:
        return self.classes == CellClass.OBSTACLE


def _visible(obstacles: np.ndarray, origin: tuple[int, int], fov_deg: float, range_cells: float) -> np.ndarray:
    """Cells in the sensor wedge that a straight ray from ``origin`` reaches.

    A ray-march between cell centres, sampled at quarter cells: a cell is shadowed when the
    ray crosses an obstacle cell before reaching it (the first obstacle cell hit is seen).
    """
    n, m = obstacles.shape
    rr, cc = np.mgrid[0:n, 0:m]
    dr = (rr - origin[0]).astype(float)
    dc = (cc - origin[1]).astype(float)
    dist = np.hypot(dr, dc)
    wedge = (np.abs(np.degrees(np.arctan2(dr, dc))) <= fov_deg / 2 + 1e-9) & (dist <= range_cells)
    steps = int(math.ceil(dist.max() * 4)) + 1
    t = np.linspace(0.0, 1.0, steps)[:, None, None]
    # Samples from the drone's centre to the target's centre; those in the target cell don't count.
    pr = np.floor(origin[0] + 0.5 + t * dr + 1e-9).astype(int)
    pc = np.floor(origin[1] + 0.5 + t * dc + 1e-9).astype(int)
    inside_target = (pr == rr) & (pc == cc)
    hit = obstacles[np.clip(pr, 0, n - 1), np.clip(pc, 0, m - 1)] & ~inside_target
    return wedge & ~hit.any(axis=0)


def fixture_map(
    obstacles: np.ndarray,
    origin: tuple[int, int] = START,
    fov_deg: float = FOV_DEG,
    range_cells: float = RANGE_CELLS,
) -> np.ndarray:
    """``CellClass`` map (uint8) from an obstacle mask, with the classes of paper Table 2.

    Precedence: obstacle > safety > global path (row of ``origin``) > free (seen) > unknown.
    """
    obstacles = np.asarray(obstacles, dtype=bool)
    classes = np.full(obstacles.shape, CellClass.UNKNOWN, dtype=np.uint8)
    classes[_visible(obstacles, origin, fov_deg, range_cells)] = CellClass.FREE
    classes[origin[0], origin[1] :] = CellClass.GLOBAL_PATH
    classes[safety_ring(obstacles, SAFETY_CELLS)] = CellClass.SAFETY
    classes[obstacles] = CellClass.OBSTACLE
    return classes


def _grid() -> tuple[np.ndarray, np.ndarray]:
    return np.mgrid[0:SIZE, 0:SIZE].astype(float)


def _cup() -> np.ndarray:
    """A: a U whose mouth faces the drone; the direct line runs into its bottom."""
    o = np.zeros((SIZE, SIZE), dtype=bool)
    o[10:31, 24:27] = True  # bottom of the cup, across the view
    o[10:13, 13:27] = True  # upper arm, reaching toward the drone
    o[28:31, 11:27] = True  # lower arm, a little longer
    o[12:15, 13:16] = True  # inward lips at the arm tips
    o[26:28, 11:14] = True
    return o


def _ell() -> np.ndarray:
    """B: an L — a long slanted wall with a foot along the drone's side."""
    r, c = _grid()
    o = np.zeros((SIZE, SIZE), dtype=bool)
    wall = (np.abs(c - (21 + 0.25 * (r - 20))) <= 1.5) & (r >= 6) & (r <= 35)
    foot = (r >= 33) & (r <= 35) & (c >= 9) & (c <= 25)
    o |= wall | foot
    return o


def _c_arc() -> np.ndarray:
    """C: a thick arc open toward the upper side, wrapped around the line of flight."""
    r, c = _grid()
    rho = np.hypot(r - 20, c - 25)
    ang = np.degrees(np.arctan2(r - 20, c - 25))  # 0 = +col, 90 = +row
    o = (rho >= 7) & (rho <= 10) & ~((ang > 35) & (ang < 150))
    return o


def _zigzag() -> np.ndarray:
    """D: a zig-zag wall filling the field of view, with passes only at the map edges."""
    r, c = _grid()
    phase = ((r - 4) % 12) / 12.0  # triangle wave, period 12 rows
    tri = np.where(phase < 0.5, phase, 1.0 - phase) * 2.0  # 0..1..0
    centre = 16 + 8 * tri
    o = (np.abs(c - centre) <= 1.2) & (r >= 5) & (r <= 33)
    return o


def _notched_blob() -> np.ndarray:
    """E: a lumpy blob with a deep notch facing the drone, and a detached lobe."""
    r, c = _grid()
    blob = (
        (np.hypot(r - 20, c - 24) <= 8.5)
        | (np.hypot(r - 13, c - 28) <= 5.5)
        | (np.hypot(r - 27, c - 21) <= 5.0)
    )
    notch = (np.abs(r - 19.5) <= 2.5) & (c <= 26)
    lobe = np.hypot(r - 8, c - 15) <= 2.5
    return (blob & ~notch) | lobe


_SHAPES: dict[str, tuple[Callable[[], np.ndarray], str]] = {
    "A": (_cup, "U-shaped cup with its mouth toward the drone: a trap for greedy avoidance"),
    "B": (_ell, "L: slanted wall across most of the view with a foot on the drone's side"),
    "C": (_c_arc, "thick C arc around the flight line, open toward +row"),
    "D": (_zigzag, "zig-zag wall covering the whole field of view, passes at the map edges"),
    "E": (_notched_blob, "lumpy blob with a notch facing the drone and a detached lobe"),
}


def _goal(classes: np.ndarray) -> tuple[int, int]:
    """Cell on the far column nearest to row 20 that is not obstacle or safety."""
    col = SIZE - 1
    for off in range(SIZE):
        for r in (START[0] + off, START[0] - off):
            if 0 <= r < SIZE and classes[r, col] < CellClass.SAFETY:
                return (r, col)
    raise VinescoutError("fixture has no admissible goal on its far column")


@functools.cache
def _classes(name: str) -> np.ndarray:
    arr = fixture_map(_SHAPES[name][0]())
    arr.setflags(write=False)
    return arr


def fixture(name: str) -> Fixture:
    """Fixture ``name`` ("A".."E"); its array is a fresh, writable copy."""
    try:
        _, description = _SHAPES[name.upper()]
    except KeyError:
        raise VinescoutError(f"unknown fixture {name!r}; choose one of {sorted(_SHAPES)}") from None
    classes = _classes(name.upper()).copy()
    return Fixture(name.upper(), description, classes, START, _goal(classes))


FIXTURES: dict[str, Callable[[], Fixture]] = {k: functools.partial(fixture, k) for k in _SHAPES}
"""Name -> builder of each local-map fixture, in the paper's order A-E."""
