"""``vinescout reproduce ...``: the paper's routing results, regenerated beside its numbers.

Errors end as one line and exit 2 in the root command (``vinescout.cli.VinescoutGroup``);
options are checked as they are parsed (``vinescout.io.finite_option``, ``out_dir_option``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer

from vinescout.errors import VinescoutError
from vinescout.io import finite_option, json_text, out_dir_option

app = typer.Typer(help="Regenerate the paper's results (Table 5, A* timing, tractor hours) beside its numbers, "
                       "and the studies beyond it (the camera's lens).",
                  no_args_is_help=True)


def _out(help: str = "Output folder (created if missing; other files in it are left alone).") -> Any:
    return typer.Option(Path("out/reproduce"), "--out", callback=out_dir_option, help=help)


@app.command()
def waypoints(
    envs: str = typer.Option("1,2,3", "--envs", help="Environments: 1, 2, 3 (presets env1-env3)."),
    densities: str = typer.Option("0,1,2,5,10", "--densities", help="Barrel area percentages."),
    planners: str = typer.Option("B,R,W,S,reactive,WM,WMO,known,oracle,oracle-flown", "--planners",
                                 help="Planners by name; 'known' is the reference flight made with the barrels "
                                      "known, 'oracle' the most waypoints any route in the battery visits "
                                      "(computed, not flown), 'oracle-flown' that route flown with the barrels "
                                      "known (what this drone reaches knowing them)."),
    seeds: int = typer.Option(5, "--seeds", help="Seeds per cell: 0 .. N-1 (the paper ran one layout)."),
    backend: str = typer.Option("kinematic", "--backend", help="kinematic or mujoco."),
    battery_s: float = typer.Option(360.0, "--battery-s", callback=finite_option,
                                    help="Flight time before the battery ends (s)."),
    passage_margin: float = typer.Option(0.10, "--passage-margin", callback=finite_option,
                                         help="Room each side of the drone in the passage every layout keeps, in m "
                                              "(0: a gap the body fits)."),
    pose_noise: float = typer.Option(0.0, "--pose-noise", callback=finite_option,
                                     help="Std of the pose estimate's x/y error the planners fly on (m); each "
                                          "episode draws it from its seed."),
    pose_noise_yaw: float = typer.Option(0.0, "--pose-noise-yaw", callback=finite_option,
                                         help="Std of the pose estimate's yaw error (rad)."),
    pose_noise_tau: float = typer.Option(0.0, "--pose-noise-tau", callback=finite_option,
                                         help="Correlation time of that error (s): 0 draws it afresh at every "
                                              "estimate; > 0 lets it drift as a filtered estimate's does."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (default: local processes)."),
    workers: Optional[int] = typer.Option(None, "--workers",
                                          help="Local worker processes (default: CPU count; not with --scheduler)."),
    out: Path = _out("Output folder (its waypoints.csv is appended to and resumed; other files are left alone)."),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Paper Table 5: % of waypoints reached per env x density x planner, several seeds.

    Writes OUT/waypoints.csv (one row per episode, appended as each ends; resumed),
    OUT/waypoints.md (the table beside the paper's values), OUT/waypoints.png and
    OUT/waypoints.json (configuration and versions).
    """
    from vinescout.experiments.waypoints import (SweepError, SweepSpec, parse_list, run_sweep, table_figure,
                                                 table_markdown)
    from vinescout.sim.types import EpisodeConfig

    if workers is not None and workers < 1:
        raise SweepError(f"--workers must be >= 1, got {workers}")
    try:
        spec = SweepSpec(envs=parse_list(envs, int, "--envs", "environment numbers (1, 2, 3)"),
                         densities=parse_list(densities, float, "--densities"),
                         planners=parse_list(planners, str, "--planners", "planner names"), seeds=seeds,
                         backend=backend,
                         episode=EpisodeConfig(battery_s=battery_s, exploring_s=min(300.0, battery_s),
                                               pose_noise_xy=pose_noise, pose_noise_yaw=pose_noise_yaw,
                                               pose_noise_tau_s=pose_noise_tau),
                         passage_margin=passage_margin)
    except ValueError as exc:  # name the options the user typed, not the fields
        raise VinescoutError(_sweep_options(str(exc))) from exc
    report = run_sweep(spec, out, scheduler=scheduler, workers=workers, progress=progress)
    md = table_markdown(report.rows, spec)
    paths = _write_summary(out, "waypoints", md, table_figure(report.rows, spec), report.dropped_lines, "episode")
    typer.echo(f"{report.total} episodes: {report.done_before} already done, {report.ran} run now, "
               f"{report.failed} failed (recorded with their error)")
    typer.echo(md)
    typer.echo("wrote " + ", ".join(str(p) for p in [out / "waypoints.csv", *paths, out / "waypoints.json"]))


def _write_summary(out: Path, stem: str, md: str, fig, dropped_lines: int, unit: str) -> list[Path]:
    """A sweep's table and plot as one output set, and a warning for a cut-short results line."""
    from vinescout.io import figure_writer, text_writer, write_output_set

    paths = write_output_set(out, {f"{stem}.md": text_writer(md), f"{stem}.png": figure_writer(fig)})
    if dropped_lines:
        typer.secho(f"warning: dropped {dropped_lines} incomplete line at the end of the results file "
                    f"(an interrupted write); its {unit} was run again", fg=typer.colors.YELLOW, err=True)
    return paths


def _sweep_options(message: str) -> str:
    """``SweepSpec`` joins its problems with "; " and names fields: prefix each by its option."""
    options = (("envs", "--envs"), ("densities", "--densities"), ("planners", "--planners"), ("seeds", "--seeds"),
               ("backend", "--backend"), ("battery_s", "--battery-s"), ("exploring_s", "--battery-s"),
               ("passage_margin", "--passage-margin"), ("pose_noise_xy", "--pose-noise"),
               ("pose_noise_yaw", "--pose-noise-yaw"), ("pose_noise_tau_s", "--pose-noise-tau"))
    parts = []
    for part in message.removeprefix("EpisodeConfig: ").split("; "):
        opt = next((o for field, o in options if part.startswith(field)), None)
        parts.append(f"{opt}: {part}" if opt else part)
    return "; ".join(parts)


@app.command("astar-timing")
def astar_timing_cmd(
    repeats: int = typer.Option(200, "--repeats", help="Timed plans per fixture and metric."),
    out: Path = _out(),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """A* time per plan, nodes and b* on the five irregular obstacles, W against S
    (paper: W up to 12x the time of S on the STM32). Writes astar_timing.json / .md."""
    import platform

    from vinescout.experiments.astar_timing import astar_timing, astar_timing_markdown
    from vinescout.io import json_writer, text_writer, write_output_set
    from vinescout.provenance import provenance

    try:
        rows = astar_timing(repeats)
    except ValueError as exc:
        raise VinescoutError(f"--repeats: {exc}") from exc
    machine = f"{platform.processor() or platform.machine()}, Python {platform.python_version()}, one thread"
    md = astar_timing_markdown(rows, machine)
    record = {"repeats": repeats, "rows": rows, "provenance": provenance(("numpy", "numba"))}
    paths = write_output_set(out, {"astar_timing.json": json_writer(record), "astar_timing.md": text_writer(md)})
    typer.echo(json_text(rows).rstrip("\n") if as_json else md)
    typer.echo("wrote " + ", ".join(str(p) for p in paths), err=as_json)  # stdout holds the JSON alone


@app.command("tractor")
def tractor_cmd(
    counts: str = typer.Option("0,5,10,15,20,25,30,35,40,45,50", "--counts", help="Hotspot counts N."),
    runs: int = typer.Option(5, "--runs", help="Random draws per N (paper: 5); runs x counts at most 100000."),
    seed: int = typer.Option(0, "--seed", help="Run r of count N draws with default_rng((seed, N, r))."),
    env: str = typer.Option("field", "--env", help="Built-in field: field (one 200x200 m block) or blocks (the mission's 5x5 blocks with alleys)."),
    placement: str = typer.Option("vines", "--placement", help="vines (in the canopies) or field (anywhere)."),
    speed: float = typer.Option(0.2, "--speed", callback=finite_option, help="Tractor speed in m/s (paper: 0.2)."),
    treatment_s: float = typer.Option(0.0, "--treatment-s", callback=finite_option,
                                      help="Treatment time per hotspot in s (paper: 0)."),
    time_limit_s: float = typer.Option(2.0, "--time-limit-s", callback=finite_option,
                                       help="OR-Tools time limit per tour in s."),
    out: Path = _out(),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Paper "Complete system performance": tractor hours to treat N random hotspots
    (N = 0..50, 5 runs each) against the full pass of the field (~20 h; ~17 h at N = 50).
    Writes tractor.csv, tractor.md (table beside the paper), tractor.png and tractor.json."""
    import itertools

    from vinescout.experiments.tractor import TractorExperimentSpec, run_tractor_experiment, write_tractor_experiment
    from vinescout.experiments.waypoints import parse_list
    from vinescout.provenance import provenance

    ns = parse_list(counts, int, "--counts", "whole numbers")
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
    paths = write_tractor_experiment(out, result, provenance(("numpy", "scipy", "ortools")))
    typer.echo((out / "tractor.md").read_text(encoding="utf-8"))
    typer.echo("wrote " + ", ".join(str(p) for p in paths))


@app.command("onboard-timing")
def onboard_timing_cmd(
    out: Path = _out(),
    as_json: bool = typer.Option(False, "--json", help="Print only the JSON summary."),
) -> None:
    """The C planner on an emulated STM32F405 (QEMU, -icount): per plan time at 168 MHz for
    W and S on the five fixtures and the recorded encounters, identity with the Python
    planner (paper: < 170 ms, W up to 12x S). Writes onboard_timing.json / .md / .png."""
    from vinescout.experiments.onboard_timing import onboard_timing, timing_figure, timing_markdown
    from vinescout.io import figure_writer, json_writer, text_writer, write_output_set
    from vinescout.onboard.build import OnboardBuildError
    from vinescout.provenance import provenance

    try:
        rec = onboard_timing()
    except OnboardBuildError as exc:
        raise VinescoutError(str(exc)) from exc
    md = timing_markdown(rec)
    full = {**{k: v for k, v in rec.items() if k != "_per_vector"}, "per_vector": rec["_per_vector"],
            "provenance": provenance(("numpy", "numba"))}
    paths = write_output_set(out, {"onboard_timing.json": json_writer(full), "onboard_timing.md": text_writer(md),
                                   "onboard_timing.png": figure_writer(timing_figure(rec))})
    if as_json:
        summary = {k: rec[k] for k in ("vectors", "identical", "w_over_s_max", "w_over_s_median", "map_share",
                                       "cpi_range", "clock_hz", "build")}
        summary.update({m: {k: rec[m][k] for k in ("median_ms", "p95_ms", "max_ms", "plans")} for m in ("W", "S")})
        summary["float64"] = {k: v for k, v in rec["float64"].items() if k != "cases"}
        summary["files"] = [str(p) for p in paths]
        typer.echo(json_text(summary, indent=None), nl=False)
        return
    typer.echo(md)
    typer.echo("wrote " + ", ".join(str(p) for p in paths))


@app.command("camera")
def camera_cmd(
    hfovs: str = typer.Option("10.39,14,18,22,26", "--hfovs",
                              help="Lens fields of view to compare (degrees across the image's 320 px side)."),
    fps: str = typer.Option("6.8", "--fps", help="Frame rates to compare (frames per second per camera)."),
    seeds: int = typer.Option(4, "--seeds", help="Mission seeds: 0 .. N-1."),
    config: Optional[Path] = typer.Option(None, "--config", help="Mission TOML file (as for vinescout mission): "
                                          "the field, pests, detector and the rig whose lenses are varied."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (default: local processes)."),
    workers: Optional[int] = typer.Option(None, "--workers",
                                          help="Local worker processes (default: CPU count; not with --scheduler)."),
    out: Path = _out("Output folder (its camera.csv is appended to and resumed; other files are left alone)."),
    progress: bool = typer.Option(True, "--progress/--no-progress"),
) -> None:
    """Beyond the paper: the mission's hotspot recall and false hotspots against the
    cameras' lens (and frame rate), each seed's flights filmed with every lens.

    Writes OUT/camera.csv (one row per seed and lens, appended as each seed ends; resumed),
    OUT/camera.md (the table, best lens marked), OUT/camera.png and OUT/camera.json.
    """
    from vinescout.experiments.camera import CameraStudySpec, run_camera_study, table_figure, table_markdown
    from vinescout.experiments.waypoints import parse_list
    from vinescout.mission.config import load_config
    from vinescout.mission.run import MissionConfig

    if workers is not None and workers < 1:
        raise VinescoutError(f"--workers must be >= 1, got {workers}")
    mission = load_config(config) if config is not None else MissionConfig()
    spec = CameraStudySpec(hfovs=parse_list(hfovs, float, "--hfovs"), fps=parse_list(fps, float, "--fps"),
                           seeds=seeds, mission=mission)
    report = run_camera_study(spec, out, scheduler=scheduler, workers=workers, progress=progress,
                              inputs={"config": config})
    md = table_markdown(report.rows, spec)
    paths = _write_summary(out, "camera", md, table_figure(report.rows, spec), report.dropped_lines, "seed")
    typer.echo(f"{report.seeds} seeds: {report.done_before} already done, {report.ran} run now")
    typer.echo(md)
    typer.echo("wrote " + ", ".join(str(p) for p in [out / "camera.csv", *paths, out / "camera.json"]))
