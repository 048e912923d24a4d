"""Top-down plot of a flown episode: world, planned path, flown trajectory and events."""

from __future__ import annotations

import numpy as np
from matplotlib.collections import LineCollection

from vinescout.sim.types import EpisodeResult
from vinescout.viz.world import plot_world
from vinescout.world.model import World

EVENT_STYLE = {
    "replan": dict(marker=".", s=18, c="#ff7f0e", label="replans"),
    "no_plan": dict(marker="s", s=28, c="#9467bd", label="no route"),
    "stuck": dict(marker="P", s=140, c="#e377c2", edgecolors="k", label="stuck"),
    "collision": dict(marker="X", s=160, c="#d62728", edgecolors="k", label="collision"),
}


def plot_episode(world: World, result: EpisodeResult, plan=None, ax=None, title: str | None = None,
                 zoom: tuple[float, float, float, float] | None = None):
    """World (with the true barrels), the planned path (thin grey), the flown trajectory
    coloured by time, waypoints reached (green) or missed (hollow), and the events."""
    fig, ax = plot_world(world, None, ax=ax, title="")
    if plan is not None:
        ax.plot(plan.path[:, 0], plan.path[:, 1], lw=0.7, c="0.35", ls="--", zorder=2, label="planned path")
    tr = result.trajectory
    if len(tr) > 1:
        seg = np.stack([tr[:-1, 1:3], tr[1:, 1:3]], axis=1)
        lc = LineCollection(seg, array=tr[:-1, 0], cmap="viridis", lw=1.6, zorder=4)
        ax.add_collection(lc)
        cb = fig.colorbar(lc, ax=ax, fraction=0.04, pad=0.02)
        cb.set_label("time [s]")
    w = result.waypoints
    ok = np.isfinite(result.reached_t)
    ax.scatter(w[ok, 0], w[ok, 1], s=16, c="#2ca02c", edgecolors="k", linewidths=0.4, zorder=5,
               label=f"reached {ok.sum()}/{len(w)}")
    ax.scatter(w[~ok, 0], w[~ok, 1], s=16, facecolors="none", edgecolors="k", linewidths=0.6, zorder=5,
               label="not reached")
    for kind, style in EVENT_STYLE.items():
        pts = np.array([(e.x, e.y) for e in result.events if e.kind == kind]).reshape(-1, 2)
        if len(pts):
            ax.scatter(pts[:, 0], pts[:, 1], zorder=6, **style)
    if zoom is not None:
        ax.set_xlim(zoom[0], zoom[2])
        ax.set_ylim(zoom[1], zoom[3])
    m = result.metrics()
    ax.set_title(title if title is not None else
                 f"{world.name}, planner {result.planner}, seed {result.seed}: {m['waypoints_reached']}/"
                 f"{m['waypoints_total']} waypoints, {m['end_reason']} at {m['flight_time_s']:.1f} s"
                 + (f" ({m['collision_with']})" if m["collision_with"] else ""))
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=4, fontsize=8, frameon=False)
    return fig, ax
