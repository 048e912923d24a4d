"""The onboard half: the local router as a C library for the Crazyflie (``onboard/``),
and its native build called from Python.

``plan_frame`` plans one frame with the C code (built for this machine on first use,
``vinescout.onboard.build``); ``run_records`` runs packed test vectors
(``vinescout.onboard.vectors``) through it. See docs/onboard.md.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose
from vinescout.onboard.build import OnboardBuildError, native_library
from vinescout.onboard.vectors import IN_DTYPE, OUT_DTYPE, STATUS, frame_record
from vinescout.planning.costs import Metric

__all__ = ["NativePlan", "OnboardBuildError", "plan_frame", "run_records"]


def _checked_library() -> ctypes.CDLL:
    lib = native_library()
    if lib.vs_rec_in_size() != IN_DTYPE.itemsize or lib.vs_rec_out_size() != OUT_DTYPE.itemsize:
        raise OnboardBuildError(f"record layout mismatch: C {lib.vs_rec_in_size()}/{lib.vs_rec_out_size()} bytes, "
                                f"Python {IN_DTYPE.itemsize}/{OUT_DTYPE.itemsize}")
    return lib


def run_records(records: np.ndarray) -> np.ndarray:
    """Each ``IN_DTYPE`` record through the native C planner; ``OUT_DTYPE`` results."""
    lib = _checked_library()
    recs = np.ascontiguousarray(records, dtype=IN_DTYPE).reshape(-1)
    out = np.zeros(len(recs), dtype=OUT_DTYPE)
    work = ctypes.create_string_buffer(int(lib.vs_work_size()))
    plan = ctypes.create_string_buffer(int(lib.vs_plan_size()))
    for i in range(len(recs)):
        lib.vs_run_record(work, plan, recs[i:].ctypes.data, out[i:].ctypes.data, None)
    return out


@dataclass(frozen=True, eq=False)
class NativePlan:
    """The C planner's answer for one frame. ``status``: 0 planned, 1 no route in the
    map, negative an input error (``reason`` names it)."""

    status: int
    classes: np.ndarray
    cells: np.ndarray
    waypoints: np.ndarray
    cost: float
    expanded: int
    destination: tuple[int, int] | None

    @property
    def reason(self) -> str:
        return STATUS.get(self.status, f"status {self.status}")


def plan_frame(ranges8: np.ndarray, pose: Pose, path_ahead_xy: np.ndarray, target_xy: np.ndarray,
               metric: Metric = "W") -> NativePlan:
    """One frame through the C planner: ToF row 4 (NaN invalid, inf no target), the pose,
    the global path ahead (at most 32 world points) and the next waypoint."""
    if metric.upper() not in ("W", "S"):
        raise VinescoutError(f"metric must be 'W' or 'S', got {metric!r}")
    o = run_records(frame_record(ranges8, pose, path_ahead_xy, target_xy, metric.upper()))[0]
    n = int(o["n_cells"])
    d = tuple(int(x) for x in o["destination"])
    return NativePlan(int(o["status"]), np.asarray(o["classes"]).reshape(40, 40).copy(),
                      np.asarray(o["cells"][:n], dtype=np.int64), np.asarray(o["waypoints"][:n], dtype=float),
                      float(o["cost"]) if n else math.inf, int(o["expanded"]), None if d[0] < 0 else d)
