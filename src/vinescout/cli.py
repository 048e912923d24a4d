"""The ``vinescout`` command: a thin layer over the library."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from vinescout.detection.cli import app as detect_app

app = typer.Typer(
    help="vinescout: nano-drone vineyard scouting, onboard A* obstacle avoidance, "
    "beetle detection and ground-vehicle hotspot routing.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(detect_app, name="detect")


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
    from vinescout.viz.world import plot_world, save_figure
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


def main() -> None:  # pragma: no cover - entry point
    app()
