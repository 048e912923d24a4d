"""The ``vinescout`` command: a thin layer over the library."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from vinescout.detection.cli import app as detect_app
from vinescout.experiments.cli import app as reproduce_app

app = typer.Typer(
    help="vinescout: nano-drone vineyard scouting, onboard A* obstacle avoidance, "
    "beetle detection and ground-vehicle hotspot routing.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(detect_app, name="detect")
app.add_typer(reproduce_app, name="reproduce")


def _fail(message: str) -> None:
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


@app.command()
def presets() -> None:
    """List the built-in vineyard presets (the paper's Env 1/2/3 and its 200x200 m field)."""
    from vinescout.world.vineyard import PRESETS, row_offsets

    for name, spec in PRESETS.items():
        typer.echo(
            f"{name:6s} {spec.width:g} x {spec.height:g} m, {len(row_offsets(spec))} rows every "
            f"{spec.row_spacing:g} m, canopy {spec.canopy_width:g} m, headland {spec.headland:g} m"
        )


@app.command()
def plan(
    env: str = typer.Option("env3", help="Built-in vineyard preset (see `vinescout presets`)."),
    world: Optional[Path] = typer.Option(None, "--world", help="Plan on this GeoJSON field instead of a preset."),
    barrels: Optional[float] = typer.Option(
        None, help="Area covered by random 1 m^2 barrels, in % (default 2 for a preset, 0 for --world)."
    ),
    seed: int = typer.Option(0, help="Seed of the barrel placement."),
    aisles_per_pass: int = typer.Option(2, help="Fly every k-th aisle (2: each row seen from one side)."),
    spacing: float = typer.Option(3.0, help="Waypoint spacing along an aisle [m]."),
    budget: float = typer.Option(300.0, help="Exploring battery budget [s] (paper: ~5 min)."),
    out: Path = typer.Option(Path("out/plan"), help="Output folder."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Generate a vineyard (or read one), plan its coverage flight, place barrels, and write
    world.geojson, coverage.png and summary.json to OUT.
    """
    from vinescout.io import atomic_write_json
    from vinescout.mission.scenario import ScenarioConfig, build_scenario
    from vinescout.planning.coverage import CoverageSpec
    from vinescout.provenance import provenance
    from vinescout.viz.figure import save_figure
    from vinescout.viz.world import plot_world
    from vinescout.world.barrels import BarrelPlacementError
    from vinescout.world.geojson import GeoJSONError, path_feature, read_geojson, write_geojson

    try:
        coverage = CoverageSpec(aisles_per_pass=aisles_per_pass, waypoint_spacing=spacing, exploring_budget=budget)
        given = read_geojson(world) if world is not None else None
        if given is None:
            from vinescout.world.vineyard import preset

            preset(env)  # validates the name
        pct = barrels if barrels is not None else (0.0 if given is not None else 2.0)
        if pct < 0 or pct >= 100:
            _fail(f"--barrels must be in [0, 100), got {pct}")
        config = ScenarioConfig(env=env if given is None else str(world), barrel_percent=pct, seed=seed, coverage=coverage)
        scenario = build_scenario(config, world=given)
    except (GeoJSONError, BarrelPlacementError, ValueError) as exc:
        _fail(str(exc))
        return
    out.mkdir(parents=True, exist_ok=True)
    p = scenario.plan
    feat = path_feature(p.path[:, :2].round(4), kind="path", name="coverage", z=p.path[:, 2], yaw=p.path[:, 3].round(4))
    wps = path_feature(p.waypoints[:, :2], kind="waypoints", z=p.waypoints[:, 2], yaw=p.waypoints[:, 3].round(4))
    write_geojson(scenario.world, out / "world.geojson", extra_features=[feat, wps])
    fig, _ = plot_world(scenario.world, p)
    save_figure(fig, out / "coverage.png")
    summary = scenario.summary()
    atomic_write_json(out / "summary.json", {"config": config.to_dict(), "summary": summary, "provenance": provenance()})
    if as_json:
        typer.echo(json.dumps(summary, indent=2))
        return
    c = summary["coverage"]
    typer.echo(f"{summary['world']}: {summary['size_m'][0]:g} x {summary['size_m'][1]:g} m, {summary['rows']} rows, "
               f"{summary['barrels']} barrels ({pct:g} % of the area, seed {seed})")
    typer.echo(f"coverage: {c['aisles_flown']} aisles (every {c['aisles_per_pass']}), {c['waypoints']} waypoints, "
               f"{c['length_m']:.0f} m, {c['flight_time_s'] / 60:.1f} min at {coverage.speed:g} m/s "
               f"(budget {budget / 60:.1f} min), rows seen {c['rows_seen']}/{c['rows_total']} "
               f"({c['rows_seen_both_sides']} from both sides)")
    for w in summary["warnings"]:
        typer.secho(f"warning: {w}", fg=typer.colors.YELLOW)
    typer.echo(f"wrote {out / 'world.geojson'}, {out / 'coverage.png'}, {out / 'summary.json'}")


@app.command()
def local(
    env: str = typer.Option("env3", help="Built-in vineyard preset."),
    barrels: float = typer.Option(2.0, help="Area covered by random barrels, in %."),
    seed: int = typer.Option(0, help="Seed of the barrel placement and of the ToF noise."),
    standoff: float = typer.Option(1.5, help="Distance along the path before the first blocking barrel [m]."),
    out: Path = typer.Option(Path("out/local"), help="Output folder."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """One obstacle encounter: the drone a little before the first barrel on its coverage
    path, one simulated ToF frame, the local map, and the W and S detours (local_map.png).
    """
    import numpy as np
    from matplotlib.figure import Figure

    from vinescout.io import atomic_write_json
    from vinescout.mission.encounter import encounter, encounter_global_cells, first_blocking_barrel
    from vinescout.mission.scenario import ScenarioConfig, build_scenario
    from vinescout.provenance import provenance
    from vinescout.viz.figure import save_figure
    from vinescout.viz.localmap import plot_local_map
    from vinescout.world.barrels import BarrelPlacementError

    try:
        config = ScenarioConfig(env=env, barrel_percent=barrels, seed=seed)
        scenario = build_scenario(config)
    except (BarrelPlacementError, ValueError) as exc:
        _fail(str(exc))
        return
    hit = first_blocking_barrel(scenario.world, scenario.plan)
    if hit is None:
        _fail(f"no barrel lies on the coverage path of {env} with {barrels:g} % barrels and seed {seed}; "
              "try another --seed or more --barrels")
        return
    try:
        enc = encounter(scenario.world, scenario.plan, hit, standoff=standoff, seed=seed)
    except ValueError as exc:
        _fail(f"--standoff: {exc}")
        return
    fig = Figure(figsize=(12.5, 5.2), layout="constrained")
    gp = encounter_global_cells(enc, scenario.plan)
    for k, metric in enumerate(("W", "S")):
        p = enc.plans[metric]
        ax = fig.add_subplot(1, 2, k + 1)
        title = f"metric {metric}: " + ("no route" if p is None else f"cost {p.cost:.1f}, {p.expanded} expanded")
        plot_local_map(enc.local_map, local_path=None if p is None else p.cells, global_path=gp, ax=ax, title=title)
    fig.suptitle(f"{env}, seed {seed}: drone at ({enc.pose.x:.1f}, {enc.pose.y:.1f}) m, "
                 f"yaw {np.degrees(enc.pose.yaw):.0f} deg, path blocked: {enc.blocked}")
    out.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out / "local_map.png")
    summary = enc.summary()
    atomic_write_json(out / "summary.json", {"config": config.to_dict(), "standoff_m": standoff,
                                              "summary": summary, "provenance": provenance()})
    if as_json:
        typer.echo(json.dumps(summary, indent=2))
        return
    typer.echo(f"drone at ({enc.pose.x:.2f}, {enc.pose.y:.2f}) m, yaw {np.degrees(enc.pose.yaw):.0f} deg; "
               f"global path blocked: {enc.blocked}")
    for metric in ("W", "S"):
        s = summary[metric]
        typer.echo(f"  {metric}: " + ("no route in the local map" if s is None else
                   f"cost {s['cost']:.1f}, {s['cells']} cells, {s['expanded']} nodes expanded, "
                   f"b* {s['effective_branching_factor']:.3f}"))
    typer.echo(f"wrote {out / 'local_map.png'}, {out / 'summary.json'}")


@app.command()
def fixtures(
    out: Path = typer.Option(Path("out/fixtures"), help="Output folder (fixtures.png, fixtures.json)."),
    as_json: bool = typer.Option(False, "--json", help="Print the per-fixture numbers as JSON."),
) -> None:
    """Local routing on the five irregular, non-convex obstacles (A-E): A* with metrics W
    and S and the reactive baseline (navground's HLBehavior), like the paper's figure."""
    from vinescout.experiments.fixtures import fixtures_figure, run_fixtures
    from vinescout.io import write_output_set

    try:
        res = run_fixtures()
    except ImportError as exc:
        _fail(str(exc))
        return
    rows = {k: fr.to_dict() for k, fr in res.items()}
    fig = fixtures_figure(res)
    blob = json.dumps(rows, indent=2, allow_nan=False)
    try:
        paths = write_output_set(out, {
            "fixtures.png": lambda p: fig.savefig(p, format="png", dpi=120, bbox_inches="tight"),
            "fixtures.json": lambda p: p.write_text(blob + "\n", encoding="utf-8")})
    except OSError as exc:
        _fail(f"cannot write to {out}: {exc}")
        return
    if as_json:
        typer.echo(blob)
        return
    for name, r in rows.items():
        w, s, h = r["W"], r["S"], r["reactive"]
        typer.echo(f"{name}: {r['description']}; expanded W {w['expanded']} / S {s['expanded']} "
                   f"(x{w['expanded'] / s['expanded']:.2f}), b* W {w['b*']:.3f} S {s['b*']:.3f}; "
                   f"reactive {'reached the goal' if h['reached'] else h['end']} after {h['length_m']:.2f} m")
    typer.echo("wrote " + ", ".join(str(p) for p in paths))


@app.command("sensor-speed")
def sensor_speed(
    out: Path = typer.Option(Path("out/sensor-speed"), help="Output folder (tof_max_speed.png)."),
) -> None:
    """Heat map of the maximum detectable obstacle speed of the ToF sensor versus distance
    and object size (paper: 4.5-19.5 m/s up to 0.65 m)."""
    from vinescout.sensing.speed import PAPER_DISTANCES, PAPER_SIDES, max_detectable_speed
    from vinescout.viz.speed import save_speed_heatmap

    if out.exists() and not out.is_dir():
        _fail(f"--out {out} exists and is not a folder")
        return
    v = max_detectable_speed(PAPER_DISTANCES[:, None], PAPER_SIDES[None, :])
    try:
        path = save_speed_heatmap(out / "tof_max_speed.png")
    except OSError as exc:
        _fail(f"cannot write to {out}: {exc}")
        return
    typer.echo(f"max detectable speed {v.min():.2f}-{v.max():.2f} m/s for distances "
               f"{PAPER_DISTANCES.min():.2f}-{PAPER_DISTANCES.max():.2f} m and object sides "
               f"{PAPER_SIDES.min():.2f}-{PAPER_SIDES.max():.2f} m; wrote {path}")


@app.command()
def fly(
    env: str = typer.Option("env3", help="Built-in vineyard preset (see `vinescout presets`)."),
    world: Optional[Path] = typer.Option(None, "--world", help="Fly this GeoJSON field instead of a preset."),
    barrels: Optional[float] = typer.Option(None, help="Area covered by random barrels, in % (default 5 for a "
                                            "preset, 0 for --world)."),
    planner: str = typer.Option("W", help="B, R, W, S, reactive, WM (or any registered planner)."),
    backend: str = typer.Option("kinematic", help="kinematic or mujoco."),
    seed: int = typer.Option(0, help="Seed of the barrels, the sensor noise and the planner."),
    battery_s: float = typer.Option(360.0, "--battery-s", help="Flight time before the battery ends [s]."),
    pose_noise: float = typer.Option(0.0, "--pose-noise", help="Std of the pose estimate's x/y error [m]."),
    gif: bool = typer.Option(True, "--gif/--no-gif", help="Also write the animation."),
    out: Path = typer.Option(Path("out/fly"), help="Output folder."),
    as_json: bool = typer.Option(False, "--json", help="Print the metrics as JSON."),
) -> None:
    """Fly one closed-loop episode: the drone follows its coverage path, senses at 15 Hz
    and replans with PLANNER. Writes episode.json, episode.png and episode.gif to OUT."""
    from vinescout.experiments.fly import fly as fly_episode
    from vinescout.experiments.fly import write_flight
    from vinescout.mission.scenario import ScenarioConfig, build_scenario
    from vinescout.provenance import provenance
    from vinescout.sim.planners.base import planner_names
    from vinescout.sim.types import EpisodeConfig
    from vinescout.world.barrels import BarrelPlacementError
    from vinescout.world.geojson import GeoJSONError, read_geojson

    try:
        if planner not in planner_names():
            raise ValueError(f"--planner: unknown planner {planner!r}; known: {', '.join(planner_names())}")
        given = read_geojson(world) if world is not None else None
        pct = barrels if barrels is not None else (0.0 if given is not None else 5.0)
        if not (0 <= pct < 100):
            raise ValueError(f"--barrels must be in [0, 100), got {pct}")
        config = EpisodeConfig(battery_s=battery_s, exploring_s=min(300.0, battery_s), pose_noise_xy=pose_noise,
                               record_maps_every_s=0.2 if gif else None)
        scenario = build_scenario(ScenarioConfig(env=env if given is None else str(world), barrel_percent=pct,
                                                 seed=seed), world=given)
        result = fly_episode(scenario, planner, backend=backend, seed=seed, config=config)
    except (GeoJSONError, BarrelPlacementError, ValueError) as exc:
        _fail(str(exc))
        return
    try:
        paths = write_flight(out, scenario, result, provenance(("numpy", "shapely", "numba")), gif=gif)
    except OSError as exc:
        _fail(f"cannot write to {out}: {exc}")
        return
    m = result.metrics()
    if as_json:
        typer.echo(json.dumps(m, indent=2))
        return
    typer.echo(f"{scenario.world.name}: {len(scenario.world.barrels)} barrels, planner {planner}, backend {backend}, "
               f"seed {seed}")
    typer.echo(f"reached {m['waypoints_reached']}/{m['waypoints_total']} waypoints "
               f"({m['waypoints_reached_pct']:.0f} %, {m['waypoints_reached_exploring']} within the "
               f"{config.exploring_s:g} s exploring share); end: {m['end_reason']}"
               + (f" ({m['collision_with']})" if m["collision_with"] else "")
               + f" at {m['flight_time_s']:.1f} s; {m['replans']} replans, {m['no_plans']} without a route")
    typer.echo("wrote " + ", ".join(str(p) for p in paths))


@app.command()
def tractor(
    hotspots: Path = typer.Option(..., "--hotspots", help="GeoJSON FeatureCollection of hotspot Points, local "
                                  "metres."),
    world: Optional[Path] = typer.Option(None, "--world", help="The field as a GeoJSON world file."),
    env: Optional[str] = typer.Option(None, "--env", help="Or a built-in preset (see `vinescout presets`)."),
    speed: float = typer.Option(0.2, "--speed", help="Tractor speed in m/s (paper: 0.2)."),
    treatment_s: float = typer.Option(0.0, "--treatment-s", help="Treatment time per hotspot in s."),
    tractors: int = typer.Option(1, "--tractors", help="Number of tractors sharing the work."),
    capacity: Optional[int] = typer.Option(None, "--capacity", help="Hotspots one tank treats (refills at the "
                                           "entrance)."),
    entrance: str = typer.Option("sw", "--entrance", help="Field corner of the entrance: sw, se, nw or ne."),
    time_limit_s: float = typer.Option(2.0, "--time-limit-s", help="OR-Tools time limit in s."),
    skip_unreachable: bool = typer.Option(False, "--skip-unreachable", help="Leave out (and count) hotspots the "
                                          "tractor cannot reach instead of failing."),
    out: Path = typer.Option(Path("out/tractor"), "--out", help="Output folder."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Route the tractor from the field entrance through the hotspots and back along the
    aisles and headlands. Writes tractor_route.geojson, tractor.json and tractor_route.png."""
    import warnings

    from vinescout.experiments.tractor import plan_hotspot_file, read_hotspots, write_route
    from vinescout.planning.tractor import UnreachableHotspotWarning
    from vinescout.provenance import provenance
    from vinescout.world.geojson import GeoJSONError, read_geojson

    if (world is None) == (env is None):
        _fail("give the field as exactly one of --world FILE.geojson or --env NAME")
        return
    try:
        if world is not None:
            field = read_geojson(world)
        else:
            from vinescout.world.vineyard import generate_vineyard, preset

            field = generate_vineyard(preset(env))
        hs = read_hotspots(hotspots)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UnreachableHotspotWarning)
            plan = plan_hotspot_file(field, hs, entrance=entrance, speed=speed, treatment_s=treatment_s,
                                     tractors=tractors, capacity=capacity, time_limit_s=time_limit_s,
                                     unreachable="skip" if skip_unreachable else "error")
    except (GeoJSONError, ValueError, RuntimeError) as exc:
        _fail(str(exc))
        return
    record = {"config": {"hotspots": str(hotspots), "world": None if world is None else str(world), "env": env,
                         "speed_m_s": speed, "treatment_s": treatment_s, "tractors": tractors, "capacity": capacity,
                         "entrance": entrance, "time_limit_s": time_limit_s, "skip_unreachable": skip_unreachable},
              "provenance": provenance(("numpy", "scipy", "ortools"))}
    try:
        paths = write_route(out, field, hs, plan, record)
    except OSError as exc:
        _fail(f"cannot write to {out}: {exc}")
        return
    s = plan.summary()
    if as_json:
        typer.echo(json.dumps(s, indent=2))
        return
    for w in caught:
        typer.secho(f"warning: {w.message}", fg=typer.colors.YELLOW, err=True)
    typer.echo(f"{field.name}: {s['visited']} hotspot{'' if s['visited'] == 1 else 's'}, {s['tractors']} "
               f"tractor(s), {s['refills']} refill(s): "
               f"{s['tractor_hours']:.2f} h at {speed:g} m/s against {s['full_coverage_hours']:.2f} h for the full "
               f"pass (saves {s['saved_hours']:.2f} h); route {', '.join(f'{x:.0f}' for x in s['route_length_m'])} m")
    typer.echo("wrote " + ", ".join(str(p) for p in paths))
