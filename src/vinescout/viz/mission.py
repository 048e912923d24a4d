"""The mission at a glance: field, every drone's flown path, crashes, hotspots true /
found / false, and the tractor's route."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from vinescout.mission.hotspots import match_hotspots
from vinescout.viz.world import plot_world


def plot_mission(result: Any) -> Figure:
    """``result`` is a ``mission.run.MissionResult``."""
    world = result.world
    fig, ax = plot_world(world, title="")
    fig.set_size_inches(10, 10 * world.height / world.width + 1.2)
    segs = [r.trajectory[:, 1:3] for r in result.sorties if len(r.trajectory) > 1]
    if segs:
        colours = [f"C{r.drone % 10}" for r in result.sorties if len(r.trajectory) > 1]
        ax.add_collection(LineCollection(segs, colors=colours, linewidths=0.7, alpha=0.8, zorder=3))
        ax.plot([], [], color="C0", lw=1, label="drone paths (colour per drone)")
    crash = np.array([(e["x"], e["y"]) for r in result.sorties for e in r.events if e["kind"] == "collision"])
    if len(crash):
        ax.scatter(crash[:, 0], crash[:, 1], marker="x", s=50, c="k", zorder=6, label=f"collisions ({len(crash)})")
    for path in result.tractor.paths:
        if len(path) > 1:
            ax.plot(path[:, 0], path[:, 1], color="#ff7f0e", lw=1.6, alpha=0.9, zorder=4)
    ax.plot([], [], color="#ff7f0e", lw=1.6, label=f"tractor route ({result.report['tractor_hours']:.2f} h)")
    truth = result.pests.hotspots_xy
    rep = result.reported_xy
    r = result.config.match_radius_m
    found, false = match_hotspots(truth, rep, match_radius=r)
    look = result.pests.plant_xy[~result.pests.is_hotspot]
    if len(look):
        ax.scatter(look[:, 0], look[:, 1], marker="o", s=16, facecolors="none", edgecolors="#bcbd22", zorder=5,
                   label=f"look-alike plants ({len(look)})")
    if len(truth):
        ax.scatter(truth[found, 0], truth[found, 1], marker="o", s=60, facecolors="none", edgecolors="#2ca02c",
                   linewidths=1.8, zorder=6, label=f"true hotspots found ({int(found.sum())})")
        ax.scatter(truth[~found, 0], truth[~found, 1], marker="o", s=60, facecolors="none", edgecolors="#d62728",
                   linewidths=1.8, zorder=6, label=f"true hotspots missed ({int((~found).sum())})")
    if len(rep):
        ax.scatter(rep[~false, 0], rep[~false, 1], marker="+", s=50, c="#1f77b4", zorder=7,
                   label=f"reported hotspots ({len(rep)})")
        ax.scatter(rep[false, 0], rep[false, 1], marker="+", s=50, c="#d62728", zorder=7,
                   label=f"false hotspots ({int(false.sum())})")
    rep_d = result.report
    ax.set_title(f"{world.name}: {rep_d['areas']} areas, {rep_d['drones']} drones, "
                 f"{rep_d['waypoints_reached_pct']:.1f} % waypoints, {rep_d['collisions']} collisions\n"
                 f"hotspots {rep_d['hotspots_found']}/{rep_d['hotspots_true']} found, {rep_d['hotspots_false']} false;"
                 f" tractor {rep_d['tractor_hours']:.2f} h vs full pass {rep_d['full_coverage_hours']:.2f} h")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=3, fontsize=8, frameon=False)
    return fig
