"""Poses and world <-> body frame transforms (world: x east, y north; body: x forward, y left)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Pose:
    """A 4-DoF pose: position in metres and yaw in radians (CCW from +x)."""

    x: float
    y: float
    z: float = 1.0
    yaw: float = 0.0

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def world_to_body(pose: Pose, xy: np.ndarray) -> np.ndarray:
    """World points (..., 2) -> body-frame points (..., 2) of a drone at ``pose``."""
    p = np.asarray(xy, dtype=float) - np.array([pose.x, pose.y])
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return np.stack([c * p[..., 0] + s * p[..., 1], -s * p[..., 0] + c * p[..., 1]], axis=-1)


def body_to_world(pose: Pose, xy: np.ndarray) -> np.ndarray:
    """Body-frame points (..., 2) -> world points (..., 2)."""
    p = np.asarray(xy, dtype=float)
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return np.stack([pose.x + c * p[..., 0] - s * p[..., 1], pose.y + s * p[..., 0] + c * p[..., 1]], axis=-1)


def lookahead_yaw(xy: np.ndarray, steps: int = 5, current_yaw: float | None = None) -> np.ndarray:
    """Yaw per point of a path: phi_i = atan2 of the vector to the point ``steps`` ahead
    (or the last point). The last point keeps the previous yaw (its own vector is zero).

    A path with no extent (one point, or all points equal) has no direction of its own:
    it keeps ``current_yaw`` (the drone's heading), or 0 when that is not given.
    """
    xy = np.asarray(xy, dtype=float)
    n = len(xy)
    keep = 0.0 if current_yaw is None else float(current_yaw)
    if n == 0:
        return np.zeros(0)
    if n == 1 or not np.any(xy != xy[0]):
        return np.full(n, keep)
    ahead = np.minimum(np.arange(n) + steps, n - 1)
    d = xy[ahead] - xy
    yaw = np.arctan2(d[:, 1], d[:, 0])
    yaw[-1] = yaw[-2]
    for i in range(n - 2, -1, -1):  # repeated points: their look-ahead vector is zero
        if not np.any(d[i]):
            yaw[i] = yaw[i + 1]
    return yaw


def arc_lengths(xy: np.ndarray) -> np.ndarray:
    """Cumulative arc length (N,) of a polyline (N, >=2), starting at 0."""
    p = np.asarray(xy, dtype=float)[:, :2]
    if len(p) == 0:
        return np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


def polyline_window(path: np.ndarray, start: float, length: float, along: np.ndarray | None = None) -> np.ndarray:
    """The vertices of ``path`` (N, k) whose arc length lies in [start, start + length],
    plus the vertex just before ``start`` (none when ``start`` falls on a vertex: the
    segment behind it is flown) and the one just after (so the first segment reaches back
    to ``start`` and the last one on to ``start + length``: a route whose next segment is
    longer than the window is still a segment, not a point).

    ``along``: the path's ``arc_lengths``, when the caller has them (a route is windowed at
    every frame; its lengths do not change)."""
    s = arc_lengths(path) if along is None else along
    if len(s) == 0:
        return np.asarray(path)[:0]
    i0 = max(int(np.searchsorted(s, start, side="right")) - 1, 0)
    i1 = int(np.searchsorted(s, start + length, side="right"))
    return np.asarray(path)[i0:max(i1 + 1, i0 + 1)]
