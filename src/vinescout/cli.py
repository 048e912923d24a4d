"""The ``vinescout`` command: a thin layer over the library."""

from __future__ import annotations

import typer

from vinescout.detection.cli import app as detect_app

app = typer.Typer(
    help="vinescout: nano-drone vineyard scouting, onboard A* obstacle avoidance, "
    "beetle detection and ground-vehicle hotspot routing.",
    no_args_is_help=True,
    add_completion=False,
)
app.add_typer(detect_app, name="detect")


def main() -> None:  # pragma: no cover - entry point
    app()
