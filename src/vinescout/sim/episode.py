"""The closed loop: one drone flies its coverage path in a world it only knows in part.

world + coverage plan + planner + backend + seed -> ``EpisodeResult``. Per control step
(50 Hz): count the waypoints within reach, apply the end rules, hand a new ToF frame
(15 Hz) or a finished route to the planner, track the route, step the dynamics, check
contact with the true geometry. The planner only ever sees the static map, its own
(optionally noisy) pose estimate and the frames; the barrels are known to the backend
alone.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose
from vinescout.planning.coverage import CoveragePlan
from vinescout.sensing.tof import ToFSpec
from vinescout.sim.backends.base import DroneBackend, make_backend
from vinescout.sim.planners.base import (MissionInfo, Observation, Planner, PlanResult, PlanStatus, make_planner,
                                         parse_planner, planner_spec)
from vinescout.sim.pose_error import PoseError
from vinescout.sim.tracker import RouteTracker
from vinescout.sim.types import WAYPOINTS_AHEAD, EndReason, EpisodeConfig, EpisodeResult, Event
from vinescout.world.model import World


def run_episode(
    world: World,
    plan: CoveragePlan,
    planner: Planner | str = "W",
    *,
    backend: DroneBackend | str = "kinematic",
    seed: int = 0,
    config: EpisodeConfig = EpisodeConfig(),
    tof: ToFSpec = ToFSpec(),
    progress: Callable[[float], None] | None = None,
) -> EpisodeResult:
    """Fly one episode. ``seed`` drives the ToF noise, the planner's randomness and the
    pose-estimate noise, each from its own stream. ``progress(t)`` is called about once
    per simulated second."""
    pl = make_planner(planner) if isinstance(planner, str) else planner
    # a planner asked for by its word is recorded by its word: "WM(guard=true)", not "WM"
    label = planner_spec(*parse_planner(planner)) if isinstance(planner, str) else pl.name
    be = make_backend(backend) if isinstance(backend, str) else backend
    sensor_rng, planner_rng, noise_rng = np.random.default_rng(seed).spawn(3)
    wps = np.asarray(plan.waypoints, dtype=float)
    if len(wps) == 0 or len(plan.path) == 0:
        raise VinescoutError("run_episode: the coverage plan has no waypoints")
    mission = MissionInfo(world.with_barrels(()), plan.path, wps, plan.waypoint_index, tof,
                          float(plan.spec.altitude), config.reach_radius, config.battery_s,
                          config.footprint_radius, config.max_accel)
    x0, y0, z0, yaw0 = (float(v) for v in plan.path[0])
    state = be.reset(world, Pose(x0, y0, z0, yaw0), config, tof, sensor_rng)
    dt = config.dt
    clock = {"sensing": 0.0, "planning": 0.0, "dynamics": 0.0, "collision": 0.0}
    t_wall = time.perf_counter()

    events: list[Event] = []
    maps: list = []
    counts = {"replans": 0, "no_plans": 0, "frames": 0}
    last_map_t = -math.inf

    pose_error = PoseError(config.pose_noise_xy, config.pose_noise_yaw, config.pose_noise_tau_s, noise_rng)

    seen = math.radians(tof.fov_deg) / 2.0  # where the tracker lets the drone move at speed

    def apply(res: PlanResult, t: float, s) -> None:
        nonlocal tracker, last_map_t
        if res.status is PlanStatus.NEW:
            tracker = RouteTracker(res.route, config.cruise_speed, config.lookahead, seen_half_angle=seen)
            if res.kind not in ("global",):
                counts["replans"] += 1
                events.append(Event(t, "replan", s.x, s.y, {"route": res.kind, **res.info}))
        elif res.status is PlanStatus.NO_PLAN:
            counts["no_plans"] += 1
            events.append(Event(t, "no_plan", s.x, s.y, dict(res.info)))
            tracker = RouteTracker(np.array([[s.x, s.y, s.z, s.yaw]]), config.cruise_speed, config.lookahead,
                                   seen_half_angle=seen)
        # every answer sets the cap until the next one (None: none)
        tracker.speed_cap = math.inf if res.speed_limit is None else float(res.speed_limit)
        replan_map = config.record_replan_maps and res.status is PlanStatus.NEW and res.kind != "global"
        if res.local_map is not None and (replan_map or (config.record_maps_every_s is not None
                                                         and t - last_map_t >= config.record_maps_every_s - 1e-9)):
            maps.append((t, res.local_map, tracker.route))  # the map and the route flown from then on
            last_map_t = t

    tracker: RouteTracker | None = None
    first = pl.reset(mission, planner_rng)
    if first.status is not PlanStatus.NEW:
        raise VinescoutError(f"planner {pl.name!r}: reset() must return a NEW route, got {first.status.value}")
    apply(first, 0.0, state)

    targets = bool(getattr(pl, "targets_waypoints", True))
    bx0, by0, bx1, by1 = world.bounds
    m = config.geofence_margin
    fx0, fy0, fx1, fy1 = bx0 - m, by0 - m, bx1 + m, by1 + m
    fence = None
    if not world.is_box:  # a concave or holed field: its own outline, grown by the margin
        import shapely

        fence = world.boundary.buffer(m)
        shapely.prepare(fence)
    reached_t = np.full(len(wps), np.nan)
    wx, wy = wps[:, 0].copy(), wps[:, 1].copy()
    r2 = config.reach_radius ** 2
    next_wp = 0
    last_new_t = 0.0
    next_frame_t = 0.0
    period = 1.0 / tof.rate_hz
    min_call = 1.0 / config.max_replan_hz
    last_call_t = -math.inf
    traj: list[tuple[float, ...]] = []
    end: EndReason | None = None
    hit: str | None = None
    next_progress = 1.0
    n_steps_max = int(math.ceil(config.battery_s / dt)) + 1

    for _ in range(n_steps_max + 1):
        t = state.t
        traj.append((t, state.x, state.y, state.z, state.yaw, state.speed))
        near = ((wx - state.x) ** 2 + (wy - state.y) ** 2) <= r2
        new = near & np.isnan(reached_t)
        if targets:  # in order: the target or the two after it (one may be missed), never
            new[next_wp + WAYPOINTS_AHEAD + 1:] = False  # a later one a closed tour passes at its start
        if new.any():
            for i in np.flatnonzero(new):
                reached_t[i] = t
                events.append(Event(t, "waypoint", float(wx[i]), float(wy[i]), {"index": int(i)}))
            last_new_t = t
            # aim past the furthest waypoint reached: one passed at more than the reach
            # radius stays missed instead of turning the drone back
            next_wp = max(next_wp, int(np.flatnonzero(~np.isnan(reached_t)).max()) + 1)
        if not np.isnan(reached_t).any():
            end = EndReason.COMPLETE
            break
        if next_wp >= len(wps) and targets:
            end = EndReason.PATH_END
            break
        if not (fx0 <= state.x <= fx1 and fy0 <= state.y <= fy1) or \
                (fence is not None and not shapely.contains_xy(fence, state.x, state.y)):
            end = EndReason.GEOFENCE
            events.append(Event(t, "geofence", state.x, state.y, {}))
            break
        if t >= config.battery_s - 1e-9:
            end = EndReason.BATTERY
            break
        if pl.stuck_timeout_s is not None and t - last_new_t >= pl.stuck_timeout_s:
            end = EndReason.STUCK
            events.append(Event(t, "stuck", state.x, state.y, {"next_waypoint": next_wp,
                                                                "since_s": round(t - last_new_t, 3)}))
            break
        if progress is not None and t >= next_progress:
            progress(t)
            next_progress += 1.0

        frame = None
        if t >= next_frame_t - 1e-9:
            c0 = time.perf_counter()
            frame = be.scan()
            clock["sensing"] += time.perf_counter() - c0
            counts["frames"] += 1
            next_frame_t += period
        done = tracker.done(state)
        if frame is not None or (done and t - last_call_t >= min_call - 1e-9):
            c0 = time.perf_counter()
            est = pose_error.estimate(t, state.pose)
            if frame is not None:
                frame = dataclasses.replace(frame, pose=est)
            obs = Observation(t, est, frame, next_wp, ~np.isnan(reached_t), tracker.route, tracker.progress, done,
                              tracker.cum)
            res = pl.update(obs)
            last_call_t = t
            if res.status is PlanStatus.GIVE_UP:
                end = EndReason.GAVE_UP
                events.append(Event(t, "give_up", state.x, state.y, dict(res.info)))
                clock["planning"] += time.perf_counter() - c0
                break
            apply(res, t, state)
            clock["planning"] += time.perf_counter() - c0

        c0 = time.perf_counter()
        state = be.step(tracker.command(state), dt)
        c1 = time.perf_counter()
        hit = be.collision()
        clock["dynamics"] += c1 - c0
        clock["collision"] += time.perf_counter() - c1
        if hit is not None:
            traj.append((state.t, state.x, state.y, state.z, state.yaw, state.speed))
            end = EndReason.COLLISION
            events.append(Event(state.t, "collision", state.x, state.y, {"with": hit}))
            break
    if end is None:  # the step budget ran out exactly at the battery limit
        end = EndReason.BATTERY
    events.append(Event(traj[-1][0], "end", traj[-1][1], traj[-1][2], {"reason": end.value}))
    clock["total"] = time.perf_counter() - t_wall
    return EpisodeResult(
        planner=label, backend=be.name, seed=seed, trajectory=np.asarray(traj, dtype=float),
        events=tuple(events), waypoints=wps, reached_t=reached_t, end_reason=end, replans=counts["replans"],
        no_plans=counts["no_plans"], frames=counts["frames"], config=config, collision_with=hit,
        maps=tuple(maps), timings_s={k: round(v, 4) for k, v in clock.items()},
    )
