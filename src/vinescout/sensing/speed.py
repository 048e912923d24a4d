"""Maximum detectable obstacle speed of a frame-based depth sensor.

Model. A frame is a snapshot every ``T = 1/f`` (15 Hz: 66.7 ms). An object of side
``o`` (its extent projected on the sensor frame) crossing the field of view at distance
``d`` overlaps the view while it travels ``w(d) + o``, where ``w(d) = 2 d tan(theta/2)``
is the width of the view at that distance (it enters with its leading edge and leaves
with its trailing edge). It is guaranteed to be in at least one frame only if that
overlap lasts at least one frame period::

    v_max(d, o) = f * (2 d tan(theta/2) + o) / n_frames

(``n_frames`` = frames it must appear in, 1 for plain detection). The speed grows
linearly with both the distance (the view widens) and the object's size.

Matching the paper (4.5-19.5 m/s for distances up to 0.65 m). The paper quotes the
sensor's 63 deg *diagonal* field of view; with ``theta = 63 deg`` (an object crossing
the square view corner to corner, the paper's reading), f = 15 Hz, n_frames = 1:

* d in [0.20, 0.65] m (0.2 m is where the sensor's +-11 % regime starts, 0.65 m the
  gray-target working distance the paper cites) and o in [0.05, 0.50] m give
  4.43-19.45 m/s, i.e. the paper's 4.5-19.5 within 0.07 m/s;
* the upper end alone pins ``o_max``: f * (2 * 0.65 * tan 31.5 deg + 0.50) = 19.45 m/s;
  the lower end is ``f * (w(d_min) + o_min)`` = 4.5 m/s, which other corners of the grid
  also give exactly (e.g. d -> 0 with o_min = 0.30 m), so the grid is not unique; the
  one above uses the paper's own distance limits.

With the 45 deg per-axis view (a straight horizontal crossing, ``crossing="axis"``) the
same grid gives 3.2-15.6 m/s: the physically conservative figure for the planner's
horizontal row.
"""

from __future__ import annotations

import math

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.sensing.tof import ToFSpec

PAPER_DISTANCES = np.round(np.arange(0.20, 0.65 + 1e-9, 0.05), 2)
"""Distance grid (m) that reproduces the paper's 4.5-19.5 m/s range."""
PAPER_SIDES = np.round(np.arange(0.05, 0.50 + 1e-9, 0.05), 2)
"""Object-side grid (m) that reproduces the paper's range."""
PAPER_RANGE = (4.5, 19.5)
"""The paper's reported minimum and maximum detectable speed (m/s)."""


def view_width(distance: np.ndarray | float, spec: ToFSpec = ToFSpec(), crossing: str = "diagonal") -> np.ndarray:
    """Width (m) of the field of view at ``distance`` along the crossing direction."""
    if crossing == "diagonal":
        theta = math.radians(spec.fov_diagonal_deg)
    elif crossing == "axis":
        theta = math.radians(spec.fov_deg)
    else:
        raise VinescoutError(f"crossing must be 'diagonal' or 'axis', got {crossing!r}")
    return 2.0 * np.asarray(distance, dtype=float) * math.tan(theta / 2.0)


def max_detectable_speed(
    distance: np.ndarray | float,
    object_side: np.ndarray | float,
    spec: ToFSpec = ToFSpec(),
    *,
    crossing: str = "diagonal",
    n_frames: int = 1,
) -> np.ndarray:
    """Highest speed (m/s) at which an object is still caught in ``n_frames`` frame(s).

    ``distance`` and ``object_side`` (m) broadcast against each other.
    """
    d = np.asarray(distance, dtype=float)
    o = np.asarray(object_side, dtype=float)
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(o))):
        raise VinescoutError("distance and object_side must be finite")
    if np.any(d < 0) or np.any(o < 0):
        raise VinescoutError("distance and object_side must be >= 0")
    if n_frames < 1:
        raise VinescoutError("n_frames must be >= 1")
    return spec.rate_hz * (view_width(d, spec, crossing) + o) / n_frames


def speed_grid(
    distances: np.ndarray = PAPER_DISTANCES,
    sides: np.ndarray = PAPER_SIDES,
    spec: ToFSpec = ToFSpec(),
    **kw,
) -> np.ndarray:
    """``max_detectable_speed`` on a grid: shape (len(sides), len(distances))."""
    return max_detectable_speed(np.asarray(distances)[None, :], np.asarray(sides)[:, None], spec, **kw)
