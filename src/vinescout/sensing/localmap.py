"""Back-projection of the ToF's 4th zone row onto the body-frame 4x4 m local map.

The map is a ``GridSpec`` over the body frame with origin (0, -size/2): col = forward
x / cell, row = (y_left + size/2) / cell, so the drone sits at cell (20, 0), the middle
of the rear edge, looking into the map (increasing col).

Each of the 8 zones of the row is a horizontal wedge 5.625 deg wide. Classes
(``CellClass``), in order of precedence:

* obstacle: conservative. A zone that measured range ``r`` marks *every* cell that
  intersects the annular sector {wedge} x [r - e, r + e], where ``e`` is the sensor's
  published accuracy bound at ``r`` (+-15 mm / +-11 %, scaled by ``band_scale``). The
  test is exact (the cell is clipped by the wedge and the distance range of the clipped
  piece compared with the band), not sampled, so no cell the target could lie in is
  missed. The near half of the band is what keeps the drone safe from a target that is
  closer than it read; the far half costs little because it lies in occluded space.
* safety: within ``safety_cells`` (Chebyshev) of an obstacle cell.
* global path: cells of the global path polyline (supercover raster), unless obstacle
  or safety; also where they lie in unknown space (the paper keeps preplanned cells).
* free: cell centre inside a zone's wedge and nearer than its measured range (for a
  no-target zone, up to the maximum range).
* unknown: everything else, including invalid zones' wedges and space behind targets.

All geometry that depends only on the specs (per-zone cell distance intervals, cell
centre zones) is computed once and cached; a map is then one pass of a compiled kernel
over the cells (``vinescout._kernels.local_map_classes``, the same arithmetic as the
array expressions written out in ``build_local_map``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose, body_to_world, world_to_body
from vinescout.grid import CellClass, GridSpec, _kernels, local_source_cell
from vinescout.sensing.tof import ToFFrame, ToFSensor, ToFSpec


@dataclass(frozen=True)
class LocalMapSpec:
    """Local map geometry: ``size`` metres square, ``cell`` side, safety margin in cells.

    ``row`` is the ToF zone row back-projected (index 3 = the 4th from the top);
    ``band_scale`` scales the range-accuracy band marked as obstacle (0: arc only).
    """

    size: float = 4.0
    cell: float = 0.1
    safety_cells: int = 2
    row: int = 3
    band_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.size <= 0 or self.cell <= 0 or self.safety_cells < 0 or self.band_scale < 0:
            raise VinescoutError(f"LocalMapSpec: invalid {self}")

    @property
    def n(self) -> int:
        return int(round(self.size / self.cell))

    @property
    def grid(self) -> GridSpec:
        return GridSpec((0.0, -self.size / 2.0), (self.n, self.n), self.cell)

    @property
    def source_cell(self) -> tuple[int, int]:
        """The drone's cell (row, col): middle of the rear edge."""
        return local_source_cell(self.grid)


@dataclass(frozen=True, eq=False)
class LocalMap:
    """One local occupancy map (``classes[row, col]`` of ``CellClass``) at ``pose``."""

    classes: np.ndarray
    grid: GridSpec
    pose: Pose
    spec: LocalMapSpec = LocalMapSpec()

    @property
    def source_cell(self) -> tuple[int, int]:
        return self.spec.source_cell

    def to_world(self, cells: np.ndarray) -> np.ndarray:
        """Cells (n, 2) as (row, col) -> world xy (n, 2) of their centres."""
        return body_to_world(self.pose, self.grid.to_metric(cells))

    def from_world(self, xy: np.ndarray) -> np.ndarray:
        """World xy (n, 2) -> cells (n, 2) as (row, col); may lie outside the map."""
        return self.grid.to_cell(world_to_body(self.pose, xy))


_NO_PATH = np.zeros((0, 2))
_CLASS_CODES = tuple(int(c) for c in (CellClass.GLOBAL_PATH, CellClass.FREE, CellClass.UNKNOWN,
                                      CellClass.SAFETY, CellClass.OBSTACLE))

# --- cached, spec-only geometry ---------------------------------------------------------


def _ray_box(ux: float, uy: float, x0, x1, y0, y1):
    """Entry/exit parameters of the ray t*(ux, uy), t >= 0, through axis-aligned boxes."""

    def slab(u: float, a: np.ndarray, b: np.ndarray):
        if abs(u) < 1e-15:
            inside = (a <= 0) & (b >= 0)
            return np.where(inside, -np.inf, np.inf), np.where(inside, np.inf, -np.inf)
        t1, t2 = a / u, b / u
        return np.minimum(t1, t2), np.maximum(t1, t2)

    lx, hx = slab(ux, x0, x1)
    ly, hy = slab(uy, y0, y1)
    t_in = np.maximum(np.maximum(lx, ly), 0.0)
    t_out = np.minimum(hx, hy)
    return t_in, t_out, t_in <= t_out


@lru_cache(maxsize=16)
def _geometry(spec: LocalMapSpec, tof: ToFSpec) -> dict[str, np.ndarray]:
    """Per-zone exact distance interval of every cell's part inside the zone wedge."""
    n, cell = spec.n, spec.cell
    rows, cols = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    rows, cols = rows.ravel(), cols.ravel()
    # cell boxes relative to the sensor (body (mount_x, 0))
    x0 = cols * cell - tof.mount_x
    y0 = rows * cell - spec.size / 2.0
    x1, y1 = x0 + cell, y0 + cell
    half = math.radians(tof.zone_width_deg) / 2.0
    az = tof.zone_azimuths()
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    cx, cy = np.clip(0.0, x0, x1), np.clip(0.0, y0, y1)  # closest point of each cell
    nz = len(az)
    dmin = np.full((nz, n * n), np.inf)
    dmax = np.full((nz, n * n), -np.inf)
    for j, a in enumerate(az):
        lo, hi = a - half, a + half
        ulo, uhi = (math.cos(lo), math.sin(lo)), (math.cos(hi), math.sin(hi))

        def inside(px, py):
            return (ulo[0] * py - ulo[1] * px >= 0) & (uhi[0] * py - uhi[1] * px <= 0)

        for px, py in corners:
            d = np.hypot(px, py)
            m = inside(px, py)
            dmax[j] = np.where(m, np.maximum(dmax[j], d), dmax[j])
        for u in (ulo, uhi):
            t_in, t_out, hit = _ray_box(u[0], u[1], x0, x1, y0, y1)
            dmin[j] = np.where(hit, np.minimum(dmin[j], t_in), dmin[j])
            dmax[j] = np.where(hit, np.maximum(dmax[j], t_out), dmax[j])
        m = inside(cx, cy)
        dmin[j] = np.where(m, np.hypot(cx, cy), dmin[j])
    # cell centres: which zone's wedge they are in, and how far
    px, py = x0 + cell / 2.0, y0 + cell / 2.0
    ang = np.arctan2(py, px)
    k = np.floor((math.radians(tof.fov_deg) / 2.0 - ang) / (2 * half)).astype(np.int64)
    zone = np.where((k >= 0) & (k < nz), k, -1)
    dist = np.hypot(px, py)
    out = {"dmin": dmin, "dmax": dmax, "zone": zone, "dist": dist}
    # The same, per zone, as lists for the kernel: the cells the wedge touches by dmin
    # (a cell it misses has dmin = inf and can never be an obstacle of that zone), and
    # the cells whose centre lies in the zone by centre distance (free up to the range).
    touched = [np.flatnonzero(np.isfinite(dmin[j])) for j in range(nz)]
    touched = [q[np.argsort(dmin[j, q], kind="stable")] for j, q in enumerate(touched)]
    centred = [np.flatnonzero(zone == j) for j in range(nz)]
    centred = [q[np.argsort(out["dist"][q], kind="stable")] for q in centred]
    for name, lists in (("obst", touched), ("free", centred)):
        out[f"{name}_ptr"] = np.concatenate([[0], np.cumsum([len(q) for q in lists])]).astype(np.int64)
        out[f"{name}_cell"] = np.concatenate(lists).astype(np.int64)
    j_of = np.repeat(np.arange(nz), np.diff(out["obst_ptr"]))
    out["obst_dmin"] = dmin[j_of, out["obst_cell"]]
    out["obst_dmax"] = dmax[j_of, out["obst_cell"]]
    out["free_dist"] = dist[out["free_cell"]]
    for v in out.values():
        v.setflags(write=False)
    el = float(tof.zone_elevations()[spec.row])
    out["cos_el"] = math.cos(el)  # the back-projected row's elevation: slant -> horizontal
    return out


def _geometry32(spec: LocalMapSpec, tof: ToFSpec) -> dict:
    """``_geometry`` with its distances rounded to float32 (the C planner's tables)."""
    g = dict(_geometry(spec, tof))
    for k in ("obst_dmin", "obst_dmax", "free_dist"):
        g[k] = g[k].astype(np.float32)
    g["cos_el"] = np.float32(g["cos_el"])
    return g


def build_local_map(
    ranges8: np.ndarray,
    pose: Pose,
    global_path_xy: np.ndarray | None = None,
    *,
    spec: LocalMapSpec = LocalMapSpec(),
    tof: ToFSpec = ToFSpec(),
    float32: bool = False,
) -> LocalMap:
    """The local map of one ToF row.

    ``ranges8``: the row's slant ranges (m), column 0 leftmost; NaN = invalid zone
    (unknown), ``inf`` = no target within range (free up to the maximum range), as
    returned by ``ToFSensor.row``. ``global_path_xy``: world polyline (N, 2), or 4-DoF
    waypoints (N, 4) of which x, y are used, or None.

    ``float32=True``: the same kernel in float32 (ranges, pose, path points, cos/sin of
    the yaw, the cached distances and the band arithmetic; the path's grid-line crossings
    stay float64, as in the kernel), the reference for the C planner in ``onboard/``.
    """
    r = np.asarray(ranges8, dtype=float).reshape(-1)
    if r.shape != (tof.n_zones,):
        raise VinescoutError(f"ranges8 must hold {tof.n_zones} ranges, got shape {np.shape(ranges8)}")
    g = _geometry(spec, tof)
    ce = g["cos_el"]
    gp = _NO_PATH
    if global_path_xy is not None and len(global_path_xy):
        gp = np.asarray(global_path_xy, dtype=float)
        gp = np.ascontiguousarray(gp.reshape(-1, gp.shape[-1]))  # (N, 2) xy or (N, 4) waypoints
        if gp.shape[1] < 2:
            raise VinescoutError(f"global_path_xy must hold (x, y) points, got shape {np.shape(global_path_xy)}")
    # One compiled pass (``vinescout._kernels.local_map_classes``), equal to the numpy:
    #   rh = r cos(el) where r is finite; e = band_scale * accuracy(r) * cos(el)
    #   obstacle = any zone with dmin <= rh + e and dmax >= rh - e
    #   free = cell centre in zone z and nearer than rh (max range if z saw nothing)
    #   then the path cells, the safety ring and the obstacles painted in that order.
    if float32:
        return _build_local_map32(r, pose, gp, spec, tof)
    classes = _kernels().local_map_classes(
        np.ascontiguousarray(r), np.asarray(tof.accuracy(r), dtype=float), ce, float(spec.band_scale),
        tof.max_range * ce,
        g["obst_ptr"], g["obst_cell"], g["obst_dmin"], g["obst_dmax"], g["free_ptr"], g["free_cell"], g["free_dist"],
        spec.n, int(spec.safety_cells),
        gp, float(pose.x), float(pose.y), math.cos(pose.yaw), math.sin(pose.yaw),
        0.0, -spec.size / 2.0, float(spec.cell),
        *_CLASS_CODES,
    )
    classes.setflags(write=False)
    return LocalMap(classes, spec.grid, pose, spec)


def _build_local_map32(r: np.ndarray, pose: Pose, gp: np.ndarray, spec: LocalMapSpec, tof: ToFSpec) -> LocalMap:
    f = np.float32
    g = _geometry32(spec, tof)
    ce = g["cos_el"]
    r32 = np.ascontiguousarray(r, dtype=f)
    with np.errstate(invalid="ignore"):
        acc = np.where(r32 < f(tof.near_limit), f(tof.near_accuracy), f(tof.far_accuracy_rel) * r32).astype(f)
    classes = _kernels().local_map_classes(
        r32, acc, ce, f(spec.band_scale), f(tof.max_range) * ce,
        g["obst_ptr"], g["obst_cell"], g["obst_dmin"], g["obst_dmax"], g["free_ptr"], g["free_cell"], g["free_dist"],
        spec.n, int(spec.safety_cells),
        np.ascontiguousarray(gp, dtype=f), f(pose.x), f(pose.y), f(math.cos(pose.yaw)), f(math.sin(pose.yaw)),
        f(0.0), f(-spec.size / 2.0), f(spec.cell),
        *_CLASS_CODES,
    )
    classes.setflags(write=False)
    return LocalMap(classes, spec.grid, pose, spec)


def local_map_from_frame(
    frame: ToFFrame,
    global_path_xy: np.ndarray | None = None,
    *,
    spec: LocalMapSpec = LocalMapSpec(),
    tof: ToFSpec = ToFSpec(),
) -> LocalMap:
    """``build_local_map`` of a frame's row ``spec.row`` at the frame's pose."""
    return build_local_map(ToFSensor.row(frame, spec.row), frame.pose, global_path_xy, spec=spec, tof=tof)
