"""The tractor after the drones: time to treat N random hotspots against the full pass.

Paper, "Complete system performance": in the 200 x 200 m vineyard the ground robot
(0.2 m/s) needs about 20 h to treat the whole field with no prior exploration, and,
knowing N in [0, 50] random hotspots from the drones, between 0 h (N = 0: it stays home)
and about 17 h (N = 50), averaged over five runs per N. Here each run draws N hotspots
on the vines (or anywhere in the field), plans the shortest closed tour from the
entrance on the row graph, and records its time next to references that show where the
paper's curve may come from: every aisle holding a hotspot driven end to end (a
tractor that cannot turn inside an aisle must drive at least those aisles whole), the
hotspots in the order they were drawn (no tour optimisation), turning anywhere or only
on the headlands, and the straight-line tour (no rows at all).

This module also holds the files of the ``vinescout tractor`` command: the hotspots
GeoJSON reader, the route GeoJSON and the route picture.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Literal

import numpy as np
from matplotlib.figure import Figure

from vinescout.errors import VinescoutError
from vinescout.planning.tour import solve_tour, tour_length
from vinescout.planning.tractor import (
    SPEED, RowGraph, TractorPlan, UnreachableHotspotError, check_hotspot_count, check_tractors, distance_matrix,
    drive_time_s, full_pass, ordered_length, plan_tractor, row_graph,
)
from vinescout.world.model import World

PAPER_FULL_COVERAGE_H = 20.0
"""Paper: the full pass without prior exploration, about 20 h."""
PAPER_TRACTOR_H = {0: 0.0, 50: 17.0}
"""Paper: tractor hours quoted in the text (the figure itself is not in the source)."""
DEFAULT_COUNTS = tuple(range(0, 51, 5))
COLUMNS = ("n_hotspots", "run", "seed", "tractor_hours", "full_coverage_hours", "tour_length_m",
           "aisles_with_hotspots", "sweep_hours", "in_order_hours", "in_order_no_turn_hours", "straight_line_hours",
           "max_snap_m", "solve_s")
PLACEMENTS = ("vines", "field")
REFERENCES = ("tractor_hours", "sweep_hours", "in_order_hours", "in_order_no_turn_hours", "straight_line_hours")
MAX_COUNT = 2000
"""Largest hotspot count N of a sweep."""
MAX_RUNS_TOTAL = 100_000
"""Most tours one sweep solves (runs x counts; the paper's is 5 x 11, each tour takes up to
``time_limit_s`` seconds), refused before the first so that a typo cannot run for years."""


@dataclass(frozen=True)
class TractorExperimentSpec:
    """One sweep: ``runs`` draws of each hotspot count in ``counts`` on preset ``env``.

    Run r of count n draws its hotspots with ``numpy.random.default_rng([seed, n, r])``.
    ``placement``: "vines" puts a hotspot uniformly along a random row, inside its
    canopy (where beetles sit; the tractor treats it from the aisle on that side);
    "field" anywhere in the field's box. ``reference_time_limit_s`` bounds the
    straight-line reference tour.
    """

    env: str = "field"
    counts: tuple[int, ...] = DEFAULT_COUNTS
    runs: int = 5
    seed: int = 0
    speed: float = SPEED
    treatment_s: float = 0.0
    time_limit_s: float = 2.0
    placement: Literal["vines", "field"] = "vines"
    entrance: str = "sw"
    reference_time_limit_s: float = 0.5

    def __post_init__(self) -> None:
        problems = []
        if not self.counts or any(not (isinstance(n, int) and 0 <= n <= MAX_COUNT) for n in self.counts):
            problems.append(f"counts must be hotspot numbers in [0, {MAX_COUNT}], got {self.counts}")
        if not (isinstance(self.runs, int) and not isinstance(self.runs, bool) and self.runs >= 1):
            problems.append(f"runs must be an integer >= 1, got {self.runs!r}")
        elif self.counts and self.runs * len(self.counts) > MAX_RUNS_TOTAL:
            problems.append(f"runs {self.runs} x {len(self.counts)} counts = {self.runs * len(self.counts)} tours, "
                            f"more than MAX_RUNS_TOTAL ({MAX_RUNS_TOTAL}; vinescout.experiments.tractor."
                            f"MAX_RUNS_TOTAL): lower --runs (at most {MAX_RUNS_TOTAL // len(self.counts)} with "
                            f"{len(self.counts)} counts) or give fewer --counts")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            problems.append(f"seed must be an integer >= 0, got {self.seed!r}")
        for name in ("speed", "time_limit_s", "reference_time_limit_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                problems.append(f"{name} must be a positive number, got {v!r}")
        if not (isinstance(self.treatment_s, (int, float)) and math.isfinite(self.treatment_s)
                and self.treatment_s >= 0):
            problems.append(f"treatment_s must be a number >= 0, got {self.treatment_s!r}")
        if self.placement not in PLACEMENTS:
            problems.append(f"placement must be one of {', '.join(PLACEMENTS)}, got {self.placement!r}")
        if problems:
            raise VinescoutError("tractor experiment: " + "; ".join(problems))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["counts"] = list(self.counts)
        return d


def random_hotspots(world: World, n: int, rng: np.random.Generator, placement: str = "vines") -> np.ndarray:
    """``n`` random hotspot positions (n, 2) in ``world``: on the vines or anywhere in its box."""
    if placement == "field":
        xmin, ymin, xmax, ymax = world.bounds
        return rng.uniform([xmin, ymin], [xmax, ymax], (n, 2))
    if placement != "vines":
        raise VinescoutError(f"placement must be one of {', '.join(PLACEMENTS)}, got {placement!r}")
    if not world.rows:
        raise VinescoutError(f"field {world.name!r} has no vine rows to put hotspots on")
    starts = np.array([r.start for r in world.rows], dtype=float)
    ends = np.array([r.end for r in world.rows], dtype=float)
    widths = np.array([r.canopy_width for r in world.rows], dtype=float)
    length = np.linalg.norm(ends - starts, axis=1)
    k = rng.choice(len(world.rows), size=n, p=length / length.sum())
    t = rng.uniform(0.0, 1.0, n)[:, None]
    side = rng.uniform(-0.5, 0.5, n)[:, None] * widths[k, None]
    u = (ends[k] - starts[k]) / length[k, None]
    normal = np.column_stack([-u[:, 1], u[:, 0]])
    return starts[k] + t * (ends[k] - starts[k]) + side * normal


@dataclass(frozen=True)
class TractorExperiment:
    """The sweep's rows (one per run, ``COLUMNS``), the full pass and the spec."""

    spec: TractorExperimentSpec
    rows: tuple[dict, ...]
    full_coverage_m: float
    full_coverage_hours: float
    aisles: int
    elapsed_s: float = 0.0
    notes: tuple[str, ...] = field(default=())

    def summary(self) -> list[dict]:
        """Per hotspot count: mean, sample standard deviation, min and max of each time."""
        out = []
        for n in self.spec.counts:
            rs = [r for r in self.rows if r["n_hotspots"] == n]
            entry: dict[str, Any] = {"n_hotspots": n, "runs": len(rs)}
            for key in REFERENCES:
                v = np.array([r[key] for r in rs], dtype=float)
                entry[key] = {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
                              "min": float(v.min()), "max": float(v.max())}
            entry["paper_hours"] = PAPER_TRACTOR_H.get(n)
            out.append(entry)
        return out


def run_tractor_experiment(spec: TractorExperimentSpec = TractorExperimentSpec(),
                           progress: Callable[[dict], None] | None = None) -> TractorExperiment:
    """Run every (count, run) of ``spec``; ``progress(row)`` is called after each."""
    from vinescout.world.vineyard import named_field

    t0 = time.perf_counter()
    world = named_field(spec.env)
    graph = row_graph(world)
    fp = full_pass(graph, spec.entrance)
    full_h = drive_time_s(fp.length, 0, spec.speed) / 3600
    rows = []
    for n in spec.counts:
        for run in range(spec.runs):
            rng = np.random.default_rng([spec.seed, n, run])
            xy = random_hotspots(world, n, rng, spec.placement)
            row = tractor_run(graph, xy, spec)
            row.update(n_hotspots=n, run=run, seed=spec.seed, full_coverage_hours=full_h)
            row = {k: row[k] for k in COLUMNS}
            rows.append(row)
            if progress is not None:
                progress(row)
    return TractorExperiment(spec=spec, rows=tuple(rows), full_coverage_m=fp.length, full_coverage_hours=full_h,
                             aisles=graph.n_aisles, elapsed_s=time.perf_counter() - t0)


def tractor_run(graph: RowGraph, xy: np.ndarray, spec: TractorExperimentSpec) -> dict:
    """One run: the optimised tour and the three reference times for hotspots ``xy``."""
    n = len(xy)
    d, pts = distance_matrix(graph, xy, spec.entrance)
    t0 = time.perf_counter()
    tour = solve_tour(d, 0, time_limit_s=spec.time_limit_s)
    solve_s = time.perf_counter() - t0
    length = tour_length(d, tour) if n else 0.0
    aisles = sorted({int(e) for e in pts.edge[1:] if e < graph.n_aisles})
    sweep = full_pass(graph, spec.entrance, aisles=aisles).length
    in_order = ordered_length(graph, pts, list(range(n + 1)))
    in_order_no_turn = ordered_length(graph, pts, list(range(n + 1)), turn_in_aisles=False)
    straight = 0.0
    if n:
        p = np.vstack([pts.snapped[:1], xy])
        e = np.linalg.norm(p[:, None] - p[None], axis=2)
        straight = tour_length(e, solve_tour(e, 0, time_limit_s=spec.reference_time_limit_s))

    def hours(m: float) -> float:
        return drive_time_s(m, n, spec.speed, spec.treatment_s) / 3600 if n else 0.0

    return {"tractor_hours": hours(length), "tour_length_m": length, "aisles_with_hotspots": len(aisles),
            "sweep_hours": hours(sweep), "in_order_hours": hours(in_order),
            "in_order_no_turn_hours": hours(in_order_no_turn), "straight_line_hours": hours(straight),
            "max_snap_m": float(pts.offset[1:].max(initial=0.0)), "solve_s": solve_s}


# --- table, figure, files --------------------------------------------------------------


def table_markdown(result: TractorExperiment) -> str:
    """The per-count table beside the paper's values (markdown)."""
    s = result.spec
    lines = [
        "# Tractor time to treat N random hotspots (paper: Complete system performance)", "",
        f"Field `{s.env}`: {result.aisles} aisles; full pass (every aisle, boustrophedon, back to the entrance) "
        f"{result.full_coverage_m:.1f} m = **{result.full_coverage_hours:.2f} h** at {s.speed:g} m/s "
        f"(paper: ~{PAPER_FULL_COVERAGE_H:g} h). Hotspots on the {s.placement}, {s.runs} runs per N "
        f"(seed {s.seed}), treatment {s.treatment_s:g} s per hotspot, tour: row-graph distances, "
        f"OR-Tools {s.time_limit_s:g} s (exact up to 10 hotspots). Times in hours, mean ± sample std "
        "[min-max].", "",
        "| N | tractor (optimised tour) | paper | saved vs full pass | every aisle with a hotspot | "
        "detection order | detection order, no turning in aisles | straight line |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for e in result.summary():
        t = e["tractor_hours"]
        paper = "—" if e["paper_hours"] is None else f"~{e['paper_hours']:g}"
        lines.append(
            f"| {e['n_hotspots']} | {t['mean']:.2f} ± {t['std']:.2f} [{t['min']:.2f}-{t['max']:.2f}] | {paper} | "
            f"{result.full_coverage_hours - t['mean']:.2f} | {e['sweep_hours']['mean']:.2f} | "
            f"{e['in_order_hours']['mean']:.2f} | {e['in_order_no_turn_hours']['mean']:.2f} | "
            f"{e['straight_line_hours']['mean']:.2f} |")
    lines += ["", "References (means): *every aisle with a hotspot* drives each such aisle end to end, in order "
              "across the field (a tractor that cannot turn inside an aisle must drive at least those aisles whole, "
              "so this is its shortest drive up to the headland moves); *detection order* visits the "
              "hotspots in the order drawn (no tour optimisation), turning anywhere or, in the next column, only "
              "on the headlands; *straight line* ignores the rows.", ""]
    return "\n".join(lines)


def tractor_figure(result: TractorExperiment) -> Figure:
    """Mean ± std (min-max band) of the tractor hours per N, the full-pass line, the
    references and the paper's quoted values."""
    summ = result.summary()
    n = np.array([e["n_hotspots"] for e in summ], dtype=float)

    def col(key: str, stat: str) -> np.ndarray:
        return np.array([e[key][stat] for e in summ])

    fig = Figure(figsize=(9.0, 4.4), layout="constrained")
    ax = fig.add_subplot()
    ax.fill_between(n, col("tractor_hours", "min"), col("tractor_hours", "max"), color="#1f77b4", alpha=0.15,
                    lw=0, label="min-max over runs")
    ax.errorbar(n, col("tractor_hours", "mean"), yerr=col("tractor_hours", "std"), marker="o", ms=4, capsize=3,
                color="#1f77b4", label="optimised tour (mean ± std)")
    ax.plot(n, col("sweep_hours", "mean"), ":", color="#2ca02c", label="every aisle with a hotspot")
    ax.plot(n, col("in_order_hours", "mean"), "-.", color="#9467bd", label="detection order")
    ax.plot(n, col("in_order_no_turn_hours", "mean"), "-.", color="#8c564b",
            label="detection order, no turning in aisles")
    ax.plot(n, col("straight_line_hours", "mean"), "--", color="0.5", lw=1, label="straight line")
    ax.axhline(result.full_coverage_hours, color="#d62728", lw=1.5,
               label=f"full pass, no exploration ({result.full_coverage_hours:.1f} h)")
    ax.axhline(PAPER_FULL_COVERAGE_H, color="#d62728", lw=1, ls="--", alpha=0.6, label="paper: full pass ~20 h")
    pn = [k for k in PAPER_TRACTOR_H if k in set(n.astype(int))]
    if pn:
        ax.plot(pn, [PAPER_TRACTOR_H[k] for k in pn], "s", mfc="none", mec="k", ms=8, label="paper (text)")
    ax.set_xlabel("detected hotspots N")
    ax.set_ylabel(f"tractor time [h] at {result.spec.speed:g} m/s")
    ax.set_ylim(0, max(result.full_coverage_hours, PAPER_FULL_COVERAGE_H,
                       float(col("in_order_no_turn_hours", "max").max())) * 1.08)
    ax.set_title(f"{result.spec.env}: ground vehicle after the drones ({result.spec.runs} runs per N)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return fig


def rows_csv(rows: tuple[dict, ...] | list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([_fmt(r[k]) for k in COLUMNS])
    return buf.getvalue()


def _fmt(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def write_tractor_experiment(out: str | os.PathLike, result: TractorExperiment, provenance: dict) -> list[Path]:
    """Write tractor.csv, tractor.md, tractor.png and tractor.json into ``out``, all or none."""
    from vinescout.io import write_output_set

    md = table_markdown(result)
    fig = tractor_figure(result)
    blob = json.dumps({
        "config": result.spec.to_dict(),
        "seeds": {"seed": result.spec.seed, "rule": "numpy.random.default_rng([seed, n_hotspots, run])"},
        "full_coverage_m": result.full_coverage_m, "full_coverage_hours": result.full_coverage_hours,
        "aisles": result.aisles, "paper": {"full_coverage_hours": PAPER_FULL_COVERAGE_H,
                                           "tractor_hours": {str(k): v for k, v in PAPER_TRACTOR_H.items()}},
        "summary": result.summary(), "elapsed_s": round(result.elapsed_s, 2), "provenance": provenance,
    }, indent=2, allow_nan=False)
    text = rows_csv(result.rows)
    return write_output_set(out, {
        "tractor.csv": lambda p: p.write_text(text, encoding="utf-8"),
        "tractor.md": lambda p: p.write_text(md, encoding="utf-8"),
        "tractor.png": lambda p: fig.savefig(p, format="png", dpi=120, bbox_inches="tight"),
        "tractor.json": lambda p: p.write_text(blob + "\n", encoding="utf-8"),
    })


# --- the `vinescout tractor` command's files -------------------------------------------


HOTSPOT_KIND = "hotspot"
"""The one kind a hotspot file routes (a Point with no ``kind`` is one too, as a GIS draws it)."""


def skipped_kinds() -> tuple[str, ...]:
    """Kinds a hotspot file may hold besides hotspots, skipped and counted: a world file's
    geometry (so a world file serves as the hotspot file) and the extras every vinescout
    file may carry (paths, routes, ...). Any feature marked ``"extra": true`` is skipped
    too: a mission's hotspots.geojson marks so its truth (true_hotspot, lookalike_plant),
    a tractor route its entrance and unreachable points."""
    from vinescout.world.geojson import EXTRA_KINDS, WORLD_KINDS

    return tuple(k for k in WORLD_KINDS if k != HOTSPOT_KIND) + EXTRA_KINDS


class SkippedFeaturesWarning(UserWarning):
    """A hotspot file held features that are not hotspots (counted by kind)."""


@dataclass(frozen=True, eq=False)
class HotspotFile:
    """Hotspots read from a GeoJSON file: positions (N, 2), each one's feature index,
    count and label, and the other features skipped: (kind, count) pairs in file order
    of first appearance (kind None: an extra without a kind)."""

    source: str
    xy: np.ndarray
    features: tuple[int, ...]
    counts: tuple[int, ...]
    labels: tuple[str, ...]
    skipped: tuple[tuple[str | None, int], ...] = ()

    @property
    def ignored(self) -> int:
        """How many features were skipped as not hotspots."""
        return sum(n for _, n in self.skipped)

    def skipped_note(self) -> str | None:
        """One line saying which features were skipped, or None when none were."""
        if not self.skipped:
            return None
        kinds = ", ".join(f"{n} {'(no kind)' if k is None else k}" for k, n in self.skipped)
        n = self.ignored
        return (f"{self.source}: {n} feature{'' if n == 1 else 's'} skipped as not hotspots ({kinds}); "
                f"{len(self.xy)} hotspot{'' if len(self.xy) == 1 else 's'} read")


def read_hotspots(path: str | os.PathLike, frame: Any = None) -> HotspotFile:
    """Read a FeatureCollection of Point hotspots in the field's local metres, or in
    WGS84 longitude/latitude projected into the field's frame.

    Top-level ``properties.frame`` must be ``"local-xy-m"`` (as in world files: the
    coordinates are metres, x east, y north), or ``"wgs84"`` (as ``vinescout mission``
    writes for a field with a geographic origin) or absent (RFC 7946 lon/lat, as a GIS
    exports it, read as field files are); lon/lat points are projected with the
    file's ``properties.origin`` or else ``frame`` (the field's ``GeoFrame``). Every feature
    with kind ``"hotspot"``, or with no ``kind`` (absent or null, as a GIS writes it), is a
    hotspot and must be a Point (optional ``count`` >= 1, ``label``). Features of the kinds
    ``skipped_kinds()`` and features marked ``"extra": true`` are skipped and counted
    (``HotspotFile.skipped``); any other kind is an error naming it, so that a typo such as
    ``"Hotspot"`` cannot drop hotspots silently. Errors are ``GeoJSONError`` naming the
    file, the feature index and the field.
    """
    from vinescout.io import read_json
    from vinescout.world import geojson
    from vinescout.world.geojson import FRAME, GeoJSONError

    src = str(path)
    obj = read_json(path, error=GeoJSONError, max_bytes=geojson.MAX_FILE_BYTES,
                    limit_name="vinescout.world.geojson.MAX_FILE_BYTES")
    if not isinstance(obj, dict) or obj.get("type") != "FeatureCollection":
        got = obj.get("type") if isinstance(obj, dict) else type(obj).__name__
        raise GeoJSONError(f"{src}: top level must be a FeatureCollection, got {got!r}")
    top = obj.get("properties")
    from vinescout.world.geo import GEO_FRAME, GeoFrame

    if top is not None and not isinstance(top, dict):
        raise GeoJSONError(f"{src}: top-level 'properties' must be an object, got {type(top).__name__}")
    top = top or {}
    file_frame = top.get("frame")
    if file_frame not in (None, FRAME, GEO_FRAME):
        raise GeoJSONError(f"{src}: top-level properties.frame must be {FRAME!r} (local metres, x east, y north), "
                           f"or {GEO_FRAME!r} or absent (WGS84 longitude/latitude, RFC 7946), got {file_frame!r}")
    if file_frame is None and top.get("units") == "m":
        raise GeoJSONError(f"{src}: top-level properties say units 'm' but give no frame: for local metres, "
                           f"top-level properties.frame must be {FRAME!r}; for WGS84 longitude/latitude, drop 'units'")
    geo = None
    if file_frame != FRAME:  # as a field file: lon/lat unless it says local metres
        origin = top.get("origin")
        geo = GeoFrame.from_dict(origin, f"{src}: properties.origin") if origin is not None else frame
        if geo is None:
            said = f"properties.frame {GEO_FRAME!r}" if file_frame else "no top-level properties.frame"
            raise GeoJSONError(f"{src}: the file has {said}, so its hotspots are WGS84 longitude/latitude (RFC "
                               "7946), but neither the file (properties.origin) nor the field (a WGS84 field file, or "
                               f"--origin) says where the field's local frame is; if the positions are local metres, "
                               f"the top-level properties.frame must be {FRAME!r}")
    feats = obj.get("features")
    if not isinstance(feats, list):
        raise GeoJSONError(f"{src}: 'features' must be a list, got {type(feats).__name__}")
    others = skipped_kinds()
    xy, idx, counts, labels = [], [], [], []
    skipped: dict[str | None, int] = {}
    for i, f in enumerate(feats):
        where = f"{src}: features[{i}]"
        if not isinstance(f, dict) or f.get("type") != "Feature":
            raise GeoJSONError(f"{where}: must be a Feature object")
        props = f.get("properties") or {}
        if not isinstance(props, dict):
            raise GeoJSONError(f"{where}: 'properties' must be an object or null")
        kind = props.get("kind")
        extra = props.get("extra") is True
        if kind is None and not extra:
            kind = HOTSPOT_KIND  # a bare Point, as a GIS exports a layer of hotspots
        if kind != HOTSPOT_KIND:
            if (isinstance(kind, str) and (kind in others or extra)) or (kind is None and extra):
                skipped[kind] = skipped.get(kind, 0) + 1
                continue
            hint = ""
            if isinstance(kind, str) and kind.strip().lower() in (HOTSPOT_KIND, *others):
                hint = f" (did you mean {kind.strip().lower()!r}?)"
            raise GeoJSONError(f"{where}: unknown kind {kind!r}{hint}: a hotspot file takes kind {HOTSPOT_KIND!r} "
                               f"(or no kind) for a hotspot, and skips the kinds {', '.join(others)} and any "
                               "feature marked \"extra\": true")
        geom = f.get("geometry")
        if not isinstance(geom, dict) or geom.get("type") != "Point":
            got = geom.get("type") if isinstance(geom, dict) else geom
            raise GeoJSONError(f"{where}: geometry must be a Point, got {got!r}")
        c = geom.get("coordinates")
        if not (isinstance(c, list) and len(c) == 2 and all(_finite_number(v) for v in c)):
            unit = "[x, y], two finite numbers in metres" if geo is None else "[lon, lat], two finite numbers in degrees"
            raise GeoJSONError(f"{where}: geometry 'coordinates' must be {unit}, got {c!r}")
        count = props.get("count", 1)
        if not (isinstance(count, int) and not isinstance(count, bool) and count >= 1):
            raise GeoJSONError(f"{where}: property 'count' must be an integer >= 1, got {count!r}")
        label = props.get("label", "popillia_japonica")
        if not (isinstance(label, str) and label):
            raise GeoJSONError(f"{where}: property 'label' must be a non-empty string, got {label!r}")
        xy.append((float(c[0]), float(c[1])))
        idx.append(i)
        counts.append(count)
        labels.append(label)
    pts = np.array(xy, dtype=float).reshape(-1, 2)
    if geo is not None and len(pts):
        x, y = geo.to_local(pts[:, 0], pts[:, 1])
        pts = np.column_stack([x, y])
    return HotspotFile(src, pts, tuple(idx), tuple(counts), tuple(labels), tuple(skipped.items()))


def _finite_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def plan_hotspot_file(world: World, hotspots: HotspotFile, **kwargs: Any) -> TractorPlan:
    """``plan_tractor`` on the file's hotspots; a hotspot outside the field or out of reach
    is reported by file and feature index, too many hotspots or more ``tractors`` than
    hotspots (beyond the first tractor) by the file. The features skipped as not hotspots
    are said in a ``SkippedFeaturesWarning`` and in the plan's notes."""
    import dataclasses

    from vinescout.world.geojson import GeoJSONError

    n = len(hotspots.xy)
    try:
        check_hotspot_count(n)
    except VinescoutError as e:
        raise GeoJSONError(f"{hotspots.source}: {e}") from None
    tractors = check_tractors(kwargs.get("tractors", 1))
    if tractors > max(n, 1):
        raise VinescoutError(f"{tractors} tractors for the {n} hotspot{'' if n == 1 else 's'} of "
                             f"{hotspots.source}: each tractor that works treats at least one, so the other "
                             f"{tractors - max(n, 1)} would stay home; give at most {max(n, 1)}")
    note = hotspots.skipped_note()
    if note is not None:
        warnings.warn(note, SkippedFeaturesWarning, stacklevel=2)
    graph = row_graph(world)
    xmin, ymin, xmax, ymax = world.bounds
    for k, (x, y) in enumerate(hotspots.xy):
        if not (xmin - 1e-9 <= x <= xmax + 1e-9 and ymin - 1e-9 <= y <= ymax + 1e-9):
            raise GeoJSONError(f"{hotspots.source}: features[{hotspots.features[k]}] (kind 'hotspot'): point "
                               f"({x:g}, {y:g}) lies outside the field {world.name!r} (bounds {world.bounds})")
    try:
        plan = plan_tractor(graph, hotspots.xy, **kwargs)
    except UnreachableHotspotError as e:
        feats = [hotspots.features[k] for k in e.indices]
        raise GeoJSONError(f"{hotspots.source}: features{feats} (kind 'hotspot'): out of the tractor's reach: "
                           f"{e}") from None
    return plan if note is None else dataclasses.replace(plan, notes=(note, *plan.notes))


def route_geojson(plan: TractorPlan, hotspots: HotspotFile) -> dict:
    """The route as a FeatureCollection in local metres: one LineString per tractor and
    the hotspots as Points in visiting order (their input feature index kept)."""
    from vinescout.mission.output import tractor_route_collection

    props = [{"feature": hotspots.features[k], "count": hotspots.counts[k], "label": hotspots.labels[k]}
             for k in range(len(hotspots.xy))]
    return tractor_route_collection(plan, props, hotspots.xy)


def route_figure(world: World, plan: TractorPlan) -> Figure:
    """Top view: the rows, the tractor route(s) with visiting order, the entrance."""
    from vinescout.viz.world import plot_world

    fig, ax = plot_world(world.with_hotspots(()), title="")
    colours = ["#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"]
    for v, path in enumerate(plan.paths):
        if len(path) > 1:
            ax.plot(path[:, 0], path[:, 1], lw=1.2, color=colours[v % len(colours)], zorder=4,
                    label=f"tractor {v}: {plan.lengths_m[v]:.0f} m, {plan.times_s[v] / 3600:.2f} h")
    visits = plan.visits()
    if visits:
        xy = np.array([vi["xy"] for vi in visits])
        ax.scatter(xy[:, 0], xy[:, 1], marker="X", s=40, c="#d62728", zorder=5, label="hotspots")
        if len(visits) <= 60:
            many = len(plan.routes) > 1
            for vi in visits:
                text = f"{vi['tractor']}.{vi['order']}" if many else str(vi["order"])
                ax.annotate(text, vi["xy"], fontsize=6, xytext=(3, 3), textcoords="offset points")
    if plan.skipped:
        ax.scatter([], [], marker="x", c="k", label=f"{len(plan.skipped)} unreachable, left out")
    ax.scatter(*plan.points.snapped[0], marker="^", s=90, c="#2ca02c", edgecolors="k", zorder=6, label="entrance")
    ax.set_title(f"{world.name}: {len(plan.kept)} hotspots, {plan.makespan_s / 3600:.2f} h against "
                 f"{plan.full_pass_s / 3600:.2f} h for the full pass")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=2, fontsize=8, frameon=False)
    return fig


def write_route(out: str | os.PathLike, world: World, hotspots: HotspotFile, plan: TractorPlan,
                record: dict) -> list[Path]:
    """Write tractor_route.geojson, tractor.json and tractor_route.png into ``out``, all or none."""
    from vinescout.io import write_output_set
    from vinescout.world.geo import geojson_to_lonlat, world_frame

    frame = world_frame(world)
    route = route_geojson(plan, hotspots)
    geo = json.dumps(route if frame is None else geojson_to_lonlat(route, frame), allow_nan=False)
    blob = json.dumps({**record, "summary": plan.summary(), "visits": [
        {**v, "feature": hotspots.features[v["hotspot"]]} for v in plan.visits()]}, indent=2, allow_nan=False)
    fig = route_figure(world, plan)
    return write_output_set(out, {
        "tractor_route.geojson": lambda p: p.write_text(geo + "\n", encoding="utf-8"),
        "tractor.json": lambda p: p.write_text(blob + "\n", encoding="utf-8"),
        "tractor_route.png": lambda p: fig.savefig(p, format="png", dpi=120, bbox_inches="tight"),
    })
