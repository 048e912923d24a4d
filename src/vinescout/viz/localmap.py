"""Local occupancy map plot in the paper's colours (Table 2 / Fig. "depth to occupancy").

Figures are built with ``matplotlib.figure.Figure`` (no pyplot, no global backend
change), so plotting works headless and from worker threads.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from vinescout.grid import CellClass
from vinescout.viz.figure import save_figure
from vinescout.sensing.localmap import LocalMap

CLASS_COLORS: dict[CellClass, str] = {
    CellClass.GLOBAL_PATH: "#8f3fbf",  # violet
    CellClass.FREE: "#3cb043",  # green
    CellClass.UNKNOWN: "#2f6fd6",  # blue
    CellClass.SAFETY: "#ff9f1c",  # orange
    CellClass.OBSTACLE: "#d62828",  # red
}
CLASS_LABELS: dict[CellClass, str] = {
    CellClass.GLOBAL_PATH: "global path",
    CellClass.FREE: "free",
    CellClass.UNKNOWN: "unknown",
    CellClass.SAFETY: "safety area",
    CellClass.OBSTACLE: "obstacle",
}


def _cmap() -> tuple[ListedColormap, BoundaryNorm]:
    classes = sorted(CLASS_COLORS)
    cmap = ListedColormap([CLASS_COLORS[c] for c in classes])
    norm = BoundaryNorm(np.arange(len(classes) + 1) - 0.5, cmap.N)
    return cmap, norm


def plot_local_map(
    local_map: LocalMap,
    *,
    local_path: np.ndarray | None = None,
    global_path: np.ndarray | None = None,
    source: tuple[int, int] | None = None,
    destination: tuple[int, int] | None = None,
    ax: Axes | None = None,
    title: str | None = None,
) -> Axes:
    """Draw the map's classes with axes in cell indices (u = col forward, v = row left).

    Paths are (N, 2) arrays of (row, col) cells: ``local_path`` solid black,
    ``global_path`` red dashed. ``source`` (white marker) defaults to the drone's cell,
    ``destination`` (black marker) to the last cell of ``local_path``.
    """
    if ax is None:
        fig = Figure(figsize=(5.6, 5.0), layout="constrained")
        ax = fig.add_subplot()
    classes = np.asarray(local_map.classes)
    n_rows, n_cols = classes.shape
    cmap, norm = _cmap()
    ax.imshow(classes, cmap=cmap, norm=norm, origin="lower", interpolation="nearest",
              extent=(-0.5, n_cols - 0.5, -0.5, n_rows - 0.5))
    handles = [Patch(color=CLASS_COLORS[c], label=CLASS_LABELS[c]) for c in sorted(CLASS_COLORS)]
    if global_path is not None and len(global_path):
        g = np.asarray(global_path).reshape(-1, 2)
        ax.plot(g[:, 1], g[:, 0], color="red", ls="--", lw=1.6)
        handles.append(Line2D([], [], color="red", ls="--", label="global path (planned)"))
    if local_path is not None and len(local_path):
        p = np.asarray(local_path).reshape(-1, 2)
        ax.plot(p[:, 1], p[:, 0], color="black", lw=1.8)
        handles.append(Line2D([], [], color="black", label="local path"))
        if destination is None:
            destination = (int(p[-1, 0]), int(p[-1, 1]))
    src = local_map.source_cell if source is None else source
    ax.plot(src[1], src[0], marker="o", ms=9, mfc="white", mec="black", ls="none")
    handles.append(Line2D([], [], marker="o", mfc="white", mec="black", ls="none", label="source"))
    if destination is not None:
        ax.plot(destination[1], destination[0], marker="s", ms=8, mfc="black", mec="white", ls="none")
        handles.append(Line2D([], [], marker="s", mfc="black", mec="white", ls="none", label="destination"))
    ax.set_xlim(-0.5, n_cols - 0.5)
    ax.set_ylim(-0.5, n_rows - 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("u (cells, forward)")
    ax.set_ylabel("v (cells, left)")
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    if title:
        ax.set_title(title)
    return ax


def save_local_map(path: str | os.PathLike, local_map: LocalMap, *, dpi: int = 120, **kwargs) -> Path:
    """Plot ``local_map`` (keyword arguments as ``plot_local_map``) and write a PNG atomically."""
    ax = plot_local_map(local_map, **kwargs)
    return save_figure(ax.figure, path, dpi)
