"""Animated GIF of one flown episode: a top-down view that follows the drone, beside its
most recent local map with the route flown from then on.

Speed: everything static (rows, posts, barrels, planned path, legends, the map panel's
axes) is built once and rendered once into a background; each frame restores it and
draws only what moves (trail, drone, field of view, waypoints, events, map image,
titles), plus the world panel itself when it follows the drone. Figures are
``matplotlib.figure.Figure`` objects (no pyplot), so this runs headless and in worker
processes. The GIF is written atomically: it appears whole or not at all.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.colors import BoundaryNorm, ListedColormap, to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon, Rectangle, Wedge
from PIL import Image

from vinescout.errors import VinescoutError
from vinescout.geometry import world_to_body
from vinescout.io import atomic_write
from vinescout.sensing.localmap import LocalMap
from vinescout.sensing.tof import ToFSpec
from vinescout.sim.types import EpisodeResult
from vinescout.viz.episode import EVENT_STYLE
from vinescout.viz.localmap import CLASS_COLORS, CLASS_LABELS
from vinescout.viz.world import draw_circles
from vinescout.world.model import World

if TYPE_CHECKING:
    from vinescout.planning.coverage import CoveragePlan

#: Figure sizes (inches) with and without the local-map panel; frame pixels = size * dpi.
FIGSIZE_WITH_MAP = (10.0, 5.0)
FIGSIZE_WORLD_ONLY = (5.5, 5.0)
#: Event kinds drawn as markers (a reached waypoint turns green; the end shows in the title).
EVENT_STYLES = {**EVENT_STYLE, "give_up": dict(marker="v", s=120, c="#7f7f7f", edgecolors="k", label="gave up")}
_TRAIL = "#1f77b4"
_FOV_FACE, _FOV_EDGE = "#ffd400", "#b38f00"
_REACHED, _OPEN = to_rgba("#2ca02c"), to_rgba("white")
_MAX_GIF_FPS = 50.0  # GIF delays are in 1/100 s, and viewers slow down anything under 2/100 s


class FrameCapWarning(UserWarning):
    """The episode needed more frames than ``max_frames``; some were dropped."""


@dataclass(frozen=True, eq=False)
class FramePlan:
    """Which trajectory samples become frames (``indices``), and how many the requested
    rate asked for before the cap (``requested``)."""

    indices: np.ndarray
    requested: int

    @property
    def dropped(self) -> int:
        return self.requested - len(self.indices)


def plan_frames(t: np.ndarray, fps: float, speedup: float, max_frames: int) -> FramePlan:
    """Sample times ``t`` (s) every ``speedup / fps`` simulated seconds, always ending on
    the last sample; beyond ``max_frames``, keep that many evenly spaced (first and last kept).

    A rate above the trajectory's own would repeat samples (and GIF writers merge
    identical frames), so it is refused.
    """
    t = np.asarray(t, dtype=float)
    if len(t) == 0:
        raise VinescoutError("plan_frames: the trajectory is empty")
    step = speedup / fps
    if len(t) > 1:
        dt = float(np.median(np.diff(t)))
        if step < dt * (1 - 1e-6):
            raise VinescoutError(f"plan_frames: {1 / step:g} frames per simulated second exceed the trajectory's "
                             f"{1 / dt:g} Hz; lower fps or raise speedup")
    grid = t[0] + step * np.arange(math.ceil((t[-1] - t[0]) / step - 1e-9))  # strictly before the end
    idx = np.unique(np.r_[np.searchsorted(t, grid + 1e-9, side="right") - 1, len(t) - 1].clip(0))
    requested = len(idx)
    if requested > max_frames:
        idx = idx[np.linspace(0, requested - 1, max_frames).round().astype(np.int64)]
    return FramePlan(idx, requested)


# --- left panel: the world around the drone -------------------------------------------


def _draw_static_world(ax: Axes, world: World, plan: CoveragePlan | None) -> None:
    """Rows, posts, barrels and the planned path: one collection each, whatever their number."""
    xmin, ymin, xmax, ymax = world.bounds
    ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, ec="0.3", lw=1.0, zorder=1))
    rows = [np.asarray(r.footprint.exterior.coords) for r in world.rows]
    if rows:
        ax.add_collection(PolyCollection(rows, facecolors="#3a7d2c", edgecolors="none", alpha=0.85, zorder=1))
    draw_circles(ax, world.posts, minimum=0.05, facecolors="0.25", edgecolors="none", zorder=2)
    draw_circles(ax, world.barrels, facecolors="#8b5a2b", edgecolors="#4a2f14", linewidths=0.6, zorder=2)
    if world.hotspots:
        h = np.array([(s.x, s.y) for s in world.hotspots])
        ax.scatter(h[:, 0], h[:, 1], marker="X", s=50, c="#d62728", zorder=3)
    if plan is not None and len(plan.path):
        ax.plot(plan.path[:, 0], plan.path[:, 1], lw=0.7, c="0.35", ls="--", zorder=3)


def _drone_outline(x: float, y: float, yaw: float, length: float) -> np.ndarray:
    """A dart pointing along ``yaw`` (nose, wing tip, notch, wing tip), ``length`` metres long."""
    body = np.array([[0.6, 0.0], [-0.4, 0.4], [-0.2, 0.0], [-0.4, -0.4]]) * length
    c, s = math.cos(yaw), math.sin(yaw)
    return body @ np.array([[c, s], [-s, c]]) + (x, y)


def _world_legend_handles(result: EpisodeResult, tof: ToFSpec, has_plan: bool) -> list[Artist]:
    """Legend entries, listing only the event kinds this episode has (no clutter)."""
    h: list[Artist] = [Line2D([], [], c=_TRAIL, lw=1.5, label="flown")]
    if has_plan:
        h.append(Line2D([], [], c="0.35", lw=0.7, ls="--", label="planned"))
    h += [Line2D([], [], marker="o", ls="none", mfc=_REACHED, mec="k", mew=0.5, ms=5, label="waypoint reached"),
          Patch(fc=_FOV_FACE, ec=_FOV_EDGE, alpha=0.5, label=f"ToF {tof.fov_deg:g}°, {tof.max_range:g} m")]
    kinds = {e.kind for e in result.events}
    for kind, s in EVENT_STYLES.items():
        if kind in kinds:
            h.append(Line2D([], [], ls="none", marker=s["marker"], mfc=s["c"], mec=s.get("edgecolors", s["c"]),
                            ms=7 if s["s"] > 50 else 4, label=s["label"]))
    return h


class _WorldPanel:
    """Top-down view: the static world, then per frame the trail, drone, field of view,
    reached waypoints and events so far. Worlds larger than twice ``window_m`` are shown
    in a ``window_m`` square that follows the drone (``follow``), smaller ones whole."""

    def __init__(self, ax: Axes, world: World, result: EpisodeResult, plan: CoveragePlan | None, tof: ToFSpec,
                 window_m: float):
        self.ax, self.tof, self.window = ax, tof, window_m
        self.traj = np.asarray(result.trajectory, dtype=float)
        xmin, ymin, xmax, ymax = world.bounds
        self.bounds = (xmin - 0.5, ymin - 0.5, xmax + 0.5, ymax + 0.5)
        self.follow = max(world.width, world.height) > 2.0 * window_m
        span = window_m if self.follow else max(world.width, world.height)
        self.marker_len = 0.035 * span
        _draw_static_world(ax, world, plan)
        w = np.asarray(result.waypoints, dtype=float).reshape(len(result.waypoints), -1)[:, :2]
        self.reached_t = np.asarray(result.reached_t, dtype=float)
        self.wps = ax.scatter(w[:, 0], w[:, 1], s=14, facecolors="white", edgecolors="k", linewidths=0.5, zorder=4)
        (self.trail,) = ax.plot([], [], c=_TRAIL, lw=1.5, zorder=5)
        self.fov = ax.add_patch(Wedge((0, 0), tof.max_range, 0, 0, fc=_FOV_FACE, ec=_FOV_EDGE, lw=0.6, alpha=0.3,
                                      zorder=6))
        self.events = []  # (times, points, scatter) per event kind that occurs
        for kind, style in EVENT_STYLES.items():
            ev = [e for e in result.events if e.kind == kind]
            if ev:
                self.events.append((np.array([e.t for e in ev]), np.array([(e.x, e.y) for e in ev]),
                                    ax.scatter([], [], zorder=7, **style)))
        self.drone = ax.add_patch(Polygon(_drone_outline(0, 0, 0, self.marker_len), closed=True, fc=_TRAIL,
                                          ec="k", lw=0.8, zorder=8))
        self.moving: list[Artist] = [self.wps, self.trail, self.fov, *(e[2] for e in self.events), self.drone]
        for a in self.moving:
            a.set_animated(True)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x east [m]")
        ax.set_ylabel("y north [m]")
        ax.set_xlim(self.bounds[0], self.bounds[2])
        ax.set_ylim(self.bounds[1], self.bounds[3])

    def update(self, i: int) -> None:
        """Show the state at trajectory sample ``i``."""
        t, x, y, _, yaw = self.traj[i, :5]
        self.trail.set_data(self.traj[: i + 1, 1], self.traj[: i + 1, 2])
        self.drone.set_xy(_drone_outline(x, y, yaw, self.marker_len))
        half = self.tof.fov_deg / 2.0
        self.fov.set_center((x, y))
        self.fov.set_theta1(math.degrees(yaw) - half)
        self.fov.set_theta2(math.degrees(yaw) + half)
        done = self.reached_t <= t + 1e-9
        self.wps.set_facecolors(np.where(done[:, None], _REACHED, _OPEN))
        for times, xy, art in self.events:
            art.set_offsets(xy[: np.searchsorted(times, t + 1e-9, side="right")])
        if self.follow:
            self._centre_on(x, y)

    def _centre_on(self, x: float, y: float) -> None:
        """A ``window`` square around the drone, slid back inside the field near its edges."""
        half = self.window / 2.0
        (a0, b0), (a1, b1) = (self.bounds[0], self.bounds[2]), (self.bounds[1], self.bounds[3])
        cx = min(max(x, a0 + half), b0 - half) if b0 - a0 > self.window else (a0 + b0) / 2.0
        cy = min(max(y, a1 + half), b1 - half) if b1 - a1 > self.window else (a1 + b1) / 2.0
        self.ax.set_xlim(cx - half, cx + half)
        self.ax.set_ylim(cy - half, cy + half)

    def draw(self, fig: Figure) -> None:
        """Draw what changed: the whole panel when it follows the drone, then the moving artists."""
        if self.follow:
            fig.draw_artist(self.ax)  # skips the animated artists
        for a in self.moving:
            self.ax.draw_artist(a)


# --- right panel: the latest local map ------------------------------------------------


def _class_cmap() -> tuple[ListedColormap, BoundaryNorm]:
    classes = sorted(CLASS_COLORS)
    cmap = ListedColormap([CLASS_COLORS[c] for c in classes])
    return cmap, BoundaryNorm(np.arange(len(classes) + 1) - 0.5, cmap.N)


def _route_in_cells(local_map: LocalMap, route) -> tuple[np.ndarray, np.ndarray]:
    """World route (N, >=2) -> continuous (u, v) plot coordinates of the map's cells
    (cell centres at integers, as the image is drawn)."""
    if route is None or len(route) == 0:
        return np.empty(0), np.empty(0)
    body = world_to_body(local_map.pose, np.asarray(route, dtype=float)[:, :2])
    g = local_map.grid
    return (body[:, 0] - g.origin[0]) / g.cell - 0.5, (body[:, 1] - g.origin[1]) / g.cell - 0.5


class _MapPanel:
    """The last recorded local map at or before the frame's time (body frame, forward to
    the right, paper's colours) and the route flown from when it was built."""

    def __init__(self, ax: Axes, maps: tuple):
        self.ax, self.maps = ax, maps
        self.times = np.array([m[0] for m in maps], dtype=float)
        first: LocalMap = maps[0][1]
        n_rows, n_cols = np.asarray(first.classes).shape
        cmap, norm = _class_cmap()
        self.image = ax.imshow(np.asarray(first.classes), cmap=cmap, norm=norm, origin="lower",
                               interpolation="nearest", extent=(-0.5, n_cols - 0.5, -0.5, n_rows - 0.5))
        (self.route,) = ax.plot([], [], c="black", lw=1.8)
        src = first.source_cell
        (self.source,) = ax.plot(src[1], src[0], marker="o", ms=8, mfc="white", mec="black", ls="none")
        self.title = ax.set_title("", fontsize=9)
        self.moving: list[Artist] = [self.image, self.route, self.source, self.title]
        for a in self.moving:
            a.set_animated(True)
        ax.set_xlim(-0.5, n_cols - 0.5)
        ax.set_ylim(-0.5, n_rows - 0.5)
        ax.set_aspect("equal")
        ax.set_xlabel("u (cells, forward)")
        ax.set_ylabel("v (cells, left)")
        handles: list[Artist] = [Patch(color=CLASS_COLORS[c], label=CLASS_LABELS[c]) for c in sorted(CLASS_COLORS)]
        handles += [Line2D([], [], c="black", lw=1.8, label="route flown\nfrom map time"),
                    Line2D([], [], marker="o", mfc="white", mec="black", ls="none", label="drone at map time")]
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, frameon=False)

    def update(self, t: float) -> None:
        """Show the last map recorded at or before ``t`` (none before the first)."""
        k = int(np.searchsorted(self.times, t + 1e-9, side="right")) - 1
        for a in (self.image, self.route, self.source):
            a.set_visible(k >= 0)
        if k < 0:
            self.title.set_text("no local map yet")
            return
        tm, local_map, route = self.maps[k]
        self.image.set_data(np.asarray(local_map.classes))
        self.route.set_data(*_route_in_cells(local_map, route))
        self.title.set_text(f"local map at t = {tm:.2f} s")

    def draw(self, fig: Figure) -> None:
        for a in self.moving:
            self.ax.draw_artist(a)


# --- frames and file ------------------------------------------------------------------


def _title(world: World, result: EpisodeResult, t: float, last: bool) -> str:
    n = int((np.asarray(result.reached_t) <= t + 1e-9).sum())
    text = f"{world.name} · planner {result.planner} · t = {t:6.2f} s · waypoints {n}/{result.waypoints_total}"
    if last:
        text += f" · {result.end_reason.value}" + (f" ({result.collision_with})" if result.collision_with else "")
    return text


class _Animation:
    """The figure, its panels and the cached background; ``frame(i)`` renders one frame."""

    def __init__(self, world: World, result: EpisodeResult, plan: CoveragePlan | None, tof: ToFSpec,
                 window_m: float, dpi: float):
        self.world, self.result = world, result
        with_map = len(result.maps) > 0
        # fixed axes positions (no layout engine): every frame has the same geometry
        self.fig = Figure(figsize=FIGSIZE_WITH_MAP if with_map else FIGSIZE_WORLD_ONLY, dpi=dpi)
        rect = (0.07, 0.22, 0.40, 0.68) if with_map else (0.13, 0.22, 0.80, 0.68)
        ax_w = self.fig.add_axes(rect)
        self.world_panel = _WorldPanel(ax_w, world, result, plan, tof, window_m)
        self.map_panel = _MapPanel(self.fig.add_axes((0.56, 0.22, 0.28, 0.68)), result.maps) if with_map else None
        self.fig.legend(handles=_world_legend_handles(result, tof, plan is not None), loc="upper center",
                        bbox_to_anchor=(rect[0] + rect[2] / 2, 0.115), ncol=3, fontsize=7, frameon=False)
        self.title = self.fig.text(0.5, 0.96, "", ha="center", va="center", fontsize=10, family="monospace",
                                   animated=True)
        self.canvas = FigureCanvasAgg(self.fig)
        self.background = None

    def _capture_background(self, i: int) -> None:
        """Render everything static once (the world panel too, unless it moves with the drone)."""
        self.world_panel.update(i)
        ax_w = self.world_panel.ax
        ax_w.apply_aspect()
        ax_w.set_visible(not self.world_panel.follow)
        self.canvas.draw()
        ax_w.set_visible(True)
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    def frame(self, i: int, *, last: bool) -> Image.Image:
        """Trajectory sample ``i`` as a palette image (1 byte a pixel, so hundreds fit in memory)."""
        if self.background is None:
            self._capture_background(i)
        t = float(self.result.trajectory[i, 0])
        self.world_panel.update(i)
        if self.map_panel is not None:
            self.map_panel.update(t)
        self.title.set_text(_title(self.world, self.result, t, last))
        self.canvas.restore_region(self.background)
        self.world_panel.draw(self.fig)
        if self.map_panel is not None:
            self.map_panel.draw(self.fig)
        self.fig.draw_artist(self.title)
        rgba = Image.frombuffer("RGBA", self.canvas.get_width_height(), self.canvas.buffer_rgba(), "raw", "RGBA",
                                0, 1)
        return rgba.convert("RGB").quantize(255, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)

    def frames(self, indices: np.ndarray) -> Iterator[Image.Image]:
        for k, i in enumerate(indices):
            yield self.frame(int(i), last=k == len(indices) - 1)


def _write_gif(path: Path, frames: Iterator[Image.Image], duration_ms: int) -> None:
    """Frames are rendered while Pillow consumes them, so only its copies are held."""
    first = next(frames)
    first.save(path, format="GIF", save_all=True, append_images=frames, duration=duration_ms, loop=0)


def _check_args(fps: float, speedup: float, max_frames: int, dpi: float, window_m: float) -> None:
    problems = []
    if not (math.isfinite(fps) and 0 < fps <= _MAX_GIF_FPS):
        problems.append(f"fps must be in (0, {_MAX_GIF_FPS:g}], got {fps!r}")
    for name, v in (("speedup", speedup), ("dpi", dpi), ("window_m", window_m)):
        if not (math.isfinite(v) and v > 0):
            problems.append(f"{name} must be a finite number > 0, got {v!r}")
    if isinstance(max_frames, bool) or int(max_frames) != max_frames or max_frames < 2:
        problems.append(f"max_frames must be an integer >= 2, got {max_frames!r}")
    if problems:
        raise VinescoutError("save_episode_gif: " + "; ".join(problems))


def save_episode_gif(
    path: str | os.PathLike,
    world: World,
    result: EpisodeResult,
    plan: CoveragePlan | None = None,
    *,
    fps: float = 10.0,
    speedup: float = 4.0,
    max_frames: int = 400,
    dpi: float = 80.0,
    window_m: float = 10.0,
    tof: ToFSpec = ToFSpec(),
) -> Path:
    """Write an animated GIF of ``result`` flown in ``world`` and return its path.

    ``plan`` (the episode's ``CoveragePlan``) adds the dashed planned path. Frames sample
    the trajectory every ``speedup / fps`` simulated seconds and play at ``fps``, i.e.
    ``speedup`` times real time, the last frame on the episode's end. More than
    ``max_frames`` are thinned to ``max_frames`` evenly spaced ones, with a
    ``FrameCapWarning`` saying how many were dropped. Worlds larger than twice
    ``window_m`` are shown in a ``window_m`` square that follows the drone. With no
    recorded maps (see ``EpisodeConfig.record_maps_every_s``) only the world panel is
    drawn. Frames are ``FIGSIZE_WITH_MAP`` (or ``FIGSIZE_WORLD_ONLY``) times ``dpi`` pixels.
    """
    _check_args(fps, speedup, max_frames, dpi, window_m)
    traj = np.asarray(result.trajectory, dtype=float)
    if traj.ndim != 2 or len(traj) == 0:
        raise VinescoutError("save_episode_gif: the episode has no trajectory")
    frames = plan_frames(traj[:, 0], fps, speedup, int(max_frames))
    if frames.dropped:
        effective = speedup * frames.requested / len(frames.indices)
        warnings.warn(f"save_episode_gif: {frames.requested} frames at {fps:g} fps x{speedup:g} exceed "
                      f"max_frames={max_frames}; kept {len(frames.indices)} evenly spaced, dropped "
                      f"{frames.dropped} (plays at about x{effective:.3g})", FrameCapWarning, stacklevel=2)
    anim = _Animation(world, result, plan, tof, window_m, dpi)
    duration_ms = int(round(1000.0 / fps))
    return atomic_write(path, lambda p: _write_gif(p, anim.frames(frames.indices), duration_ms))
