"""One flown episode from a scenario, and its output set: episode.json, episode.png and
(optionally) episode.gif, written together or not at all."""

from __future__ import annotations

import json
from pathlib import Path

from vinescout.mission.scenario import Scenario
from vinescout.sim.episode import run_episode
from vinescout.sim.types import EpisodeConfig, EpisodeResult
from vinescout.viewer.page import PAGE_NAME

OPTIONAL_MEMBERS = ("episode.gif", PAGE_NAME)
"""Members of a flight's folder that a run may not write: a flight without an animation
drops the old one, and the viewer page (``vinescout view``) shows the flight it was made
for, so a new flight removes it (``view`` makes it again)."""


def stale_members(out: str | Path, *, gif: bool) -> list[Path]:
    """The files of an earlier flight in ``out`` that :func:`write_flight` will remove."""
    return [Path(out) / n for n in OPTIONAL_MEMBERS if (Path(out) / n).is_file() and not (gif and n == "episode.gif")]


def fly(scenario: Scenario, planner: str = "W", *, backend: str = "kinematic", seed: int = 0,
        config: EpisodeConfig = EpisodeConfig(), progress=None) -> EpisodeResult:
    return run_episode(scenario.world, scenario.plan, planner, backend=backend, seed=seed, config=config,
                       progress=progress)


def episode_record(scenario: Scenario, result: EpisodeResult, provenance: dict) -> dict:
    """Everything about the flight as plain JSON: config, metrics, events, trajectory."""
    tr = result.trajectory
    return {
        "scenario": {"config": scenario.config.to_dict(), "summary": scenario.summary()},
        "episode": {"config": result.config.to_dict(), "seed": result.seed, "planner": result.planner,
                    "backend": result.backend},
        "metrics": result.metrics(),
        "timings_s": result.timings_s,
        "reached_t": [None if t != t else round(float(t), 3) for t in result.reached_t],
        "events": [e.to_dict() for e in result.events],
        "trajectory": {"columns": ["t", "x", "y", "z", "yaw", "speed"],
                       "every_s": result.config.dt * 5,
                       "rows": tr[::5].round(4).tolist()},
        "provenance": provenance,
    }


def write_flight(out: str | Path, scenario: Scenario, result: EpisodeResult, provenance: dict, *,
                 gif: bool = True, gif_fps: int = 10, gif_speedup: float | None = None,
                 gif_max_frames: int = 400) -> list[Path]:
    """``gif_speedup`` None: at least 4x real time, more for a long flight so that the
    animation keeps every sampled frame within ``gif_max_frames``."""
    from vinescout.io import write_output_set
    from vinescout.viz.episode import plot_episode

    record = episode_record(scenario, result, provenance)
    fig, _ = plot_episode(scenario.world, result, scenario.plan)
    writers = {
        "episode.json": lambda p: p.write_text(json.dumps(record, indent=1, allow_nan=False) + "\n", encoding="utf-8"),
        "episode.png": lambda p: fig.savefig(p, format="png", dpi=120, bbox_inches="tight"),
    }
    if gif:
        from vinescout.viz.animation import save_episode_gif

        speedup = gif_speedup or max(4.0, result.flight_time_s * gif_fps / (gif_max_frames - 2))
        writers["episode.gif"] = lambda p: save_episode_gif(p, scenario.world, result, scenario.plan, fps=gif_fps,
                                                            speedup=speedup, max_frames=gif_max_frames)
    return write_output_set(out, writers, optional=OPTIONAL_MEMBERS)
