"""Top-view plot of a vineyard world with its coverage path.

Shapes are drawn as one matplotlib collection per kind (canopies, posts, barrels), not one
patch each: a file with hundreds of thousands of barrels then draws in seconds instead
of hanging.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.collections import EllipseCollection, LineCollection, PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import PathPatch
from matplotlib.path import Path

from vinescout.world.model import Circle, World


def plot_world(world: World, plan: Any = None, *, ax: Any = None, title: str | None = None,
               show_waypoints: bool = True) -> tuple[Figure, Any]:
    """Draw the field outline (holes shaded), rows (green canopy), posts, barrels (brown),
    hotspots (red) and, if given, a ``CoveragePlan``: the dense path coloured by flight
    time and its waypoints.
    """
    if ax is None:
        size = 8.0
        fig = Figure(figsize=(size, size * world.height / world.width + 0.4))
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    xmin, ymin, xmax, ymax = world.bounds
    _draw_field(ax, world)
    canopies = [np.asarray(r.footprint.exterior.coords) for r in world.rows if not r.footprint.is_empty]
    if canopies:
        ax.add_collection(PolyCollection(canopies, facecolors="#3a7d2c", edgecolors="none", alpha=0.85))
    draw_circles(ax, world.posts, minimum=0.05, facecolors="0.25", edgecolors="none")
    draw_circles(ax, world.barrels, facecolors="#8b5a2b", edgecolors="#4a2f14", linewidths=0.6)
    if world.hotspots:
        h = np.array([(s.x, s.y) for s in world.hotspots])
        ax.scatter(h[:, 0], h[:, 1], marker="X", s=60, c="#d62728", zorder=5, label="hotspots")
    if plan is not None:
        _draw_plan(fig, ax, plan, show_waypoints=show_waypoints)
    ax.set_xlim(xmin - 0.5, xmax + 0.5)
    ax.set_ylim(ymin - 0.5, ymax + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    if title is None:
        title = f"{world.name}: {len(world.rows)} rows, {len(world.barrels)} barrels"
        if plan is not None:
            title += f"\ncoverage {plan.length:.0f} m, {plan.flight_time / 60:.1f} min at {plan.spec.speed:g} m/s"
    ax.set_title(title)
    if world.hotspots or plan is not None:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=3, fontsize=8, frameon=False)
    return fig, ax


def _draw_field(ax: Any, world: World) -> None:
    """The outline of every part and hole; what lies outside the field (holes, notches) is shaded."""
    polys = getattr(world.boundary, "geoms", [world.boundary])
    rings = [np.asarray(r.coords)[:, :2] for p in polys for r in (p.exterior, *p.interiors)]
    ax.add_collection(LineCollection(rings, colors="0.3", linewidths=1.0))
    if world.is_box:
        return
    xmin, ymin, xmax, ymax = world.bounds
    frame = np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax], [xmin, ymin]])
    verts = [frame] + [r[::-1] if _ccw(r) == _ccw(frame) else r for r in rings]  # even-odd: the field is the gap
    codes = [c for v in verts for c in [Path.MOVETO] + [Path.LINETO] * (len(v) - 2) + [Path.CLOSEPOLY]]
    ax.add_patch(PathPatch(Path(np.concatenate(verts), codes), facecolor="0.85", edgecolor="none", zorder=0))


def _ccw(ring: np.ndarray) -> bool:
    x, y = ring[:, 0], ring[:, 1]
    return float(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1])) > 0


def draw_circles(ax: Any, circles: tuple[Circle, ...], *, minimum: float = 0.0, **style: Any) -> None:
    """Circles of their true radius in data units (at least ``minimum``), as one collection
    (posts and barrels here and in the animation; ``style``: the collection's keywords)."""
    if not circles:
        return
    xyr = np.array([(c.x, c.y, c.radius) for c in circles], dtype=float)
    d = 2.0 * np.maximum(xyr[:, 2], minimum)
    ax.add_collection(EllipseCollection(d, d, np.zeros(len(d)), units="xy", offsets=xyr[:, :2],
                                        offset_transform=ax.transData, **style))


def _draw_plan(fig: Figure, ax: Any, plan: Any, *, show_waypoints: bool) -> None:
    xy = plan.path[:, :2]
    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))]) / plan.spec.speed
    pts = ax.scatter(xy[:, 0], xy[:, 1], c=t, s=1.5, cmap="viridis", zorder=3)
    ax.plot(xy[:, 0], xy[:, 1], lw=0.6, c="0.2", alpha=0.4, zorder=2)
    if show_waypoints:
        w = plan.waypoints
        ax.scatter(w[:, 0], w[:, 1], s=10, c="white", edgecolors="k", linewidths=0.5, zorder=4, label="waypoints")
    ax.scatter(*xy[0], marker="^", s=80, c="#1f77b4", edgecolors="k", zorder=6, label="start")
    cb = fig.colorbar(pts, ax=ax, fraction=0.04, pad=0.02)
    cb.set_label("flight time [s]")
