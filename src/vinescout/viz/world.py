"""Top-view plot of a vineyard world with its coverage path."""

from __future__ import annotations


import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Polygon as PolygonPatch

from vinescout.world.model import World


def plot_world(world: World, plan=None, ax=None, title: str | None = None, show_waypoints: bool = True):
    """Draw rows (green canopy), posts, barrels (brown), hotspots (red) and, if given,
    a ``CoveragePlan``: the dense path coloured by flight time and its waypoints.
    """
    if ax is None:
        size = 8.0
        fig = Figure(figsize=(size, size * world.height / world.width + 0.4))
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    xmin, ymin, xmax, ymax = world.bounds
    ax.add_patch(PolygonPatch(np.asarray(world.boundary.exterior.coords), fill=False, ec="0.3", lw=1.0))
    for row in world.rows:
        ax.add_patch(PolygonPatch(np.asarray(row.footprint.exterior.coords), fc="#3a7d2c", ec="none", alpha=0.85))
    for p in world.posts:
        ax.add_patch(CirclePatch((p.x, p.y), max(p.radius, 0.05), fc="0.25", ec="none"))
    for b in world.barrels:
        ax.add_patch(CirclePatch((b.x, b.y), b.radius, fc="#8b5a2b", ec="#4a2f14", lw=0.6))
    if world.hotspots:
        h = np.array([(s.x, s.y) for s in world.hotspots])
        ax.scatter(h[:, 0], h[:, 1], marker="X", s=60, c="#d62728", zorder=5, label="hotspots")
    if plan is not None:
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
