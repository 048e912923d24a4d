"""Thinning the heavy parts of a run so that its page loads and replays smoothly.

A default mission has ~70 000 planned-path points (0.1 m apart along straight aisles)
and ~40 000 trajectory samples (5 Hz). Planned paths are simplified (Douglas-Peucker,
a few centimetres: a straight aisle keeps its two ends); trajectories are kept whole
up to a budget of points and evenly decimated past it, always keeping each sortie's
last sample. The page says what was thinned (``notes``).
"""

from __future__ import annotations

import numpy as np

from vinescout.errors import VinescoutError

PATH_TOLERANCE_M = 0.02
"""Largest distance a simplified planned path strays from the original: 2 cm, far
under a screen pixel at the zoom that shows a whole area."""
TRACK_BUDGET = 60_000
"""Trajectory samples embedded in one page, over all sorties."""


def simplify(xy: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices of the points of the polyline ``xy`` (N, 2) kept by Douglas-Peucker with
    ``tolerance``: every dropped point lies within it of the simplified line; the ends
    are always kept."""
    xy = np.asarray(xy, dtype=float)
    n = len(xy)
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        p, q = xy[a], xy[b]
        seg = q - p
        pts = xy[a + 1:b] - p
        length = float(np.hypot(*seg))
        if length == 0.0:
            d = np.hypot(pts[:, 0], pts[:, 1])
        else:
            d = np.abs(seg[0] * pts[:, 1] - seg[1] * pts[:, 0]) / length
            # beyond the segment's ends the distance is to the nearer end
            u = (pts @ (seg / length)) / length  # not / length**2: that underflows to 0 for a tiny segment
            d = np.where(u < 0, np.hypot(pts[:, 0], pts[:, 1]), d)
            d = np.where(u > 1, np.hypot(pts[:, 0] - seg[0], pts[:, 1] - seg[1]), d)
        k = int(np.argmax(d))
        if d[k] > tolerance:
            m = a + 1 + k
            keep[m] = True
            stack.append((a, m))
            stack.append((m, b))
    return np.flatnonzero(keep)


def decimation_step(total: int, budget: int = TRACK_BUDGET) -> int:
    """Keep every k-th trajectory sample so that ``total`` samples fit in ``budget``."""
    if budget < 1:
        raise VinescoutError(f"budget must be >= 1, got {budget}")
    return max(1, -(-total // budget))


def decimate(n: int, step: int) -> np.ndarray:
    """Indices 0, step, 2 step, ... of ``n`` samples, with the last one always kept."""
    if n == 0:
        return np.zeros(0, dtype=int)
    idx = np.arange(0, n, step)
    if idx[-1] != n - 1:
        idx = np.r_[idx, n - 1]
    return idx
