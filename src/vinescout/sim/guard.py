"""Seen-corridor speed guard: fly only as fast as the drone can stop in space it has checked.

The ToF sees 45 deg ahead, so space beside the drone is only ever checked from further
back, and a route that bends around an obstacle sweeps the drone into space no frame has
covered: the unseen flank of a barrel it is rounding (Env 3 at 10 %, string-pulled WM:
the barrel stayed 50-90 deg off the heading for the last 2 s before contact). The guard
is the usual rule of safe flight in unknown space, a speed at which the drone stops
within what is known:

* the corridor is the set of cells the drone's footprint (grown by ``margin``) sweeps
  along the route over the next ``horizon`` metres; a cell counts when its square meets
  that disc, so the test is conservative at every cell size;
* cells under the grown footprint where the drone is now are left out: no turn of a
  forward-looking sensor shows them, and the drone stands among them without contact
  (the planner must not let it get that near to what it has not seen: WM stops and
  turns to look at an unknown cell once the cap falls below 0.5 m/s, ~11 cm short);
* at the first corridor cell not known, ``d`` metres ahead, the speed is capped at
  ``sqrt(2 a (d - margin))``: the braking distance at the drone's deceleration ``a``
  ends ``margin`` short of it.

A pure function over plain arrays: the planner decides what "known" means (WM: seen,
flown, looked at or on the static map; and, with ``margin=0``, "not measured occupied",
which stops the bare footprint short of an obstacle cell).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.grid import GridSpec

SAMPLE_STEP_M = 0.05
"""Spacing of the route samples whose footprint discs make the corridor (half a 0.1 m cell)."""


@functools.lru_cache(maxsize=8)
def _offsets(k: int) -> np.ndarray:
    """Cell offsets (row, col) of the (2k+1)^2 block around a cell."""
    off = np.stack(np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij"), axis=-1).reshape(-1, 2)
    off.setflags(write=False)
    return off


def _square_distance(centres: np.ndarray, points: np.ndarray, half: float) -> np.ndarray:
    """Distance from each point to the axis-aligned square of side ``2 half`` around each centre."""
    q = np.maximum(np.abs(centres - points) - half, 0.0)
    return np.hypot(q[..., 0], q[..., 1])


def corridor_speed(known: np.ndarray | Callable[[np.ndarray, np.ndarray], np.ndarray], grid: GridSpec,
                   xy: np.ndarray, route: np.ndarray, start: float,
                   along: np.ndarray, *, radius: float, margin: float, accel: float,
                   horizon: float) -> tuple[float, np.ndarray | None]:
    """(speed cap, first unknown cell's centre) for flying from ``xy`` along ``route`` on
    from arc length ``start``.

    ``known`` (``grid.shape``, bool) marks cells whose content is known, or is a function
    of (rows, cols) index arrays giving the same for those cells (a planner whose "known"
    is several grids combined then reads only the few hundred cells the corridor needs);
    cells off the grid count as unknown. ``xy`` is the drone's position, ``route`` (N, >=2)
    the route's vertices with arc lengths ``along`` (N,). The cap is ``inf`` (and the cell
    None) when the whole corridor within ``horizon`` is known.
    """
    if not callable(known):
        mask = np.asarray(known, dtype=bool)
        if mask.shape != tuple(grid.shape):
            raise VinescoutError(f"corridor_speed: known has shape {mask.shape}, the grid {tuple(grid.shape)}")
        known = lambda r, q: mask[r, q]  # noqa: E731
    for name, v, low in (("radius", radius, 0.0), ("margin", margin, 0.0), ("accel", accel, None),
                         ("horizon", horizon, None)):
        if not (math.isfinite(v) and (v >= low if low is not None else v > 0)):
            raise VinescoutError(f"corridor_speed: {name} must be a finite number "
                                 f"{'>= 0' if low is not None else '> 0'}, got {v!r}")
    route = np.asarray(route, dtype=float)
    along = np.asarray(along, dtype=float)
    xy = np.asarray(xy, dtype=float)
    # the way the drone goes: from where it is (not from the route's point at ``start``,
    # which lags or leads it by centimetres) through the route's vertices still ahead
    i0 = int(np.searchsorted(along, start + 1e-9, side="right"))
    # the vertices within reach of the horizon, with a metre's slack for a drone off the
    # route (its way there may be shorter than the route's)
    i1 = int(np.searchsorted(along, start + horizon + 1.0, side="right")) + 1
    way = np.vstack([xy[None], route[i0:i1, :2]])
    if len(way) < 2:
        return math.inf, None
    w = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(way, axis=0).T))])
    s = np.arange(0.0, min(horizon, w[-1]) + 1e-9, SAMPLE_STEP_M)
    pts = np.stack([np.interp(s, w, way[:, 0]), np.interp(s, w, way[:, 1])], axis=1)
    reach = radius + margin
    c = grid.cell
    cells = grid.to_cell(pts)[:, None, :] + _offsets(int(math.ceil(reach / c)) + 1)[None]  # (samples, offsets, 2)
    centres = grid.to_metric(cells)
    swept = _square_distance(centres, pts[:, None, :], c / 2) <= reach
    swept &= _square_distance(centres, xy[None, None, :], c / 2) > reach
    on = grid.contains(cells)
    r = np.clip(cells[..., 0], 0, grid.shape[0] - 1)
    q = np.clip(cells[..., 1], 0, grid.shape[1] - 1)
    unknown = swept & ~(on & known(r, q))
    hit = unknown.any(axis=1)
    if not hit.any():
        return math.inf, None
    i = int(np.argmax(hit))
    ahead = float(s[i])
    first = centres[i][unknown[i]]
    target = first[int(np.argmin(np.hypot(*(first - pts[i]).T)))]
    return math.sqrt(2.0 * accel * max(0.0, ahead - margin)), target
