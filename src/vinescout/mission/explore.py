"""One sortie of the fleet: a drone flies its area in the closed loop, its cameras film
the canopy, every frame with a beetle in view (and a seeded sample of empty ones) goes
through the detector, and each detection is placed on the map.

This is the unit of work the mission runs in parallel (local processes or a Dask
cluster), so it takes and returns plain picklable data. Frames are made, not recorded:
for each frame instant the camera model decides which beetles are in view (in the
image, in range, on a canopy face turned to the camera, not hidden behind a row, post
or barrel) and how large they appear, and the synthetic generator draws exactly those
on a leaf background. The detector sees the frame; nothing else of the truth reaches
the detections. A detection's place is where the ray through its box centre meets the
canopy of the known rows.
"""

from __future__ import annotations

import base64
import dataclasses
import io
import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.spatial import cKDTree

from vinescout.detection.classes import CLASSES, PEST_CLASSES
from vinescout.errors import VinescoutError
from vinescout.mission.pests import Infestation
from vinescout.planning.coverage import CoveragePlan
from vinescout.sensing import camera as cam_model
from vinescout.sensing.camera import CameraSpec
from vinescout.sim.episode import run_episode
from vinescout.sim.pose_error import PoseError
from vinescout.sim.types import EndReason, EpisodeConfig, EpisodeResult
from vinescout.world.model import World

TRAJECTORY_HZ = 5.0
"""Rate the kept trajectories are downsampled to (the loop runs at 50 Hz)."""


@dataclass(frozen=True)
class DetectionSettings:
    """How frames reach the detector and what is kept of them. The defaults are the
    shipped ``demo-small`` model, made for small beetles (recall 0.89 on 16 px ones at
    score 0.3), at that score; the default cameras' lens is chosen for this pair by the
    camera study (``sensing.camera``)."""

    model: str = "demo-small"
    score: float = 0.3
    empty_frames: int = 20
    thumbnail_px: int = 160
    max_thumbnails: int = 200
    threads: int = 1

    def __post_init__(self) -> None:
        if not (isinstance(self.score, (int, float)) and math.isfinite(self.score) and 0 < self.score < 1):
            raise VinescoutError(f"detection score must be a number in (0, 1), got {self.score!r}")
        for name in ("empty_frames", "max_thumbnails", "thumbnail_px", "threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise VinescoutError(f"detection {name} must be a whole number >= 0, got {v!r}")


@dataclass(frozen=True, eq=False)
class SortieTask:
    """Everything one sortie needs. ``world`` is the area with its barrels (the truth the
    drone flies in); ``sight`` the obstacles around it that can hide a beetle; ``rows``
    the known canopy footprints detections are placed on; ``pests`` the beetles that
    the cameras could see from the area."""

    area: int
    sortie: int
    drone: int
    world: World
    plan: CoveragePlan
    first_waypoint: int
    planner: str
    backend: str
    seed: int
    episode: EpisodeConfig
    pests: Infestation
    sight: shapely.Geometry
    rows: shapely.Geometry
    rig: tuple[CameraSpec, ...]
    detection: DetectionSettings


@dataclass(frozen=True, eq=False)
class SortieResult:
    area: int
    sortie: int
    drone: int
    seed: int
    first_waypoint: int
    metrics: dict
    end_reason: str
    reached_t: np.ndarray
    waypoints: np.ndarray
    trajectory: np.ndarray
    events: list[dict]
    maps: list[dict]
    detections: list[dict]
    frames: dict
    thumbnails: dict[str, str] = field(default_factory=dict)
    timings_s: dict = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return self.end_reason == EndReason.COMPLETE.value


_DETECTORS: dict[tuple[str, int, float], object] = {}


def _detector(settings: DetectionSettings):
    """One loaded detector per process and model (loading costs more than a frame)."""
    from vinescout.detection.runtime import Detector

    key = (str(settings.model), settings.threads, settings.score)
    if key not in _DETECTORS:
        _DETECTORS[key] = Detector(settings.model, threads=settings.threads or None, score_thresh=settings.score)
    return _DETECTORS[key]


def sub_plan(plan: CoveragePlan, first: int) -> CoveragePlan:
    """The coverage flight from waypoint ``first`` on (a re-flight of what was left)."""
    if first == 0:
        return plan
    start = int(plan.waypoint_index[first])
    return dataclasses.replace(plan, waypoints=plan.waypoints[first:], path=plan.path[start:],
                               waypoint_index=plan.waypoint_index[first:] - start)


def poses_at(trajectory: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(N, 4) x, y, z, yaw interpolated at ``times`` from a (T, >=5) t, x, y, z, yaw trajectory."""
    t = trajectory[:, 0]
    yaw = np.unwrap(trajectory[:, 4])
    return np.column_stack([np.interp(times, t, trajectory[:, k]) for k in (1, 2, 3)] + [np.interp(times, t, yaw)])


def _visible(cam: CameraSpec, pose: np.ndarray, pests: Infestation, tree: cKDTree | None, sight) -> tuple:
    """Indices of beetles in view of ``cam`` at ``pose``, their pixel centres and lengths."""
    empty = (np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0))
    if tree is None:
        return empty
    near = tree.query_ball_point(pose[:2], cam.max_range_m)
    if not near:
        return empty
    idx = np.asarray(near, dtype=np.int64)
    pts = pests.beetle_xyz[idx]
    uv, depth, ok = cam_model.project(cam, tuple(pose), pts)
    if not ok.any():
        return empty
    facing = np.einsum("ij,ij->i", pests.beetle_normal[idx, :2], pose[None, :2] - pts[:, :2]) > 0
    ok &= facing
    if not ok.any():
        return empty
    sel = np.flatnonzero(ok)
    los = cam_model.line_of_sight(sight, pose[:2], pts[sel, :2])
    sel = sel[los]
    return idx[sel], uv[sel], cam_model.apparent_length_px(cam, depth[sel], pests.beetle_length_m[idx[sel]])


def _thumbnail(image, boxes: np.ndarray, scores: np.ndarray, labels: list[str], px: int) -> str:
    from PIL import ImageDraw

    img = image.copy()
    d = ImageDraw.Draw(img)
    for b, s, lab in zip(boxes, scores, labels):
        colour = (230, 40, 40) if lab in PEST_CLASSES else (250, 210, 40)
        d.rectangle([float(v) for v in b], outline=colour, width=2)
    img.thumbnail((px, px))
    buf = io.BytesIO()
    img.save(buf, format="JPEG", quality=80)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _match(boxes: np.ndarray, labels: list[str], truth: list[tuple[list[float], int]]) -> tuple[int, int]:
    """(true Popillia boxes in the frame, of them found by a Popillia detection), by the
    detectability benchmark's rule (``detection.evaluate.count_found``)."""
    from vinescout.detection.evaluate import count_found

    pest = [b for b, c in truth if CLASSES[c] in PEST_CLASSES]
    det = [b for b, lab in zip(boxes, labels) if lab in PEST_CLASSES]
    return len(pest), count_found(pest, det)


def _believed(pose: np.ndarray, episode: EpisodeConfig, rng: np.random.Generator,
              drift: np.ndarray | None = None) -> np.ndarray:
    """The pose the drone places a detection from: its estimate, as noisy as the one its
    planner gets (``pose_noise_xy``, ``pose_noise_yaw``), not the simulator's truth. A
    white error is drawn per frame from the frame's own seed, so a frame renders the same
    alone or in a run; a drifting one (``pose_noise_tau_s`` > 0) is the frame's row of
    ``drift``, the camera's error series over its frame times (``_drift``)."""
    if episode.pose_noise_xy == 0 and episode.pose_noise_yaw == 0:
        return pose
    if drift is None:
        drift = PoseError(episode.pose_noise_xy, episode.pose_noise_yaw, 0.0, rng).sample(0.0)
    dx, dy, dyaw = drift
    return pose + np.array([dx, dy, 0.0, dyaw])


def _drift(times: np.ndarray, episode: EpisodeConfig, rng: np.random.Generator) -> np.ndarray | None:
    """(frames, 3) pose errors at the frame times when the error drifts, else None: one
    process per camera, of the planner's spread and correlation time (not its very draws;
    a correlation time comes with a spread, ``EpisodeConfig`` refuses one without)."""
    if episode.pose_noise_tau_s == 0:
        return None
    source = PoseError(episode.pose_noise_xy, episode.pose_noise_yaw, episode.pose_noise_tau_s, rng)
    return np.array([source.sample(float(t)) for t in times]).reshape(-1, 3)


@dataclass(frozen=True, eq=False)
class Filmed:
    """What a rig's cameras gave along one flown trajectory: the detections (placed on
    the map), the frame thumbnails kept, the frame counts and where the time went."""

    detections: list[dict]
    thumbnails: dict[str, str]
    frames: dict
    timings_s: dict


def film(task: SortieTask, trajectory: np.ndarray, rig: tuple[CameraSpec, ...] | None = None,
         detection: DetectionSettings | None = None) -> Filmed:
    """Film ``trajectory`` (t, x, y, z, yaw, ... rows) with ``rig`` (default the task's),
    run the frames through the detector and place each detection. Separate from the
    flight so that one flight can be filmed with several rigs (``experiments.camera``)."""
    import time

    from vinescout.detection.synth import SceneObject, render_scene

    rig = task.rig if rig is None else cam_model.check_rig(rig)
    settings = task.detection if detection is None else detection
    det = _detector(settings)
    tree = cKDTree(task.pests.beetle_xyz[:, :2]) if len(task.pests) else None
    species = task.pests.beetle_species
    rng = np.random.default_rng([task.seed, task.area, task.sortie, 7])
    detections: list[dict] = []
    thumbs: dict[str, str] = {}
    stats = {"frames": 0, "frames_with_beetles": 0, "frames_empty_sampled": 0, "beetles_in_view": 0,
             "popillia_in_view": 0, "popillia_detected": 0, "detections": 0, "detections_unlocated": 0,
             "false_alarm_detections_on_empty": 0, "popillia_false_alarms_on_empty": 0, "thumbnails_dropped": 0}
    shapely.prepare(task.sight)
    shapely.prepare(task.rows)
    t1 = time.perf_counter()
    t_render = 0.0
    t_detect = 0.0
    for c, cam in enumerate(rig):
        times = cam_model.frame_times(0.0, float(trajectory[-1, 0]), cam.fps)
        poses = poses_at(trajectory, times)
        # six words: never the stream of a frame's own seed (five)
        drift = _drift(times, task.episode, np.random.default_rng([task.seed, task.area, task.sortie, c, 1, 11]))
        stats["frames"] += len(times)
        seen: list[tuple[int, tuple]] = []
        empty: list[int] = []
        for k, pose in enumerate(poses):
            vis = _visible(cam, pose, task.pests, tree, task.sight)
            if len(vis[0]):
                seen.append((k, vis))
            else:
                empty.append(k)
        # the empty-frame sample is shared out over the cameras, the first ones taking the remainder
        share, extra = divmod(settings.empty_frames, len(rig))
        n_empty = min(share + (c < extra), len(empty))
        sample = rng.choice(np.asarray(empty, dtype=np.int64), size=n_empty, replace=False).tolist() if n_empty else []
        jobs = sorted(seen + [(k, None) for k in sample], key=lambda j: j[0])
        stats["frames_with_beetles"] += len(seen)
        stats["frames_empty_sampled"] += len(sample)
        for k, vis in jobs:
            frame_rng = np.random.default_rng([task.seed, task.area, task.sortie, c, k])
            objects = []
            if vis is not None:
                idx, uv, length = vis
                objects = [SceneObject(species[i], float(u), float(v), float(L), float(task.pests.beetle_angle_deg[i]))
                           for i, (u, v), L in zip(idx, uv, length)]
                stats["beetles_in_view"] += len(objects)
            r0 = time.perf_counter()
            image, truth = render_scene(frame_rng, objects, cam.width_px, cam.height_px)
            r1 = time.perf_counter()
            found = det.detect(image)
            t_render += r1 - r0
            t_detect += time.perf_counter() - r1
            labels = [found.classes[int(i)] for i in found.labels]
            n_pest, n_hit = _match(found.boxes, labels, truth)
            stats["popillia_in_view"] += n_pest
            stats["popillia_detected"] += n_hit
            if vis is None:
                stats["false_alarm_detections_on_empty"] += len(labels)
                stats["popillia_false_alarms_on_empty"] += sum(lab in PEST_CLASSES for lab in labels)
            if not len(labels):
                continue
            pose = _believed(poses[k], task.episode, frame_rng, None if drift is None else drift[k])
            centres = np.column_stack([(found.boxes[:, 0] + found.boxes[:, 2]) / 2,
                                       (found.boxes[:, 1] + found.boxes[:, 3]) / 2])
            xy = cam_model.georeference(task.rows, cam, tuple(pose), centres)
            frame_id = f"a{task.area}s{task.sortie}c{c}f{k}"
            if len(thumbs) < settings.max_thumbnails:
                thumbs[frame_id] = _thumbnail(image, found.boxes, found.scores, labels, settings.thumbnail_px)
            else:
                stats["thumbnails_dropped"] += 1
            for j, lab in enumerate(labels):
                located = bool(np.isfinite(xy[j]).all())
                stats["detections"] += 1
                stats["detections_unlocated"] += not located
                detections.append({
                    "area": task.area, "sortie": task.sortie, "drone": task.drone, "camera": cam.name,
                    "frame": frame_id, "t": round(float(times[k]), 3), "label": lab,
                    "score": round(float(found.scores[j]), 4),
                    "box": [round(float(v), 1) for v in found.boxes[j]],
                    "x": round(float(xy[j, 0]), 3) if located else None,
                    "y": round(float(xy[j, 1]), 3) if located else None,
                    "pose": [round(float(v), 3) for v in pose], "empty_frame": vis is None,
                })
    t_all = time.perf_counter() - t1
    return Filmed(detections, thumbs, stats, {"frames": round(t_all - t_render - t_detect, 3),
                                              "render": round(t_render, 3), "detect": round(t_detect, 3)})


def fly(task: SortieTask) -> EpisodeResult:
    """The closed-loop flight of ``task``'s sortie: its area's plan from ``first_waypoint``."""
    return run_episode(task.world, sub_plan(task.plan, task.first_waypoint), task.planner, backend=task.backend,
                       seed=task.seed, config=task.episode)


def fly_sortie(task: SortieTask) -> SortieResult:
    """Fly, film, detect, locate: one sortie from its task."""
    import time

    t0 = time.perf_counter()
    ep = fly(task)
    t_fly = time.perf_counter() - t0
    traj = ep.trajectory
    shot = film(task, traj)
    step = max(1, int(round(1.0 / (task.episode.dt * TRAJECTORY_HZ))))
    keep = np.unique(np.r_[np.arange(0, len(traj), step), len(traj) - 1])
    maps = [{"t": round(float(t), 3), "classes": np.asarray(m.classes, dtype=np.uint8),
             "pose": [round(float(v), 4) for v in (m.pose.x, m.pose.y, m.pose.yaw)],
             "route": np.asarray(r)[:, :2].round(3)} for t, m, r in ep.maps]
    return SortieResult(
        area=task.area, sortie=task.sortie, drone=task.drone, seed=task.seed, first_waypoint=task.first_waypoint,
        metrics=ep.metrics(), end_reason=ep.end_reason.value, reached_t=ep.reached_t, waypoints=ep.waypoints,
        trajectory=traj[keep, :5], events=[e.to_dict() for e in ep.events if e.kind != "waypoint"], maps=maps,
        detections=shot.detections, frames=shot.frames, thumbnails=shot.thumbnails,
        timings_s={"flight": round(t_fly, 3), **shot.timings_s},
    )
