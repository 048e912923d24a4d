"""Training: the paper's recipe by default, a from-scratch demo recipe by name.

Resumable: a checkpoint after every epoch holds model, optimizer, epoch and config; the
learning rate is a pure function of the global step and the data order/augmentation of an
epoch depend only on (seed, epoch), so an interrupted-then-resumed run follows the same
trajectory as an uninterrupted one.
"""

from __future__ import annotations

import csv
import dataclasses
import io as _io
import math
import numbers
import time
from dataclasses import dataclass, field
from pathlib import Path

from vinescout.detection.classes import CLASSES, INPUT_WH
from vinescout.detection.errors import DatasetError, ModelError, OptionError
from vinescout.detection.postprocess import STANDARD_SCALES
from vinescout.io import Writer, json_writer, text_writer
from vinescout.provenance import DETECTION_PACKAGES, run_record


@dataclass
class TrainConfig:
    """Defaults = the paper's fine-tuning recipe (SGD 2.5e-4, momentum 0.9, wd 5e-4,
    10 warm-up epochs, cosine to 5e-5, 300 epochs)."""

    data: str = ""
    out: str = "runs/detector"
    epochs: int = 300
    batch_size: int = 8
    optimizer: str = "sgd"  # sgd | adamw
    lr: float = 2.5e-4
    momentum: float = 0.9
    weight_decay: float = 5e-4
    warmup_epochs: float = 10.0
    warmup_start_factor: float = 0.01
    min_lr: float = 5e-5
    seed: int = 0
    device: str = "cpu"
    threads: int | None = None
    pretrained: str | None = None
    init: str | None = None  # a vinescout model.pt to start from, class head included (fine-tuning our own model)
    input_wh: tuple[int, int] = INPUT_WH
    train_frac: float = 0.8
    augment: bool = True
    val_every: int = 0  # epochs between mAP checks on the held-out split (0 = only at the end)
    max_steps_per_epoch: int | None = None  # for smoke tests
    recipe: str = "paper"
    classes: tuple[str, ...] = field(default_factory=lambda: CLASSES)
    skip_invalid: bool = False  # skip (and count) invalid annotations instead of refusing the dataset
    empty_negatives: bool = True  # beetle-free images train the background (see detection.loss)
    anchor_scales: tuple[float, ...] | str = STANDARD_SCALES  # default boxes: a preset name or 7 scales (postprocess)


RECIPES: dict[str, dict] = {
    "paper": {},
    # From scratch on synthetic images, ~1 h on 2 CPU cores: no pretrained features to
    # protect, so a much larger step (AdamW), short warm-up, cosine to ~0.
    "demo": {"optimizer": "adamw", "lr": 2e-3, "weight_decay": 1e-4, "warmup_epochs": 1.0,
             "min_lr": 2e-5, "batch_size": 16, "epochs": 13, "recipe": "demo"},
}


def recipe(name: str, **overrides) -> TrainConfig:
    """A recipe's config with the given fields replaced (``None`` keeps the recipe's value)."""
    if name not in RECIPES:
        raise OptionError(f"unknown recipe {name!r}; known: {', '.join(RECIPES)}")
    cfg = TrainConfig(**{**RECIPES[name], "recipe": name})
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    for k, v in overrides.items():
        if k not in fields:
            raise OptionError(f"unknown training setting {k!r}; known: {', '.join(sorted(fields))}")
        if v is not None:
            setattr(cfg, k, v)
    return cfg


def _whole(cfg: TrainConfig, name: str, lo: int, *, optional: bool = False) -> None:
    v = getattr(cfg, name)
    if optional and v is None:
        return
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < lo:
        raise OptionError(f"{name} must be a whole number >= {lo}, got {v!r}")


def _real(cfg: TrainConfig, name: str, lo: float, hi: float = math.inf, *, lo_open: bool = False) -> None:
    v = getattr(cfg, name)
    ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and lo <= v <= hi
    if not ok or (lo_open and v == lo):
        bound = f"> {lo:g}" if lo_open else f">= {lo:g}"
        raise OptionError(f"{name} must be a finite number {bound}" + (f" and <= {hi:g}" if hi < math.inf else "")
                          + f", got {v!r}")


def validate_config(cfg: TrainConfig) -> None:
    """Refuse settings that would train nothing, crash mid-run or write a silently wrong model."""
    from vinescout.detection.model_format import check_anchor_scales, check_classes, check_input_wh

    _whole(cfg, "epochs", 1)
    _whole(cfg, "batch_size", 2)  # BatchNorm on SSDLite's 1x1 feature map needs 2 images per batch
    _whole(cfg, "seed", 0)
    _whole(cfg, "val_every", 0)
    _whole(cfg, "threads", 1, optional=True)
    _whole(cfg, "max_steps_per_epoch", 1, optional=True)
    _real(cfg, "lr", 0.0, lo_open=True)
    _real(cfg, "min_lr", 0.0, cfg.lr if isinstance(cfg.lr, numbers.Real) else math.inf)
    _real(cfg, "momentum", 0.0, 1.0)
    _real(cfg, "weight_decay", 0.0)
    _real(cfg, "warmup_epochs", 0.0)
    _real(cfg, "warmup_start_factor", 0.0, 1.0, lo_open=True)
    _real(cfg, "train_frac", 0.0, 1.0, lo_open=True)
    if cfg.init is not None and cfg.pretrained is not None:
        raise OptionError("give either init (a vinescout model to fine-tune) or pretrained (a torchvision COCO "
                          "checkpoint), not both")
    if cfg.optimizer not in ("sgd", "adamw"):
        raise OptionError(f"optimizer must be 'sgd' or 'adamw', got {cfg.optimizer!r}")
    try:
        check_input_wh(list(cfg.input_wh), "training config")
        check_classes(list(cfg.classes), "training config")
        cfg.anchor_scales = check_anchor_scales(cfg.anchor_scales, "training config")
    except ModelError as exc:
        raise OptionError(str(exc)) from None


def lr_at(step: int, steps_per_epoch: int, cfg: TrainConfig) -> float:
    """Linear warm-up to ``lr`` then cosine decay to ``min_lr`` at the last step."""
    total = max(1, cfg.epochs * steps_per_epoch)
    warm = int(round(cfg.warmup_epochs * steps_per_epoch))
    if step < warm:
        f = cfg.warmup_start_factor + (1 - cfg.warmup_start_factor) * step / max(1, warm)
        return cfg.lr * f
    t = (step - warm) / max(1, total - warm)
    return cfg.min_lr + 0.5 * (cfg.lr - cfg.min_lr) * (1 + math.cos(math.pi * min(1.0, t)))


RUN_FILES = ("config.json", "log.csv", "last.pt", "model.pt", "result.json")
"""The files :func:`train` writes into ``cfg.out``."""


def _torch_writer(obj) -> Writer:
    """Serialize now (the checkpoint of this moment), write when the set is written."""
    import torch

    buf = _io.BytesIO()
    torch.save(obj, buf)
    data = buf.getvalue()
    return lambda p: p.write_bytes(data)


def _csv_writer(rows: list[dict]) -> Writer:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    s = _io.StringIO()
    w = csv.DictWriter(s, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)
    return text_writer(s.getvalue())


def _start_afresh(out: Path, keep: set[Path]) -> None:
    """Remove an earlier run's files from ``out`` (not those this run reads, ``keep``), so
    that none of them is taken for this run's: no old model.pt beside a new config.json,
    no old last.pt that a later ``--resume`` would continue with the new settings."""
    for name in RUN_FILES:
        f = out / name
        if f.is_file() and f.resolve() not in keep:
            f.unlink()


def _read_csv(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def check_device(device: str) -> None:
    """``cpu``, ``cuda`` or ``cuda:N`` that this torch build can use, else a clear error
    before any work (torch would fail deep inside the first ``.to()``)."""
    import re

    import torch

    m = re.fullmatch(r"cuda(?::(\d+))?", device)
    if device == "cpu":
        return
    if m is None:
        raise OptionError(f"device must be 'cpu', 'cuda' or 'cuda:N', got {device!r}")
    if not torch.cuda.is_available():
        build = f"CUDA {torch.version.cuda}" if torch.version.cuda else "a CPU-only build"
        raise OptionError(f"device {device!r}: no CUDA GPU is usable here (torch {torch.__version__}, {build})")
    if m.group(1) is not None and int(m.group(1)) >= torch.cuda.device_count():
        raise OptionError(f"device {device!r}: only {torch.cuda.device_count()} CUDA device(s) here")


def train(cfg: TrainConfig, *, resume: bool = False, progress: bool = True) -> dict:
    """Train; returns a summary. Files in ``cfg.out``: config.json, log.csv, last.pt
    (full checkpoint), model.pt (weights), result.json.

    The folder is written as training goes, not staged and renamed at the end: ``last.pt``
    must be in place after every epoch for ``resume``. What holds instead is that old and
    new never mix: a fresh run (no ``resume``, or no last.pt to resume from) first removes
    an earlier run's files (except one this run reads as ``init`` or ``pretrained``),
    once the data and the starting weights are known to be usable; last.pt and log.csv
    are written together after each epoch, model.pt and result.json together at the end
    (:func:`vinescout.detection.outputs.write_set`). Other files in the folder are left alone.
    config.json records the training data's content (:func:`~vinescout.detection.datasets.provenance_input`).
    """
    import torch

    from vinescout.detection.outputs import check_targets, write_set

    validate_config(cfg)
    check_device(cfg.device)
    check_targets(cfg.out, RUN_FILES)  # before the work, not after it

    from vinescout.detection.augment import (
        DetectionDataset,
        collate,
        eval_transforms,
        train_transforms,
    )
    from vinescout.detection.datasets import provenance_input, read_dataset, split
    from vinescout.detection.evaluate import coco_map, predict_torch
    from vinescout.detection.model import build_model

    ds = read_dataset(cfg.data, classes=cfg.classes, skip_invalid=cfg.skip_invalid)
    train_s, val_s = split(ds.samples, cfg.train_frac, cfg.seed)
    _check_train_split(cfg, train_s)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    model = build_model(len(cfg.classes), tuple(cfg.input_wh), cfg.pretrained, cfg.anchor_scales)
    if cfg.init is not None:
        _load_init(model, cfg)
    model.empty_negatives = bool(cfg.empty_negatives)
    model = model.to(cfg.device)
    out = Path(cfg.out)  # created (or an earlier run's files removed) only once the data and weights are usable
    params = [p for p in model.parameters() if p.requires_grad]
    if cfg.optimizer == "sgd":
        opt = torch.optim.SGD(params, lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay)
    else:
        opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)

    train_set = DetectionDataset(train_s, train_transforms(tuple(cfg.input_wh)) if cfg.augment else eval_transforms(tuple(cfg.input_wh)))
    spe = math.ceil(len(train_set) / cfg.batch_size)
    if len(train_set) > 1 and len(train_set) % cfg.batch_size == 1:
        spe -= 1  # a last batch of one image breaks BatchNorm on the 1x1 feature map
    if cfg.max_steps_per_epoch:
        spe = min(spe, cfg.max_steps_per_epoch)

    start_epoch, log = 0, []
    ckpt_path = out / "last.pt"
    fresh = not (resume and ckpt_path.exists())
    if not fresh:
        start_epoch = _resume(ckpt_path, model, opt, cfg)
        log = [r for r in _read_csv(out / "log.csv") if str(r.get("epoch", "")).isdigit() and int(r["epoch"]) <= start_epoch]
    from vinescout.detection.datasets import summarize

    meta = run_record(cfg, packages=DETECTION_PACKAGES, inputs={"init": cfg.init, "pretrained": cfg.pretrained})
    meta["provenance"]["inputs"] = {"data": provenance_input(cfg.data, ds), **meta["provenance"]["inputs"]}
    meta.update({"num_train": len(train_s), "num_val": len(val_s), "data_issues": [str(i) for i in ds.issues[:200]],
                 "data_issue_counts": summarize(ds.issues)})
    config_json = json_writer(meta)  # serialized before an earlier run's files are removed
    if fresh:
        out.mkdir(parents=True, exist_ok=True)
        _start_afresh(out, {Path(f).resolve() for f in (cfg.init, cfg.pretrained) if f is not None})
    write_set(out, {"config.json": config_json})

    for epoch in range(start_epoch, cfg.epochs):
        model.train()
        g = torch.Generator().manual_seed(cfg.seed * 1_000_003 + epoch)
        order = torch.randperm(len(train_set), generator=g).tolist()
        torch.manual_seed(cfg.seed * 7919 + epoch)  # augmentation RNG for this epoch
        t0 = time.time()
        sums = {"loss": 0.0, "bbox_regression": 0.0, "classification": 0.0}
        bar = range(spe)
        if progress:
            from tqdm import tqdm

            bar = tqdm(bar, desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="step", leave=False)
        for k in bar:
            idx = order[k * cfg.batch_size:(k + 1) * cfg.batch_size]
            if not idx:
                break
            imgs, targets = collate([train_set[i] for i in idx])
            imgs = [im.to(cfg.device) for im in imgs]
            targets = [{kk: v.to(cfg.device) for kk, v in t.items()} for t in targets]
            lr = lr_at(epoch * spe + k, spe, cfg)
            for pg in opt.param_groups:
                pg["lr"] = lr
            losses = model(imgs, targets)
            loss = sum(losses.values())
            if not torch.isfinite(loss):
                raise FloatingPointError(f"non-finite loss at epoch {epoch + 1} step {k}: {losses}")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sums["loss"] += float(loss.detach())
            for kk, v in losses.items():
                sums[kk] += float(v.detach())
            if progress:
                bar.set_postfix(loss=f"{sums['loss'] / (k + 1):.3f}", lr=f"{lr:.2e}")  # type: ignore[union-attr]
        row = {"epoch": epoch + 1, "steps": spe, "lr": lr, **{k: v / spe for k, v in sums.items()},
               "time_s": round(time.time() - t0, 2)}
        last = epoch + 1 == cfg.epochs
        if val_s and ((cfg.val_every and (epoch + 1) % cfg.val_every == 0) or last):
            row["val_map50"] = coco_map(val_s, predict_torch(model, val_s, device=cfg.device), cfg.classes)["map50"]
            model.train()
        log.append(row)
        write_set(out, {"last.pt": _torch_writer({"model": model.state_dict(), "optimizer": opt.state_dict(),
                                                  "epoch": epoch + 1, "config": dataclasses.asdict(cfg)}),
                        "log.csv": _csv_writer(log)})
        if progress:
            print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()), flush=True)
    result = {**meta, "final": log[-1] if log else None, "epochs_done": len(log)}
    write_set(out, {"model.pt": _torch_writer({"model": model.state_dict(), "classes": list(cfg.classes),
                                               "input_wh": list(cfg.input_wh),
                                               "anchor_scales": list(cfg.anchor_scales), "recipe": cfg.recipe,
                                               "seed": cfg.seed}),
                    "result.json": json_writer(result)})
    return result


def _load_init(model, cfg: TrainConfig) -> None:
    """Start from a vinescout checkpoint: same classes (in order) and input size, or refused.

    Its anchor scales may differ from the run's: the weights fit any scales, and moving a
    trained model to smaller default boxes is what fine-tuning with ``anchor_scales`` is for."""
    trained, classes, wh = load_trained(cfg.init)
    if tuple(classes) != tuple(cfg.classes) or tuple(wh) != tuple(cfg.input_wh):
        raise ModelError(f"{cfg.init}: trained for classes {list(classes)} at {wh[0]}x{wh[1]}, but this run trains "
                         f"{list(cfg.classes)} at {cfg.input_wh[0]}x{cfg.input_wh[1]}")
    model.load_state_dict(trained.state_dict())


def _check_train_split(cfg: TrainConfig, train_s: list) -> None:
    """At least two images (one batch that BatchNorm accepts) and at least one box to learn from."""
    if len(train_s) < 2:
        raise DatasetError(f"{cfg.data}: {len(train_s)} training image(s) after the {cfg.train_frac:.0%} split; "
                           "training needs at least 2 (add images)")
    if not any(len(s.boxes) for s in train_s):
        raise DatasetError(f"{cfg.data}: the training split holds no annotated box: nothing to learn")


def _resume(ckpt_path: Path, model, opt, cfg: TrainConfig) -> int:
    """Load model and optimizer state from a training checkpoint; the epoch it ended."""
    from vinescout.detection.model import load_torch_file

    ck = load_torch_file(ckpt_path, map_location=cfg.device)
    if not isinstance(ck, dict) or not {"model", "optimizer", "epoch"} <= set(ck):
        raise ModelError(f"{ckpt_path}: not a vinescout training checkpoint (needs model, optimizer, epoch)")
    before = _checkpoint_anchor_scales(ck, ckpt_path)
    if before != tuple(cfg.anchor_scales):
        raise ModelError(f"{ckpt_path}: trained with anchor scales {list(before)}, but this run asks for "
                         f"{list(cfg.anchor_scales)}; resume with the same --anchors, or start afresh")
    epoch = ck["epoch"]
    if isinstance(epoch, bool) or not isinstance(epoch, int) or epoch < 0:
        raise ModelError(f"{ckpt_path}: 'epoch' must be a whole number >= 0, got {epoch!r}")
    try:
        model.load_state_dict(ck["model"])
    except (RuntimeError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ModelError(f"{ckpt_path}: checkpoint does not fit this model "
                         f"({state_dict_mismatch(model, ck['model'], exc) if isinstance(ck['model'], dict) else exc}); "
                         "resume with the recipe it was trained with, or start afresh without --resume") from None
    try:
        opt.load_state_dict(ck["optimizer"])
    except (RuntimeError, ValueError, KeyError, TypeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"{ckpt_path}: checkpoint does not fit this optimizer ({first}); "
                         "resume with the recipe it was trained with, or start afresh without --resume") from None
    return epoch


def _checkpoint_anchor_scales(ck: dict, path: Path) -> tuple[float, ...]:
    """The anchor scales a checkpoint was trained with (standard for files written before they were recorded)."""
    from vinescout.detection.model_format import check_anchor_scales

    cfg = ck.get("config") if isinstance(ck.get("config"), dict) else {}
    value = ck.get("anchor_scales", cfg.get("anchor_scales", STANDARD_SCALES))
    return check_anchor_scales(value, f"{path}: checkpoint")


def load_trained(path: str | Path, device: str = "cpu"):
    """A torch model from ``model.pt`` or ``last.pt`` (classes/input size from the file)."""
    from vinescout.detection.model import build_model, load_torch_file
    from vinescout.detection.model_format import check_classes, check_input_wh

    path = Path(path)
    ck = load_torch_file(path, map_location=device)  # refuses a missing file, a folder, a non-checkpoint
    if not isinstance(ck, dict) or not isinstance(ck.get("model"), dict):
        raise ModelError(f"{path}: not a vinescout checkpoint (no 'model' state dict); a torchvision COCO "
                         "checkpoint goes to `detect train --pretrained`")
    cfg = ck.get("config") if isinstance(ck.get("config"), dict) else {}
    classes = check_classes(ck.get("classes") or cfg.get("classes") or CLASSES, f"{path}: checkpoint")
    wh = check_input_wh(ck.get("input_wh") or cfg.get("input_wh") or INPUT_WH, f"{path}: checkpoint")
    model = build_model(len(classes), wh, anchor_scales=_checkpoint_anchor_scales(ck, path))
    try:
        model.load_state_dict(ck["model"])
    except (RuntimeError, TypeError, AttributeError) as exc:
        raise ModelError(f"{path}: checkpoint does not fit the detector for {len(classes)} classes at "
                         f"{wh[0]}x{wh[1]}: {state_dict_mismatch(model, ck['model'], exc)}") from None
    return model.eval(), classes, wh


def state_dict_mismatch(model, state: dict, exc: BaseException | None = None, first: int = 3) -> str:
    """What keeps ``state`` from loading into ``model``: the missing and unexpected keys and
    the shape mismatches, each counted with its first ``first`` names (torch's own message
    lists hundreds of keys over many lines, or nothing past its first line)."""
    expected = model.state_dict()

    def some(names: list[str]) -> str:
        return ", ".join(names[:first]) + (", ..." if len(names) > first else "")

    def shape(v) -> str:
        return "x".join(str(d) for d in v.shape) if hasattr(v, "shape") else type(v).__name__

    missing = [str(k) for k in expected if k not in state]
    unexpected = [str(k) for k in state if k not in expected]
    shapes = [f"{k}: {shape(state[k])} in the checkpoint vs {shape(v)}" for k, v in expected.items()
              if k in state and (not hasattr(state[k], "shape") or tuple(state[k].shape) != tuple(v.shape))]
    parts = [f"{len(xs)} {one if len(xs) == 1 else many} ({some(xs)})" for one, many, xs in
             (("missing key", "missing keys", missing), ("unexpected key", "unexpected keys", unexpected),
              ("shape mismatch", "shape mismatches", shapes)) if xs]
    if parts:
        return "; ".join(parts)
    text = str(exc).strip().splitlines() if exc is not None else []
    return text[0] if text else (type(exc).__name__ if exc is not None else "unknown mismatch")
