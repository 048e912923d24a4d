"""The drone's cameras: pinhole projection, line of sight to the canopy, georeferencing.

Frames. A camera sits at the drone's body origin (x, y, z), turned ``yaw_deg`` about the
body z axis (CCW, so +90 looks along body +y, to the left), tilted ``pitch_deg`` (+
looks up) and turned ``roll_deg`` about its optical axis in quarter turns (0: landscape,
the image's long side horizontal; +-90: portrait, the sensor mounted on its side, so the
long side spans the canopy's height; 180: upside down). Pixels: origin at the top-left corner of the image, u to the right,
v down, pixel (i, j) spans [i, i + 1] x [j, j + 1], the optical axis through the image
centre (W/2, H/2), square pixels (the vertical field of view follows from the aspect).
Depth is the distance along the optical axis; ranges are Euclidean distances.

Choosing the lens: measured on the mission, not read off one curve. A Popillia japonica
adult is 8-11 mm long. The OV5647's stock 54 x 41 deg lens at 320x240 has a focal length
of ~314 px, so a 10 mm beetle on the canopy face 1.1 m from the aisle midline spans ~3 px.
Recall of the shipped ``Detector("demo-small")`` (int8, score >= 0.3; a Popillia detection
with IoU >= 0.3 or its centre in the true box) against the beetle's apparent body length,
60 frames per length with 1-3 Popillia each (96-128 beetles per length), random places,
headings and lighting, no blur::

    python benchmarks/detectability.py --model demo-small --score 0.3 --frames 60 --empty 200 \
        --lengths 8,10,12,14,16,18,20,24,28,34,48,80

    length px  8     10    12    14    16    18    20    24    28    34    48    80
    recall     0.32  0.59  0.75  0.74  0.89  0.91  0.92  0.82  0.75  0.93  0.90  0.95

No Popillia false alarm on 200 empty frames; 0-8 % of the look-alike frames give one.
The dip at 24-28 px lies between the default boxes of the first two feature maps (the
``small`` anchor scales, :mod:`vinescout.detection.postprocess`). The ``demo`` model, with
SSDLite's standard default boxes (smallest 64 x 48 px), finds nothing below 24 px and
needs 34 px for 0.89 (score 0.5): a lens for it frames a 7 cm band of the canopy.

The lens that puts a 10 mm beetle on :data:`DETECTABLE_LENGTH_PX` = 16 px (10.39 deg, the
first length where that recall passes 0.8) is not the best one for the mission: it frames
a 20 cm band of a canopy whose beetles spread over 1.2 m, and each beetle once. A wider
lens frames a taller band and each beetle in several frames, at fewer pixels each. The
camera study (``vinescout reproduce camera``, :mod:`vinescout.experiments.camera`) flies
the default mission's field on 6 seeds and films the same flights with each lens; at
6.8 fps the mean hotspot recall is 0.67 at 10.39 deg, 0.77 at 14, 0.75 at 16, 0.82 at 18,
0.83 at 20 and 0.80 at 23 deg (``docs/results/camera.md``). :data:`DEFAULT_HFOV_DEG` is the
best of them, 20 deg; on six more seeds 18 and 20 deg tie (0.81 and 0.80).

The default rig (:data:`DEFAULT_RIG`): two side-looking cameras (yaw +90 and -90, so the
drone flying every other aisle images the rows on both sides), each with a ``hfov_deg`` =
20 deg lens (focal length 907 px; 15.1 deg across the 240 px side), mounted portrait
(``roll_deg`` = 90: the image's 320 px width spans the canopy's height). On the OV5647
that is a 320x240 window read at the native 1.4 um pitch behind a ~1.3 mm lens. The
consequences, stated plainly:

* a frame covers 29.1 cm of the row by 38.8 cm of height at 1.1 m;
* at 1 m/s and 6.8 fps frames are 14.7 cm apart along the row, so every point of the row
  is in about two frames; gaps open above 1.98 m/s;
* the vertical band seen is 38.8 cm, 0.81-1.19 m above ground when level at 1 m, of a
  canopy 1.8 m tall (pitching the camera moves the band, it does not widen it);
* a beetle is small: 8 mm is 6.5 px, 10 mm 8.2 px, 11 mm 9.1 px, where one frame finds
  it at most a third to a half of the time; the hotspot is found from the several beetles
  of a plant and the two frames of each;
* at 1 m/s the image moves 825 px/s, so an exposure over ~1.2 ms smears a beetle by more
  than a pixel;
* two detector streams at 6.8 fps are 13.6 inferences/s, double the paper's single
  stream (6.8 fps, 147 ms per frame on GAP9 NE16). One GAP9 would give each camera 3.4
  fps, and the camera study measures what that costs: recall 0.64 at 20 deg, 0.73 at 18.

This model is pure numpy + shapely (no torch): sensing does not depend on detection.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np
import shapely
from shapely import STRtree

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose

__all__ = ["CANOPY_DISTANCE_M", "CameraError", "CameraRig", "CameraSpec", "DEFAULT_HFOV_DEG", "DEFAULT_RIG",
           "DETECTABLE_LENGTH_PX", "POPILLIA_LENGTH_M", "Projection", "apparent_length_px", "check_camera",
           "check_rig", "frame_times", "georeference", "imaged_fraction", "line_of_sight", "pixel_rays", "project"]


class CameraError(VinescoutError):
    """A camera setting or input that cannot describe a view (non-finite, out of range, wrong shape)."""


POPILLIA_LENGTH_M = 0.010
"""Body length of a typical Popillia japonica adult (8-11 mm)."""
CANOPY_DISTANCE_M = 1.1
"""Aisle midline to canopy face: (2.8 m row spacing - 0.6 m canopy) / 2."""
DETECTABLE_LENGTH_PX = 16.0
"""Apparent body length from which the demo-small detector's recall is >= 0.8 at score 0.3 (measured; module docstring)."""
DEFAULT_HFOV_DEG = 20.0
"""The lens of the default rig: the best hotspot recall of the camera study (module docstring)."""

ROLLS_DEG = (0.0, 90.0, -90.0, 180.0)
"""The sensor's mounts about its optical axis: landscape, portrait either way, upside down."""
MAX_SIDE_PX = 8192
MAX_RANGE_M = 100.0
MAX_FPS = 1000.0
MAX_FRAMES = 10_000_000
"""Most frame instants :func:`frame_times` returns (a mission is ~10^4)."""


def _number(name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(float(v)):
        raise CameraError(f"{name} must be a finite number, got {v!r}")
    return float(v)


def check_camera(cam: "CameraSpec") -> "CameraSpec":
    """``cam`` when every field is usable, else :class:`CameraError` naming the field."""
    if not isinstance(cam.name, str) or not cam.name.strip():
        raise CameraError(f"CameraSpec.name must be a non-empty string, got {cam.name!r}")
    for f in ("width_px", "height_px"):
        v = getattr(cam, f)
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not 1 <= v <= MAX_SIDE_PX:
            raise CameraError(f"CameraSpec.{f} must be a whole number of pixels from 1 to {MAX_SIDE_PX}, got {v!r}")
    if not 0 < _number("CameraSpec.hfov_deg", cam.hfov_deg) < 180:
        raise CameraError(f"CameraSpec.hfov_deg must be > 0 and < 180 deg (a pinhole camera), got {cam.hfov_deg!r}")
    if not -360 <= _number("CameraSpec.yaw_deg", cam.yaw_deg) <= 360:
        raise CameraError(f"CameraSpec.yaw_deg must be from -360 to 360 deg, got {cam.yaw_deg!r}")
    if not -90 <= _number("CameraSpec.pitch_deg", cam.pitch_deg) <= 90:
        raise CameraError(f"CameraSpec.pitch_deg must be from -90 to 90 deg, got {cam.pitch_deg!r}")
    if _number("CameraSpec.roll_deg", cam.roll_deg) not in ROLLS_DEG:
        raise CameraError(f"CameraSpec.roll_deg must be one of {', '.join(f'{r:g}' for r in ROLLS_DEG)} (quarter "
                          f"turns of the sensor: 0 landscape, 90 or -90 portrait), got {cam.roll_deg!r}")
    if not 0 < _number("CameraSpec.fps", cam.fps) <= MAX_FPS:
        raise CameraError(f"CameraSpec.fps must be > 0 and <= {MAX_FPS:g}, got {cam.fps!r}")
    lo = _number("CameraSpec.min_range_m", cam.min_range_m)
    hi = _number("CameraSpec.max_range_m", cam.max_range_m)
    if not 0 <= lo < hi <= MAX_RANGE_M:
        raise CameraError(f"need 0 <= CameraSpec.min_range_m < CameraSpec.max_range_m <= {MAX_RANGE_M:g} m, "
                          f"got {cam.min_range_m!r} and {cam.max_range_m!r}")
    return cam


@dataclass(frozen=True)
class CameraSpec:
    """One camera of the rig: image size, lens, mount on the body, frame rate and useful range.

    The defaults are the left camera of :data:`DEFAULT_RIG` but landscape (``roll_deg`` 0;
    the rig's are portrait); ``hfov_deg`` is the field of view across the image's width
    (the vertical one in portrait); the lens is the camera study's best (module
    docstring), the rate is the paper's 6.8 fps.
    """

    name: str = "left"
    width_px: int = 320
    height_px: int = 240
    hfov_deg: float = DEFAULT_HFOV_DEG
    yaw_deg: float = 90.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    fps: float = 6.8
    min_range_m: float = 0.1
    max_range_m: float = 4.0

    def __post_init__(self) -> None:
        check_camera(self)

    @property
    def focal_px(self) -> float:
        """Focal length in pixels: (W / 2) / tan(hfov / 2)."""
        return (self.width_px / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view (deg) of the same pinhole: square pixels, one focal length."""
        return math.degrees(2.0 * math.atan((self.height_px / 2.0) / self.focal_px))

    def footprint_m(self, distance_m: float) -> tuple[float, float]:
        """Width and height (m) the frame covers on a plane facing the camera ``distance_m`` away."""
        d = _number("distance_m", distance_m)
        if d <= 0:
            raise CameraError(f"distance_m must be > 0, got {distance_m!r}")
        return (self.width_px * d / self.focal_px, self.height_px * d / self.focal_px)

    @property
    def portrait(self) -> bool:
        """Whether the image's width spans the vertical (the sensor turned a quarter turn)."""
        return abs(self.roll_deg) == 90

    def extent_m(self, distance_m: float) -> tuple[float, float]:
        """Horizontal and vertical extent (m) of the frame on a plane facing the camera ``distance_m`` away."""
        w, h = self.footprint_m(distance_m)
        return (h, w) if self.portrait else (w, h)


CameraRig = tuple[CameraSpec, ...]
"""The cameras one drone carries (each runs its own detector stream)."""

DEFAULT_RIG: CameraRig = (CameraSpec(name="left", yaw_deg=90.0, roll_deg=90.0),
                          CameraSpec(name="right", yaw_deg=-90.0, roll_deg=90.0))
"""Two side-looking portrait cameras: flying every other aisle, the drone sees the rows on both sides."""


def check_rig(rig: Sequence[CameraSpec]) -> CameraRig:
    """``rig`` as a tuple when it holds at least one :class:`CameraSpec` and the names are unique."""
    if isinstance(rig, CameraSpec) or not isinstance(rig, Sequence) or len(rig) == 0:
        raise CameraError(f"a camera rig must be a non-empty sequence of CameraSpec, got {rig!r}")
    for i, c in enumerate(rig):
        if not isinstance(c, CameraSpec):
            raise CameraError(f"camera rig entry {i} must be a CameraSpec, got {type(c).__name__}")
    names = [c.name for c in rig]
    if len(set(names)) != len(names):
        raise CameraError(f"camera rig names must be unique, got {names}")
    return tuple(rig)


class Projection(NamedTuple):
    """What :func:`project` returns: pixels (N, 2), depth along the axis (N,), visibility (N,)."""

    uv: np.ndarray
    depth: np.ndarray
    in_frame: np.ndarray


def _pose(pose: Pose | Sequence[float]) -> np.ndarray:
    p = (pose.x, pose.y, pose.z, pose.yaw) if isinstance(pose, Pose) else pose
    try:
        arr = np.asarray(p, dtype=float)
    except (TypeError, ValueError):
        raise CameraError(f"pose must be (x, y, z, yaw) or a Pose, got {pose!r}") from None
    if arr.shape != (4,):
        raise CameraError(f"pose must be (x, y, z, yaw) or a Pose, got {pose!r}")
    if not np.all(np.isfinite(arr)):
        raise CameraError(f"pose must hold finite numbers, got {pose!r}")
    return arr


def _points(name: str, pts: object, dim: int) -> np.ndarray:
    try:
        arr = np.asarray(pts, dtype=float)
    except (TypeError, ValueError):
        raise CameraError(f"{name} must be an (N, {dim}) array of numbers") from None
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise CameraError(f"{name} must be an (N, {dim}) array, got shape {list(arr.shape)}")
    if not np.all(np.isfinite(arr)):
        raise CameraError(f"{name} must hold finite numbers")
    return arr


def _axes(cam: CameraSpec, pose: np.ndarray) -> np.ndarray:
    """World-frame unit vectors of the image axes as rows: u (right), v (down), forward (the
    optical axis). A roll turns u and v about the optical axis (+90: u points down the canopy)."""
    psi = pose[3] + math.radians(cam.yaw_deg)
    th = math.radians(cam.pitch_deg)
    cp, sp, ct, st = math.cos(psi), math.sin(psi), math.cos(th), math.sin(th)
    forward = np.array((ct * cp, ct * sp, st))
    right = np.array((sp, -cp, 0.0))
    down = np.array((st * cp, st * sp, -ct))
    r = math.radians(cam.roll_deg)
    cr, sr = round(math.cos(r)), round(math.sin(r))  # quarter turns: exact
    return np.array([cr * right + sr * down, cr * down - sr * right, forward])


def project(cam: CameraSpec, pose_xyzyaw: Pose | Sequence[float], points_xyz: np.ndarray) -> Projection:
    """World points (N, 3) to pixels of ``cam`` on a drone at ``pose_xyzyaw`` (x, y, z, yaw).

    ``in_frame`` is true for points in front of the camera, at a range within
    [min_range_m, max_range_m] and inside the image (0 <= u < W, 0 <= v < H); points at
    or behind the camera plane get NaN pixels. Occlusion is :func:`line_of_sight`'s job.
    """
    pose = _pose(pose_xyzyaw)
    pts = _points("points_xyz", points_xyz, 3)
    rel = pts - pose[:3]
    cam_xyz = rel @ _axes(cam, pose).T
    depth = cam_xyz[:, 2]
    front = depth > 0
    f = cam.focal_px
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(front, cam.width_px / 2.0 + f * cam_xyz[:, 0] / depth, np.nan)
        v = np.where(front, cam.height_px / 2.0 + f * cam_xyz[:, 1] / depth, np.nan)
    rng = np.linalg.norm(rel, axis=1)
    inside = front & (u >= 0) & (u < cam.width_px) & (v >= 0) & (v < cam.height_px)
    in_frame = inside & (rng >= cam.min_range_m) & (rng <= cam.max_range_m)
    return Projection(np.stack([u, v], axis=1), depth, in_frame)


def apparent_length_px(cam: CameraSpec, depth: float | np.ndarray, length_m: float | np.ndarray) -> float | np.ndarray:
    """Pixels an object ``length_m`` long spans at ``depth`` (pinhole, facing the camera): f L / depth."""
    d = np.asarray(depth, dtype=float)
    length = np.asarray(length_m, dtype=float)
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise CameraError("depth must be finite and > 0 m")
    if not np.all(np.isfinite(length)) or np.any(length < 0):
        raise CameraError("length_m must be finite and >= 0 m")
    out = cam.focal_px * length / d
    return float(out) if out.ndim == 0 else out


def pixel_rays(cam: CameraSpec, pose: Pose | Sequence[float], uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The camera centre (3,) and unit world directions (N, 3) of the rays through pixels ``uv`` (N, 2)."""
    p = _pose(pose)
    pix = _points("uv", uv, 2)
    f = cam.focal_px
    cam_dirs = np.column_stack([(pix[:, 0] - cam.width_px / 2.0) / f, (pix[:, 1] - cam.height_px / 2.0) / f,
                                np.ones(len(pix))])
    d = cam_dirs @ _axes(cam, p)
    return p[:3].copy(), d / np.linalg.norm(d, axis=1, keepdims=True)


def _geometry(name: str, obstacles: object) -> shapely.Geometry:
    if isinstance(obstacles, shapely.Geometry):
        return obstacles
    try:
        parts = list(obstacles)  # type: ignore[call-overload]
    except TypeError:
        raise CameraError(f"{name} must be a shapely geometry or a sequence of polygons, got "
                          f"{type(obstacles).__name__}") from None
    if not all(isinstance(g, shapely.Geometry) for g in parts):
        raise CameraError(f"{name} must be a shapely geometry or a sequence of polygons")
    return shapely.union_all(parts) if parts else shapely.GeometryCollection()


def line_of_sight(obstacles_2d: shapely.Geometry | Sequence[shapely.Geometry], cam_xy: Sequence[float],
                  points_xy: np.ndarray, *, target_clearance: float = 0.03) -> np.ndarray:
    """Whether each point (N, 2) is seen from ``cam_xy`` past the obstacle footprints.

    The target sits on a canopy face, i.e. on an obstacle's boundary, so the 2D segment
    from the camera is shortened by ``target_clearance`` metres at the target end before
    it is tested: a point on the facing face is clear, one on the far face of the same row
    or behind another row is not. Heights are ignored (a 1.2 m barrel hides the canopy
    above it too: conservative). A geometry passed in is prepared in place (shapely's
    cache, harmless and reused on the next call: pass ``world.obstacle_union``).
    """
    geom = _geometry("obstacles_2d", obstacles_2d)
    c = _points("cam_xy", [cam_xy], 2)[0] if np.ndim(cam_xy) == 1 else None
    if c is None:
        raise CameraError(f"cam_xy must be an (x, y) pair, got {cam_xy!r}")
    pts = _points("points_xy", points_xy, 2)
    clear = _number("target_clearance", target_clearance)
    if not 0 <= clear <= 1:
        raise CameraError(f"target_clearance must be from 0 to 1 m, got {target_clearance!r}")
    seen = np.ones(len(pts), dtype=bool)
    if geom.is_empty or len(pts) == 0:
        return seen
    d = pts - c
    dist = np.linalg.norm(d, axis=1)
    test = dist > clear  # a target within the clearance of the camera has nothing between them
    with np.errstate(divide="ignore", invalid="ignore"):
        ends = pts[test] - d[test] * (clear / dist[test])[:, None]
    lines = shapely.linestrings(np.stack([np.broadcast_to(c, ends.shape), ends], axis=1))
    if not shapely.is_prepared(geom):
        shapely.prepare(geom)
    seen[test] = ~shapely.intersects(geom, lines)
    return seen


def georeference(world_obstacles: shapely.Geometry | Sequence[shapely.Geometry], cam: CameraSpec,
                 pose: Pose | Sequence[float], uv: np.ndarray) -> np.ndarray:
    """World (x, y) where the ray through each pixel (N, 2) first meets an obstacle footprint; NaN if none.

    A beetle sits on the canopy face, so a detection is placed where the ray through its
    box centre enters a footprint (2D: the prisms are vertical). A ray meets nothing when
    no footprint lies within ``max_range_m`` along it, or before it reaches the ground
    (a descending ray that hits the ground first sees soil, not canopy); those rows are
    NaN for the caller to count. Pass the static footprints (rows, posts); the camera is
    assumed in free space (from inside a footprint the answer is the camera's own xy).
    """
    geom = _geometry("world_obstacles", world_obstacles)
    origin, dirs = pixel_rays(cam, pose, uv)
    out = np.full((len(dirs), 2), np.nan)
    if geom.is_empty or len(dirs) == 0:
        return out
    t_max = np.full(len(dirs), cam.max_range_m)
    down = dirs[:, 2] < 0
    t_max[down] = np.minimum(t_max[down], max(origin[2], 0.0) / -dirs[down, 2])
    reach = t_max * np.linalg.norm(dirs[:, :2], axis=1)  # horizontal length of the usable ray
    ok = np.flatnonzero(reach > 1e-9)
    if len(ok) == 0:
        return out
    ends = origin[:2] + dirs[ok, :2] * t_max[ok, None]
    lines = shapely.linestrings(np.stack([np.broadcast_to(origin[:2], ends.shape), ends], axis=1))
    parts = shapely.get_parts(geom)
    li, pi = STRtree(parts).query(lines, predicate="intersects")
    if len(li) == 0:
        return out
    hits = shapely.intersection(lines[li], parts[pi])
    xy, idx = shapely.get_coordinates(hits, return_index=True)
    if len(xy) == 0:
        return out
    ray = li[idx]  # index into ``ok`` of the ray each coordinate belongs to
    along = np.einsum("ij,ij->i", xy - origin[:2], dirs[ok[ray], :2])
    order = np.lexsort((along, ray))
    first = order[np.unique(ray[order], return_index=True)[1]]
    out[ok[ray[first]]] = xy[first]
    return out


def frame_times(t_start: float, t_end: float, fps: float) -> np.ndarray:
    """Frame instants t_start + k / fps in [t_start, t_end] (a fixed grid, no drift from summing)."""
    t0, t1, rate = _number("t_start", t_start), _number("t_end", t_end), _number("fps", fps)
    if t1 < t0:
        raise CameraError(f"t_end must be >= t_start, got {t_start!r} and {t_end!r}")
    if not 0 < rate <= MAX_FPS:
        raise CameraError(f"fps must be > 0 and <= {MAX_FPS:g}, got {fps!r}")
    n = math.floor((t1 - t0) * rate + 1e-9) + 1
    if n > MAX_FRAMES:
        raise CameraError(f"{n:,} frames from t_start to t_end at fps {rate:g}: more than "
                          f"vinescout.sensing.camera.MAX_FRAMES ({MAX_FRAMES:,})")
    return t0 + np.arange(n) / rate


def imaged_fraction(cam: CameraSpec, distance_m: float, speed_mps: float) -> float:
    """Share of a row's length one camera frames when flying past it at ``speed_mps``, ``distance_m`` away."""
    v = _number("speed_mps", speed_mps)
    if v < 0:
        raise CameraError(f"speed_mps must be >= 0, got {speed_mps!r}")
    width, _ = cam.extent_m(distance_m)
    return 1.0 if v == 0 else min(1.0, width * cam.fps / v)
