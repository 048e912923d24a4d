"""The shipped demo model's metadata: how it was trained, exported and evaluated.

Read from the files the pipeline writes (the training folder's ``config.json`` and
``log.csv``, ``export.json``, ``detect report``'s ``deploy.json``, optionally the
false-alarm benchmark). A model fine-tuned with ``detect train --init`` records the run
it started from, and so on back to the first: ``lineage`` lists those runs, oldest first,
as far as their folders are still there (each start is identified by its sha256).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from vinescout import io
from vinescout.detection.errors import OptionError

MAX_LINEAGE = 32
"""Runs followed back through ``init``; a longer chain is refused as a loop."""


def read_json(path: Path, what: str) -> dict:
    """A JSON object from ``path`` (``vinescout.io.read_json``: bounded, strict numbers), or
    an error naming the file and what it should be."""
    if not Path(path).exists():
        raise OptionError(f"{what} not found: {path}")
    obj = io.read_json(path, error=lambda msg: OptionError(f"{msg} ({what})"))
    if not isinstance(obj, dict):
        raise OptionError(f"{path}: {what} must be a JSON object")
    return obj


def field(obj: dict, path: Path, *keys: str) -> Any:
    """``obj[k1][k2]...``, or an error naming the file and the missing field."""
    cur: Any = obj
    for depth, k in enumerate(keys):
        if not isinstance(cur, dict) or k not in cur:
            raise OptionError(f"{path}: field {'.'.join(keys[:depth + 1])!r} is missing (is it the right file?)")
        cur = cur[k]
    return cur


def _read_log(run_dir: Path) -> list[dict]:
    path = run_dir / "log.csv"
    try:
        with path.open(newline="", encoding="utf-8") as f:
            return list(csv.DictReader(f))
    except FileNotFoundError:
        raise OptionError(f"the training log not found: {path}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise OptionError(f"{path}: the training log is not a readable CSV ({exc})") from None


def _train_time(log: list[dict], path: Path) -> float:
    try:
        return round(sum(float(r.get("time_s") or 0) for r in log), 1)
    except ValueError as exc:
        raise OptionError(f"{path}: column time_s holds a non-number ({exc})") from None


def _run_summary(run_dir: Path) -> dict:
    """One training run: its folder, recipe, epochs, time, data and start."""
    cfg_path = run_dir / "config.json"
    meta = read_json(cfg_path, "the training config")
    conf = field(meta, cfg_path, "config")
    log = _read_log(run_dir)
    inputs = meta.get("provenance", {}).get("inputs", {}) if isinstance(meta.get("provenance"), dict) else {}
    return {"run": str(run_dir), "recipe": conf.get("recipe"), "epochs": len(log), "lr": conf.get("lr"),
            "seed": meta.get("seed"), "data": conf.get("data"), "train_time_s": _train_time(log, run_dir / "log.csv"),
            "init": inputs.get("init") or (None if conf.get("init") is None else {"path": conf.get("init")}),
            "pretrained": conf.get("pretrained"),
            # runs older than the setting trained with torchvision's loss, which ignores empty images
            "empty_negatives": bool(conf.get("empty_negatives", False))}


def lineage(run_dir: Path) -> list[dict]:
    """The runs behind ``run_dir``, oldest first, following each ``init`` to the folder of the
    ``model.pt`` it names while that folder still holds a ``config.json``."""
    chain, cur = [], Path(run_dir)
    while True:
        if len(chain) >= MAX_LINEAGE:  # also how a loop (a run started from its own model) ends
            raise OptionError(f"{run_dir}: the runs' --init chain loops or is longer than {MAX_LINEAGE}")
        run = _run_summary(cur)
        chain.append(run)
        init = (run["init"] or {}).get("path")
        if not init or not (Path(init).parent / "config.json").is_file():
            break
        cur = Path(init).parent
    return chain[::-1]


def package_metadata(export_dir: Path, report_json: Path, run_dir: Path, note: str,
                     false_alarms: Path | None = None, file: str = "detector_int8.onnx",
                     detectability: Path | None = None) -> dict:
    """The metadata JSON that goes beside a shipped model (``file``, e.g. ``detector_int8.onnx``)."""

    src = Path(export_dir) / "detector_int8.onnx"
    rep = read_json(report_json, "the report")
    cfg_path = Path(run_dir) / "config.json"
    train_meta = read_json(cfg_path, "the training config")
    log = _read_log(Path(run_dir))
    runs = lineage(Path(run_dir))
    meta = {
        "note": note,
        "file": file,
        "bytes": src.stat().st_size,
        "classes": field(train_meta, cfg_path, "config", "classes"),
        "input_wh": field(train_meta, cfg_path, "config", "input_wh"),
        "recipe": field(train_meta, cfg_path, "config"),
        "seed": field(train_meta, cfg_path, "seed"),
        "train_time_s": round(sum(r["train_time_s"] for r in runs), 1),
        "epochs": sum(r["epochs"] for r in runs),
        "lineage": runs,
        "train_log": log,
        "versions": field(train_meta, cfg_path, "provenance"),
        "train_machine": field(train_meta, cfg_path, "provenance", "machine"),
        "evaluation": {"data": field(rep, report_json, "config", "data"), "rows": field(rep, report_json, "rows"),
                       "machine": field(rep, report_json, "provenance", "machine")},
        "export": field(read_json(Path(export_dir) / "export.json", "the export record"),
                        Path(export_dir) / "export.json", "config"),
    }
    data = meta["recipe"].get("data")
    if data:  # how the training images were made (generator, seed, backgrounds), if still there
        coco = Path(data) / "annotations.json" if Path(data).is_dir() else Path(data)
        if coco.is_file():
            meta["training_data"] = field(read_json(coco, "the training annotations"), coco, "info")
    if false_alarms is not None:
        meta["false_alarms"] = read_json(false_alarms, "the false-alarm benchmark")
    if detectability is not None:
        meta["detectability"] = read_json(detectability, "the detectability benchmark")
    return meta
