"""Writing figures: PNG, atomically. Figures are ``matplotlib.figure.Figure`` objects built
without pyplot, so importing the project never changes the process-wide backend."""

from __future__ import annotations

import os
from pathlib import Path

from matplotlib.figure import Figure

from vinescout.io import atomic_write


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 120) -> Path:
    return atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=dpi, bbox_inches="tight"))
