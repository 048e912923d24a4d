"""Cell-cost schemes for A*: metric W (paper Table 2) and metric S (distance only)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.grid import CellClass


@dataclass(frozen=True)
class CostScheme:
    """Cost of entering a cell of each class. Obstacles are always ``inf``.

    The paper's values are the defaults; only their ranking matters, which is checked.
    """

    global_path: float = 0.0
    free: float = 25.0
    unknown: float = 50.0
    safety: float = 75.0

    def __post_init__(self) -> None:
        vals = (self.global_path, self.free, self.unknown, self.safety)
        if any(not np.isfinite(v) or v < 0 for v in vals):
            raise VinescoutError(f"CostScheme costs must be finite and >= 0, got {vals}")
        if not (self.global_path <= self.free <= self.unknown <= self.safety):
            raise VinescoutError(
                "CostScheme must keep the ranking global_path <= free <= unknown <= safety, "
                f"got {vals}"
            )

    def lookup(self) -> np.ndarray:
        """Cost per ``CellClass`` value, indexable by a class array."""
        return np.array([self.global_path, self.free, self.unknown, self.safety, np.inf])


METRIC_W = CostScheme()
"""The paper's weighted metric (Table 2)."""

Metric = Literal["W", "S"]
"""A* metric names: ``"W"`` weighs cells by class (Table 2), ``"S"`` is distance only.
Lower case is accepted at run time and normalized."""


def cell_costs(classes: np.ndarray, metric: Metric = "W", scheme: CostScheme = METRIC_W) -> np.ndarray:
    """Per-cell entry cost for ``astar`` from a ``CellClass`` array.

    ``metric="W"``: the scheme's class costs. ``metric="S"``: zero everywhere but obstacles
    (so A* minimises step length only). Obstacles are ``inf`` in both.
    """
    classes = np.asarray(classes)
    if classes.ndim != 2:
        raise VinescoutError(f"classes must be a 2-D array, got shape {classes.shape}")
    if not (np.issubdtype(classes.dtype, np.integer) or classes.dtype == bool):  # 1.5 is no class
        raise VinescoutError(f"classes must be an integer array of CellClass values, got dtype {classes.dtype}")
    if classes.size and (classes.min() < 0 or classes.max() > CellClass.OBSTACLE):
        raise VinescoutError("classes must hold CellClass values 0..4")
    metric = metric.upper()
    if metric == "W":
        return scheme.lookup()[classes]
    if metric == "S":
        return np.where(classes == CellClass.OBSTACLE, np.inf, 0.0)
    raise VinescoutError(f"metric must be 'W' or 'S', got {metric!r}")
