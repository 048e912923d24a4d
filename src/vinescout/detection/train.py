"""Training: the paper's recipe by default, a from-scratch demo recipe by name.

Resumable: a checkpoint after every epoch holds model, optimizer, epoch, config and the
data's digests; the learning rate is a pure function of the global step and the data
order/augmentation of an epoch depend only on (seed, epoch), so an interrupted-then-resumed
run follows the same trajectory as an uninterrupted one. That holds only for the same
settings and data, so a resume compares them with the checkpoint's and refuses any other
(:func:`check_same_run`).
"""

from __future__ import annotations

import csv
import dataclasses
import io as _io
import math
import numbers
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from vinescout.detection.classes import CLASSES, INPUT_WH
from vinescout.detection.errors import DatasetError, ModelError, OptionError
from vinescout.detection.postprocess import STANDARD_SCALES
from vinescout.errors import VinescoutError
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

RESUME_MAY_CHANGE: dict[str, str] = {
    "out": "the folder may be a copy of the run's: its last.pt is what is resumed",
    "data": "the path may differ (a moved copy); the content is compared instead: the sha256 of the annotation "
            "files and of the images",
    "init": "the path may differ; the file's sha256 is compared instead",
    "pretrained": "the path may differ; the file's sha256 is compared instead",
    "epochs": "may change as long as it stays above the epochs done; the cosine tail is re-planned",
    "device": "where the run computes, not what it computes",
    "threads": "how many CPU threads, not what they compute",
    "val_every": "the held-out checks are evaluations only; they do not change the training",
}
"""The settings a ``resume`` may change, and why; every other field of :class:`TrainConfig`
(the recipe, optimizer, learning-rate schedule, batch size, seed, input size, classes,
anchors, augmentation, split, ...) decides the trajectory, and a resume refuses any change
to it (:func:`check_same_run`). ``progress`` is no setting of the run at all."""

LOG_INTS = ("epoch", "steps")
"""log.csv columns holding whole numbers; every other column holds a float."""


class TrainWarning(UserWarning):
    """A run that trains something other than its settings suggest (a batch larger than the
    data, a warm-up the run never finishes) or has nothing left to do."""


class TrainingError(VinescoutError):
    """A run that cannot go on: its loss diverged, or ``resume`` would continue a checkpoint
    with other settings, other data or fewer epochs, or its log does not fit its checkpoint."""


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


def _replaced_by_first_epoch(out: Path, keep: set[Path]) -> list[str]:
    """The earlier run's files in ``out`` that a fresh run's first epoch checkpoint drops
    (model.pt and result.json; config.json, last.pt and log.csv are replaced by the new
    ones), except those this run reads as ``init`` or ``pretrained`` (``keep``)."""
    return [name for name in ("model.pt", "result.json") if (out / name).resolve() not in keep]


def _read_log(path: Path, epochs_done: int) -> list[dict]:
    """log.csv's rows of epochs 1..``epochs_done`` with their numbers typed as written
    (whole numbers for :data:`LOG_INTS`, floats for the rest; a cell left empty, such as
    ``val_map50`` of an epoch without a held-out check, is left out of its row).

    The log and last.pt are written together, so a log that does not hold exactly those
    epochs belongs to another run (or was edited): refused rather than resumed from."""
    rows: list[dict] = []
    if path.is_file():
        with path.open(newline="", encoding="utf-8") as f:
            for line, raw in enumerate(csv.DictReader(f), start=2):
                row: dict = {}
                for key, text in raw.items():
                    if key is None or text is None:
                        raise TrainingError(f"{path}:{line}: not as many fields as the header names")
                    if text == "":
                        continue
                    try:
                        value: float = int(text) if key in LOG_INTS else float(text)
                    except ValueError:
                        kind = "a whole number" if key in LOG_INTS else "a number"
                        raise TrainingError(f"{path}:{line}: {key} must be {kind}, got {text!r}") from None
                    row[key] = value
                if row.get("epoch", 0) <= epochs_done:
                    rows.append(row)
    epochs = [r.get("epoch") for r in rows]
    if epochs != list(range(1, epochs_done + 1)):
        raise TrainingError(f"{path}: holds the epochs {epochs} but {path.parent / 'last.pt'} ends at epoch "
                            f"{epochs_done} (expected rows for epochs 1 to {epochs_done}): the log does not belong "
                            "to the checkpoint; start afresh without --resume")
    return rows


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
    must be in place after every epoch for ``resume``. What holds instead:

    * old and new never mix, and a fresh run that fails early loses nothing. A fresh run
      (no ``resume``, or no last.pt to resume from) writes nothing until its first epoch
      is done; then config.json, last.pt and log.csv are written as one set that also
      removes an earlier run's model.pt and result.json (except a file this run reads as
      ``init`` or ``pretrained``). A fresh run that fails before that (bad data, a
      diverging loss, Ctrl-C) leaves an earlier run's files exactly as they were; one that
      fails later leaves its own resumable checkpoint. After that, last.pt and log.csv are
      written together after each epoch, model.pt and result.json together at the end
      (:func:`vinescout.detection.outputs.write_set`). Other files in the folder are left alone.
    * ``resume`` continues only the same run: before anything is written, the settings
      and the data's sha256 are compared with the checkpoint's (:func:`check_same_run`;
      :data:`RESUME_MAY_CHANGE` lists what may differ), and ``epochs`` must exceed the
      epochs done. Asking for exactly the epochs done finishes a run whose model.pt and
      result.json were not written yet, and otherwise rewrites nothing and warns
      (:class:`TrainWarning`) that the run is already complete.
    * a non-finite loss or weight stops the run with a :class:`TrainingError` naming the
      epoch and step; nothing of that epoch is written.

    config.json records the training data's content (:func:`~vinescout.detection.datasets.provenance_input`)
    and ``batch_size_asked``; ``config.batch_size`` is the batch the steps really use
    (at most the number of training images, with a :class:`TrainWarning` when it is fewer).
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
    from vinescout.detection.datasets import provenance_input, read_dataset, split, summarize
    from vinescout.detection.evaluate import coco_map, predict_torch
    from vinescout.detection.model import build_model

    ds = read_dataset(cfg.data, classes=cfg.classes, skip_invalid=cfg.skip_invalid)
    train_s, val_s = split(ds.samples, cfg.train_frac, cfg.seed)
    _check_train_split(cfg, train_s)
    batch_size_asked = cfg.batch_size
    cfg = _fit_batch(cfg, len(train_s))  # a copy: the caller's config is left as given
    spe = steps_per_epoch(len(train_s), cfg)

    meta = run_record(cfg, packages=DETECTION_PACKAGES, inputs={"init": cfg.init, "pretrained": cfg.pretrained})
    meta["provenance"]["inputs"] = {"data": provenance_input(cfg.data, ds), **meta["provenance"]["inputs"]}
    meta.update({"batch_size_asked": batch_size_asked, "num_train": len(train_s), "num_val": len(val_s),
                 "data_issues": [str(i) for i in ds.issues[:200]], "data_issue_counts": summarize(ds.issues)})
    inputs = run_inputs(meta)
    config_json = json_writer(meta)

    out = Path(cfg.out)  # nothing is written into it before the first epoch is done
    ckpt_path = out / "last.pt"
    fresh = not (resume and ckpt_path.exists())
    start_epoch, log, ck = 0, [], None
    if not fresh:
        ck = _load_checkpoint(ckpt_path, cfg.device)
        check_same_run(ckpt_path, ck, cfg, inputs, len(train_s))
        start_epoch = ck["epoch"]
        _check_epochs_left(ckpt_path, start_epoch, cfg.epochs)
        log = _read_log(out / "log.csv", start_epoch)
        if start_epoch == cfg.epochs:
            complete = _completed_result(out, start_epoch, log)
            if complete is not None:
                return complete

    _warn_short_warmup(cfg, spe)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    # a resumed run's weights come from last.pt: its starting weights were checked by digest only
    model = build_model(len(cfg.classes), tuple(cfg.input_wh), cfg.pretrained if fresh else None, cfg.anchor_scales)
    if fresh and cfg.init is not None:
        _load_init(model, cfg)
    model.empty_negatives = bool(cfg.empty_negatives)
    model = model.to(cfg.device)
    params = [p for p in model.parameters() if p.requires_grad]
    if cfg.optimizer == "sgd":
        opt = torch.optim.SGD(params, lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay)
    else:
        opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    if ck is not None:
        _restore(ckpt_path, ck, model, opt)

    train_set = DetectionDataset(train_s, train_transforms(tuple(cfg.input_wh)) if cfg.augment else eval_transforms(tuple(cfg.input_wh)))
    keep = {Path(f).resolve() for f in (cfg.init, cfg.pretrained) if f is not None}
    config_pending = True  # config.json goes with this invocation's first checkpoint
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
                parts = ", ".join(f"{kk} {float(v.detach()):g}" for kk, v in losses.items())
                raise _diverged(cfg, epoch, k, spe, lr, f"the loss is not finite ({parts})", fresh and config_pending)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if not bool(torch.stack([torch.isfinite(p).all() for p in params]).all()):  # one device sync
                raise _diverged(cfg, epoch, k, spe, lr, "the step made weights non-finite", fresh and config_pending)
            sums["loss"] += float(loss.detach())
            for kk, v in losses.items():
                sums[kk] += float(v.detach())
            if progress:
                bar.set_postfix(loss=f"{sums['loss'] / (k + 1):.3f}", lr=f"{lr:.2e}")  # type: ignore[union-attr]
        if not _outputs_finite(model, imgs[0]):  # finite weights so large that no output is a number
            raise _diverged(cfg, epoch, k, spe, lr, "the model's outputs are no longer finite",
                            fresh and config_pending)
        row = {"epoch": epoch + 1, "steps": spe, "lr": lr, **{k: v / spe for k, v in sums.items()},
               "time_s": round(time.time() - t0, 2)}
        last = epoch + 1 == cfg.epochs
        if val_s and ((cfg.val_every and (epoch + 1) % cfg.val_every == 0) or last):
            row["val_map50"] = coco_map(val_s, predict_torch(model, val_s, device=cfg.device), cfg.classes)["map50"]
            model.train()
        log.append(row)
        writers = {"last.pt": _torch_writer({"model": model.state_dict(), "optimizer": opt.state_dict(),
                                             "epoch": epoch + 1, "config": dataclasses.asdict(cfg),
                                             "inputs": inputs}),
                   "log.csv": _csv_writer(log)}
        dropped: list[str] = []
        if config_pending:
            writers["config.json"] = config_json
            dropped = _replaced_by_first_epoch(out, keep) if fresh else []
        write_set(out, writers, optional=dropped)
        config_pending = False
        if progress:
            print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()), flush=True)
    result = {**meta, "final": log[-1] if log else None, "epochs_done": len(log)}
    final = {"model.pt": _torch_writer({"model": model.state_dict(), "classes": list(cfg.classes),
                                        "input_wh": list(cfg.input_wh),
                                        "anchor_scales": list(cfg.anchor_scales), "recipe": cfg.recipe,
                                        "seed": cfg.seed}),
             "result.json": json_writer(result)}
    if config_pending:  # a resume that only finishes a run whose last epoch was checkpointed
        final["config.json"] = config_json
    write_set(out, final)
    return result


def _outputs_finite(model, image) -> bool:
    """Whether the network's raw outputs for one image are finite, in eval mode (which
    changes no state: no BatchNorm statistics, no random numbers), so the check leaves
    the trajectory as it was. A huge step can leave finite weights whose activations
    overflow: the loss would show it only at the next step, which the last step lacks."""
    import torch

    model.eval()
    try:
        with torch.no_grad():
            images, _ = model.transform([image])
            feats = list(model.backbone(images.tensors).values())
            head = model.head(feats)
        return all(bool(torch.isfinite(t).all()) for t in [*feats, *head.values()])
    finally:
        model.train()


def steps_per_epoch(num_train: int, cfg: TrainConfig) -> int:
    """Batches per epoch: a last batch of one image is dropped (BatchNorm on the 1x1
    feature map refuses it), and at most ``max_steps_per_epoch``."""
    spe = math.ceil(num_train / cfg.batch_size)
    if num_train > 1 and num_train % cfg.batch_size == 1:
        spe -= 1
    if cfg.max_steps_per_epoch:
        spe = min(spe, cfg.max_steps_per_epoch)
    return spe


def _fit_batch(cfg: TrainConfig, num_train: int) -> TrainConfig:
    """The config with the batch the steps really use: a batch larger than the training
    split trains on all of it at every step, and the saved config must say so."""
    if cfg.batch_size <= num_train:
        return cfg
    warnings.warn(TrainWarning(
        f"{cfg.data}: batch_size {cfg.batch_size} is more than the {num_train} training images: each step "
        f"trains on all {num_train}; config.json records batch_size {num_train} (and batch_size_asked "
        f"{cfg.batch_size})"), stacklevel=3)
    return dataclasses.replace(cfg, batch_size=num_train)


def _warn_short_warmup(cfg: TrainConfig, spe: int) -> None:
    """Warn when the run ends inside its warm-up: it never trains at ``lr``, the rate its
    settings name (:func:`lr_at` reaches it at step ``round(warmup_epochs * spe)``)."""
    total = cfg.epochs * spe
    warm = int(round(cfg.warmup_epochs * spe))
    if warm < total:
        return
    peak = lr_at(total - 1, spe, cfg)
    warnings.warn(TrainWarning(
        f"the warm-up lasts {cfg.warmup_epochs:g} epoch(s) = {warm} step(s) at {spe} per epoch, but the run ends "
        f"after {cfg.epochs} epoch(s) = {total} step(s): the learning rate climbs only to {peak:.3g} at the last step, never "
        f"to the peak lr {cfg.lr:.3g}; train {warm // spe + 1} or more epochs to reach it"), stacklevel=3)


def _diverged(cfg: TrainConfig, epoch: int, k: int, spe: int, lr: float, what: str, untouched: bool) -> TrainingError:
    where = f"{cfg.out} is left as it was" if untouched else f"{Path(cfg.out) / 'last.pt'} keeps the last epoch done"
    return TrainingError(f"training diverged at epoch {epoch + 1} step {k + 1} of {spe} (learning rate {lr:.3g}): "
                         f"{what}; start afresh with a lower --lr than {cfg.lr:g} ({where})")


def run_inputs(meta: dict) -> dict:
    """What a checkpoint records of its inputs, for :func:`check_same_run`: the data's
    annotation and image digests and the starting files' sha256 (None when not given)."""
    rec = meta["provenance"]["inputs"]
    data = rec["data"]
    return {"data annotations": dict(data["annotations"]), "data images": dict(data["images"]),
            **{k: ({"path": rec[k]["path"], "sha256": rec[k]["sha256"]} if k in rec else None)
               for k in ("init", "pretrained")}}


def _recorded_inputs(ck: dict, ckpt_path: Path) -> dict:
    """A checkpoint's :func:`run_inputs`; for one written before they were kept in it,
    those of the config.json beside it when that config.json belongs to the same run."""
    if isinstance(ck.get("inputs"), dict):
        return ck["inputs"]
    from vinescout.io import read_json

    cfg_path = ckpt_path.parent / "config.json"
    meta = read_json(cfg_path, error=TrainingError) if cfg_path.is_file() else None
    try:
        if _plain(meta["config"]) == _plain(ck["config"]):
            return run_inputs(meta)
    except (KeyError, TypeError):
        pass
    raise TrainingError(f"{ckpt_path}: records no digest of its training data and {cfg_path} does not describe "
                        "the same run: cannot check that --data is the data it was trained on; start afresh "
                        "without --resume")


def _plain(v):
    """Lists and tuples alike (a checkpoint may hold either), for comparing settings."""
    if isinstance(v, (list, tuple)):
        return tuple(_plain(x) for x in v)
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v


def _show(v) -> str:
    v = _plain(v)
    return repr(list(v)) if isinstance(v, tuple) else repr(v)


def _show_input(rec: dict | None) -> str:
    if rec is None:
        return "none"
    s = f"sha256 {str(rec.get('sha256'))[:16]}..."
    if "files" in rec:
        return f"{s} ({rec['files']} file(s), {rec.get('bytes')} bytes)"
    return f"{s} ({rec.get('path')})"


def check_same_run(ckpt_path: Path, ck: dict, cfg: TrainConfig, inputs: dict, num_train: int) -> None:
    """Refuse to resume ``ck`` with settings or data other than its run's, listing every
    difference as ``name: checkpoint X, asked Y`` in one error.

    Every field of :class:`TrainConfig` is compared except :data:`RESUME_MAY_CHANGE`;
    the data and the starting weights are compared by their recorded sha256
    (:func:`run_inputs`). The batch size is compared as the batch the steps use, which
    is at most ``num_train``."""
    saved = ck.get("config")
    if not isinstance(saved, dict):
        raise TrainingError(f"{ckpt_path}: records no training settings: cannot check that this run continues it; "
                            "start afresh without --resume")
    asked = dataclasses.asdict(cfg)
    diffs = []
    for name in [*asked, *(k for k in saved if k not in asked)]:
        if name in RESUME_MAY_CHANGE:
            continue
        if name == "anchor_scales":
            before = _checkpoint_anchor_scales(ck, ckpt_path)
        elif name not in saved:
            diffs.append(f"{name}: checkpoint (not recorded), asked {_show(asked[name])}")
            continue
        else:
            before = saved[name]
        now = asked.get(name, "(no such setting)")
        if name == "batch_size" and isinstance(before, int) and not isinstance(before, bool):
            before = min(before, num_train)
        if _plain(before) != _plain(now):
            diffs.append(f"{name}: checkpoint {_show(before)}, asked {_show(now)}")
    recorded = _recorded_inputs(ck, ckpt_path)
    for name, now in inputs.items():
        before = recorded.get(name)
        sha_before = before.get("sha256") if isinstance(before, dict) else None
        sha_now = now.get("sha256") if isinstance(now, dict) else None
        if sha_before != sha_now:
            diffs.append(f"{name}: checkpoint {_show_input(before)}, asked {_show_input(now)}")
    if diffs:
        raise TrainingError(
            f"{ckpt_path}: --resume would continue this checkpoint with other settings or data than its run "
            f"({len(diffs)} difference(s)): " + "; ".join(diffs) + ". Resume with the same settings and data (only "
            "--epochs above the epochs done, --device, --threads, --val-every, --out and the paths may change), or "
            "start afresh without --resume (into another --out to keep this run)")


def _check_epochs_left(ckpt_path: Path, done: int, epochs: int) -> None:
    if epochs < done:
        raise TrainingError(f"{ckpt_path}: the run has already done {done} epochs, more than the {epochs} asked "
                            f"(--epochs): nothing is resumed and nothing rewritten; give --epochs above {done} to "
                            "train on, or start afresh without --resume")


def _completed_result(out: Path, done: int, log: list[dict]) -> dict | None:
    """The stored result of a run that already did all its ``done`` epochs and wrote its
    model.pt and result.json (a :class:`TrainWarning` says nothing was done), else None:
    a run stopped between its last checkpoint and its final files is finished instead."""
    from vinescout.io import read_json

    path = out / "result.json"
    if not (path.is_file() and (out / "model.pt").is_file()):
        return None
    stored = read_json(path, error=TrainingError)
    if not isinstance(stored, dict) or stored.get("epochs_done") != done:
        return None
    warnings.warn(TrainWarning(f"{out}: the run is already complete ({done} of {done} epochs, model.pt and "
                               f"result.json in place): nothing to do, nothing rewritten; give --epochs above "
                               f"{done} to train on"), stacklevel=3)
    return {**stored, "final": log[-1]}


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


def _load_checkpoint(ckpt_path: Path, device: str) -> dict:
    """A training checkpoint (model, optimizer, epoch), loaded without running code, its
    ``epoch`` checked; the states are loaded by :func:`_restore` once the run is known to
    be the same (:func:`check_same_run`)."""
    from vinescout.detection.model import load_torch_file

    ck = load_torch_file(ckpt_path, map_location=device)
    if not isinstance(ck, dict) or not {"model", "optimizer", "epoch"} <= set(ck):
        raise ModelError(f"{ckpt_path}: not a vinescout training checkpoint (needs model, optimizer, epoch)")
    epoch = ck["epoch"]
    if isinstance(epoch, bool) or not isinstance(epoch, int) or epoch < 0:
        raise ModelError(f"{ckpt_path}: 'epoch' must be a whole number >= 0, got {epoch!r}")
    return ck


def _restore(ckpt_path: Path, ck: dict, model, opt) -> None:
    """Load a checkpoint's model and optimizer state; a clear error where they do not fit."""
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
