"""Paper Table 5: % of waypoints reached, Env 1/2/3 x barrel density x planner x seed.

One task is one closed-loop episode. Results are appended to ``waypoints.csv`` (one row
per episode, with its configuration hash and code version) by the one process that
collects them, as each episode ends, so an interrupted sweep resumes where it stopped
and a worker that dies loses only its own episode. An episode that raises is recorded
with its error and does not stop the sweep. Episodes run in local processes, or on a
Dask cluster given its scheduler address: the same sweep scales out with no code change.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
import traceback
from concurrent.futures.process import BrokenProcessPool
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.experiments.results_file import SweepError, check_out_folder, read_rows, sweep_session
from vinescout.experiments.results_file import latest_rows as _latest_rows
from vinescout.experiments.results_file import number_problems
from vinescout.sim.types import EpisodeConfig

PAPER_TABLE5: dict[int, dict[str, tuple[float, ...]]] = {
    # env -> planner -> % reached at densities 0, 1, 2, 5, 10 % (paper Table 5)
    1: {"B": (100, 88, 47, 37, 20), "R": (84, 83, 81, 71, 61), "W": (100, 100, 100, 100, 100), "S": (100, 53, 53, 20, 20)},
    2: {"B": (100, 56, 35, 36, 12), "R": (44, 43, 42, 41, 29), "W": (100, 100, 100, 100, 100), "S": (100, 65, 65, 54, 65)},
    3: {"B": (100, 30, 21, 20, 5), "R": (13, 10, 9, 9, 8), "W": (100, 100, 80, 77, 50), "S": (100, 32, 32, 32, 10)},
}
PAPER_DENSITIES: tuple[float, ...] = (0.0, 1.0, 2.0, 5.0, 10.0)
KNOWN = "known"
"""The reference flight, not a planner: the coverage plan made with the barrels on the map,
followed blind (B without its stuck rule). What a drone that knew every barrel reaches in
the same battery: the bound a planner that discovers them in flight is measured against."""
ORACLE = "oracle"
"""Not flown: the most waypoints any drone could reach in the battery, in any order, with
every barrel known, turning on the spot at cruise speed (``planning.orienteering``). It
separates what the layout allows from what a planner and the flight make of it."""
ORACLE_FLOWN = "oracle-flown"
"""The oracle's route flown: the waypoints in the order the ``ORACLE`` visits them (those it
leaves out after), routed with every barrel known and followed blind through the same
dynamics as every planner (acceleration, yaw rate, the corner and heading speed rules).
What this drone reaches with every barrel known, on the route that is best when turns
cost nothing: a planner that finds the barrels in flight would need a better route than
that, flown as fast, to do better (the order ignores turns, so it is not a proof: the
plan's own order, ``KNOWN``, beats it on some layouts)."""
ORACLE_TIME_LIMIT_S = 5.0
"""OR-Tools' search time per oracle route (guided local search spends all of it)."""
PSEUDO_PLANNERS: tuple[str, ...] = (KNOWN, ORACLE, ORACLE_FLOWN)
DEFAULT_PLANNERS: tuple[str, ...] = ("B", "R", "W", "S", "reactive", "WM", "WMO", KNOWN, ORACLE, ORACLE_FLOWN)

COLUMNS: tuple[str, ...] = (
    "env", "density_pct", "planner", "seed", "backend", "barrels", "waypoints_total", "waypoints_reached",
    "waypoints_reached_pct", "waypoints_reached_exploring", "collided", "collision_with", "blocked", "end_reason",
    "flight_time_s", "distance_m", "replans", "no_plans", "known_route_m", "wall_s", "error", "config_hash",
    "vinescout", "git",
)
"""The results file's header; the first ten are the documented contract."""

MAX_EPISODES = 100_000
"""A sweep larger than this is refused (each episode is seconds to minutes of CPU)."""


def _default_passage_margin() -> float:
    from vinescout.world.barrels import PASSAGE_MARGIN

    return PASSAGE_MARGIN


@dataclass(frozen=True)
class SweepSpec:
    """What to run. ``seeds`` is a count: seeds 0 .. seeds - 1."""

    envs: tuple[int, ...] = (1, 2, 3)
    densities: tuple[float, ...] = PAPER_DENSITIES
    planners: tuple[str, ...] = DEFAULT_PLANNERS
    seeds: int = 5
    backend: str = "kinematic"
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    passage_margin: float = field(default_factory=_default_passage_margin)
    """The layouts' passage rule (``world.barrels.PASSAGE_MARGIN``): part of the config hash."""

    def __post_init__(self) -> None:
        from vinescout.sim.planners.base import check_planner, parse_planner, planner_names
        from vinescout.world.barrels import passage_margin_problem

        problems = []
        if not self.envs or any(e not in (1, 2, 3) for e in self.envs):
            problems.append(f"envs must be among 1, 2, 3 (presets env1-env3), got {list(self.envs)}")
        if not self.densities or any(not (isinstance(d, (int, float)) and math.isfinite(d) and 0 <= d < 100)
                                     for d in self.densities):
            problems.append(f"densities must be barrel percentages in [0, 100), got {list(self.densities)}")
        elif any(float(d) != round(float(d), 6) for d in self.densities):  # the results file's precision
            problems.append(f"densities must have at most 6 decimals (as the results file keeps them), got "
                            f"{list(self.densities)}")
        known = planner_names() + list(PSEUDO_PLANNERS)
        words, bad = [], []
        for p in self.planners:  # a name, or a name with options: WM(smooth=true)
            try:
                name, options = parse_planner(p)
                if name in PSEUDO_PLANNERS and options:
                    bad.append(f"{p!r}: {name!r} is a reference row, not a planner: it takes no options")
                else:
                    words.append(name if name in PSEUDO_PLANNERS else check_planner(p))
            except VinescoutError as exc:
                bad.append(str(exc))
        if not self.planners or bad:
            problems.append(f"planners must be known names ({', '.join(known)}), with options as "
                            "NAME(key=value;...): " + ("; ".join(bad) if bad else "none given"))
        else:  # one spelling per planner, so that a resumed sweep finds its rows
            object.__setattr__(self, "planners", tuple(words))
        problems += filter(None, [passage_margin_problem(self.passage_margin)])
        if not (isinstance(self.seeds, int) and self.seeds >= 1):
            problems.append(f"seeds must be a count >= 1, got {self.seeds!r}")
        if self.backend not in ("kinematic", "mujoco"):
            problems.append(f"backend must be kinematic or mujoco, got {self.backend!r}")
        n = len(self.envs) * len(self.densities) * len(self.planners) * max(self.seeds, 0)
        if n > MAX_EPISODES:
            problems.append(f"seeds x envs x densities x planners = {n} episodes, more than the limit of "
                            f"{MAX_EPISODES}")
        for name in ("envs", "densities", "planners"):
            values = getattr(self, name)
            if len(set(values)) != len(values):
                problems.append(f"{name} must not repeat, got {list(values)}")
        if problems:
            raise SweepError("; ".join(problems))

    def tasks(self) -> list[dict]:
        return [{"env": e, "density_pct": float(d), "planner": p, "seed": s, "backend": self.backend,
                 "passage_margin": float(self.passage_margin)}
                for e in self.envs for d in self.densities for s in range(self.seeds) for p in self.planners]

    def config_hash(self) -> str:
        """Hash of everything that changes an episode's outcome except its own key (a rule
        added later, at its default, leaves it as it was: ``EpisodeConfig.identity``)."""
        blob = json.dumps({"episode": self.episode.identity(), "passage_margin": float(self.passage_margin)},
                          sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:12]


def _margin(task: dict) -> float:
    """The task's passage rule (a task written before the rule existed: the default)."""
    return float(task.get("passage_margin", _default_passage_margin()))


def task_key(row: dict) -> tuple:
    return (int(row["env"]), float(row["density_pct"]), str(row["planner"]), int(row["seed"]), str(row["backend"]))


def check_row(row: dict) -> str | None:
    """What is wrong with a finished row's values (None: nothing). A failed episode's row
    holds its error and no metrics."""
    if row["error"]:
        return None
    problems = number_problems(row, counts=("barrels", "waypoints_total", "waypoints_reached",
                                            "waypoints_reached_exploring", "replans", "no_plans"),
                               amounts=("waypoints_reached_pct", "flight_time_s", "distance_m", "known_route_m",
                                        "wall_s"),
                               flags=("collided", "blocked"))
    if problems:
        return "; ".join(problems)
    total, reached, early = (int(row[k]) for k in ("waypoints_total", "waypoints_reached",
                                                   "waypoints_reached_exploring"))
    if not 0 < total or reached > total or early > reached:
        return (f"waypoints_reached_exploring <= waypoints_reached <= waypoints_total (> 0) expected, got "
                f"{early}, {reached}, {total}")
    if abs(float(row["waypoints_reached_pct"]) - 100.0 * reached / total) > 0.006:
        return f"waypoints_reached_pct {row['waypoints_reached_pct']} is not 100 * {reached} / {total}"
    return None


@lru_cache(maxsize=8)
def known_plan(env: int, density_pct: float, seed: int, passage_margin: float | None = None):
    """The coverage plan of a layout made with its barrels on the map (same waypoints), its
    legs round the barrels string-pulled as WM's routes are (a reference flown with the
    grid's 45 deg steps would be slowed by every bend that WM's routes no longer make)."""
    import warnings

    from vinescout.planning.coverage import CoverageBudgetWarning, plan_coverage

    sc = _scenario(env, density_pct, seed, passage_margin)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoverageBudgetWarning)
        plan = plan_coverage(sc.world, sc.plan.spec, known_barrels=True, smooth=True)
    if not np.array_equal(plan.waypoints[:, :2], sc.plan.waypoints[:, :2]):
        raise SweepError(f"env {env}, {density_pct:g} %, seed {seed}: the plan made with the barrels known has "
                         "other waypoints than the episode's; the reference flight would score other points")
    return plan


@lru_cache(maxsize=8)
def _scenario(env: int, density_pct: float, seed: int, passage_margin: float | None = None):
    from vinescout.mission.scenario import ScenarioConfig, build_scenario

    pm = _default_passage_margin() if passage_margin is None else float(passage_margin)
    return build_scenario(ScenarioConfig(env=f"env{env}", barrel_percent=density_pct, seed=seed, passage_margin=pm))


def known_route_m(env: int, density_pct: float, seed: int, passage_margin: float | None = None) -> float:
    """Length of the coverage flight planned with the barrels on the map: what a drone
    that knew them would have to fly at least (against ``battery_s`` x 1 m/s)."""
    return round(known_plan(env, density_pct, seed, passage_margin).length, 2)


def oracle_distances(env: int, density_pct: float, seed: int, passage_margin: float | None = None) -> np.ndarray:
    """Shortest path lengths (m) between a layout's waypoints on the grid the known flight
    is planned on (barrels grown by the drone's half-width): what the ``ORACLE`` orders."""
    from vinescout.planning.coverage import flight_occupancy
    from vinescout.planning.orienteering import grid_distances
    from vinescout.world.raster import world_grid

    sc = _scenario(env, density_pct, seed, passage_margin)
    grid = world_grid(sc.world)
    xy = sc.plan.waypoints[:, :2]
    blocked = flight_occupancy(sc.world, grid, xy, known_barrels=True)
    return grid_distances(blocked, grid.cell, grid.to_cell(xy))


@lru_cache(maxsize=8)
def oracle_visits(env: int, density_pct: float, seed: int, episode: EpisodeConfig,
                  passage_margin: float | None = None, time_limit_s: float = ORACLE_TIME_LIMIT_S):
    """The ``ORACLE`` route of a layout: ``planning.orienteering.most_visits`` over
    ``oracle_distances``, within ``battery_s`` at ``cruise_speed``, from the first
    waypoint. Returns (``Visits``, number of waypoints). Cached, so that the ``ORACLE`` row
    and the ``ORACLE_FLOWN`` row of a layout run in one process share one time-limited
    search (and so one route)."""
    from vinescout.planning.orienteering import most_visits

    d = oracle_distances(env, density_pct, seed, passage_margin)
    budget = episode.battery_s * episode.cruise_speed
    return most_visits(d, budget, 0, time_limit_s=time_limit_s), len(d)


def oracle_plan(env: int, density_pct: float, seed: int, episode: EpisodeConfig,
                passage_margin: float | None = None):
    """The ``ORACLE_FLOWN`` plan: the layout's waypoints in the oracle's order (the ones it
    leaves out after, in the plan's order), routed with the barrels known."""
    from vinescout.planning.coverage import reorder_plan

    visits, n = oracle_visits(env, density_pct, seed, episode, passage_margin)
    first = set(visits.order)
    order = np.array([*visits.order, *(i for i in range(n) if i not in first)], dtype=np.int64)
    return reorder_plan(_scenario(env, density_pct, seed, passage_margin).world,
                        known_plan(env, density_pct, seed, passage_margin), order, known_barrels=True, smooth=True)


def _oracle_metrics(task: dict, episode: EpisodeConfig) -> dict:
    """A results row's fields for the ``ORACLE`` (as if flown at cruise speed)."""
    visits, n = oracle_visits(task["env"], task["density_pct"], task["seed"], episode, _margin(task))
    explore = episode.exploring_s * episode.cruise_speed
    return {"waypoints_total": n, "waypoints_reached": visits.count,
            "waypoints_reached_pct": round(100.0 * visits.count / max(1, n), 2),
            "waypoints_reached_exploring": sum(a <= explore for a in visits.arrival_m),
            "collided": False, "blocked": False, "end_reason": "complete" if visits.count == n else "battery",
            "flight_time_s": round(visits.length_m / episode.cruise_speed, 3), "distance_m": round(visits.length_m, 3),
            "replans": 0, "no_plans": 0}


def run_task(task: dict, episode: EpisodeConfig, config_hash: str) -> dict:
    """One episode as a results row; an exception becomes the row's ``error``.

    A top-level function of plain arguments, so process pools and Dask can ship it.
    """
    from vinescout.provenance import git_revision, package_version
    from vinescout.sim.episode import run_episode

    row = {k: "" for k in COLUMNS}
    row.update(task)
    row.update({"config_hash": config_hash, "vinescout": package_version(), "git": git_revision() or ""})
    t0 = time.perf_counter()
    try:
        pm = _margin(task)
        sc = _scenario(task["env"], task["density_pct"], task["seed"], pm)
        if task["planner"] == ORACLE:
            row.update(_oracle_metrics(task, episode))
        else:
            if task["planner"] in (KNOWN, ORACLE_FLOWN):
                from vinescout.sim.planners.blind import BlindPlanner

                plan = (known_plan(task["env"], task["density_pct"], task["seed"], pm) if task["planner"] == KNOWN
                        else oracle_plan(task["env"], task["density_pct"], task["seed"], episode, pm))
                planner = BlindPlanner(None)
            else:
                plan, planner = sc.plan, task["planner"]
            res = run_episode(sc.world, plan, planner, backend=task["backend"], seed=task["seed"], config=episode)
            m = res.metrics()
            row.update({k: m[k] for k in ("waypoints_total", "waypoints_reached", "waypoints_reached_pct",
                                          "waypoints_reached_exploring", "collided", "blocked", "end_reason",
                                          "flight_time_s", "distance_m", "replans", "no_plans")})
            row["collision_with"] = m["collision_with"] or ""
        row["barrels"] = len(sc.world.barrels)
        row["known_route_m"] = known_route_m(task["env"], task["density_pct"], task["seed"], pm)
    except Exception as exc:  # recorded, the sweep goes on
        last = traceback.extract_tb(exc.__traceback__)[-1]
        row["error"] = f"{type(exc).__name__}: {exc} (at {Path(last.filename).name}:{last.lineno})"
        row["end_reason"] = "error"
    row["wall_s"] = round(time.perf_counter() - t0, 3)
    return row


# -- the results file ---------------------------------------------------------------------


def read_results(path: Path) -> tuple[list[dict], int]:
    """Rows of a waypoints results file and the number of incomplete trailing lines dropped."""
    return read_rows(path, COLUMNS, task_key, "waypoints", check_row)


def latest_rows(rows: Iterable[dict]) -> dict[tuple, dict]:
    """The last row per episode key (a retried episode replaces its failed try)."""
    return _latest_rows(rows, task_key)


# -- running --------------------------------------------------------------------------------


@dataclass
class SweepReport:
    total: int
    done_before: int
    ran: int
    failed: int
    dropped_lines: int
    rows: list[dict]


def run_sweep(spec: SweepSpec, out: Path, *, scheduler: str | None = None, workers: int | None = None,
              progress: bool = True, on_row: Callable[[dict], None] | None = None) -> SweepReport:
    """Run every episode of ``spec`` not yet in ``out/waypoints.csv`` (same config hash).

    The results file is checked (read only) and the executor reached before anything is
    written: a foreign file or an unreachable ``scheduler`` leaves ``out`` as it was.
    """
    out = check_out_folder(out)
    path = out / "waypoints.csv"
    chash = spec.config_hash()
    tasks = spec.tasks()
    todo = _todo(read_results(path)[0], tasks, chash, path)
    with sweep_session(path, COLUMNS, task_key, "waypoints", check_row, work=bool(todo), scheduler=scheduler,
                       workers=workers) as (results, pool):
        latest = latest_rows(results.rows)
        _write_config(out, spec, chash)
        failed = 0
        if pool is not None:
            submit, as_completed, _ = pool
            bar = None
            try:
                if progress:
                    from tqdm import tqdm

                    bar = tqdm(total=len(todo), unit="episode", desc="waypoints", smoothing=0.05)
                futures = [submit(run_task, t, spec.episode, chash) for t in todo]
                for fut in as_completed(futures):
                    try:
                        row = fut.result()
                    except BrokenProcessPool:
                        done_now = len(results.rows) - len(latest)
                        raise SweepError(
                            f"a worker process died (killed, or out of memory) after {done_now} of {len(todo)} "
                            f"episodes; those are saved in {results.path}: run the same command again to resume"
                        ) from None
                    results.append(row)
                    failed += bool(row["error"])
                    if on_row is not None:
                        on_row(row)
                    if bar is not None:
                        bar.update(1)
                        bar.set_postfix(failed=failed)
            finally:
                if bar is not None:
                    bar.close()
        rows = [r for k, r in latest_rows(results.rows).items() if k in {task_key(t) for t in tasks}]
        return SweepReport(len(tasks), len(tasks) - len(todo), len(todo), failed, results.dropped, rows)


def _todo(rows: Sequence[dict], tasks: Sequence[dict], chash: str, path: Path) -> list[dict]:
    """The tasks without a finished row in ``rows``; rows of another configuration are refused."""
    latest = latest_rows(rows)
    foreign = {r["config_hash"] for r in latest.values() if r["config_hash"] != chash}
    if foreign:
        raise SweepError(f"{path} holds episodes of another episode configuration (the episode "
                         f"settings or the layouts' --passage-margin; hash {sorted(foreign)} != {chash}); "
                         "use another --out")
    done = {k for k, r in latest.items() if not r["error"]}
    return [t for t in tasks if task_key(t) not in done]


def _write_config(out: Path, spec: SweepSpec, chash: str) -> None:
    from vinescout.io import atomic_write_json
    from vinescout.provenance import provenance

    atomic_write_json(out / "waypoints.json", {
        "spec": {**asdict(spec), "episode": asdict(spec.episode)}, "config_hash": chash,
        "provenance": provenance(("numpy", "scipy", "shapely", "numba", "mujoco", "navground", "distributed")),
    })


# -- the table ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Cell:
    n: int
    mean: float
    lo: float
    hi: float
    collisions: int
    blocked: int
    errors: int


def summarize(rows: Iterable[dict]) -> dict[tuple[int, float, str], Cell]:
    """Per (env, density, planner): mean / min / max % reached over seeds, and counts."""
    groups: dict[tuple[int, float, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((int(r["env"]), float(r["density_pct"]), str(r["planner"])), []).append(r)
    out = {}
    for key, rs in groups.items():
        ok = [r for r in rs if not r["error"]]
        pct = [float(r["waypoints_reached_pct"]) for r in ok]
        out[key] = Cell(len(ok), float(np.mean(pct)) if pct else math.nan, min(pct, default=math.nan),
                        max(pct, default=math.nan), sum(str(r["collided"]) == "true" for r in ok),
                        sum(str(r["blocked"]) == "true" for r in ok), len(rs) - len(ok))
    return out


def paper_value(env: int, density: float, planner: str) -> float | None:
    try:
        return float(PAPER_TABLE5[env][planner][PAPER_DENSITIES.index(float(density))])
    except (KeyError, ValueError):
        return None


def _pose_noise_sentence(episode: EpisodeConfig) -> str:
    """What the table's heading says of the pose error ("" on an exact pose)."""
    parts = [f"{v:g} {unit} of {what} noise" for v, unit, what in
             ((episode.pose_noise_xy, "m", "x/y"), (episode.pose_noise_yaw, "rad", "yaw")) if v]
    if not parts:
        return ""
    when = (f"correlated over {episode.pose_noise_tau_s:g} s" if episode.pose_noise_tau_s
            else "independent at every estimate")
    return (f" The planners fly on a pose estimate with {' and '.join(parts)} (standard deviation, drawn from "
            f"each episode's seed, {when}).")


def table_markdown(rows: Sequence[dict], spec: SweepSpec) -> str:
    """The paper's layout: densities down, env x planner across; ours (paper) per cell,
    then the collisions and blockages per cell."""
    s = summarize(rows)
    lines = [f"# Waypoints reached (paper Table 5), {spec.seeds} seed(s) per cell, backend {spec.backend}", "",
             "Each cell: mean % of waypoints reached over the seeds [min-max], the paper's value in "
             "parentheses (one layout per cell there). Reached = within "
             f"{spec.episode.reach_radius:g} m; end = last waypoint, collision, stuck, or "
             f"{spec.episode.battery_s:g} s of battery."
             + _pose_noise_sentence(spec.episode)
             + (f" `{KNOWN}` is not a planner but the reference: the coverage plan made with the barrels on "
                "the map, flown blind (no stuck rule), i.e. what a drone that knew every barrel reaches in the "
                "same battery." if KNOWN in spec.planners else "")
             + (f" `{ORACLE}` is not flown: the most waypoints a route within the battery at cruise speed "
                "visits in any order, every barrel known and turns taken on the spot (OR-Tools on the grid's "
                "shortest paths): what the layout allows any drone." if ORACLE in spec.planners else "")
             + (f" `{ORACLE_FLOWN}` is the oracle's route flown blind with the barrels known, through the same "
                "dynamics as every planner (acceleration, yaw rate, corner and heading speeds): what this drone "
                "reaches knowing every barrel, on the route that is best when turns cost nothing."
                if ORACLE_FLOWN in spec.planners else ""),
             ""]
    head = ["area occupied [%]"] + [f"Env {e} {p}" for e in spec.envs for p in spec.planners]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for d in spec.densities:
        cells = []
        for e in spec.envs:
            for p in spec.planners:
                c = s.get((e, float(d), p))
                pv = paper_value(e, d, p)
                if c is None or c.n == 0:
                    txt = "–"
                else:
                    txt = f"{c.mean:.0f}" + (f" [{c.lo:.0f}-{c.hi:.0f}]" if spec.seeds > 1 else "")
                if pv is not None:
                    txt += f" ({pv:.0f})"
                cells.append(txt)
        lines.append(f"| **{d:g}** | " + " | ".join(cells) + " |")
    lines += ["", "Coverage flight planned with the barrels on the map (mean over the seeds): what a drone that "
              f"knew them would fly at least, against the {spec.episode.battery_s:g} s battery at 1 m/s:", "",
              "| area occupied [%] | " + " | ".join(f"Env {e}" for e in spec.envs) + " |",
              "|" + "---|" * (len(spec.envs) + 1)]
    for d in spec.densities:
        vals = []
        for e in spec.envs:
            ks = [float(r["known_route_m"]) for r in rows if int(r["env"]) == e and float(r["density_pct"]) == float(d)
                  and not r["error"] and r.get("known_route_m") not in ("", None)]
            vals.append(f"{np.mean(ks):.0f} m (max {max(ks):.0f} m)" if ks else "–")
        lines.append(f"| **{d:g}** | " + " | ".join(vals) + " |")
    lines += ["", "Collisions / blockages (stuck) / failed episodes per cell, out of the seeds:", ""]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for d in spec.densities:
        cells = []
        for e in spec.envs:
            for p in spec.planners:
                c = s.get((e, float(d), p))
                cells.append("–" if c is None else f"{c.collisions}/{c.blocked}/{c.errors}")
        lines.append(f"| **{d:g}** | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def table_figure(rows: Sequence[dict], spec: SweepSpec):
    """% reached against density, one panel per env, a line per planner (seed spread as
    a band), the paper's values as hollow markers of the same colour."""
    from matplotlib.figure import Figure

    s = summarize(rows)
    fig = Figure(figsize=(4.6 * len(spec.envs), 4.6), layout="constrained")
    colors = {p: f"C{i}" for i, p in enumerate(spec.planners)}
    for k, e in enumerate(spec.envs):
        ax = fig.add_subplot(1, len(spec.envs), k + 1)
        for p in spec.planners:
            ds = [d for d in spec.densities if (e, float(d), p) in s]
            if not ds:
                continue
            c = [s[(e, float(d), p)] for d in ds]
            ax.plot(ds, [v.mean for v in c], "-o", color=colors[p], label=p, ms=4)
            if spec.seeds > 1:
                ax.fill_between(ds, [v.lo for v in c], [v.hi for v in c], color=colors[p], alpha=0.07, lw=0)
            pv = [(d, paper_value(e, d, p)) for d in spec.densities]
            pv = [(d, v) for d, v in pv if v is not None]
            if pv:
                ax.plot(*zip(*pv), ls=":", marker="s", mfc="none", color=colors[p], ms=6, lw=0.8)
        ax.set_title(f"Env {e}")
        ax.set_xlabel("area occupied by barrels [%]")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        if k == 0:
            ax.set_ylabel("waypoints reached [%]")
    handles, labels = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=9,
               title="solid: ours (band: seed spread), dotted squares: the paper", title_fontsize=9, frameon=False)
    return fig


def write_summary(out: Path, rows: Sequence[dict], spec: SweepSpec) -> list[Path]:
    from vinescout.io import atomic_write_text
    from vinescout.viz.figure import save_figure

    out = Path(out)
    return [atomic_write_text(out / "waypoints.md", table_markdown(rows, spec)),
            save_figure(table_figure(rows, spec), out / "waypoints.png")]


def parse_list(text: str, kind: type, option: str, what: str | None = None) -> tuple:
    """``"1,2,3"`` -> (1, 2, 3), with an error naming the option and the text typed.

    The one parser of the commands' comma lists. An empty item (``"14,,"``, ``"1, ,2"``) is
    refused, not skipped: a slip of the keyboard must not shrink a sweep unseen. ``what``
    names the values in the messages (default: ``"<kind> values"``).
    """
    what = what or f"{kind.__name__} values"
    text = str(text)
    if not text.strip():
        raise SweepError(f"{option}: empty list; expected comma-separated {what}")
    items = [t.strip() for t in text.split(",")]
    empty = [str(i) for i, t in enumerate(items, start=1) if not t]
    if empty:
        raise SweepError(f"{option}: empty item{'s' if len(empty) > 1 else ''} (position {', '.join(empty)} of "
                         f"{len(items)}) in {text!r}: expected comma-separated {what}, none of them empty")
    try:
        vals = tuple(kind(t) for t in items)
    except ValueError:
        raise SweepError(f"{option}: expected comma-separated {what}, got {text!r}") from None
    if kind is float and not all(math.isfinite(v) for v in vals):
        raise SweepError(f"{option}: values must be finite, got {text!r}")
    return vals


__all__ = [
    "PAPER_TABLE5", "PAPER_DENSITIES", "DEFAULT_PLANNERS", "COLUMNS", "SweepError", "SweepSpec", "run_task",
    "run_sweep", "read_results", "summarize", "table_markdown", "table_figure", "write_summary", "parse_list",
]
