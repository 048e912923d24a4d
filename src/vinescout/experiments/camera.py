"""Which lens: the mission's hotspot recall and false hotspots against the cameras'
field of view and frame rate.

The camera is the mission's tightest trade. A narrow lens makes a beetle large enough
for the detector but frames a thin band of the canopy, and each beetle once; a wide one
frames a taller band and each beetle in several frames, at fewer pixels per beetle, so
the detector finds fewer of those it sees and confuses more look-alikes. Where the
optimum lies depends on the detector's recall against size, the beetles' spread over the
canopy and the frame rate, so it is measured on the mission itself, not read off one of
them.

Each seed's field (the mission's, from a :class:`MissionConfig`) is flown once per area
(first sorties, as ``vinescout mission`` flies them, same seeds), and the same flights
are filmed with every variant: the mission's rig with every camera's ``hfov_deg`` and
``fps`` replaced. The variants therefore differ by the camera alone, and the variant
equal to the mission's own rig gives the mission's own hotspot numbers (without its
re-flights). One results row per seed and variant, appended when the seed ends; an
interrupted study resumes from its CSV.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from vinescout.experiments.results_file import (SweepError, check_out_folder, latest_rows, number_problems, read_rows,
                                              sweep_session)
from vinescout.mission.run import MissionConfig
from vinescout.sensing.camera import CANOPY_DISTANCE_M, POPILLIA_LENGTH_M, CameraError, CameraSpec

DEFAULT_HFOVS: tuple[float, ...] = (10.39, 14.0, 18.0, 22.0, 26.0)
DEFAULT_FPS: tuple[float, ...] = (6.8,)
MAX_VARIANTS = 100
"""Most lens x frame-rate variants one study films (each refilms every flight)."""
MAX_SEEDS = 1000

COLUMNS: tuple[str, ...] = (
    "seed", "hfov_deg", "fps", "band_cm", "along_cm", "beetle_px", "areas", "sorties_complete",
    "waypoints_reached_pct", "frames", "frames_with_beetles", "popillia_in_view", "popillia_detected",
    "popillia_false_alarms_on_empty", "popillia_score_mean", "hotspots_true", "hotspots_reported", "hotspots_found", "hotspots_false",
    "hotspots_outvoted", "recall", "precision", "wall_s", "config_hash", "vinescout",
)
"""The results file's header: one row per seed and variant."""


def row_key(row: dict) -> tuple:
    return (int(row["seed"]), float(row["hfov_deg"]), float(row["fps"]))


def check_row(row: dict) -> str | None:
    """What is wrong with a row's values (None: nothing)."""
    problems = number_problems(
        row, counts=("areas", "sorties_complete", "frames", "frames_with_beetles", "popillia_in_view",
                     "popillia_detected", "popillia_false_alarms_on_empty", "hotspots_true", "hotspots_reported",
                     "hotspots_found", "hotspots_false", "hotspots_outvoted"),
        amounts=("band_cm", "along_cm", "beetle_px", "waypoints_reached_pct", "popillia_score_mean", "recall",
                 "precision", "wall_s"))
    if problems:
        return "; ".join(problems)
    for name, hi in (("waypoints_reached_pct", 100.0), ("recall", 1.0), ("precision", 1.0), ("popillia_score_mean", 1.0)):
        if float(row[name]) > hi:
            return f"{name} must be at most {hi:g}, got {row[name]!r}"
    if int(row["hotspots_found"]) > int(row["hotspots_true"]):
        return f"hotspots_found {row['hotspots_found']} is more than hotspots_true {row['hotspots_true']}"
    return None


@dataclass(frozen=True)
class CameraStudySpec:
    """Variants ``hfovs`` x ``fps`` of the rig of ``mission``, on seeds 0 .. ``seeds`` - 1."""

    hfovs: tuple[float, ...] = DEFAULT_HFOVS
    fps: tuple[float, ...] = DEFAULT_FPS
    seeds: int = 4
    mission: MissionConfig = field(default_factory=MissionConfig)

    def __post_init__(self) -> None:
        problems = []
        for name in ("hfovs", "fps"):
            v = getattr(self, name)
            if not v or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)
                            for x in v):
                problems.append(f"{name} must be one or more finite numbers, got {list(v) if v else v!r}")
            elif len(set(v)) != len(v):
                problems.append(f"{name} must not repeat, got {list(v)}")
        if not problems:
            try:
                self.rigs()
            except CameraError as exc:
                problems.append(f"a lens variant cannot be built: {exc}")
            if len(self.hfovs) * len(self.fps) > MAX_VARIANTS:
                problems.append(f"{len(self.hfovs) * len(self.fps)} variants asked, more than the limit of "
                                f"{MAX_VARIANTS}")
        if isinstance(self.seeds, bool) or not isinstance(self.seeds, int) or not 1 <= self.seeds <= MAX_SEEDS:
            problems.append(f"seeds must be a count from 1 to {MAX_SEEDS}, got {self.seeds!r}")
        if not isinstance(self.mission, MissionConfig):
            problems.append(f"mission must be a MissionConfig, got {type(self.mission).__name__}")
        if problems:
            raise SweepError("; ".join(problems))

    def rigs(self) -> list[tuple[float, float, tuple[CameraSpec, ...]]]:
        """(hfov, fps, rig) per variant, hfov-major."""
        return [(float(h), float(f), tuple(replace(c, hfov_deg=float(h), fps=float(f)) for c in self.mission.rig))
                for h in self.hfovs for f in self.fps]

    def config_hash(self) -> str:
        """Hash of everything but the seed and the variant (the mission, its rig's other fields;
        its flight rules as ``EpisodeConfig.identity`` gives them)."""
        cfg = {**self.mission.to_dict(), "episode": self.mission.episode.identity()}
        cfg.pop("seed", None)
        blob = json.dumps(cfg, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:12]


def geometry(cam: CameraSpec, distance_m: float = CANOPY_DISTANCE_M) -> dict:
    """The frame's extent on the canopy ``distance_m`` away and a 10 mm beetle's length there."""
    along, band = cam.extent_m(distance_m)
    return {"band_cm": round(band * 100, 1), "along_cm": round(along * 100, 1),
            "beetle_px": round(POPILLIA_LENGTH_M * cam.focal_px / distance_m, 1)}


def film_variants(task, rigs: Sequence[tuple[CameraSpec, ...]]) -> dict:
    """Worker: fly ``task``'s sortie once and film it with every rig. Thumbnails are not
    kept (the study compares counts)."""
    from vinescout.mission.explore import film, fly

    ep = fly(task)
    settings = replace(task.detection, max_thumbnails=0)
    shots = [film(task, ep.trajectory, rig, settings) for rig in rigs]
    reached = np.isfinite(ep.reached_t)
    return {"area": task.area, "complete": ep.end_reason.value == "complete", "reached": int(reached.sum()),
            "waypoints": int(len(reached)),
            "shots": [{"detections": s.detections, "frames": s.frames} for s in shots]}


def _seed_rows(spec: CameraStudySpec, seed: int, submit, as_completed, chash: str, version: str,
               bar=None) -> list[dict]:
    """Fly one seed's field and score every variant: one row per variant."""
    from vinescout.mission.hotspots import score_hotspots
    from vinescout.mission.run import area_views, build_field, hotspot_counts, hotspot_map, sortie_task

    t0 = time.perf_counter()
    config = replace(spec.mission, seed=seed)
    full, areas, pests = build_field(config)
    views = area_views(full, areas, pests, config.rig)
    variants = spec.rigs()
    rigs = [r for _, _, r in variants]
    futures = [submit(film_variants, sortie_task(config, views, a, 0, 0, a.index), rigs) for a in areas]
    if bar is not None:
        bar.total += len(futures)
        bar.refresh()
    flown = []
    for fut in as_completed(futures):
        try:
            flown.append(fut.result())
        except BrokenProcessPool:
            raise SweepError(f"a worker process died (killed, or out of memory) during seed {seed}; the seeds "
                             "before it are saved: run the same command again to resume") from None
        if bar is not None:
            bar.update(1)
    flown.sort(key=lambda f: f["area"])
    reached = sum(f["reached"] for f in flown)
    total = sum(f["waypoints"] for f in flown)
    rows = []
    for v, (hfov, fps, rig) in enumerate(variants):
        dets = [d for f in flown for d in f["shots"][v]["detections"]]
        frames = {k: sum(f["shots"][v]["frames"][k] for f in flown)
                  for k in ("frames", "frames_with_beetles", "popillia_in_view", "popillia_detected",
                            "popillia_false_alarms_on_empty")}
        hmap, keep, votes = hotspot_map(config, dets)
        outvoted = hotspot_counts(config, hmap, keep, votes)["hotspots_outvoted"]
        pest_scores = [d["score"] for d in dets if "hotspot" in d]  # the placed Popillia detections
        score = score_hotspots(pests.hotspots_xy, hmap.xy[keep], match_radius=config.match_radius_m)
        rows.append({"seed": seed, "hfov_deg": hfov, "fps": fps, **geometry(rig[0]), "areas": len(flown),
                     "sorties_complete": sum(f["complete"] for f in flown),
                     "waypoints_reached_pct": round(100.0 * reached / total, 2) if total else 100.0, **frames,
                     "popillia_score_mean": round(float(np.mean(pest_scores)), 4) if pest_scores else 0.0,
                     "hotspots_true": score.true, "hotspots_reported": score.reported, "hotspots_found": score.found,
                     "hotspots_false": score.false, "hotspots_outvoted": outvoted, "recall": round(score.recall, 4),
                     "precision": round(score.precision, 4), "wall_s": round(time.perf_counter() - t0, 2),
                     "config_hash": chash, "vinescout": version})
    return rows


@dataclass
class StudyReport:
    seeds: int
    done_before: int
    ran: int
    dropped_lines: int
    rows: list[dict]


def run_camera_study(spec: CameraStudySpec, out: Path, *, scheduler: str | None = None,
                     workers: int | None = None, progress: bool = True,
                     on_seed: Callable[[int, list[dict]], None] | None = None,
                     inputs: Mapping[str, str | os.PathLike | None] | None = None) -> StudyReport:
    """Run every seed of ``spec`` not yet complete in ``out/camera.csv`` (same config hash).

    ``inputs``: the files the spec was read from by role (``{"config": "m.toml"}``),
    recorded with their content hashes in ``camera.json`` beside the detector's file.

    The results file is checked (read only) and the executor reached before anything is
    written: a foreign file or an unreachable ``scheduler`` leaves ``out`` as it was."""
    from vinescout import __version__
    from vinescout.mission.run import check_model

    out = check_out_folder(out)
    check_model(spec.mission.detection.model)
    path = out / "camera.csv"
    chash = spec.config_hash()
    latest = latest_rows(read_rows(path, COLUMNS, row_key, "camera", check_row)[0], row_key)
    foreign = {r["config_hash"] for r in latest.values() if r["config_hash"] != chash}
    if foreign:
        raise SweepError(f"{path} holds a study of another mission configuration (hash "
                         f"{sorted(foreign)} != {chash}); use another --out")
    keys = [(h, f) for h, f, _ in spec.rigs()]
    todo = [s for s in range(spec.seeds) if any((s, h, f) not in latest for h, f in keys)]
    with sweep_session(path, COLUMNS, row_key, "camera", check_row, work=bool(todo), scheduler=scheduler,
                       workers=workers) as (results, pool):
        _write_config(out, spec, chash, inputs)
        if pool is not None:
            submit, as_completed, _ = pool
            bar = None
            try:
                if progress:
                    from tqdm import tqdm

                    bar = tqdm(total=0, unit="sortie", desc="camera study", smoothing=0.05)
                for s in todo:
                    rows = _seed_rows(spec, s, submit, as_completed, chash, __version__, bar)
                    for r in rows:
                        results.append(r)
                    if on_seed is not None:
                        on_seed(s, rows)
            finally:
                if bar is not None:
                    bar.close()
        wanted = {(s, h, f) for s in range(spec.seeds) for h, f in keys}
        rows = [r for k, r in latest_rows(results.rows, row_key).items() if k in wanted]
        return StudyReport(spec.seeds, spec.seeds - len(todo), len(todo), results.dropped, rows)


def _write_config(out: Path, spec: CameraStudySpec, chash: str,
                  inputs: Mapping[str, str | os.PathLike | None] | None = None) -> None:
    from vinescout.detection.runtime import resolve_model
    from vinescout.io import atomic_write_json
    from vinescout.provenance import provenance

    atomic_write_json(out / "camera.json", {
        "spec": {"hfovs": list(spec.hfovs), "fps": list(spec.fps), "seeds": spec.seeds,
                 "mission": spec.mission.to_dict()},
        "config_hash": chash, "provenance": provenance(("numpy", "scipy", "shapely", "onnxruntime"), inputs={
            **(inputs or {}), "model": resolve_model(spec.mission.detection.model)}),
    })


@dataclass(frozen=True)
class Variant:
    hfov_deg: float
    fps: float
    rows: tuple[dict, ...]

    def values(self, col: str) -> np.ndarray:
        return np.array([float(r[col]) for r in self.rows])

    def mean(self, col: str) -> float:
        return float(self.values(col).mean())


def summarize(rows: Iterable[dict]) -> list[Variant]:
    """Rows grouped by variant, in hfov then fps order."""
    groups: dict[tuple[float, float], list[dict]] = {}
    for r in rows:
        groups.setdefault((float(r["hfov_deg"]), float(r["fps"])), []).append(r)
    return [Variant(h, f, tuple(sorted(g, key=lambda r: int(r["seed"])))) for (h, f), g in sorted(groups.items())]


def best(variants: Sequence[Variant]) -> Variant | None:
    """The variant with the highest mean recall; ties go to fewer false hotspots, then the narrower lens."""
    if not variants:
        return None
    return max(variants, key=lambda v: (round(v.mean("recall"), 6), -v.mean("hotspots_false"), -v.hfov_deg))


def table_markdown(rows: Sequence[dict], spec: CameraStudySpec) -> str:
    variants = summarize(rows)
    top = best(variants)
    seeds = sorted({int(r["seed"]) for r in rows})
    lines = [
        f"# Camera study: hotspot recall against the lens ({len(seeds)} seed{'s' if len(seeds) != 1 else ''}: "
        f"{', '.join(map(str, seeds))})", "",
        "Each seed's mission field flown once per area (first sorties), the same flights filmed with every lens; "
        "the detector is the mission's "
        f"(`{spec.mission.detection.model}`, score {spec.mission.detection.score:g}). Band and along: the frame's "
        f"extent on the canopy {CANOPY_DISTANCE_M:g} m away; beetle: a 10 mm beetle's length there.", "",
        "| hfov [deg] | fps | band x along [cm] | beetle [px] | recall mean (min-max) | found / true | false "
        "hotspots mean (max) | Popillia detected / in view | frames with beetles |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for v in variants:
        r0 = v.rows[0]
        rec = v.values("recall")
        mark = " **best**" if v is top else ""
        lines.append(
            f"| {v.hfov_deg:g}{mark} | {v.fps:g} | {float(r0['band_cm']):g} x {float(r0['along_cm']):g} | "
            f"{float(r0['beetle_px']):g} | {rec.mean():.3f} ({rec.min():.2f}-{rec.max():.2f}) | "
            f"{int(v.values('hotspots_found').sum())} / {int(v.values('hotspots_true').sum())} | "
            f"{v.mean('hotspots_false'):.2f} ({int(v.values('hotspots_false').max())}) | "
            f"{int(v.values('popillia_detected').sum())} / {int(v.values('popillia_in_view').sum())} | "
            f"{int(v.values('frames_with_beetles').sum())} |")
    return "\n".join(lines) + "\n"


def table_figure(rows: Sequence[dict], spec: CameraStudySpec):
    from matplotlib.figure import Figure

    variants = summarize(rows)
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.add_subplot()
    ax2 = ax.twinx()
    for fps in sorted({v.fps for v in variants}):
        vs = [v for v in variants if v.fps == fps]
        h = [v.hfov_deg for v in vs]
        rec = [v.values("recall") for v in vs]
        line, = ax.plot(h, [r.mean() for r in rec], "o-", label=f"recall, {fps:g} fps")
        ax.fill_between(h, [r.min() for r in rec], [r.max() for r in rec], color=line.get_color(), alpha=0.15)
        ax2.plot(h, [v.mean("hotspots_false") for v in vs], "s--", color=line.get_color(), alpha=0.6,
                 label=f"false hotspots, {fps:g} fps")
    ax.axhline(0.8, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("camera field of view across the 320 px side [deg]")
    ax.set_ylabel("hotspot recall (mean, min-max band)")
    ax.set_ylim(0, 1.02)
    ax2.set_ylabel("false hotspots per mission (mean)")
    ax2.set_ylim(bottom=0)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="lower center", fontsize=8)
    ax.set_title(f"Lens against hotspot recall, {len({int(r['seed']) for r in rows})} seeds "
                 f"({spec.mission.detection.model})", fontsize=10)
    return fig
