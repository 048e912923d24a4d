"""The ``vinescout`` command: a thin layer over the library (parse, call it, print).

Errors are reported in one place, the root group (``VinescoutGroup``): a
``VinescoutError`` (or another ``ValueError`` of the library, or an ``OSError``) ends as
one line ``error: ...`` and exit code 2, for every command including ``detect`` and
``reproduce``. Options are checked as they are parsed, before any work: numbers must be
finite (``finite_option``), ``--out`` must be a folder that can hold the results
(``out_dir_option``).
"""

from __future__ import annotations

import contextlib
import re
import signal
import threading
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, NoReturn, Optional

import typer
from typer.core import TyperGroup

from vinescout.detection.cli import app as detect_app
from vinescout.errors import VinescoutError
from vinescout.experiments.cli import app as reproduce_app
from vinescout.io import finite_option, json_text, out_dir_option


class VinescoutGroup(TyperGroup):
    """The root command: what the commands raise as bad input ends here as one line."""

    def invoke(self, ctx: Any) -> Any:
        with _sigterm_unwinds():
            try:
                return super().invoke(ctx)
            except typer.BadParameter as exc:  # an option of the wrong type, e.g. --seed nan
                hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
                fail(exc.format_message() + hint)
            except BrokenPipeError:  # the reader went away (`vinescout ... | head`): click exits quietly
                raise
            except (VinescoutError, OSError) as exc:  # bad input; any other error is a bug and keeps its traceback
                fail(describe(exc))


app = typer.Typer(
    cls=VinescoutGroup,
    help="vinescout: nano-drone vineyard scouting, onboard A* obstacle avoidance, "
    "beetle detection and ground-vehicle hotspot routing.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(detect_app, name="detect")
app.add_typer(reproduce_app, name="reproduce")


def describe(exc: BaseException) -> str:
    """One line for an error: an OSError by file and reason, others by their message."""
    if isinstance(exc, OSError) and exc.filename and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    text = "; ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    return text or type(exc).__name__


def fail(message: str) -> NoReturn:
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


@contextlib.contextmanager
def _sigterm_unwinds() -> Iterator[None]:
    """SIGTERM raises SystemExit(143) instead of killing the process outright, so that an
    output set being written is cleaned up (``vinescout.io.write_output_set``)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def unwind(signum: int, frame: Any) -> None:
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, unwind)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def naming_options(options: Mapping[str, str]) -> Iterator[None]:
    """The library names its fields (``waypoint_spacing``), the user typed options
    (``--spacing``): a ValueError naming a field is raised again naming the option."""
    try:
        yield
    except ValueError as exc:
        msg = describe(exc)
        named = [opt for field, opt in options.items() if re.search(rf"\b{re.escape(field)}\b", msg)]
        named = [opt for opt in dict.fromkeys(named) if opt not in msg]
        if not named:
            raise
        raise VinescoutError(f"{', '.join(named)}: {msg}") from exc


def _float(default: Optional[float], *decls: str, help: str) -> Any:
    """A float option that refuses NaN and infinities, naming itself."""
    return typer.Option(default, *decls, callback=finite_option, help=help)


def _out(default: str, help: str = "Output folder (created if missing; other files in it are left alone).") -> Any:
    return typer.Option(Path(default), "--out", callback=out_dir_option, help=help)


def _barrel_percent(value: Optional[float], default: float) -> float:
    pct = default if value is None else value
    if not 0 <= pct < 100:
        raise VinescoutError(f"--barrels must be in [0, 100), got {pct:g}")
    return pct


def _given_world(env: Optional[str], world: Optional[Path], default_env: str = "env3") -> tuple[str, Any]:
    """(the preset's name, None), or (the file's name, the ``--world`` field): one of them,
    not both (an explicit ``--env`` beside ``--world`` would be ignored)."""
    from vinescout.world.geojson import read_geojson
    from vinescout.world.vineyard import preset

    if world is not None:
        if env is not None:
            raise VinescoutError("give the field as one of --world FILE.geojson or --env NAME, not both")
        return str(world), read_geojson(world)
    env = default_env if env is None else env
    preset(env)
    return env, None


@contextlib.contextmanager
def _from_file(world: Optional[Path]) -> Iterator[None]:
    """A field that cannot be planned is named by the file the user gave, not only by the
    world's name inside it."""
    from vinescout.planning.coverage import CoverageError

    try:
        yield
    except CoverageError as exc:
        if world is None or str(world) in str(exc):
            raise
        raise CoverageError(f"{world}: {exc}") from exc


def _planner_option(option: str, spec: str) -> str:
    """A planner name, or a name with options (``WM(smooth=true)``), checked before any work."""
    from vinescout.sim.planners.base import check_planner

    try:
        return check_planner(spec)
    except VinescoutError as exc:
        raise VinescoutError(f"{option}: {exc}") from None


def _known(option: str, kind: str, name: str, known: list[str]) -> None:
    """Refuse an unknown registered name before any work (a flight takes seconds)."""
    if name not in known:
        raise VinescoutError(f"{option}: unknown {kind} {name!r}; known: {', '.join(known)}")


def _warn(messages: list[str]) -> None:
    for w in messages:
        typer.secho(f"warning: {w}", fg=typer.colors.YELLOW, err=True)


def _wrote(paths: list[Path]) -> None:
    typer.echo("wrote " + ", ".join(str(p) for p in paths))


_SCENARIO_OPTIONS = {"percent": "--barrels", "barrel_percent": "--barrels", "preset": "--env", "seed": "--seed",
                     "passage_margin": "--passage-margin"}
_PLAN_OPTIONS = {**_SCENARIO_OPTIONS, "aisles_per_pass": "--aisles-per-pass", "waypoint_spacing": "--spacing",
                 "exploring_budget": "--budget"}
_FLY_OPTIONS = {**_SCENARIO_OPTIONS, "planner": "--planner", "backend": "--backend", "battery_s": "--battery-s",
                "exploring_s": "--battery-s", "pose_noise_xy": "--pose-noise", "pose_noise_yaw": "--pose-noise-yaw",
                "pose_noise_tau_s": "--pose-noise-tau", "passage_margin": "--passage-margin"}
_TRACTOR_OPTIONS = {"preset": "--env", "speed": "--speed", "treatment_s": "--treatment-s", "tractors": "--tractors",
                    "capacity": "--capacity", "entrance": "--entrance", "time_limit_s": "--time-limit-s"}


@app.command()
def presets() -> None:
    """List the built-in vineyard presets (the paper's Env 1/2/3 and its 200x200 m field)."""
    from vinescout.world.vineyard import BLOCK_PRESETS, PRESETS, row_offsets

    for name, spec in PRESETS.items():
        typer.echo(
            f"{name:6s} {spec.width:g} x {spec.height:g} m, {len(row_offsets(spec))} rows every "
            f"{spec.row_spacing:g} m, canopy {spec.canopy_width:g} m, headland {spec.headland:g} m"
        )
    for name, lay in BLOCK_PRESETS.items():
        b = lay.block
        typer.echo(
            f"{name:6s} {lay.size[0]:g} x {lay.size[1]:g} m: {lay.blocks_x} x {lay.blocks_y} blocks of {b.width:g} x "
            f"{b.height:g} m ({len(row_offsets(b))} rows every {b.row_spacing:g} m, headland {b.headland:g} m) "
            f"with {lay.alley:g} m service alleys (the mission's default field)"
        )


@app.command()
def plan(
    env: Optional[str] = typer.Option(None, help="Built-in vineyard preset (default env3; see `vinescout presets`)."),
    world: Optional[Path] = typer.Option(None, "--world", help="Plan on this GeoJSON field instead of a preset."),
    barrels: Optional[float] = _float(
        None, help="Area covered by random 1 m^2 barrels, in % (default 2 for a preset, 0 for --world)."
    ),
    seed: int = typer.Option(0, help="Seed of the barrel placement."),
    aisles_per_pass: int = typer.Option(2, help="Fly every k-th aisle (2: each row seen from one side)."),
    spacing: float = _float(3.0, help="Waypoint spacing along an aisle (m)."),
    budget: float = _float(300.0, help="Exploring battery budget in s (paper: ~5 min)."),
    out: Path = _out("out/plan"),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Generate a vineyard (or read one), plan its coverage flight, place barrels, and write
    world.geojson, coverage.png and summary.json to OUT.
    """
    from vinescout.io import figure_writer, json_writer, write_output_set
    from vinescout.mission.scenario import ScenarioConfig, build_scenario
    from vinescout.planning.coverage import CoverageSpec
    from vinescout.provenance import provenance
    from vinescout.viz.world import plot_world
    from vinescout.world.geojson import path_feature, world_to_geojson
    from vinescout.world.vineyard import generate_vineyard

    with naming_options(_PLAN_OPTIONS):
        coverage = CoverageSpec(aisles_per_pass=aisles_per_pass, waypoint_spacing=spacing, exploring_budget=budget)
        name, given = _given_world(env, world)
        pct = _barrel_percent(barrels, 0.0 if given is not None else 2.0)
        config = ScenarioConfig(env=name, barrel_percent=pct, seed=seed, coverage=coverage)
        with _from_file(world):
            n_aisles = _check_aisles_per_pass(given if given is not None else generate_vineyard(name), coverage)
            scenario = build_scenario(config, world=given)
    summary = {**scenario.summary(), "warning_count": len(scenario.warnings)}
    p = scenario.plan
    path = path_feature(p.path[:, :2].round(4), kind="path", name="coverage", z=p.path[:, 2], yaw=p.path[:, 3].round(4))
    wps = path_feature(p.waypoints[:, :2], kind="waypoints", z=p.waypoints[:, 2], yaw=p.waypoints[:, 3].round(4))
    fig, _ = plot_world(scenario.world, p)
    paths = write_output_set(out, {
        "world.geojson": json_writer(world_to_geojson(scenario.world, extra_features=[path, wps])),
        "coverage.png": figure_writer(fig),
        "summary.json": json_writer({"config": config.to_dict(), "summary": summary,
                                     "provenance": provenance(inputs={"world": world})}),
    })
    if as_json:
        typer.echo(json_text(summary), nl=False)
        return
    c = summary["coverage"]
    typer.echo(f"{summary['world']}: {summary['size_m'][0]:g} x {summary['size_m'][1]:g} m, {summary['rows']} rows, "
               f"{summary['barrels']} barrels ({summary['barrel_percent']:g} % of the area, seed {seed})")
    # the planner adds the last aisle when rows beside it would stay unseen: say so, "every k" alone would not
    last_added = any(a.index == n_aisles - 1 for a in p.aisles) and (n_aisles - 1) % aisles_per_pass != 0
    typer.echo(f"coverage: {c['aisles_flown']} aisles (every {c['aisles_per_pass']}"
               f"{', and the last' if last_added else ''}), {c['waypoints']} waypoints, "
               f"{c['length_m']:.0f} m, {c['flight_time_s'] / 60:.1f} min at {coverage.speed:g} m/s "
               f"(budget {budget / 60:.1f} min), rows seen {c['rows_seen']}/{c['rows_total']} "
               f"({c['rows_seen_both_sides']} from both sides)")
    _warn(summary["warnings"])
    _wrote(paths)


def _check_aisles_per_pass(world: Any, coverage: Any) -> int:
    """The field's number of aisles; an ``--aisles-per-pass`` above it is refused, naming
    it, since such a k cannot be flown as typed (the plan would fly the first aisle and
    the last, whatever k)."""
    from vinescout.planning.coverage import vineyard_aisles

    aisles = vineyard_aisles(world, turn_margin=coverage.turn_margin, boundary_margin=coverage.boundary_margin)
    n = 1 + max(a.index for a in aisles)
    if coverage.aisles_per_pass > n:
        raise VinescoutError(f"--aisles-per-pass {coverage.aisles_per_pass} is more than the {n} aisle"
                             f"{'s' if n != 1 else ''} of {world.name!r} (between its {len(world.rows)} rows): "
                             f"give 1 to {n}")
    return n


@app.command()
def local(
    env: str = typer.Option("env3", help="Built-in vineyard preset."),
    barrels: float = _float(2.0, help="Area covered by random barrels, in %."),
    seed: int = typer.Option(0, help="Seed of the barrel placement and of the ToF noise."),
    standoff: float = _float(1.5, help="Distance along the path before the first blocking barrel (m)."),
    out: Path = _out("out/local"),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """One obstacle encounter: the drone a little before the first barrel on its coverage
    path, one simulated ToF frame, the local map, and the W and S detours (local_map.png).
    """
    import numpy as np

    from vinescout.io import figure_writer, json_writer, write_output_set
    from vinescout.mission.encounter import encounter, first_blocking_barrel
    from vinescout.mission.scenario import ScenarioConfig, build_scenario
    from vinescout.provenance import provenance

    with naming_options(_SCENARIO_OPTIONS):
        config = ScenarioConfig(env=env, barrel_percent=_barrel_percent(barrels, 2.0), seed=seed)
        scenario = build_scenario(config)
    hit = first_blocking_barrel(scenario.world, scenario.plan)
    if hit is None:
        raise VinescoutError(f"no barrel lies on the coverage path of {env} with {barrels:g} % barrels and seed "
                             f"{seed}; try another --seed or more --barrels")
    try:
        enc = encounter(scenario.world, scenario.plan, hit, standoff=standoff, seed=seed)
    except ValueError as exc:  # every reason the encounter refuses is about the standoff
        raise VinescoutError(f"--standoff: {describe(exc)}") from exc
    summary = enc.summary()
    paths = write_output_set(out, {
        "local_map.png": figure_writer(_encounter_figure(enc, scenario, f"{env}, seed {seed}")),
        "summary.json": json_writer({"config": config.to_dict(), "standoff_m": standoff, "summary": summary,
                                     "provenance": provenance()}),
    })
    if as_json:
        typer.echo(json_text(summary), nl=False)
        return
    typer.echo(f"drone at ({enc.pose.x:.2f}, {enc.pose.y:.2f}) m, yaw {np.degrees(enc.pose.yaw):.0f} deg; "
               f"global path blocked: {enc.blocked}")
    for metric in ("W", "S"):
        s = summary[metric]
        typer.echo(f"  {metric}: " + ("no route in the local map" if s is None else
                   f"cost {s['cost']:.1f}, {s['cells']} cells, {s['expanded']} nodes expanded, "
                   f"b* {s['effective_branching_factor']:.3f}"))
    _wrote(paths)


def _encounter_figure(enc: Any, scenario: Any, label: str) -> Any:
    """The local map with the W and S detours side by side."""
    import numpy as np
    from matplotlib.figure import Figure

    from vinescout.mission.encounter import encounter_global_cells
    from vinescout.viz.localmap import plot_local_map

    fig = Figure(figsize=(12.5, 5.2), layout="constrained")
    gp = encounter_global_cells(enc, scenario.plan)
    for k, metric in enumerate(("W", "S")):
        p = enc.plans[metric]
        title = f"metric {metric}: " + ("no route" if p is None else f"cost {p.cost:.1f}, {p.expanded} expanded")
        plot_local_map(enc.local_map, local_path=None if p is None else p.cells, global_path=gp,
                       ax=fig.add_subplot(1, 2, k + 1), title=title)
    fig.suptitle(f"{label}: drone at ({enc.pose.x:.1f}, {enc.pose.y:.1f}) m, "
                 f"yaw {np.degrees(enc.pose.yaw):.0f} deg, path blocked: {enc.blocked}")
    return fig


@app.command()
def fixtures(
    out: Path = _out("out/fixtures", "Output folder (fixtures.png, fixtures.json: the numbers and provenance)."),
    as_json: bool = typer.Option(False, "--json", help="Print the per-fixture numbers as JSON."),
) -> None:
    """Local routing on the five irregular, non-convex obstacles (A-E): A* with metrics W
    and S and the reactive baseline (navground's HLBehavior), like the paper's figure."""
    from vinescout.experiments.fixtures import fixtures_figure, run_fixtures
    from vinescout.io import figure_writer, json_writer, write_output_set
    from vinescout.provenance import provenance

    try:
        res = run_fixtures()
    except ImportError as exc:  # the reactive baseline needs navground
        raise VinescoutError(describe(exc)) from exc
    rows = {k: fr.to_dict() for k, fr in res.items()}
    paths = write_output_set(out, {"fixtures.png": figure_writer(fixtures_figure(res)), "fixtures.json": json_writer(
        {"fixtures": rows, "provenance": provenance(("numpy", "numba", "navground"))})})
    if as_json:
        typer.echo(json_text(rows), nl=False)
        return
    for name, r in rows.items():
        w, s, h = r["W"], r["S"], r["reactive"]
        typer.echo(f"{name}: {r['description']}; expanded W {w['expanded']} / S {s['expanded']} "
                   f"(x{w['expanded'] / s['expanded']:.2f}), b* W {w['b*']:.3f} S {s['b*']:.3f}; "
                   f"reactive {'reached the goal' if h['reached'] else h['end']} after {h['length_m']:.2f} m")
    _wrote(paths)


@app.command("sensor-speed")
def sensor_speed(
    out: Path = _out("out/sensor-speed", "Output folder (tof_max_speed.png, tof_max_speed.json: the grid, the "
                     "speeds and provenance)."),
) -> None:
    """Heat map of the maximum detectable obstacle speed of the ToF sensor versus distance
    and object size (paper: 4.5-19.5 m/s up to 0.65 m)."""
    import dataclasses

    from vinescout.io import figure_writer, json_writer, write_output_set
    from vinescout.provenance import provenance
    from vinescout.sensing.speed import PAPER_DISTANCES, PAPER_SIDES, max_detectable_speed
    from vinescout.sensing.tof import ToFSpec
    from vinescout.viz.speed import plot_speed_heatmap

    v = max_detectable_speed(PAPER_DISTANCES[:, None], PAPER_SIDES[None, :])
    record = {"config": {"tof": dataclasses.asdict(ToFSpec()), "crossing": "diagonal", "n_frames": 1},
              "distances_m": PAPER_DISTANCES, "object_sides_m": PAPER_SIDES,
              "max_speed_m_s": {"rows": "distances_m", "columns": "object_sides_m", "values": v.round(4)},
              "provenance": provenance()}
    paths = write_output_set(out, {"tof_max_speed.png": figure_writer(plot_speed_heatmap().figure),
                                   "tof_max_speed.json": json_writer(record)})
    typer.echo(f"max detectable speed {v.min():.2f}-{v.max():.2f} m/s for distances "
               f"{PAPER_DISTANCES.min():.2f}-{PAPER_DISTANCES.max():.2f} m and object sides "
               f"{PAPER_SIDES.min():.2f}-{PAPER_SIDES.max():.2f} m; wrote {', '.join(str(p) for p in paths)}")


@app.command()
def fly(
    env: Optional[str] = typer.Option(None, help="Built-in vineyard preset (default env3; see `vinescout presets`)."),
    world: Optional[Path] = typer.Option(None, "--world", help="Fly this GeoJSON field instead of a preset."),
    barrels: Optional[float] = _float(None, help="Area covered by random barrels, in % (default 5 for a "
                                      "preset, 0 for --world)."),
    planner: str = typer.Option("W", help="B, R, W, S, reactive, WM, WMO (or any registered planner)."),
    backend: str = typer.Option("kinematic", help="kinematic or mujoco."),
    seed: int = typer.Option(0, help="Seed of the barrels, the sensor noise and the planner."),
    battery_s: float = _float(360.0, "--battery-s", help="Flight time before the battery ends (s)."),
    pose_noise: float = _float(0.0, "--pose-noise", help="Std of the pose estimate's x/y error (m)."),
    pose_noise_yaw: float = _float(0.0, "--pose-noise-yaw", help="Std of the pose estimate's yaw error (rad)."),
    pose_noise_tau: float = _float(0.0, "--pose-noise-tau", help="Correlation time of the pose error (s; 0: drawn "
                                   "afresh at every estimate)."),
    passage_margin: float = _float(0.10, "--passage-margin", help="Room each side of the drone in the passage "
                                   "the random barrels must leave, in m (0: a gap the body fits)."),
    gif: bool = typer.Option(True, "--gif/--no-gif", help="Also write the animation."),
    out: Path = _out("out/fly"),
    as_json: bool = typer.Option(False, "--json", help="Print the metrics as JSON."),
) -> None:
    """Fly one closed-loop episode: the drone follows its coverage path, senses at 15 Hz
    and replans with PLANNER. Writes episode.json, episode.png and episode.gif to OUT."""
    from vinescout.experiments.fly import fly as fly_episode
    from vinescout.experiments.fly import stale_members, write_flight
    from vinescout.mission.scenario import ScenarioConfig, build_scenario
    from vinescout.provenance import provenance
    from vinescout.sim.backends.base import BACKENDS
    from vinescout.sim.types import EpisodeConfig

    planner = _planner_option("--planner", planner)
    _known("--backend", "backend", backend, BACKENDS.names())
    with naming_options(_FLY_OPTIONS):
        name, given = _given_world(env, world)
        pct = _barrel_percent(barrels, 0.0 if given is not None else 5.0)
        # the exploring share follows the battery; a bad battery is reported once, as itself
        explore = min(300.0, battery_s) if battery_s > 0 else 300.0
        config = EpisodeConfig(battery_s=battery_s, exploring_s=explore, pose_noise_xy=pose_noise,
                               pose_noise_yaw=pose_noise_yaw, pose_noise_tau_s=pose_noise_tau,
                               record_maps_every_s=0.2 if gif else None)
        with _from_file(world):
            scenario = build_scenario(ScenarioConfig(env=name, barrel_percent=pct, seed=seed,
                                                     passage_margin=passage_margin), world=given)
        result = fly_episode(scenario, planner, backend=backend, seed=seed, config=config)
    stale = stale_members(out, gif=gif)
    paths = write_flight(out, scenario, result, provenance(("numpy", "shapely", "numba"), inputs={"world": world}),
                         gif=gif)
    m = result.metrics()
    if as_json:
        typer.echo(json_text(m), nl=False)
        return
    typer.echo(f"{scenario.world.name}: {len(scenario.world.barrels)} barrels, planner {planner}, backend {backend}, "
               f"seed {seed}")
    typer.echo(f"reached {m['waypoints_reached']}/{m['waypoints_total']} waypoints "
               f"({m['waypoints_reached_pct']:.0f} %, {m['waypoints_reached_exploring']} within the "
               f"{config.exploring_s:g} s exploring share); end: {m['end_reason']}"
               + (f" ({m['collision_with']})" if m["collision_with"] else "")
               + f" at {m['flight_time_s']:.1f} s; {m['replans']} replans, {m['no_plans']} without a route")
    _wrote(paths)
    if stale:
        typer.echo("removed " + ", ".join(map(str, stale)) + " (of the earlier flight in this folder)")


@app.command()
def tractor(
    hotspots: Path = typer.Option(..., "--hotspots", help="GeoJSON FeatureCollection of hotspot Points, local "
                                  "metres (properties.frame 'local-xy-m') or WGS84 lon/lat (as `vinescout mission` "
                                  "writes them, or a GIS exports them without a frame)."),
    world: Optional[Path] = typer.Option(None, "--world", help="The field as a GeoJSON world file."),
    env: Optional[str] = typer.Option(None, "--env", help="Or a built-in preset (see `vinescout presets`)."),
    speed: float = _float(0.2, "--speed", help="Tractor speed in m/s (paper: 0.2)."),
    treatment_s: float = _float(0.0, "--treatment-s", help="Treatment time per hotspot in s."),
    tractors: int = typer.Option(1, "--tractors", help="Number of tractors sharing the work (1 to 100, at most one per "
                                 "hotspot)."),
    capacity: Optional[int] = typer.Option(None, "--capacity", help="Hotspots one tank treats (refills at the "
                                           "entrance)."),
    entrance: str = typer.Option("sw", "--entrance", help="Field corner of the entrance: sw, se, nw or ne."),
    time_limit_s: float = _float(2.0, "--time-limit-s", help="OR-Tools time limit in s."),
    skip_unreachable: bool = typer.Option(False, "--skip-unreachable", help="Leave out (and count) hotspots the "
                                          "tractor cannot reach instead of failing."),
    out: Path = _out("out/tractor"),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Route the tractor from the field entrance through the hotspots and back along the
    aisles and headlands. Writes tractor_route.geojson, tractor.json and tractor_route.png."""
    import warnings

    from vinescout.experiments.tractor import plan_hotspot_file, read_hotspots, write_route
    from vinescout.planning.tractor import UnreachableHotspotWarning
    from vinescout.provenance import provenance
    from vinescout.world.geojson import read_geojson
    from vinescout.world.vineyard import named_field

    if (world is None) == (env is None):
        raise VinescoutError("give the field as exactly one of --world FILE.geojson or --env NAME")
    with naming_options(_TRACTOR_OPTIONS):
        field = read_geojson(world) if world is not None else named_field(env)
        from vinescout.world.geo import world_frame

        hs = read_hotspots(hotspots, world_frame(field))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UnreachableHotspotWarning)
            try:
                plan = plan_hotspot_file(field, hs, entrance=entrance, speed=speed, treatment_s=treatment_s,
                                         tractors=tractors, capacity=capacity, time_limit_s=time_limit_s,
                                         unreachable="skip" if skip_unreachable else "error")
            except RuntimeError as exc:  # OR-Tools found no tour within the time limit
                raise VinescoutError(f"--time-limit-s: {describe(exc)}") from exc
    record = {"config": {"hotspots": str(hotspots), "world": None if world is None else str(world), "env": env,
                         "speed_m_s": speed, "treatment_s": treatment_s, "tractors": tractors, "capacity": capacity,
                         "entrance": entrance, "time_limit_s": time_limit_s, "skip_unreachable": skip_unreachable},
              "provenance": provenance(("numpy", "scipy", "ortools"), inputs={"hotspots": hotspots, "world": world})}
    paths = write_route(out, field, hs, plan, record)
    s = plan.summary()
    if as_json:
        typer.echo(json_text(s), nl=False)
        return
    _warn([str(w.message) for w in caught])
    typer.echo(f"{field.name}: {s['visited']} hotspot{'' if s['visited'] == 1 else 's'}, {s['tractors']} "
               f"tractor(s), {s['refills']} refill(s): "
               f"{s['tractor_hours']:.2f} h at {speed:g} m/s against {s['full_coverage_hours']:.2f} h for the full "
               f"pass (saves {s['saved_hours']:.2f} h); route {', '.join(f'{x:.0f}' for x in s['route_length_m'])} m")
    _wrote(paths)


_MISSION_OPTIONS = {"drones": "--drones", "hotspots": "--hotspots", "seed": "--seed", "planner": "--planner",
                    "backend": "--backend", "barrel_percent": "--barrels", "percent": "--barrels", "model": "--model"}


@app.command()
def mission(
    world: Optional[Path] = typer.Option(None, "--world", help="The field as GeoJSON (a vinescout world in local "
                                         "metres, or a WGS84 field as QGIS writes it; rows are planted along its "
                                         "longest side when it has none). Default: the built-in 200x200 m "
                                         "vineyard of 5x5 blocks."),
    drones: Optional[int] = typer.Option(None, "--drones", help="Drones in the fleet (default: one per area; at most 5000); "
                                         "areas are assigned to minimise the longest flight."),
    hotspots: Optional[int] = typer.Option(None, "--hotspots", help="Infested vine plants to draw (default 20)."),
    model: Optional[str] = typer.Option(None, "--model", help="Detector: an ONNX file from `vinescout detect "
                                        "export` (default: the shipped demo-small model, trained for the "
                                        "small beetles the default cameras see)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed of the barrels, pests, sensor noise and frames "
                                       "(default 0)."),
    barrels: Optional[float] = _float(None, help="Area covered by random 1 m^2 barrels, in % (default 2 on the "
                                      "built-in field; 0 for --world, which keeps the field's own barrels)."),
    planner: Optional[str] = typer.Option(None, help="Local planner of the drones (default WM: W with memory "
                                     "and recovery; W, S, reactive, B, R also run)."),
    backend: Optional[str] = typer.Option(None, help="Drone backend: kinematic (default) or mujoco."),
    origin: Optional[str] = typer.Option(None, "--origin", help="LAT,LON of the field's local origin: GeoJSON "
                                         "outputs in WGS84 longitude/latitude."),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML file with every other setting (see "
                                          "docs/mission.md)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (default: local "
                                            "processes)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Local worker processes (default: one per CPU; "
                                          "not with --scheduler)."),
    out: Path = _out("out/mission"),
    as_json: bool = typer.Option(False, "--json", help="Print the report's numbers as JSON."),
) -> None:
    """The whole system: drones explore the field in the closed loop with cameras and the
    detector, detections become a hotspot map, and the tractor's route through the
    hotspots is planned. Writes report.json, hotspots.geojson, tractor_route.geojson,
    drone_paths.geojson, mission.png, the viewer's data and index.html (the mission as one
    offline page) to OUT."""
    import dataclasses

    from vinescout.detection.runtime import resolve_model
    from vinescout.mission.config import load_config
    from vinescout.mission.output import write_mission
    from vinescout.mission.run import MissionConfig, prepare_mission, run_mission
    from vinescout.parallel import check_executor_options
    from vinescout.provenance import run_record
    from vinescout.sim.backends.base import BACKENDS

    if workers is not None and workers < 1:
        raise VinescoutError(f"--workers must be >= 1, got {workers}")
    check_executor_options(scheduler, workers)  # before anything is read or flown
    # a problem in the file is named by the file, section and key: no option to blame
    cfg = load_config(config) if config is not None else MissionConfig()
    # a value's problem is named by where it came from: the option typed, else the file
    typed = {"drones": drones, "hotspots": hotspots, "seed": seed, "planner": planner, "backend": backend,
             "barrel_percent": barrels, "percent": barrels, "model": model}
    sources = {field: opt if typed[field] is not None else str(config) for field, opt in _MISSION_OPTIONS.items()
               if typed[field] is not None or config is not None}
    with naming_options(sources):
        changes: dict[str, Any] = {}
        for key, value in (("drones", drones), ("seed", seed), ("planner", planner), ("backend", backend),
                           ("barrel_percent", barrels)):
            if value is not None:
                changes[key] = value
        if hotspots is not None:
            changes["pests"] = dataclasses.replace(cfg.pests, hotspots=hotspots)
        if model is not None:
            changes["detection"] = dataclasses.replace(cfg.detection, model=model)
        cfg = dataclasses.replace(cfg, **changes)
        given_in = "--planner" if planner is not None else (str(config) if config is not None else "planner")
        cfg = dataclasses.replace(cfg, planner=_planner_option(given_in, cfg.planner))
        _known("--backend", "backend", cfg.backend, BACKENDS.names())
        cfg, field, notes = prepare_mission(cfg, world, origin)

        def log(line: str) -> None:
            if not as_json:
                typer.echo(line, err=True)

        result = run_mission(cfg, field, scheduler=scheduler, workers=workers, progress=not as_json, log=log)
    record = run_record(cfg, packages=("numpy", "shapely", "onnxruntime", "ortools"),
                        inputs={"world": world, "config": config, "model": resolve_model(cfg.detection.model)})
    paths = write_mission(out, result, record)
    from vinescout.viewer import build_page

    paths.append(build_page(out).path)  # the folder as one page to open in a browser (vinescout view)
    r = result.report
    if as_json:
        typer.echo(json_text({k: v for k, v in r.items() if k not in ("per_area", "tractor")}), nl=False)
        return
    typer.echo(f"areas {r['areas']}, drones {r['drones']}, sorties {r['sorties']}: waypoints reached "
               f"{r['waypoints_reached_pct']:.1f} %, collisions {r['collisions']}, unexplored waypoints "
               f"{r['unexplored_waypoints']}")
    # with nothing to find (or nothing reported) the ratio is a convention, not a measurement
    recall = f"recall {r['recall']:.2f}" if r["hotspots_true"] else "recall n/a: none to find"
    precision = f"precision {r['precision']:.2f}" if r["hotspots_reported"] else "precision n/a: none reported"
    typer.echo(f"hotspots: {r['hotspots_true']} true, {r['hotspots_found']} found ({recall}), "
               f"{r['hotspots_false']} false of {r['hotspots_reported']} reported ({precision})")
    if r.get("false_hotspots_expected_all_frames") is not None:
        typer.echo(f"  had every frame been run through the detector: about {r['false_hotspots_expected_all_frames']:.0f} "
                   f"false hotspots from the empty frames (95 % CI "
                   f"{r['false_hotspots_expected_all_frames_ci95'][0]:.0f}-{r['false_hotspots_expected_all_frames_ci95'][1]:.0f}; "
                   f"precision {r['precision_expected_all_frames']:.2f}; "
                   f"{r['frames']['popillia_false_alarms_on_empty']} Popillia detections on "
                   f"{r['frames']['frames_empty_sampled']} sampled empty frames, "
                   f"{r['frames']['frames'] - r['frames']['frames_with_beetles']} empty frames in all)")
    typer.echo(f"tractor: {r['tractor_distance_m']:.0f} m, {r['tractor_hours']:.2f} h against "
               f"{r['full_coverage_hours']:.2f} h for the full pass: {r['hours_saved']:.2f} h saved")
    typer.echo(f"time: {r['wall_time_s']:.1f} s ("
               + ", ".join(f"{k} {v:.1f} s" for k, v in r["timings_s"].items()) + ")")
    _warn([*notes, *r["warnings"]])
    _wrote(paths)


@app.command()
def view(
    folder: Path = typer.Argument(..., help="The --out folder of `vinescout mission` or of `vinescout fly`."),
    kind: Optional[str] = typer.Option(None, "--kind", help="mission or flight, for a folder that holds both."),
    serve: bool = typer.Option(False, "--serve", help="Then serve the page on 127.0.0.1 until Ctrl-C."),
    port: Optional[int] = typer.Option(None, "--port", help="Port of --serve (default 8000; 0: any free port)."),
) -> None:
    """Write FOLDER/index.html: one page, working offline from disk, with the field, each
    drone's planned and flown path, replans, collisions, hotspots and their detections,
    the tractor route, a replay slider with the local maps, and the report's numbers."""
    from vinescout.viewer import build_page, serve_page

    if port is not None and not serve:  # a port of no server: refused rather than ignored
        raise VinescoutError(f"--port needs --serve (got --port {port} without it; add --serve to serve the page, "
                             "or leave --port out to only write it)")
    port = 8000 if port is None else port
    if not 0 <= port <= 65535:
        raise VinescoutError(f"--port must be in 0..65535, got {port}")
    page = build_page(folder, kind=kind)
    _warn(list(page.warnings))
    typer.echo(f"{page.kind} page: {page.size_bytes / 1e6:.1f} MB, " + "; ".join(page.notes[:2]))
    _wrote([page.path])
    if serve:
        serve_page(folder, port, ready=lambda url: typer.echo(f"serving {url} (Ctrl-C stops)"))
