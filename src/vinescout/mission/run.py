"""The whole system, from field to tractor route: the paper's complete mission.

Stages, each a plain function of the previous one's data:

1. **field** - the built-in 200 x 200 m vineyard of 5 x 5 blocks (or the user's field),
   split into areas of one battery each (``mission.areas``), barrels placed per area off
   its waypoints, pests and look-alikes drawn on the vines (``mission.pests``);
2. **fleet** - areas assigned to the drones as a min-max problem (``mission.fleet``);
3. **flights** - every sortie flown in the closed loop with its cameras and the detector
   (``mission.explore``), in parallel; a sortie that crashes, is blocked or runs out of
   battery leaves its remaining waypoints to a re-flight by another sortie, and what is
   still unexplored after the re-flights is listed, never dropped;
4. **hotspots** - Popillia detections merged into a hotspot map, scored against the truth
   (found within 2 m; false when no truth lies within 2 m), per area and in total;
5. **tractor** - the shortest closed route from the entrance through the reported
   hotspots on the row graph, its hours at 0.2 m/s, and the full pass it replaces.

``run_mission`` returns a ``MissionResult``; ``mission.output`` writes its folder.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import shapely

from vinescout.detection.classes import PEST_CLASSES
from vinescout.errors import VinescoutError
from vinescout.mission.areas import Area, area_of_points, split_areas
from vinescout.mission.explore import DetectionSettings, SortieResult, SortieTask, fly_sortie
from vinescout.mission.fleet import MAX_DRONES, FleetPlan, Sortie, assign_sorties
from vinescout.mission.hotspots import HotspotMap, lookalike_votes, merge_detections, score_hotspots
from vinescout.mission.pests import Infestation, PestSpec, infestation_from_world
from vinescout.planning.coverage import CoverageSpec
from vinescout.sensing.camera import DEFAULT_RIG, CameraSpec
from vinescout.sim.types import EpisodeConfig
from vinescout.world.barrels import barrel_count, place_barrels
from vinescout.world.model import World

STAGES = ("field", "fleet", "flights", "hotspots", "tractor")


class MissionError(VinescoutError):
    """A mission setting or field that cannot be run."""


@dataclass(frozen=True)
class TractorSettings:
    """The tractor stage's settings (``planning.tractor.plan_tractor``), checked here so
    that a bad value is refused before the flights, not after them."""

    speed: float = 0.2
    treatment_s: float = 0.0
    tractors: int = 1
    capacity: int | None = None
    entrance: str = "sw"
    time_limit_s: float = 2.0

    def __post_init__(self) -> None:
        from vinescout.planning import tractor as t

        problems = []
        v = self.time_limit_s
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            problems.append(f"time_limit_s must be a positive number of seconds, got {v!r}")
        # the planner's own checks, all of them at once
        for check, value in ((t.check_speed, self.speed), (t.check_treatment_s, self.treatment_s),
                             (t.check_tractors, self.tractors), (t.check_capacity, self.capacity)):
            try:
                check(value)
            except VinescoutError as exc:
                problems.append(str(exc))
        if self.entrance not in t.CORNERS:
            problems.append(f"entrance must be one of {', '.join(t.CORNERS)}, got {self.entrance!r}")
        if problems:
            raise MissionError("tractor: " + "; ".join(problems))


@dataclass(frozen=True)
class MissionConfig:
    """Everything that determines a mission (written beside its results).

    ``planner`` defaults to WM, the paper's W with a world memory and recovery: on the
    default field at 2 % barrels W alone crashes in nearly every area (README, "The
    whole mission"). ``drones`` None: one drone per area (the paper's setting). ``reflights``: rounds of
    re-flights for sorties that ended early. ``min_detections``: Popillia detections a merged
    hotspot needs to be reported. ``species_vote``: the share of the beetle detections at
    a hotspot (Popillia and look-alikes within ``merge_radius_m``) that must be Popillia
    (0.5: at least as many as the look-alikes; 0: no vote).
    """

    seed: int = 0
    layout: str = "blocks"
    barrel_percent: float | None = None
    drones: int | None = None
    planner: str = "WM"
    backend: str = "kinematic"
    coverage: CoverageSpec = field(default_factory=CoverageSpec)
    episode: EpisodeConfig = field(default_factory=lambda: EpisodeConfig(record_replan_maps=True))
    pests: PestSpec = field(default_factory=PestSpec)
    rig: tuple[CameraSpec, ...] = DEFAULT_RIG
    detection: DetectionSettings = field(default_factory=DetectionSettings)
    merge_radius_m: float = 1.0
    match_radius_m: float = 2.0
    min_detections: int = 1
    species_vote: float = 0.5
    reflights: int = 1
    swap_s: float = 60.0
    tractor: TractorSettings = field(default_factory=TractorSettings)

    def __post_init__(self) -> None:
        problems = []
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            problems.append(f"seed must be a whole number >= 0, got {self.seed!r}")
        if self.drones is not None and (isinstance(self.drones, bool) or not isinstance(self.drones, int)
                                        or not 1 <= self.drones <= MAX_DRONES):
            problems.append(f"drones must be a whole number from 1 to {MAX_DRONES} (vinescout.mission.fleet."
                            f"MAX_DRONES; beyond one drone per area, drones stay idle), got {self.drones!r}")
        for name in ("barrel_percent", "merge_radius_m", "match_radius_m", "swap_s"):
            v = getattr(self, name)
            if name == "barrel_percent" and v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                problems.append(f"{name} must be a finite number >= 0, got {v!r}")
        v = self.species_vote
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not 0 <= v <= 1:
            problems.append(f"species_vote must be a share from 0 to 1, got {v!r}")
        if not problems and self.barrel_percent is not None and not 0 <= self.barrel_percent <= 50:
            problems.append(f"barrel_percent must be from 0 to 50 %, got {self.barrel_percent}")
        for name in ("merge_radius_m", "match_radius_m"):
            if not problems and getattr(self, name) <= 0:
                problems.append(f"{name} must be > 0 m")
        for name, least in (("min_detections", 1), ("reflights", 0)):  # a hotspot is made of detections
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < least:
                problems.append(f"{name} must be a whole number >= {least}, got {v!r}")
        if not self.rig:
            problems.append("rig must hold at least one camera")
        if problems:
            raise MissionError("mission: " + "; ".join(problems))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True, eq=False)
class MissionResult:
    config: MissionConfig
    world: World
    areas: tuple[Area, ...]
    pests: Infestation
    fleet: FleetPlan
    sorties: tuple[SortieResult, ...]
    reached: tuple[np.ndarray, ...]
    hotspots: HotspotMap
    reported_xy: np.ndarray
    tractor: object
    report: dict
    reported: np.ndarray
    """Per hotspot of ``hotspots``: whether it is reported (``reported_xy`` are those)."""
    lookalike_votes: np.ndarray
    """Per hotspot of ``hotspots``: the look-alike detections that voted at it."""
    warnings: tuple[str, ...] = ()


def build_field(config: MissionConfig, world: World | None = None) -> tuple[World, list[Area], Infestation]:
    """Stage 1: the static field, its areas, the barrels (per area) and the pests."""
    from vinescout.world.vineyard import generate_blocks

    static = generate_blocks(config.layout) if world is None else world.with_barrels(())
    pct = config.barrel_percent if config.barrel_percent is not None else (2.0 if world is None else 0.0)
    if not static.rows:
        raise MissionError(f"field {static.name!r} has no vine rows: draw the rows, or give the field outline only "
                           "and let vinescout plant it (vinescout.world.vineyard_in_field)")
    areas = split_areas(static, config.coverage)
    seeds = np.random.SeedSequence(config.seed).spawn(len(areas) + 1)
    if world is not None and world.barrels and pct == 0:
        placed_world = world  # the field's own barrels
        barrels_of = area_of_points(areas, np.array([(b.x, b.y) for b in world.barrels]))
        areas = [replace(a, world=a.world.with_barrels(tuple(b for b, k in zip(world.barrels, barrels_of)
                                                             if k == a.index))) for a in areas]
    else:
        placed: list = []
        new_areas = []
        for a, ss in zip(areas, seeds[:-1]):
            if barrel_count(a.world, pct) > 0:
                full = place_barrels(a.world, pct, a.plan.waypoints[:, :2],
                                     np.random.default_rng(ss))
                a = replace(a, world=full)
                placed += list(full.barrels)
            new_areas.append(a)
        areas = new_areas
        placed_world = static.with_barrels(tuple(placed))
    pests = infestation_from_world(static, config.pests, np.random.default_rng(seeds[-1]))
    return placed_world, areas, pests


def _fleet(config: MissionConfig, areas: list[Area]) -> FleetPlan:
    """Stage 2: one sortie per area, assigned to the drones (min-max makespan)."""
    drones = config.drones or len(areas)
    sorties = [Sortie(a.index, 0, 1, float(a.plan.flight_time), 0.0) for a in areas]
    return assign_sorties(sorties, drones, swap_s=config.swap_s, seed=config.seed)


def area_views(world: World, areas: list[Area], pests: Infestation, rig: tuple[CameraSpec, ...]) -> dict[int, tuple]:
    """Per area what the cameras of its drone can meet: obstacles that hide beetles, the
    known canopy detections are placed on, and the beetles, all within the rig's reach."""
    reach = max(c.max_range_m for c in rig)
    obstacles = np.array(world.obstacles(), dtype=object)  # rows first, then posts and barrels
    tree = shapely.STRtree(obstacles)
    return {a.index: _area_view(obstacles, len(world.rows), tree, a, pests, reach) for a in areas}


def _area_view(obstacles: np.ndarray, n_rows: int, tree: shapely.STRtree, area: Area, pests: Infestation,
               reach: float) -> tuple:
    x0, y0, x1, y1 = area.rect
    window = shapely.box(x0 - reach, y0 - reach, x1 + reach, y1 + reach)
    near = np.sort(tree.query(window, predicate="intersects"))
    sight = shapely.union_all(obstacles[near])
    rows = shapely.union_all(obstacles[near[near < n_rows]])
    b = pests.beetle_xyz
    inside = (b[:, 0] >= x0 - reach) & (b[:, 0] <= x1 + reach) & (b[:, 1] >= y0 - reach) & (b[:, 1] <= y1 + reach)
    plants = np.unique(pests.beetle_plant[inside])
    return sight, rows, pests.subset(plants)


def sortie_task(config: MissionConfig, views: dict[int, tuple], area: Area, sortie: int, first: int,
                drone: int) -> SortieTask:
    """Sortie ``sortie`` of ``area`` from its waypoint ``first``, flown by ``drone``; its seed
    depends on the mission seed, the area and the sortie only."""
    sight, rows, sub = views[area.index]
    seed = int(np.random.SeedSequence([config.seed, area.index, sortie]).generate_state(1)[0])
    return SortieTask(area.index, sortie, drone, area.world, area.plan, first, config.planner, config.backend,
                      seed, config.episode, sub, sight, rows, config.rig, config.detection)


def hotspot_map(config: MissionConfig, detections: list[dict]) -> tuple[HotspotMap, np.ndarray, np.ndarray]:
    """Stage 4: the placed Popillia detections merged into hotspots (each such detection
    gets its ``hotspot`` index); per hotspot the look-alike detections that vote against
    it; and which hotspots are reported: ``min_detections`` Popillia detections and at
    least a ``species_vote`` share of the beetle detections there."""
    placed = [d for d in detections if d["x"] is not None]
    pest_dets = [d for d in placed if d["label"] in PEST_CLASSES]
    xy = np.array([(d["x"], d["y"]) for d in pest_dets], dtype=float).reshape(-1, 2)
    scores = np.array([d["score"] for d in pest_dets], dtype=float)
    hmap = merge_detections(xy, scores, radius=config.merge_radius_m)
    for d, m in zip(pest_dets, hmap.members):
        d["hotspot"] = int(m)
    other = np.array([(d["x"], d["y"]) for d in placed if d["label"] not in PEST_CLASSES], dtype=float).reshape(-1, 2)
    votes = lookalike_votes(hmap, xy, other, radius=config.merge_radius_m)
    keep = (hmap.detections >= config.min_detections) \
        & (hmap.detections >= config.species_vote * (hmap.detections + votes) - 1e-9)
    return hmap, keep, votes


def hotspot_counts(config: MissionConfig, hmap: HotspotMap, keep: np.ndarray, votes: np.ndarray) -> dict:
    """What became of the merged hotspots that are not reported: too few Popillia
    detections, or outvoted by look-alikes (each hotspot counted once, the first reason)."""
    thin = hmap.detections < config.min_detections
    return {"hotspots_below_min_detections": int(thin.sum()), "hotspots_outvoted": int((~thin & ~keep).sum()),
            "lookalike_detections_at_hotspots": int(votes.sum())}


def _remaining(result: SortieResult) -> int | None:
    """Area waypoint index a re-flight starts from, None when the sortie left nothing."""
    if result.complete:
        return None
    got = np.flatnonzero(np.isfinite(result.reached_t))
    nxt = (int(got.max()) + 1) if len(got) else 0
    if nxt >= len(result.reached_t):
        return None
    return result.first_waypoint + nxt


def run_mission(config: MissionConfig = MissionConfig(), world: World | None = None, *,
                scheduler: str | None = None, workers: int | None = None,
                progress: bool = False, log: Callable[[str], None] | None = None) -> MissionResult:
    """Run the mission (see the module docstring) and build its report."""
    from vinescout.parallel import executor
    from vinescout.planning.tractor import UnreachableHotspotWarning, plan_tractor, row_graph

    say = log or (lambda s: None)
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    notes: list[str] = []
    check_model(config.detection.model)  # before any flight, not in the first worker minutes later

    t0 = time.perf_counter()
    full, areas, pests = build_field(config, world)
    for a in areas:
        notes += [f"area {a.index}: {n}" for n in a.notes]
    outside = len(full.barrels) - sum(len(a.world.barrels) for a in areas)
    if outside:
        notes.append(f"{outside} of the field's {len(full.barrels)} barrels lie outside every area (in the alleys or "
                     "headland margins): no drone's flight meets them")
    timings["field"] = time.perf_counter() - t0
    say(f"field: {full.name}, {full.width:.0f} x {full.height:.0f} m, {len(full.rows)} rows, {len(areas)} areas, "
        f"{len(full.barrels)} barrels, {int(pests.is_hotspot.sum())} infested plants, "
        f"{int((~pests.is_hotspot).sum())} look-alike plants")

    t0 = time.perf_counter()
    fleet = _fleet(config, areas)
    drones = fleet.drones
    if drones > len(areas):
        notes.append(f"{drones - len(areas)} of {drones} drones stay idle: the field has only {len(areas)} "
                     f"area{'s' if len(areas) != 1 else ''}")
    timings["fleet"] = time.perf_counter() - t0

    views = area_views(full, areas, pests, config.rig)
    drone_of_area = {s.area: d for s, d in zip(fleet.sorties, fleet.drone_of)}

    def task(area: Area, sortie: int, first: int, drone: int) -> SortieTask:
        return sortie_task(config, views, area, sortie, first, drone)

    t0 = time.perf_counter()
    results: list[SortieResult] = []
    submit, as_completed, close = executor(scheduler, workers)
    try:
        wave = [task(a, 0, 0, drone_of_area[a.index]) for a in areas]
        for round_ in range(config.reflights + 1):
            if not wave:
                break
            label = "flights" if round_ == 0 else f"re-flights {round_}"
            got = _run_wave(wave, submit, as_completed, progress, label)
            results += got
            say(f"{label}: {len(got)} sorties, {sum(r.end_reason == 'collision' for r in got)} collisions, "
                f"{sum(not r.complete for r in got)} ended early")
            if round_ == config.reflights:
                break
            # each unfinished area goes to the drone that lands first (another sortie)
            busy = _drone_busy(fleet, results, config.swap_s)
            wave = []
            for r in sorted(got, key=lambda r: r.area):
                first = _remaining(r)
                if first is None:
                    continue
                d = int(np.argmin(busy))
                busy[d] += areas[r.area].plan.flight_time + config.swap_s
                wave.append(task(areas[r.area], r.sortie + 1, first, d))
    finally:
        close()
    timings["flights"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    reached = _reached_per_area(areas, results)
    hmap, keep, votes = hotspot_map(config, [d for r in results for d in r.detections])
    reported = hmap.xy[keep]
    total = score_hotspots(pests.hotspots_xy, reported, match_radius=config.match_radius_m)
    timings["hotspots"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    graph = row_graph(full)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnreachableHotspotWarning)
        tr = config.tractor
        tplan = plan_tractor(graph, reported, entrance=tr.entrance, speed=tr.speed, treatment_s=tr.treatment_s,
                             tractors=tr.tractors, capacity=tr.capacity, time_limit_s=tr.time_limit_s,
                             unreachable="skip")
    notes += [f"tractor: {w.message}" for w in caught if issubclass(w.category, UnreachableHotspotWarning)]
    timings["tractor"] = time.perf_counter() - t0
    notes += _exploration_notes(reached, results)

    report = _report(config, full, areas, pests, fleet, results, reached, hmap, keep, votes, reported, total, tplan,
                     notes, timings, time.perf_counter() - t_start)
    return MissionResult(config, full, tuple(areas), pests, fleet, tuple(results), tuple(reached), hmap, reported,
                         tplan, report, reported=keep, lookalike_votes=votes, warnings=tuple(notes))


def _run_wave(tasks: list[SortieTask], submit, as_completed, progress: bool, label: str) -> list[SortieResult]:
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), unit="sortie", desc=label, smoothing=0.1)
    try:
        futures = [submit(fly_sortie, t) for t in tasks]
        out = []
        for fut in as_completed(futures):
            try:
                out.append(fut.result())
            except MissionError:
                raise
            except Exception as exc:  # a worker that died or raised: say which sortie
                from concurrent.futures.process import BrokenProcessPool

                if isinstance(exc, BrokenProcessPool):
                    raise MissionError("a worker process died (killed, or out of memory) during the flights; "
                                       "run again with fewer --workers") from None
                raise
            if bar is not None:
                bar.update(1)
        return sorted(out, key=lambda r: (r.area, r.sortie))
    finally:
        if bar is not None:
            bar.close()


def _drone_loads(fleet: FleetPlan, results: list[SortieResult]) -> tuple[np.ndarray, np.ndarray]:
    """Per drone: seconds flown so far and sorties flown."""
    busy = np.zeros(fleet.drones)
    count = np.zeros(fleet.drones, dtype=int)
    for r in results:
        busy[r.drone] += float(r.metrics.get("flight_time_s", 0.0))
        count[r.drone] += 1
    return busy, count


def _drone_busy(fleet: FleetPlan, results: list[SortieResult], swap_s: float) -> np.ndarray:
    """When each drone is free again: its flights and a battery swap after each."""
    busy, count = _drone_loads(fleet, results)
    return busy + swap_s * count


def _flown_makespan(fleet: FleetPlan, results: list[SortieResult]) -> float:
    """Time until the last drone lands: its flown sorties plus a battery swap between two."""
    busy, count = _drone_loads(fleet, results)
    return float(np.max(busy + fleet.swap_s * np.maximum(count - 1, 0), initial=0.0))


EXPLORED_WARN_PCT = 90.0
"""Below this share of waypoints explored, the mission warns that its hotspot map, and so
the tractor's hours saved, hold for the explored part of the field only."""


def _explored(reached: list[np.ndarray]) -> tuple[int, int]:
    """(waypoints, waypoints reached) over all areas."""
    return sum(len(g) for g in reached), sum(int(g.sum()) for g in reached)


def _exploration_notes(reached: list[np.ndarray], results: list[SortieResult]) -> list[str]:
    """A warning when much of the field went unexplored: the tractor skips every place the
    drones never saw, so 'hours saved' would otherwise read as a result for the whole field."""
    n_wp, n_got = _explored(reached)
    if not n_wp or 100.0 * n_got / n_wp >= EXPLORED_WARN_PCT:
        return []
    crashes = sum(r.end_reason == "collision" for r in results)
    return [f"only {100.0 * n_got / n_wp:.1f} % of the waypoints were explored ({n_wp - n_got} of {n_wp} not; "
            f"{crashes} collisions in {len(results)} sorties): hotspots in the unexplored part cannot be found, so "
            "the tractor's route and the hours saved hold for the explored part of the field only"]


def _reached_per_area(areas: list[Area], results: list[SortieResult]) -> list[np.ndarray]:
    """Per area, for each waypoint: reached by any of its sorties."""
    out = [np.zeros(len(a.plan.waypoints), dtype=bool) for a in areas]
    for r in results:
        got = np.isfinite(r.reached_t)
        out[r.area][r.first_waypoint:r.first_waypoint + len(got)] |= got
    return out


def _camera_summary(config: MissionConfig, world: World, n_frames: int) -> dict:
    """What the rig can see at all: each camera's patch on the canopy face across the
    aisle, the height band it covers, the share of the row length it frames at cruise
    speed, and the frames' summed patch area over the canopy faces of the field (an
    upper bound on the share of the canopy imaged: overlaps are not removed)."""
    from vinescout.sensing.camera import imaged_fraction

    canopy = float(np.mean([r.canopy_width for r in world.rows])) if world.rows else 0.0
    d = max((world.row_spacing - canopy) / 2.0, 1e-3)
    heights = [r.height for r in world.rows] or [1.8]
    face_area = 2.0 * sum(r.centerline.length * r.height for r in world.rows)
    cams = []
    patch = 0.0
    for cam in config.rig:
        w, h = cam.extent_m(d)
        mid = config.coverage.altitude + d * math.tan(math.radians(cam.pitch_deg))
        cams.append({"name": cam.name, "patch_cm": [round(100 * w, 1), round(100 * h, 1)],
                     "band_m": [round(mid - h / 2, 3), round(mid + h / 2, 3)],
                     "row_length_framed_pct": round(100 * imaged_fraction(cam, d, config.episode.cruise_speed), 1)})
        patch = max(patch, w * h)
    return {"canopy_distance_m": round(d, 3), "canopy_height_m": round(float(np.mean(heights)), 3), "cameras": cams,
            "canopy_imaged_pct_at_most": round(100 * n_frames * patch / face_area, 2) if face_area else None}


def check_model(model: str) -> None:
    """The detector's file exists and is a vinescout model (ModelError naming it otherwise)."""
    from vinescout.detection.model_format import load_proto, read_spec
    from vinescout.detection.runtime import resolve_model

    path = resolve_model(model)
    read_spec(load_proto(path), path)


def _false_hotspots_all_frames(frames: dict, frames_without: int, total, min_detections: int) -> dict:
    """False hotspots and precision had the detector seen every frame, not a sample.

    Only the frames that hold a beetle, plus a sample of the empty ones, go through the
    detector (all ~10^5 would take an hour of CPU). A false Popillia detection on an empty
    frame lies metres from any other, so with ``min_detections`` = 1 each makes a hotspot
    of its own: the sample's rate times the frames without a beetle is the expected number
    of such hotspots on a real flight, where every frame is seen. The sampled ones stand in
    the hotspot map already; they are replaced by that expectation. With ``min_detections``
    > 1 isolated false detections make no hotspot, and nothing is extrapolated (None).
    """
    from scipy.stats import beta

    sampled = frames.get("frames_empty_sampled", 0)
    if not sampled or min_detections > 1:
        return {"false_hotspots_expected_all_frames": None, "false_hotspots_expected_all_frames_ci95": None,
                "precision_expected_all_frames": None}
    fa = frames.get("popillia_false_alarms_on_empty", 0)
    expected = fa / sampled * frames_without
    # exact (Clopper-Pearson) 95 % interval of the per-frame rate: a sample of a few hundred
    # frames with 0 or 1 false alarm bounds it only loosely, and the interval says how loosely
    lo = float(beta.ppf(0.025, fa, sampled - fa + 1)) if fa > 0 else 0.0
    hi = float(beta.ppf(0.975, fa + 1, sampled - fa)) if fa < sampled else 1.0
    true_reported = total.reported - total.false
    false_all = max(total.false - fa, 0) + expected
    precision = true_reported / (true_reported + false_all) if true_reported + false_all > 0 else 1.0
    return {"false_hotspots_expected_all_frames": round(expected, 1),
            "false_hotspots_expected_all_frames_ci95": [round(lo * frames_without, 1), round(hi * frames_without, 1)],
            "precision_expected_all_frames": round(precision, 4)}


def _ranges(idx: np.ndarray) -> list[list[int]]:
    """Consecutive runs of indices as [first, last] pairs."""
    if len(idx) == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.r_[idx[0], idx[breaks + 1]]
    ends = np.r_[idx[breaks], idx[-1]]
    return [[int(a), int(b)] for a, b in zip(starts, ends)]


def _report(config, full, areas, pests, fleet, results, reached, hmap, keep, votes, reported, total, tplan, notes,
            timings, wall) -> dict:
    truth = pests.hotspots_xy
    t_area = area_of_points(areas, truth)
    r_area = area_of_points(areas, reported)
    per_area = []
    for a in areas:
        mine = [r for r in results if r.area == a.index]
        got = reached[a.index]
        s = score_hotspots(truth[t_area == a.index], reported, match_radius=config.match_radius_m)
        f = score_hotspots(truth, reported[r_area == a.index], match_radius=config.match_radius_m)
        missed = np.flatnonzero(~got)
        per_area.append({
            "area": a.index, "name": a.name, "bounds": [round(v, 3) for v in a.rect], "rows": len(a.rows),
            "barrels": len(a.world.barrels), "waypoints": int(len(got)), "waypoints_reached": int(got.sum()),
            "sorties": [{"sortie": r.sortie, "drone": r.drone, "first_waypoint": r.first_waypoint,
                         "end": r.end_reason, "flight_time_s": r.metrics.get("flight_time_s"),
                         "waypoints_reached": r.metrics.get("waypoints_reached"), "replans": r.metrics.get("replans"),
                         "frames": r.frames, "timings_s": r.timings_s} for r in mine],
            "unexplored_waypoints": _ranges(missed),
            "unexplored_xy": [[round(float(v), 2) for v in a.plan.waypoints[i, :2]] for i in missed[:50]],
            "hotspots_true": s.true, "hotspots_found": s.found, "hotspots_reported": f.reported,
            "hotspots_false": f.false, "recall": round(s.recall, 4), "precision": round(f.precision, 4),
            "coverage": a.plan.summary(), "notes": list(a.notes),
        })
    frames = {}
    for r in results:
        for k, v in r.frames.items():
            frames[k] = frames.get(k, 0) + v
    empty = frames.get("frames_empty_sampled", 0)
    fa_rate = frames.get("false_alarm_detections_on_empty", 0) / empty if empty else None
    frames_without = frames.get("frames", 0) - frames.get("frames_with_beetles", 0)
    fa_all = _false_hotspots_all_frames(frames, frames_without, total, config.min_detections)
    n_wp, n_got = _explored(reached)
    ts = tplan.summary()
    tractor_h = ts["tractor_hours"]
    full_h = ts["full_coverage_hours"]
    flights_s = [r.metrics.get("flight_time_s", 0.0) for r in results]
    return {
        "areas": len(areas),
        "drones": fleet.drones,
        "sorties": len(results),
        "waypoints_total": n_wp,
        "waypoints_reached": n_got,
        "waypoints_reached_pct": round(100.0 * n_got / n_wp, 2) if n_wp else 100.0,
        "collisions": sum(r.end_reason == "collision" for r in results),
        "sorties_ended_early": {k: sum(r.end_reason == k for r in results)
                                for k in sorted({r.end_reason for r in results}) if k != "complete"},
        "unexplored_waypoints": n_wp - n_got,
        "barrels": len(full.barrels),
        "barrels_outside_areas": len(full.barrels) - sum(len(a.world.barrels) for a in areas),
        "hotspots_true": total.true,
        "hotspots_reported": total.reported,
        "hotspots_found": total.found,
        "hotspots_false": total.false,
        "recall": round(total.recall, 4),
        "precision": round(total.precision, 4),
        "lookalike_plants": int((~pests.is_hotspot).sum()),
        "beetles": len(pests),
        "detections": len([d for r in results for d in r.detections]),
        "popillia_detections": int(hmap.members.size),
        **hotspot_counts(config, hmap, keep, votes),
        "frames": frames,
        "false_alarms_per_empty_frame": None if fa_rate is None else round(fa_rate, 5),
        "false_alarms_expected_on_all_empty_frames": None if fa_rate is None else round(fa_rate * frames_without, 1),
        **fa_all,
        "camera": _camera_summary(config, full, frames.get("frames", 0)),
        "tractor_distance_m": round(float(sum(tplan.lengths_m)), 1),
        "tractor_hours": tractor_h,
        "full_coverage_hours": full_h,
        "hours_saved": round(full_h - tractor_h, 4),
        "tractor": ts,
        "fleet": {"planned_makespan_s": round(fleet.makespan_s, 1), "lower_bound_s": round(fleet.lower_bound_s, 1),
                  "optimal": fleet.optimal, "swap_s": fleet.swap_s,
                  "makespan_s": round(_flown_makespan(fleet, results), 1),
                  "longest_flight_s": round(max(flights_s, default=0.0), 1)},
        "per_area": per_area,
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
        "wall_time_s": round(wall, 2),
        "warnings": notes,
    }


def prepare_mission(config: MissionConfig, path: str | None, origin: str | None = None
                    ) -> tuple[MissionConfig, World, list[str]]:
    """The config with its field-dependent defaults settled, the field (``prepare_world``)
    and notes: ``barrel_percent`` None becomes 2 % on the built-in field and 0 on a field
    file, which keeps its own barrels."""
    world, notes = prepare_world(path, origin, config.layout)
    if config.barrel_percent is None:
        config = replace(config, barrel_percent=2.0 if path is None else 0.0)
    return config, world, notes


def prepare_world(path: str | None, origin: str | None = None, layout: str = "blocks") -> tuple[World, list[str]]:
    """The mission's field: the GeoJSON at ``path`` (local metres, or WGS84 projected to
    metres about ``origin`` or its centroid) or the built-in ``layout``; a field given
    as an outline only is planted with rows along its longest side (said in the notes)."""
    from vinescout.world.geo import parse_origin
    from vinescout.world.geojson import read_geojson
    from vinescout.world.vineyard import generate_blocks

    frame = parse_origin(origin) if origin is not None else None
    notes: list[str] = []
    if path is None:
        world = generate_blocks(layout)
        if frame is not None:
            world = replace(world, meta={**world.meta, "geo": frame.to_dict()})
        return world, notes
    world = read_geojson(path, origin=frame)
    if not world.rows:
        world, note = plant_rows(world)
        notes.append(f"{path}: {note}")
    return world, notes


def plant_rows(world: World) -> tuple[World, str]:
    """``world``'s outline filled with rows (default spacing and canopy) along the longest
    side of its minimum rotated rectangle, as a vineyard is usually planted."""
    from vinescout.world.vineyard import VineyardSpec, vineyard_in_field

    rect = np.asarray(world.boundary.minimum_rotated_rectangle.exterior.coords)[:4]
    sides = np.diff(np.vstack([rect, rect[:1]]), axis=0)
    longest = sides[int(np.argmax(np.linalg.norm(sides, axis=1)))]
    theta = math.atan2(longest[1], longest[0])
    theta = (theta + math.pi / 2) % math.pi - math.pi / 2  # the same line either way
    spec = VineyardSpec(orientation=theta, name=world.name)
    planted = vineyard_in_field(world.boundary, spec, name=world.name)
    planted = replace(planted, barrels=world.barrels, hotspots=world.hotspots, meta={**world.meta, **planted.meta})
    return planted, (f"the field has no rows: planted {len(planted.rows)} rows every {spec.row_spacing:g} m along its "
                     f"longest side ({math.degrees(theta):.1f} deg from east)")
