"""``vinescout reproduce ...``: the paper's routing results, regenerated beside its numbers."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

app = typer.Typer(help="Regenerate the paper's results (Table 5, A* timing, tractor hours) beside its numbers.",
                  no_args_is_help=True)


def _fail(message: str) -> None:
    typer.secho(f"error: {message}", fg=typer.colors.RED, err=True)
    raise typer.Exit(code=2)


@app.command()
def waypoints(
    envs: str = typer.Option("1,2,3", "--envs", help="Environments: 1, 2, 3 (presets env1-env3)."),
    densities: str = typer.Option("0,1,2,5,10", "--densities", help="Barrel area percentages."),
    planners: str = typer.Option("B,R,W,S,reactive,WM", "--planners", help="Planners by name."),
    seeds: int = typer.Option(5, "--seeds", help="Seeds per cell: 0 .. N-1 (the paper ran one layout)."),
    backend: str = typer.Option("kinematic", "--backend", help="kinematic or mujoco."),
    battery_s: float = typer.Option(360.0, "--battery-s", help="Flight time before the battery ends [s]."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (default: local processes)."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Local worker processes (default: CPU count)."),
    out: Path = typer.Option(Path("out/reproduce"), "--out", help="Output folder (the CSV there is resumed)."),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Paper Table 5: % of waypoints reached per env x density x planner, several seeds.

    Writes OUT/waypoints.csv (one row per episode, appended as each ends; resumed),
    OUT/waypoints.md (the table beside the paper's values), OUT/waypoints.png and
    OUT/waypoints.json (configuration and versions).
    """
    from vinescout.experiments.waypoints import SweepError, SweepSpec, parse_list, run_sweep, write_summary
    from vinescout.sim.types import EpisodeConfig

    try:
        if workers is not None and workers < 1:
            raise SweepError(f"--workers must be >= 1, got {workers}")
        spec = SweepSpec(envs=parse_list(envs, int, "--envs"), densities=parse_list(densities, float, "--densities"),
                         planners=parse_list(planners, str, "--planners"), seeds=seeds, backend=backend,
                         episode=EpisodeConfig(battery_s=battery_s, exploring_s=min(300.0, battery_s)))
        report = run_sweep(spec, out, scheduler=scheduler, workers=workers, progress=progress)
    except (SweepError, ValueError) as exc:
        _fail(str(exc))
        return
    paths = write_summary(out, report.rows, spec)
    if report.dropped_lines:
        typer.secho(f"warning: dropped {report.dropped_lines} incomplete line at the end of the results file "
                    "(an interrupted write); its episode was run again", fg=typer.colors.YELLOW)
    typer.echo(f"{report.total} episodes: {report.done_before} already done, {report.ran} run now, "
               f"{report.failed} failed (recorded with their error)")
    typer.echo((out / "waypoints.md").read_text(encoding="utf-8"))
    typer.echo("wrote " + ", ".join(str(p) for p in [out / "waypoints.csv", *paths, out / "waypoints.json"]))


@app.command("astar-timing")
def astar_timing_cmd(
    repeats: int = typer.Option(200, "--repeats", help="Timed plans per fixture and metric."),
    out: Path = typer.Option(Path("out/reproduce"), "--out", help="Output folder."),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """A* time per plan, nodes and b* on the five irregular obstacles, W against S
    (paper: W up to 12x the time of S on the STM32). Writes astar_timing.json / .md."""
    import platform

    from vinescout.experiments.astar_timing import astar_timing, astar_timing_markdown
    from vinescout.io import write_output_set
    from vinescout.provenance import provenance

    try:
        rows = astar_timing(repeats)
    except ValueError as exc:
        _fail(str(exc))
        return
    machine = f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, one thread"
    md = astar_timing_markdown(rows, machine)
    blob = json.dumps({"repeats": repeats, "rows": rows, "provenance": provenance(("numpy", "numba"))}, indent=2,
                      allow_nan=False)
    try:
        write_output_set(out, {"astar_timing.json": lambda p: p.write_text(blob + "\n"),
                               "astar_timing.md": lambda p: p.write_text(md)})
    except OSError as exc:
        _fail(f"cannot write to {out}: {exc}")
        return
    typer.echo(json.dumps(rows, indent=2) if as_json else md)
    typer.echo(f"wrote {out / 'astar_timing.json'}, {out / 'astar_timing.md'}")


@app.command("tractor")
def tractor_cmd(
    counts: str = typer.Option("0,5,10,15,20,25,30,35,40,45,50", "--counts", help="Hotspot counts N."),
    runs: int = typer.Option(5, "--runs", help="Random draws per N (paper: 5)."),
    seed: int = typer.Option(0, "--seed", help="Run r of count N draws with default_rng([seed, N, r])."),
    env: str = typer.Option("field", "--env", help="Vineyard preset (paper: the 200x200 m field)."),
    placement: str = typer.Option("vines", "--placement", help="vines (in the canopies) or field (anywhere)."),
    speed: float = typer.Option(0.2, "--speed", help="Tractor speed in m/s (paper: 0.2)."),
    treatment_s: float = typer.Option(0.0, "--treatment-s", help="Treatment time per hotspot in s (paper: 0)."),
    time_limit_s: float = typer.Option(2.0, "--time-limit-s", help="OR-Tools time limit per tour in s."),
    out: Path = typer.Option(Path("out/reproduce"), "--out", help="Output folder."),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Paper "Complete system performance": tractor hours to treat N random hotspots
    (N = 0..50, 5 runs each) against the full pass of the field (~20 h; ~17 h at N = 50).
    Writes tractor.csv, tractor.md (table beside the paper), tractor.png and tractor.json."""
    import itertools

    from vinescout.experiments.tractor import TractorExperimentSpec, run_tractor_experiment, write_tractor_experiment
    from vinescout.provenance import provenance

    try:
        items = [t.strip() for t in counts.split(",") if t.strip()]
        if not items:
            raise ValueError("--counts: empty list")
        try:
            ns = tuple(int(t) for t in items)
        except ValueError:
            raise ValueError(f"--counts: expected comma-separated whole numbers, got {counts!r}") from None
        spec = TractorExperimentSpec(env=env, counts=ns, runs=runs, seed=seed, speed=speed, treatment_s=treatment_s,
                                     time_limit_s=time_limit_s, placement=placement)  # type: ignore[arg-type]
        report = None
        if progress:
            total = len(ns) * runs

            done = itertools.count(1)

            def report(row: dict) -> None:
                typer.echo(f"[{next(done)}/{total}] N={row['n_hotspots']} run {row['run']}: "
                           f"{row['tractor_hours']:.2f} h", err=True)
        result = run_tractor_experiment(spec, progress=report)
    except ValueError as exc:
        _fail(str(exc))
        return
    try:
        paths = write_tractor_experiment(out, result, provenance(("numpy", "scipy", "ortools")))
    except OSError as exc:
        _fail(f"cannot write to {out}: {exc}")
        return
    typer.echo((out / "tractor.md").read_text(encoding="utf-8"))
    typer.echo("wrote " + ", ".join(str(p) for p in paths))
