"""Heat map of the maximum detectable obstacle speed over distance and object side."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from vinescout.viz.figure import save_figure
from vinescout.sensing.speed import PAPER_DISTANCES, PAPER_SIDES, speed_grid
from vinescout.sensing.tof import ToFSpec


def plot_speed_heatmap(
    distances: np.ndarray = PAPER_DISTANCES,
    sides: np.ndarray = PAPER_SIDES,
    *,
    spec: ToFSpec = ToFSpec(),
    crossing: str = "diagonal",
    annotate: bool = True,
    ax: Axes | None = None,
    title: str | None = None,
) -> Axes:
    """Cells: distance (x) by object side O_side (y), coloured and labelled in m/s."""
    if ax is None:
        fig = Figure(figsize=(7.0, 5.0), layout="constrained")
        ax = fig.add_subplot()
    d = np.asarray(distances, dtype=float)
    o = np.asarray(sides, dtype=float)
    v = speed_grid(d, o, spec, crossing=crossing)
    im = ax.imshow(v, origin="lower", cmap="viridis", aspect="auto", interpolation="nearest")
    ax.set_xticks(np.arange(len(d)), [f"{x:.2f}" for x in d], rotation=45)
    ax.set_yticks(np.arange(len(o)), [f"{x:.2f}" for x in o])
    ax.set_xlabel("distance from the sensor (m)")
    ax.set_ylabel("$O_\\mathrm{side}$ (m)")
    ax.figure.colorbar(im, ax=ax, label="max detectable speed (m/s)")
    if annotate:
        mid = (np.nanmin(v) + np.nanmax(v)) / 2.0
        for i in range(v.shape[0]):
            for j in range(v.shape[1]):
                ax.text(j, i, f"{v[i, j]:.1f}", ha="center", va="center", fontsize=7,
                        color="black" if v[i, j] > mid else "white")
    ax.set_title(title or f"max detectable speed, {spec.rate_hz:g} Hz ({v.min():.1f}-{v.max():.1f} m/s)")
    return ax


def save_speed_heatmap(path: str | os.PathLike, *, dpi: int = 120, **kwargs) -> Path:
    """Plot the heat map (keyword arguments as ``plot_speed_heatmap``) and write a PNG atomically."""
    ax = plot_speed_heatmap(**kwargs)
    return save_figure(ax.figure, path, dpi)
