"""VL53L5CX multizone time-of-flight sensor: zone geometry, exact ray casting, noise.

Zone geometry. The sensor has 8x8 zones over a square 45 deg x 45 deg field of view.
Zones are laid out on an azimuth/elevation grid of 45/8 = 5.625 deg per zone; the corner
ray of that grid is ``acos(cos 22.5 deg ** 2)`` = 31.4 deg off the boresight, i.e. a
62.8 deg diagonal, which is the datasheet's "63 deg diagonal" (a pinhole/tangent-plane
layout would give only 60.7 deg). Row 0 is the top row, column 0 the leftmost zone seen
from behind the sensor (largest body +y). The 4th row from the top (index 3), used by the
local planner, looks 2.8125 deg above the horizon.

Ranges. Every obstacle of the world is a vertical extrusion (vine canopy polygons, posts
and barrels as cylinders) from the ground to its height. A ray is intersected exactly
with those prisms in closed form (no grid marching): the ray's horizontal parameter
interval inside each footprint is intersected with the interval where its height lies in
``[0, obstacle height]``; this covers wall hits, top-face hits of descending rays and
rays that pass over short obstacles. The ground plane is hit by descending rays.
Distances are slant ranges along the ray (what a time of flight measures).

The real sensor reports, per zone, the closest target inside the zone's cone. We model
that by casting ``subrays x subrays`` rays spread over each zone and keeping the minimum
(default 3x3): a 10 cm post between two zone centres is still seen, which matters
because the local map marks each zone's whole angular width as obstacle. ``subrays=1``
casts only the zone centres.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose
from vinescout.world.model import World

_EPS = 1e-12


class ZoneStatus(IntEnum):
    """Per-zone result: the driver's ``nb_target_detected`` / ``target_status`` reduced to
    what a planner needs (status 5 or 9 -> VALID, no target detected -> NO_TARGET, any
    other status -> INVALID)."""

    VALID = 0
    NO_TARGET = 1
    """Nothing within the maximum range: the zone's line of sight is free up to it."""
    INVALID = 2
    """No usable measurement (target nearer than the minimum range): treat as unknown."""


@dataclass(frozen=True)
class ToFSpec:
    """VL53L5CX parameters (datasheet figures, as quoted by the paper).

    Noise: the published accuracy is +-15 mm for 20-200 mm and +-11 % for 0.2-4 m. We
    read these +- figures as bounds that hold ~95 % of readings, i.e. 2 sigma
    (``accuracy_sigmas=2``): sigma = 7.5 mm below 0.2 m and 5.5 % of the range above.
    ``accuracy()`` returns the published bound (used by the local map as its
    conservative band), ``sigma()`` the Gaussian noise it implies.

    Mounting: forward-looking along the body x axis, level, ``mount_x`` metres ahead of
    the body origin and ``mount_z`` above the flight altitude (both 0 by default).
    """

    n_zones: int = 8
    fov_deg: float = 45.0
    fov_diagonal_deg: float = 63.0
    max_range: float = 4.0
    min_range: float = 0.02
    rate_hz: float = 15.0
    near_limit: float = 0.2
    near_accuracy: float = 0.015
    far_accuracy_rel: float = 0.11
    accuracy_sigmas: float = 2.0
    subrays: int = 3
    mount_x: float = 0.0
    mount_z: float = 0.0

    def __post_init__(self) -> None:
        if self.n_zones < 1 or self.subrays < 1:
            raise VinescoutError("ToFSpec: n_zones and subrays must be >= 1")
        if not (0 < self.fov_deg < 180):
            raise VinescoutError(f"ToFSpec: fov_deg must be in (0, 180), got {self.fov_deg}")
        if not (0 <= self.min_range < self.max_range):
            raise VinescoutError("ToFSpec: need 0 <= min_range < max_range")
        if self.rate_hz <= 0 or self.accuracy_sigmas <= 0:
            raise VinescoutError("ToFSpec: rate_hz and accuracy_sigmas must be > 0")

    @property
    def zone_width_deg(self) -> float:
        """Angular width of one zone per axis (5.625 deg)."""
        return self.fov_deg / self.n_zones

    @property
    def frame_period(self) -> float:
        return 1.0 / self.rate_hz

    def zone_azimuths(self) -> np.ndarray:
        """Azimuth (rad, body frame, positive left) of each column's centre, col 0 leftmost."""
        w = math.radians(self.zone_width_deg)
        return math.radians(self.fov_deg) / 2.0 - (np.arange(self.n_zones) + 0.5) * w

    def zone_elevations(self) -> np.ndarray:
        """Elevation (rad, positive up) of each row's centre, row 0 the top row."""
        return self.zone_azimuths()

    def accuracy(self, d: np.ndarray | float) -> np.ndarray:
        """Published +- accuracy bound (m) at range ``d``."""
        d = np.asarray(d, dtype=float)
        return np.where(d < self.near_limit, self.near_accuracy, self.far_accuracy_rel * d)

    def sigma(self, d: np.ndarray | float) -> np.ndarray:
        """Standard deviation (m) of the range noise at range ``d``."""
        return self.accuracy(d) / self.accuracy_sigmas


def zone_directions(spec: ToFSpec = ToFSpec()) -> np.ndarray:
    """Unit vectors (n, n, 3) of the zone centres in the body frame (x fwd, y left, z up)."""
    az = spec.zone_azimuths()[None, :]
    el = spec.zone_elevations()[:, None]
    az, el = np.broadcast_arrays(az, el)
    return np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)


@dataclass(frozen=True, eq=False)
class RayScene:
    """A world's obstacles pre-extracted into numpy arrays for fast ray casting.

    Circles (posts, barrels) are kept exact. Polygons are stored as convex pieces in
    half-plane form (``normals @ p <= offsets``), padded to a common edge count; a
    non-convex footprint is split into triangles first.
    """

    circle_xy: np.ndarray  # (M, 2)
    circle_r: np.ndarray  # (M,)
    circle_h: np.ndarray  # (M,)
    poly_normals: np.ndarray  # (P, K, 2) outward unit normals (0 for padding)
    poly_offsets: np.ndarray  # (P, K)
    poly_h: np.ndarray  # (P,)
    poly_lo: np.ndarray  # (P, 2) bounding-box lower corner
    poly_hi: np.ndarray  # (P, 2) bounding-box upper corner

    @classmethod
    def from_parts(
        cls,
        polygons: list[Polygon] = (),
        polygon_heights: list[float] = (),
        circles: list[tuple[float, float, float, float]] = (),
    ) -> "RayScene":
        """Build from footprint polygons with heights and (x, y, radius, height) circles."""
        pieces: list[np.ndarray] = []
        heights: list[float] = []
        for poly, h in zip(polygons, polygon_heights, strict=True):
            for piece in _convex_pieces(poly):
                pieces.append(piece)
                heights.append(float(h))
        k = max((len(p) for p in pieces), default=3)
        P = len(pieces)
        normals = np.zeros((P, k, 2))
        offsets = np.full((P, k), np.inf)
        box_lo = np.zeros((P, 2))
        box_hi = np.zeros((P, 2))
        for i, v in enumerate(pieces):
            e = np.roll(v, -1, axis=0) - v
            n = np.stack([e[:, 1], -e[:, 0]], axis=1)  # outward for a CCW ring
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            normals[i, : len(v)] = n
            offsets[i, : len(v)] = np.einsum("ij,ij->i", n, v)
            box_lo[i], box_hi[i] = v.min(axis=0), v.max(axis=0)
        c = np.asarray(circles, dtype=float).reshape(-1, 4)
        return cls(c[:, :2].copy(), c[:, 2].copy(), c[:, 3].copy(), normals, offsets,
                   np.asarray(heights, dtype=float), box_lo, box_hi)

    @classmethod
    def from_world(cls, world: World) -> "RayScene":
        """Rows as canopy polygons; posts and barrels as exact cylinders."""
        circles = [(c.x, c.y, c.radius, c.height) for c in (*world.posts, *world.barrels)]
        return cls.from_parts([r.footprint for r in world.rows], [r.height for r in world.rows], circles)

    @functools.cached_property
    def _kernel_arrays(self) -> tuple[np.ndarray, ...]:
        """The arrays in ``fan_ranges``' order, float64 and C-contiguous (made once)."""
        return tuple(np.ascontiguousarray(a, dtype=float) for a in (
            self.circle_xy.reshape(-1, 2), self.circle_r, self.circle_h, self.poly_normals, self.poly_offsets,
            self.poly_h, self.poly_lo.reshape(-1, 2), self.poly_hi.reshape(-1, 2)))

    def cull(self, lo: np.ndarray, hi: np.ndarray, reach: float) -> "RayScene":
        """Only the obstacles that may lie within ``reach`` of the box [lo, hi] of origins."""
        def gap(blo: np.ndarray, bhi: np.ndarray) -> np.ndarray:  # box-to-box distance
            d = np.maximum(np.maximum(lo - bhi, blo - hi), 0.0)
            return np.hypot(d[:, 0], d[:, 1])

        r = self.circle_r[:, None]
        mc = gap(self.circle_xy - r, self.circle_xy + r) <= reach
        mp = gap(self.poly_lo, self.poly_hi) <= reach
        return RayScene(self.circle_xy[mc], self.circle_r[mc], self.circle_h[mc], self.poly_normals[mp],
                        self.poly_offsets[mp], self.poly_h[mp], self.poly_lo[mp], self.poly_hi[mp])


def _convex_pieces(poly: shapely.Geometry) -> list[np.ndarray]:
    """CCW vertex arrays (no repeated closing vertex) of convex pieces covering ``poly``."""
    if poly.is_empty or poly.area <= 0:
        return []
    if not isinstance(poly, Polygon):  # MultiPolygon / collection: each part on its own
        return [v for part in shapely.get_parts(poly) if isinstance(part, Polygon) for v in _convex_pieces(part)]
    if not poly.interiors and poly.convex_hull.area - poly.area <= 1e-9 * max(poly.area, 1.0):
        rings = [orient(poly, 1.0)]
    else:
        rings = [orient(t, 1.0) for t in shapely.get_parts(shapely.constrained_delaunay_triangles(poly))]
    out = []
    for r in rings:
        v = np.asarray(r.exterior.coords)[:-1]
        e = np.roll(v, -1, axis=0) - v
        v = v[np.linalg.norm(e, axis=1) > 1e-12]  # drop zero-length edges
        if len(v) >= 3:
            out.append(v)
    return out


def _height_window(z0: np.ndarray, s: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal-parameter interval [a, b] where ``0 <= z0 + t*s <= h`` (broadcast)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = -z0 / s  # t where the ray is at the ground
        th = (h - z0) / s  # t where the ray is at the obstacle top
    up, down = s > _EPS, s < -_EPS
    level_in = (z0 >= 0) & (z0 <= h)
    a = np.where(up, t0, np.where(down, th, np.where(level_in, -np.inf, np.inf)))
    b = np.where(up, th, np.where(down, t0, np.where(level_in, np.inf, -np.inf)))
    return a, b


def _footprint_intervals(sc: RayScene, o: np.ndarray, ang: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Horizontal parameter interval [t_in, t_out] of each ray (n,) inside each footprint
    (circles then polygons), shaped (n, Q), empty as (inf, -inf); and heights (Q,)."""
    ux, uy = np.cos(ang)[:, None], np.sin(ang)[:, None]
    ox, oy = o[:, 0:1], o[:, 1:2]
    t_in, t_out = [], []
    if len(sc.circle_r):
        dx = ox - sc.circle_xy[None, :, 0]
        dy = oy - sc.circle_xy[None, :, 1]
        b = ux * dx + uy * dy
        disc = b * b - (dx * dx + dy * dy - sc.circle_r[None, :] ** 2)
        sq = np.sqrt(np.maximum(disc, 0.0))
        miss = disc < 0
        t_in.append(np.where(miss, np.inf, -b - sq))
        t_out.append(np.where(miss, -np.inf, -b + sq))
    if len(sc.poly_h):
        nx, ny = sc.poly_normals[None, :, :, 0], sc.poly_normals[None, :, :, 1]
        nd = nx * ux[..., None] + ny * uy[..., None]  # (n, P, K)
        num = sc.poly_offsets[None] - (nx * ox[..., None] + ny * oy[..., None])
        with np.errstate(divide="ignore", invalid="ignore"):
            q = num / nd
        ti = np.where(nd < 0, q, -np.inf).max(axis=2)
        to = np.where(nd > 0, q, np.inf).min(axis=2)
        outside = ((nd == 0) & (num < 0)).any(axis=2)  # parallel to an edge, on its outer side
        t_in.append(np.where(outside, np.inf, ti))
        t_out.append(np.where(outside, -np.inf, to))
    n = len(ang)
    if not t_in:
        return np.zeros((n, 0)), np.zeros((n, 0)), np.zeros(0)
    return np.concatenate(t_in, axis=1), np.concatenate(t_out, axis=1), np.concatenate([sc.circle_h, sc.poly_h])


def _first_hit(t_in, t_out, a, b) -> np.ndarray:
    """Smallest t >= 0 inside both intervals, per ray (min over the last axis); inf if none."""
    lo = np.maximum(np.maximum(t_in, a), 0.0)
    hi = np.minimum(t_out, b)
    return np.where(lo <= hi, lo, np.inf).min(axis=-1, initial=np.inf)


def _ground(z0: np.ndarray, s: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where((s < -_EPS) & (z0 >= 0), -z0 / s, np.inf)


def _as_scene(scene: RayScene | World) -> RayScene:
    return RayScene.from_world(scene) if isinstance(scene, World) else scene


def cast_rays(
    scene: RayScene | World,
    origins: np.ndarray,
    angles: np.ndarray,
    max_range: float = 4.0,
    z: np.ndarray | float = 1.0,
    pitch: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Slant distance (n,) along each ray to the first obstacle or ground; ``inf`` if none
    within ``max_range``.

    ``origins`` (n, 2) (or (1, 2), shared) world xy, ``angles`` (n,) world yaw, ``z``
    origin height and ``pitch`` elevation (rad, positive up), both scalar or (n,).
    """
    scene = _as_scene(scene)
    ang = np.asarray(angles, dtype=float).reshape(-1)
    n = len(ang)
    o = np.broadcast_to(np.asarray(origins, dtype=float).reshape(-1, 2), (n, 2))
    if n == 0:
        return np.zeros(0)
    z0 = np.broadcast_to(np.asarray(z, dtype=float), (n,))
    s = np.tan(np.broadcast_to(np.asarray(pitch, dtype=float), (n,)))
    sc = scene.cull(o.min(axis=0), o.max(axis=0), max_range)  # horizontal reach <= slant range
    t_in, t_out, h = _footprint_intervals(sc, o, ang)
    a, b = _height_window(z0[:, None], s[:, None], h[None, :])
    best = np.minimum(_first_hit(t_in, t_out, a, b), _ground(z0, s))
    d = best * np.sqrt(1.0 + s * s)
    return np.where(d <= max_range, d, np.inf)


def cast_fan(
    scene: RayScene | World,
    origin: np.ndarray,
    yaws: np.ndarray,
    pitches: np.ndarray,
    max_range: float = 4.0,
    z: float = 1.0,
) -> np.ndarray:
    """Slant distances (E, A) of every (pitch, yaw) pair of rays from one origin.

    Same result as ``cast_rays`` on the outer product, computed separably: the footprint
    intervals depend only on the yaw and the height windows only on the pitch.
    """
    scene = _as_scene(scene)
    o = np.asarray(origin, dtype=float).reshape(1, 2)
    yaws = np.asarray(yaws, dtype=float).reshape(-1)
    s = np.tan(np.asarray(pitches, dtype=float).reshape(-1))
    return _fan(scene, float(o[0, 0]), float(o[0, 1]), yaws, s, max_range, z, 1)


def _fan(scene: RayScene, ox: float, oy: float, yaws: np.ndarray, s: np.ndarray, max_range: float, z: float,
         sub: int) -> np.ndarray:
    """``cast_fan`` from (ox, oy) with pitch slopes ``s`` = tan(pitch), min-reduced over
    ``sub`` x ``sub`` blocks of rays, in one compiled pass (``vinescout._kernels.fan_ranges``):
    the array expressions of ``_footprint_intervals``, ``_height_window``, ``_first_hit``
    and ``_ground`` on the scene culled by ``RayScene.cull``, evaluated ray by ray."""
    if len(yaws) % sub or len(s) % sub:
        raise VinescoutError(f"_fan: {len(s)} pitches x {len(yaws)} yaws do not split into {sub} x {sub} blocks")
    if len(yaws) == 0 or len(s) == 0:
        return np.full((len(s) // sub, len(yaws) // sub), np.inf)
    return _kernels().fan_ranges(*scene._kernel_arrays, ox, oy, np.cos(yaws), np.sin(yaws), np.ascontiguousarray(s),
                               float(z), float(max_range), int(sub), _EPS)


def _kernels():
    """``vinescout._kernels``, imported on first use (keeps numba out of import time)."""
    global _KERNELS
    if _KERNELS is None:
        from vinescout import _kernels

        _KERNELS = _kernels
    return _KERNELS


_KERNELS = None


@dataclass(frozen=True, eq=False)
class ToFFrame:
    """One 8x8 depth frame: ranges in metres (NaN where not VALID) and per-zone status."""

    distances: np.ndarray  # (n, n) float
    status: np.ndarray  # (n, n) uint8 ZoneStatus
    pose: Pose


class ToFSensor:
    """A simulated VL53L5CX. ``rng=None`` gives noise-free ranges (for tests and oracles)."""

    def __init__(self, spec: ToFSpec = ToFSpec(), rng: np.random.Generator | None = None) -> None:
        self.spec = spec
        self.rng = rng
        k = spec.subrays
        off = ((np.arange(k) + 0.5) / k - 0.5) * math.radians(spec.zone_width_deg)
        self._az = (spec.zone_azimuths()[:, None] + off[None, :]).reshape(-1)  # (n*k,) by column
        self._el = (spec.zone_elevations()[:, None] + off[None, :]).reshape(-1)  # (n*k,) by row
        self._slope = np.tan(self._el)  # what cast_fan computes from the pitches on every call

    def true_ranges(self, scene: RayScene | World, pose: Pose) -> np.ndarray:
        """Noise-free (n, n) closest-target range per zone; ``inf`` for nothing in range."""
        spec = self.spec
        # body_to_world(pose, (mount_x, 0)) written out, the same operations in the same order
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        ox = pose.x + c * spec.mount_x - s * 0.0
        oy = pose.y + s * spec.mount_x + c * 0.0
        # cast_fan(...).reshape(n, k, n, k).min(axis=(1, 3)), the block minimum fused in
        return _fan(_as_scene(scene), float(ox), float(oy), pose.yaw + self._az, self._slope, spec.max_range,
                    pose.z + spec.mount_z, spec.subrays)

    def scan(self, scene: RayScene | World, pose: Pose) -> ToFFrame:
        """Measure one frame at ``pose`` (pass a ``RayScene`` to avoid re-extracting the world).

        Status: VALID, NO_TARGET where nothing is within range, INVALID below the minimum
        range. Measured range where VALID: the true range plus Gaussian noise of
        ``spec.sigma`` (one standard normal draw per zone, every zone, every frame),
        clipped to [min_range, max_range]; NaN elsewhere.
        """
        spec = self.spec
        true = np.ascontiguousarray(self.true_ranges(scene, pose), dtype=float)
        noisy = self.rng is not None
        z = self.rng.standard_normal(true.shape) if noisy else true
        sigma = np.asarray(spec.sigma(true), dtype=float) if noisy else true  # read where valid only
        meas, status = _kernels().frame_from_ranges(true, z, sigma, noisy, float(spec.min_range),
                                                    float(spec.max_range), _VALID, _NO_TARGET, _INVALID)
        return ToFFrame(meas, status, pose)

    @staticmethod
    def row(frame: ToFFrame, index: int = 3, no_target: float = np.inf) -> np.ndarray:
        """Ranges of one zone row (default the 4th from the top), ready for the local map:
        NaN for invalid zones, ``no_target`` (default ``inf``: free line of sight) for
        zones that saw nothing within range.
        """
        st = frame.status[index]
        d = frame.distances[index].copy()
        d[st == _NO_TARGET] = no_target
        d[st == _INVALID] = np.nan
        return d


# the statuses as plain ints: comparing an array with an IntEnum member costs microseconds
_VALID, _NO_TARGET, _INVALID = int(ZoneStatus.VALID), int(ZoneStatus.NO_TARGET), int(ZoneStatus.INVALID)
