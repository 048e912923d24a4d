"""Shared test vectors of the C planner, its Python reference and the comparison.

A vector is one fixed-layout record (``IN_DTYPE``, the C struct ``vs_rec_in_t``): a
whole frame (ToF row, pose, global path ahead, target: map, destination and search) or a
class map with a goal (search only). The same records run through the native library,
the native sanitizer build and the emulated MCU, and the results (``OUT_DTYPE``) are
compared with the Python planner in float32 mode (exactly: classes, path cells, cost,
destination and expanded nodes) and in float64 mode (costs within 1e-5 relative; paths
that differ only by an equal-cost tie counted).

Sources: the five irregular fixtures (``sensing.local_fixtures``) with W and S; the
edge cases (target outside the map, on an obstacle, no route, a one-cell plan, an
obstacle in the drone's own cell, invalid and no-target zones); and encounters recorded
from generated vineyards at 0-10 % barrels (``ENCOUNTERS_FILE``, made by
``record_encounters``), each with W and S.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose
from vinescout.grid import CellClass
from vinescout.planning.costs import METRIC_W, Metric

N = 40
MAX_PATH_POINTS = 32
MAX_PLAN = 256
KIND_FRAME, KIND_CLASSES = 0, 1
METRICS = ("W", "S")
STATUS = {0: "ok", 1: "no route", -1: "bad argument", -2: "map size", -3: "range", -4: "pose", -5: "path",
          -6: "target", -7: "costs", -8: "open list full", -9: "plan too long", -10: "no cell"}

IN_DTYPE = np.dtype([
    ("kind", "<u4"), ("metric", "<u4"), ("costs", "<f4", 4), ("altitude", "<f4"), ("ranges", "<f4", 8),
    ("pose", "<f4", 4), ("target", "<f4", 2), ("n_path", "<i4"), ("path", "<f4", (MAX_PATH_POINTS, 2)),
    ("classes", "u1", N * N), ("goal", "<i4", 2), ("map_side", "<i4"),
])
OUT_DTYPE = np.dtype([
    ("status", "<i4"), ("cost", "<f4"), ("expanded", "<u4"), ("generated", "<u4"), ("open_peak", "<u4"),
    ("n_cells", "<i4"), ("destination", "<i4", 2), ("ticks_map", "<u4"), ("ticks_search", "<u4"),
    ("classes", "u1", N * N), ("cells", "u1", (MAX_PLAN, 2)), ("waypoints", "<f4", (MAX_PLAN, 4)),
])

ENCOUNTERS_FILE = Path(__file__).with_name("data") / "encounters.npz"

_F = np.float32


@dataclass(frozen=True, eq=False)
class Vector:
    """One record and what the Python side needs besides it (the yaw in float64)."""

    name: str
    source: str  # "fixture", "edge" or "encounter"
    record: np.ndarray  # IN_DTYPE scalar
    yaw: float = 0.0

    @property
    def metric(self) -> str:
        return METRICS[int(self.record["metric"])]


def _base(metric: Metric) -> np.ndarray:
    r = np.zeros((), IN_DTYPE)
    r["metric"] = METRICS.index(metric)
    s = METRIC_W
    r["costs"] = (s.global_path, s.free, s.unknown, s.safety)
    r["altitude"] = 1.0
    r["map_side"] = N
    r["pose"] = (0.0, 0.0, 1.0, 0.0)
    return r


def frame_record(ranges8: np.ndarray, pose: Pose, path_xy: np.ndarray, target_xy: np.ndarray,
                 metric: Metric = "W") -> np.ndarray:
    """The record of one frame (values rounded to float32 as the MCU receives them)."""
    r = _base(metric)
    r["kind"] = KIND_FRAME
    r["ranges"] = np.asarray(ranges8, dtype=float).reshape(8)
    r["pose"] = (pose.x, pose.y, math.cos(pose.yaw), math.sin(pose.yaw))
    p = np.asarray(path_xy, dtype=float).reshape(-1, np.shape(path_xy)[-1])[:, :2]
    if len(p) > MAX_PATH_POINTS:
        raise VinescoutError(f"path ahead has {len(p)} points; the C planner takes at most {MAX_PATH_POINTS}")
    r["n_path"] = len(p)
    r["path"][: len(p)] = p
    r["target"] = np.asarray(target_xy, dtype=float)[:2]
    return r


def classes_record(classes: np.ndarray, goal: tuple[int, int], metric: Metric = "W") -> np.ndarray:
    r = _base(metric)
    r["kind"] = KIND_CLASSES
    r["classes"] = np.asarray(classes, dtype=np.uint8).reshape(-1)
    r["goal"] = goal
    return r


# ------------------------------------------------------------------ the vectors


def fixture_vectors() -> list[Vector]:
    from vinescout.sensing.local_fixtures import FIXTURES

    out = []
    for name, make in FIXTURES.items():
        fx = make()
        for m in METRICS:
            out.append(Vector(f"fixture {name} {m}", "fixture", classes_record(fx.classes, fx.goal, m)))
    return out


def edge_vectors() -> list[Vector]:
    """Target outside the map (ahead, behind, beside), on an obstacle, no route, a
    one-cell plan, an obstacle in the drone's cell, invalid and no-target zones."""
    inf, nan = np.inf, np.nan
    pose = Pose(10.0, 5.0, 1.0, 0.3)
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)

    def world(bx: float, by: float) -> tuple[float, float]:
        return (pose.x + c * bx - s * by, pose.y + s * bx + c * by)

    line = np.array([world(-0.5, 0.0), world(8.0, 0.0)])
    wall = np.full(8, 1.2)
    cases = {
        "target ahead outside": (wall, world(9.0, 0.0)),
        "target behind": (wall, world(-3.0, 0.5)),
        "target beside outside": (wall, world(1.0, 6.0)),
        "target on obstacle": (wall, world(1.2, 0.0)),
        "one-cell plan": (wall, world(0.01, 0.02)),
        "obstacle in drone cell": (np.array([inf, inf, inf, 0.03, 0.03, inf, inf, inf]), world(3.0, 0.0)),
        "invalid and no-target zones": (np.array([nan, inf, 2.0, nan, 0.5, inf, 3.9, 0.1]), world(3.5, -0.5)),
        "all free": (np.full(8, inf), world(3.0, 0.0)),
        "all invalid": (np.full(8, nan), world(3.0, 0.0)),
    }
    out = []
    for name, (ranges, target) in cases.items():
        for m in METRICS:
            out.append(Vector(f"edge {name} {m}", "edge", frame_record(ranges, pose, line, np.array(target), m),
                              pose.yaw))
    # no route: a closed wall across the whole map between the drone and the goal
    cls = np.full((N, N), CellClass.FREE, dtype=np.uint8)
    cls[:, 20] = CellClass.OBSTACLE
    cls[:, 18:20] = CellClass.SAFETY
    cls[:, 21:23] = CellClass.SAFETY
    for m in METRICS:
        out.append(Vector(f"edge no route {m}", "edge", classes_record(cls, (20, 39), m)))
        out.append(Vector(f"edge start is goal {m}", "edge", classes_record(cls, (20, 0), m)))
    return out


def load_encounters(path: Path = ENCOUNTERS_FILE) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def encounter_vectors(path: Path = ENCOUNTERS_FILE) -> list[Vector]:
    e = load_encounters(path)
    out = []
    for i in range(len(e["yaw"])):
        pose = Pose(float(e["xy"][i, 0]), float(e["xy"][i, 1]), 1.0, float(e["yaw"][i]))
        path = e["path"][i, : int(e["n_path"][i])]
        for m in METRICS:
            out.append(Vector(f"encounter {i} {e['label'][i]} {m}", "encounter",
                              frame_record(e["ranges"][i], pose, path, e["target"][i], m), pose.yaw))
    return out


def all_vectors() -> list[Vector]:
    return fixture_vectors() + edge_vectors() + encounter_vectors()


def pack(vectors: list[Vector]) -> np.ndarray:
    return np.array([v.record for v in vectors], dtype=IN_DTYPE)


def representative(vectors: list[Vector], per_source: int = 12) -> list[Vector]:
    """A deterministic subset: every fixture and edge case, and every k-th encounter frame
    (``per_source`` of them, each with W and S)."""
    enc = [v for v in vectors if v.source == "encounter"]
    pairs = list(zip(enc[0::2], enc[1::2]))
    step = max(1, len(pairs) // per_source)
    return [v for v in vectors if v.source != "encounter"] + [v for p in pairs[::step][:per_source] for v in p]


# ------------------------------------------------------------------ recording encounters


def _path_ahead(path: np.ndarray, i: int, length: float = 6.0) -> np.ndarray:
    """The global path from the vertex before index i over ``length`` metres, reduced to
    its corners (collinear vertices dropped) and at most ``MAX_PATH_POINTS`` points."""
    from vinescout.geometry import arc_lengths

    xy = path[max(i - 1, 0):, :2]
    s = arc_lengths(xy)
    xy = xy[: max(int(np.searchsorted(s, length, side="right")), 2)]
    keep = [0]
    for k in range(1, len(xy) - 1):
        a, b = xy[k] - xy[keep[-1]], xy[k + 1] - xy[k]
        if abs(a[0] * b[1] - a[1] * b[0]) > 1e-9 * max(np.hypot(*a) * np.hypot(*b), 1e-12):
            keep.append(k)
    keep.append(len(xy) - 1)
    return xy[keep][:MAX_PATH_POINTS]


def record_encounters(seed: int = 0, seeds_per_cell: int = 2, per_world: int = 10) -> dict[str, np.ndarray]:
    """Frames a drone on its coverage path sees before obstacles: env1-3 x 0/1/2/5/10 %
    barrels x seeds. With barrels, the stations are 0.5-2.5 m (along the path) before
    the path enters a barrel; at 0 %, evenly along the path. Pose: the path point with
    Gaussian tracking error (5 cm, 3 deg); the frame has the sensor's noise."""
    from vinescout.geometry import arc_lengths
    from vinescout.planning.coverage import CoverageSpec, plan_coverage
    from vinescout.sensing.tof import RayScene, ToFSensor
    from vinescout.world import generate_vineyard
    from vinescout.world.barrels import place_barrels

    rows: dict[str, list] = {k: [] for k in ("ranges", "xy", "yaw", "path", "n_path", "target", "label")}
    for ei, env in enumerate(("env1", "env2", "env3")):
        base = generate_vineyard(env)
        plan = plan_coverage(base, CoverageSpec())
        along = arc_lengths(plan.path)
        for density in (0, 1, 2, 5, 10):
            for sd in range(seeds_per_cell if density else 1):
                rng = np.random.default_rng([seed, ei, density, sd])
                # the layouts the shipped vectors were recorded on (before the passage margin)
                world = (place_barrels(base, float(density), plan.waypoints, rng, passage_margin=0.0)
                         if density else base)
                stations: list[tuple[int, int]] = []  # (path index of the pose, index the target follows)
                if density:
                    import shapely

                    inside = shapely.contains_xy(shapely.union_all([b.footprint for b in world.barrels]),
                                                 plan.path[:, 0], plan.path[:, 1])
                    starts = np.flatnonzero(inside & ~np.concatenate([[False], inside[:-1]]))
                    for k in starts:
                        for standoff in (0.5, 1.0, 1.5, 2.5):
                            i = int(np.searchsorted(along, along[k] - standoff))
                            if 0 < i < k:
                                stations.append((i, int(k)))
                else:
                    for i in np.linspace(5, len(along) - 5, per_world).astype(int):
                        stations.append((int(i), int(i)))
                if len(stations) > per_world:
                    pick = rng.choice(len(stations), per_world, replace=False)
                    stations = [stations[j] for j in sorted(pick)]
                scene = RayScene.from_world(world)
                sensor = ToFSensor(rng=rng)
                for i, k in stations:
                    off = rng.normal(0.0, 0.05, 2)
                    xy = (plan.path[i, :2] + off).astype(_F).astype(float)
                    yaw = float(plan.path[i, 3] + rng.normal(0.0, math.radians(3.0)))
                    pose = Pose(float(xy[0]), float(xy[1]), 1.0, yaw)
                    frame = sensor.scan(scene, pose)
                    later = np.flatnonzero(plan.waypoint_index > k)
                    target = plan.waypoints[later[0], :2] if len(later) else plan.path[-1, :2]
                    ahead = _path_ahead(plan.path, i)
                    p = np.zeros((MAX_PATH_POINTS, 2))
                    p[: len(ahead)] = ahead
                    rows["ranges"].append(ToFSensor.row(frame))
                    rows["xy"].append(xy)
                    rows["yaw"].append(yaw)
                    rows["path"].append(p)
                    rows["n_path"].append(len(ahead))
                    rows["target"].append(target)
                    rows["label"].append(f"{env} {density}% s{sd}")
    out = {k: np.array(v) for k, v in rows.items()}
    out["ranges"] = out["ranges"].astype(_F)
    out["path"] = out["path"].astype(_F)
    out["target"] = out["target"].astype(_F)
    return out


# ------------------------------------------------------------------ reference and comparison


@dataclass(frozen=True, eq=False)
class Result:
    """One planner's answer to a vector, in the fields the comparison reads."""

    status: int
    classes: np.ndarray
    cells: np.ndarray  # (n, 2), empty when none
    cost: float
    destination: tuple[int, int] | None
    expanded: int
    waypoints: np.ndarray  # (n, 4)


def _inputs(v: Vector) -> tuple:
    r = v.record
    pose = Pose(float(r["pose"][0]), float(r["pose"][1]), float(r["altitude"]), v.yaw)
    return np.asarray(r["ranges"], dtype=float), pose, np.asarray(r["path"][: int(r["n_path"])], dtype=float), \
        np.asarray(r["target"], dtype=float)


def reference(v: Vector, *, float32: bool = True) -> Result:
    """The Python planner's answer: ``build_local_map`` + ``replan`` (frames) or
    ``cell_costs`` + ``astar`` from the drone's cell (class maps)."""
    from vinescout.planning.astar import astar
    from vinescout.planning.costs import cell_costs
    from vinescout.planning.local import replan
    from vinescout.sensing.localmap import LocalMapSpec, build_local_map

    r = v.record
    metric = v.metric
    if int(r["kind"]) == KIND_FRAME:
        ranges, pose, path, target = _inputs(v)
        local = build_local_map(ranges, pose, path, float32=float32)
        plan = replan(local, target, metric=metric, float32=float32)
        if plan is None:
            return Result(1, local.classes, np.zeros((0, 2), int), math.inf, None, -1, np.zeros((0, 4)))
        return Result(0, local.classes, plan.cells, plan.cost, plan.destination, plan.expanded, plan.waypoints)
    classes = np.asarray(r["classes"]).reshape(N, N)
    goal = (int(r["goal"][0]), int(r["goal"][1]))
    costs = cell_costs(classes, metric)
    src = LocalMapSpec().source_cell
    if not np.isfinite(costs[src]):
        costs[src] = METRIC_W.safety if metric == "W" else 0.0
    res = astar(costs, src, goal, float32=float32)
    if res.path is None:
        return Result(1, classes, np.zeros((0, 2), int), math.inf, goal, res.expanded, np.zeros((0, 4)))
    return Result(0, classes, res.path, res.cost, goal, res.expanded, np.zeros((len(res.path), 4)))


def from_output(o: np.ndarray) -> Result:
    n = int(o["n_cells"])
    d = tuple(int(x) for x in o["destination"])
    return Result(int(o["status"]), np.asarray(o["classes"]).reshape(N, N), np.asarray(o["cells"][:n], dtype=np.int64),
                  float(o["cost"]), None if d[0] < 0 else d, int(o["expanded"]),
                  np.asarray(o["waypoints"][:n], dtype=float))


def differences(c: Result, ref: Result, *, waypoints: bool = True) -> list[str]:
    """What differs between the C result and the float32 reference (empty: identical)."""
    out = []
    if c.status != ref.status:
        return [f"status {STATUS.get(c.status, c.status)} vs {STATUS.get(ref.status, ref.status)}"]
    if not np.array_equal(c.classes, ref.classes):
        out.append(f"classes differ in {int((c.classes != ref.classes).sum())} cells")
    if ref.status == 0:
        if not np.array_equal(c.cells, ref.cells):
            out.append(f"path cells differ ({len(c.cells)} vs {len(ref.cells)})")
        if c.cost != ref.cost:
            out.append(f"cost {c.cost!r} vs {ref.cost!r}")
        if c.destination != ref.destination:
            out.append(f"destination {c.destination} vs {ref.destination}")
        if c.expanded != ref.expanded:
            out.append(f"expanded {c.expanded} vs {ref.expanded}")
        if waypoints and ref.waypoints.any() and len(c.cells) == len(ref.cells):
            dxy = np.abs(c.waypoints[:, :3] - ref.waypoints[:, :3]).max()
            dyaw = np.abs((c.waypoints[:, 3] - ref.waypoints[:, 3] + np.pi) % (2 * np.pi) - np.pi).max()
            if dxy > 1e-3 or dyaw > 1e-4:
                out.append(f"waypoints off by {dxy:.2g} m / {dyaw:.2g} rad")
    return out


def float64_agreement(vectors: list[Vector], refs32: list[Result]) -> dict[str, Any]:
    """The float32 planner against the float64 one: how many give the same path, how many
    differ only by an equal-cost tie (costs within 1e-5 relative), and the rest."""
    same = tie = other = classes_differ = 0
    max_rel = 0.0
    shown: list[str] = []
    for v, a in zip(vectors, refs32):
        b = reference(v, float32=False)
        classes_differ += int(not np.array_equal(a.classes, b.classes))
        if a.status != b.status:
            other += 1
            shown.append(f"{v.name}: status {a.status} vs {b.status}")
            continue
        if a.status != 0:
            same += 1
            continue
        rel = abs(a.cost - b.cost) / max(abs(b.cost), 1e-12)
        max_rel = max(max_rel, rel)
        if np.array_equal(a.cells, b.cells):
            same += 1
        elif rel <= 1e-5:
            tie += 1
            shown.append(f"{v.name}: equal-cost tie, {len(a.cells)} vs {len(b.cells)} cells, cost {b.cost:.4f}")
        else:
            other += 1
            shown.append(f"{v.name}: cost {a.cost:.5f} (float32) vs {b.cost:.5f} (float64)"
                         + ("; the maps differ" if not np.array_equal(a.classes, b.classes) else ""))
    return {"same_path": same, "equal_cost_tie": tie, "different": other, "maps_differ": classes_differ,
            "max_cost_rel_diff": max_rel, "cases": shown}
