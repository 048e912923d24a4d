"""Parametric vineyard generator and the paper's environment presets."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from vinescout.world.model import Circle, VineRow, World


@dataclass(frozen=True)
class VineyardSpec:
    """Geometry of a block of straight, parallel vine rows.

    Rows run along ``orientation`` (radians, CCW from +x) and are centred across the
    block; ``headland`` is the free strip at both row ends where vehicles turn.
    """

    width: float = 40.0
    height: float = 40.0
    row_spacing: float = 2.8
    canopy_width: float = 0.6
    canopy_height: float = 1.8
    headland: float = 2.0
    post_spacing: float = 5.0
    post_radius: float = 0.05
    orientation: float = 0.0
    name: str = "vineyard"

    def __post_init__(self) -> None:
        checks = {
            "width": self.width > 0,
            "height": self.height > 0,
            "row_spacing": self.row_spacing > self.canopy_width > 0,
            "canopy_width": self.canopy_width > 0,
            "headland": 0 <= self.headland < self.width / 2,
            "post_spacing": self.post_spacing > 0,
            "post_radius": self.post_radius >= 0,
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"VineyardSpec: invalid {', '.join(bad)} in {self}")


PRESETS: dict[str, VineyardSpec] = {
    "env1": VineyardSpec(width=10.0, height=10.0, headland=1.5, name="env1"),
    "env2": VineyardSpec(width=20.0, height=20.0, headland=2.0, name="env2"),
    "env3": VineyardSpec(width=40.0, height=40.0, headland=2.0, name="env3"),
    "field": VineyardSpec(width=200.0, height=200.0, headland=4.0, name="field"),
}
"""The paper's Env 1/2/3 (10, 20, 40 m squares) and its 200x200 m vineyard."""


def preset(name: str) -> VineyardSpec:
    try:
        return PRESETS[name.lower()]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}") from None


def row_offsets(spec: VineyardSpec) -> np.ndarray:
    """Across-row coordinates of the row centrelines, centred in the block."""
    n = int(math.floor(spec.height / spec.row_spacing + 1e-9))
    if n < 1:
        raise ValueError(f"block height {spec.height} m holds no row at spacing {spec.row_spacing} m")
    first = (spec.height - (n - 1) * spec.row_spacing) / 2.0
    return first + spec.row_spacing * np.arange(n)


def generate_vineyard(spec: VineyardSpec | str = "env3") -> World:
    """Build the ``World`` of a vineyard block (rows and posts, no barrels or hotspots).

    The block is laid out with rows along +x in [0, width] x [0, height] and then
    rotated by ``orientation`` about its centre; bounds are the rotated block's box.
    """
    if isinstance(spec, str):
        spec = preset(spec)
    cx, cy = spec.width / 2.0, spec.height / 2.0
    c, s = math.cos(spec.orientation), math.sin(spec.orientation)

    def rot(x: float, y: float) -> tuple[float, float]:
        dx, dy = x - cx, y - cy
        return (float(cx + c * dx - s * dy), float(cy + s * dx + c * dy))

    x0, x1 = spec.headland, spec.width - spec.headland
    rows: list[VineRow] = []
    posts: list[Circle] = []
    n_posts = max(1, int(math.ceil((x1 - x0) / spec.post_spacing - 1e-9)))
    post_x = np.linspace(x0, x1, n_posts + 1)
    for y in row_offsets(spec):
        rows.append(VineRow(rot(x0, y), rot(x1, y), spec.canopy_width, spec.canopy_height))
        for px in post_x:
            posts.append(Circle(*rot(float(px), float(y)), spec.post_radius, spec.canopy_height))
    if spec.orientation == 0.0:
        bounds = (0.0, 0.0, spec.width, spec.height)
    else:
        corners = np.array([rot(0, 0), rot(spec.width, 0), rot(spec.width, spec.height), rot(0, spec.height)])
        bounds = (*corners.min(axis=0).tolist(), *corners.max(axis=0).tolist())
    return World(
        bounds=tuple(float(b) for b in bounds),
        rows=tuple(rows),
        posts=tuple(posts),
        row_spacing=spec.row_spacing,
        name=spec.name,
        meta={"spec": asdict(spec)},
    )
