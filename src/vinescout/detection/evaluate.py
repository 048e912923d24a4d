"""COCO mAP@0.5 overall, per class and per *relative* box size, plus PR curves and a
confusion matrix.

Size buckets follow the paper: box area / image area small < 10 %, medium 10-25 %,
large > 25 %. Boxes are divided by their image's width and height before scoring (IoU is
unchanged by that), so COCO's ``area`` ranges express the fractions directly.

A cell without ground truth has no AP: it is ``None`` (JSON ``null``, "n/a" in tables),
never pycocotools' ``-1`` placeholder, and ``no_ground_truth`` lists the classes concerned.
"""

from __future__ import annotations

import contextlib
import io
import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from vinescout.detection.classes import CLASSES
from vinescout.detection.datasets import Sample
from vinescout.detection.errors import DatasetError, OptionError

SIZE_RANGES: dict[str, tuple[float, float]] = {"all": (0.0, 1.0), "small": (0.0, 0.10), "medium": (0.10, 0.25), "large": (0.25, 1.0)}


@dataclass(frozen=True, eq=False)
class Prediction:
    """Detections for one image, pixels xyxy, labels 0-based (compared by identity: arrays)."""

    boxes: np.ndarray  # (N, 4)
    scores: np.ndarray  # (N,)
    labels: np.ndarray  # (N,)


def coco_dicts(samples: Sequence[Sample], preds: Sequence[Prediction] | None, classes: Sequence[str] = CLASSES):
    """GT and detection dicts in relative (0-1) coordinates, area = fraction of the image."""
    images, anns, dets = [], [], []
    for i, s in enumerate(samples, start=1):
        images.append({"id": i, "width": 1, "height": 1, "file_name": str(s.image)})
        sx, sy = 1.0 / s.width, 1.0 / s.height
        for b, l in zip(s.boxes.tolist(), s.labels.tolist()):
            w, h = (b[2] - b[0]) * sx, (b[3] - b[1]) * sy
            anns.append({"id": len(anns) + 1, "image_id": i, "category_id": int(l) + 1,
                         "bbox": [b[0] * sx, b[1] * sy, w, h], "area": w * h, "iscrowd": 0})
        if preds is not None:
            p = preds[i - 1]
            for b, sc, l in zip(np.asarray(p.boxes).tolist(), np.asarray(p.scores).tolist(), np.asarray(p.labels).tolist()):
                dets.append({"image_id": i, "category_id": int(l) + 1, "score": float(sc),
                             "bbox": [b[0] * sx, b[1] * sy, (b[2] - b[0]) * sx, (b[3] - b[1]) * sy]})
    gt = {"images": images, "annotations": anns, "categories": [{"id": k + 1, "name": c} for k, c in enumerate(classes)]}
    return gt, dets


def set_relative_params(params) -> None:
    """COCOeval parameters for mAP@0.5 with the paper's relative size buckets."""
    params.iouThrs = np.array([0.5])
    params.areaRng = [list(v) for v in SIZE_RANGES.values()]
    params.areaRngLbl = list(SIZE_RANGES)
    params.maxDets = [100]


def _ap(precision: np.ndarray) -> float | None:
    """Mean over recall thresholds of the valid (>-1) precisions; None when there is no GT."""
    valid = precision[precision > -1]
    return float(valid.mean()) if valid.size else None


def _gt_counts(gt: dict, num_classes: int) -> np.ndarray:
    """GT boxes per (class, size bucket), buckets inclusive at both ends as in COCOeval."""
    counts = np.zeros((num_classes, len(SIZE_RANGES)), np.int64)
    for a in gt["annotations"]:
        for j, (lo, hi) in enumerate(SIZE_RANGES.values()):
            if lo <= a["area"] <= hi:
                counts[a["category_id"] - 1, j] += 1
    return counts


def _without_detections(counts: np.ndarray, classes: Sequence[str]) -> dict:
    """AP 0 where ground truth exists (nothing was found), None where it does not."""
    labels = list(SIZE_RANGES)

    def cell(n: int) -> float | None:
        return 0.0 if n else None

    return {"map50": cell(int(counts[:, 0].sum())), "per_class": {c: cell(counts[k, 0]) for k, c in enumerate(classes)},
            "per_size": {lbl: cell(int(counts[:, a].sum())) for a, lbl in enumerate(labels) if lbl != "all"},
            "per_class_size": {c: {lbl: cell(counts[k, a]) for a, lbl in enumerate(labels) if lbl != "all"}
                               for k, c in enumerate(classes)},
            "pr_curves": {}}


def coco_map(samples: Sequence[Sample], preds: Sequence[Prediction], classes: Sequence[str] = CLASSES,
             backend: str = "faster") -> dict:
    """mAP@0.5: overall, per class, per size and per class x size (None where no GT exists).

    ``backend``: "faster" (faster-coco-eval) or "pycocotools"; they agree, the first is faster.
    """
    if backend not in ("faster", "pycocotools"):
        raise OptionError(f"backend must be 'faster' or 'pycocotools', got {backend!r}")
    if len(samples) != len(preds):
        raise OptionError(f"{len(samples)} samples but {len(preds)} predictions")
    if not samples:
        raise DatasetError("empty dataset: no images to evaluate (check --split and the dataset)")
    gt, dets = coco_dicts(samples, preds, classes)
    counts = _gt_counts(gt, len(classes))
    info = {"num_images": len(samples), "num_gt": len(gt["annotations"]),
            "no_ground_truth": [c for k, c in enumerate(classes) if counts[k, 0] == 0]}
    if not dets or not gt["annotations"]:
        return {**_without_detections(counts, classes), **info}
    with contextlib.redirect_stdout(io.StringIO()):
        if backend == "faster":
            from faster_coco_eval import COCO
            from faster_coco_eval import COCOeval_faster as COCOeval

            cgt = COCO(gt)
        else:
            from pycocotools.coco import COCO
            from pycocotools.cocoeval import COCOeval

            cgt = COCO()
            cgt.dataset = gt
            cgt.createIndex()
        cdt = cgt.loadRes(dets)
        ev = COCOeval(cgt, cdt, "bbox")
        set_relative_params(ev.params)
        ev.evaluate()
        ev.accumulate()
    return {**_scores(np.asarray(ev.eval["precision"]), np.asarray(ev.params.recThrs), classes), **info}


def _scores(prec: np.ndarray, rec_thrs: np.ndarray, classes: Sequence[str]) -> dict:
    """AP cells from COCOeval's precision array [T=1, R, K, A, M=1]."""
    labels = list(SIZE_RANGES)
    return {
        "map50": _ap(prec[0, :, :, 0, -1]),
        "per_class": {c: _ap(prec[0, :, k, 0, -1]) for k, c in enumerate(classes)},
        "per_size": {lbl: _ap(prec[0, :, :, a, -1]) for a, lbl in enumerate(labels) if lbl != "all"},
        "per_class_size": {c: {lbl: _ap(prec[0, :, k, a, -1]) for a, lbl in enumerate(labels) if lbl != "all"}
                           for k, c in enumerate(classes)},
        "pr_curves": {c: {"recall": rec_thrs.tolist(), "precision": prec[0, :, k, 0, -1].tolist()}
                      for k, c in enumerate(classes) if _ap(prec[0, :, k, 0, -1]) is not None},
    }


def _iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    tl = np.maximum(a[:, None, :2], b[None, :, :2])
    br = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(br - tl, 0, None), axis=2)
    area_a = np.prod(a[:, 2:] - a[:, :2], axis=1)
    area_b = np.prod(b[:, 2:] - b[:, :2], axis=1)
    return inter / (area_a[:, None] + area_b[None, :] - inter)


def count_found(truth: Sequence, detections: Sequence, iou_match: float = 0.3) -> int:
    """How many true boxes the detections find, one detection per box: each detection
    (in the given order, best score first) claims the unclaimed true box it overlaps most
    with IoU >= ``iou_match``, or else the first one holding its centre. The loose rule
    suits tiny boxes, whose IoU a one-pixel offset ruins."""
    t = np.asarray(truth, dtype=float).reshape(-1, 4)
    d = np.asarray(detections, dtype=float).reshape(-1, 4)
    if len(t) == 0 or len(d) == 0:
        return 0
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.nan_to_num(_iou_matrix(d, t))
    cx, cy = (d[:, 0] + d[:, 2]) / 2, (d[:, 1] + d[:, 3]) / 2
    inside = (t[None, :, 0] <= cx[:, None]) & (cx[:, None] <= t[None, :, 2]) \
        & (t[None, :, 1] <= cy[:, None]) & (cy[:, None] <= t[None, :, 3])
    used = np.zeros(len(t), dtype=bool)
    for k in range(len(d)):
        o = np.where(used, -1.0, iou[k])
        best = int(np.argmax(o))
        if o[best] >= iou_match:
            used[best] = True
            continue
        inner = np.flatnonzero(inside[k] & ~used)
        if len(inner):
            used[inner[0]] = True
    return int(used.sum())


def confusion_matrix(samples: Sequence[Sample], preds: Sequence[Prediction], num_classes: int = len(CLASSES),
                     score_thresh: float = 0.5, iou_thresh: float = 0.5) -> np.ndarray:
    """Rows = true class (last row: background = false positive), columns = predicted class
    (last column: missed). Detections are matched to GT greedily by IoU regardless of class,
    so a Popillia called Phyllopertha shows up off the diagonal rather than as a miss."""
    C = num_classes
    m = np.zeros((C + 1, C + 1), dtype=np.int64)
    for s, p in zip(samples, preds):
        keep = np.asarray(p.scores) >= score_thresh
        pb, pl = np.asarray(p.boxes)[keep], np.asarray(p.labels)[keep]
        order = np.argsort(-np.asarray(p.scores)[keep], kind="stable")
        pb, pl = pb[order], pl[order]
        iou = _iou_matrix(pb, s.boxes)
        gt_used = np.zeros(len(s.boxes), bool)
        for d in range(len(pb)):
            cand = np.where(~gt_used & (iou[d] >= iou_thresh))[0] if len(s.boxes) else np.array([], int)
            if cand.size:
                g = cand[np.argmax(iou[d, cand])]
                gt_used[g] = True
                m[s.labels[g], pl[d]] += 1
            else:
                m[C, pl[d]] += 1
        for g in np.where(~gt_used)[0]:
            m[s.labels[g], C] += 1
    return m


def predict_torch(model, samples: Sequence[Sample], batch_size: int = 8, device: str = "cpu", *,
                  progress: bool = False) -> list[Prediction]:
    """Run the torch model (its own resize and post-processing) on samples."""
    import torch

    from vinescout.detection.images import load_image

    model.eval().to(device)
    out: list[Prediction] = []
    rng = range(0, len(samples), batch_size)
    if progress:
        from tqdm import tqdm

        rng = tqdm(rng, desc="eval", unit="batch")
    with torch.no_grad():
        for i in rng:
            imgs = [torch.from_numpy(load_image(s.image).copy()).permute(2, 0, 1).float().div(255).to(device)
                    for s in samples[i:i + batch_size]]
            for r in model(imgs):
                out.append(Prediction(r["boxes"].cpu().numpy(), r["scores"].cpu().numpy(), r["labels"].cpu().numpy() - 1))
    return out


def predict_detector(detector, samples: Sequence[Sample], *, progress: bool = False) -> list[Prediction]:
    """Run an ONNX :class:`~vinescout.detection.runtime.Detector` with mAP-style thresholds."""
    it: Sequence[Sample] | object = samples
    if progress:
        from tqdm import tqdm

        it = tqdm(samples, desc="eval", unit="img")
    out = []
    for s in it:  # type: ignore[union-attr]
        d = detector.detect(s.image, score_thresh=0.001)
        out.append(Prediction(d.boxes, d.scores, d.labels))
    return out


def evaluate(predict: Callable[[Sequence[Sample]], list[Prediction]], samples: Sequence[Sample],
             classes: Sequence[str] = CLASSES) -> tuple[dict, list[Prediction]]:
    preds = predict(samples)
    return coco_map(samples, preds, classes), preds


@dataclass(frozen=True)
class FalseAlarms:
    """Detections on frames known to hold no beetle, at one score threshold."""

    threshold: float
    frames: int
    detections: int
    frames_with_any: int
    per_class: dict[str, int]

    @property
    def per_frame(self) -> float:
        return self.detections / self.frames if self.frames else math.nan

    def to_dict(self) -> dict:
        return {"threshold": self.threshold, "frames": self.frames, "detections": self.detections,
                "per_frame": round(self.per_frame, 4), "frames_with_any": self.frames_with_any,
                "per_class": dict(self.per_class)}


def false_alarms(detector, images: Sequence, thresholds: Sequence[float] = (0.3, 0.5)) -> list[FalseAlarms]:
    """Every detection on beetle-free ``images`` is a false alarm: counted per threshold and class.

    Each image is run once at the lowest threshold; higher thresholds filter those scores.
    """
    from vinescout.detection.runtime import check_threshold

    ts = sorted({check_threshold("score threshold", t) for t in thresholds})
    if not ts:
        raise OptionError("false_alarms needs at least one score threshold")
    if len(images) == 0:
        raise OptionError("false_alarms needs at least one beetle-free image")
    scores, labels = [], []
    for img in images:
        d = detector.detect(img, score_thresh=ts[0])
        scores.append(np.asarray(d.scores, dtype=float))
        labels.append(np.asarray(d.labels, dtype=int))
    out = []
    for t in ts:
        kept = [lab[s >= t] for s, lab in zip(scores, labels)]
        per_class = {c: int(sum(int((k == i).sum()) for k in kept)) for i, c in enumerate(detector.classes)}
        out.append(FalseAlarms(t, len(images), int(sum(len(k) for k in kept)), int(sum(len(k) > 0 for k in kept)),
                               per_class))
    return out
