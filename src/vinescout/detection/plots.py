"""Precision-recall curves, the confusion matrix and drawn detections (matplotlib / PIL).

Each function returns the figure or image; the commands write them as part of their
output set (:func:`vinescout.io.figure_writer`), so nothing here touches a file."""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from vinescout.detection.classes import DISPLAY_NAMES

COLOURS = ((230, 60, 40), (40, 120, 230), (240, 200, 30))


def pr_curves_figure(result: Mapping):
    """Precision against recall per class (a matplotlib ``Figure``, no pyplot state)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5, 4))
    ax = fig.subplots()
    for cls, curve in result.get("pr_curves", {}).items():
        p = np.asarray(curve["precision"], float)
        r = np.asarray(curve["recall"], float)
        ok = p > -1  # pycocotools marks recall levels without ground truth with -1
        ax.plot(r[ok], p[ok], label=f"{DISPLAY_NAMES.get(cls, cls)} (AP50 {result['per_class'][cls]:.2f})")
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    m = result["map50"]
    ax.set_title(f"PR at IoU 0.5, mAP50 {'n/a (no ground truth)' if m is None else f'{m:.3f}'}")
    ax.legend(loc="lower left", fontsize=8)
    return fig


def confusion_figure(matrix: np.ndarray, classes: Sequence[str]):
    """The confusion matrix of :func:`vinescout.detection.evaluate.confusion_matrix` (a ``Figure``)."""
    from matplotlib.figure import Figure

    labels = [DISPLAY_NAMES.get(c, c) for c in classes]
    fig = Figure(figsize=(5.5, 4.5))
    ax = fig.subplots()
    ax.imshow(matrix, cmap="Blues")
    ax.set_xticks(range(len(labels) + 1), labels + ["missed"], rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(len(labels) + 1), labels + ["background (FP)"], fontsize=8)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    for i in range(matrix.shape[0]):
        for j in range(matrix.shape[1]):
            ax.text(j, i, str(int(matrix[i, j])), ha="center", va="center", fontsize=8,
                    color="white" if matrix[i, j] > matrix.max() / 2 else "black")
    ax.set_title("confusion at IoU 0.5")
    return fig


def draw_detections(rgb: np.ndarray, detections):
    """Boxes, class names and scores drawn over the image (a PIL image)."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(rgb)
    d = ImageDraw.Draw(img)
    for b, l, s in zip(detections.boxes, detections.labels, detections.scores):
        c = COLOURS[int(l) % len(COLOURS)]
        d.rectangle([float(v) for v in b], outline=c, width=2)
        d.text((float(b[0]) + 2, float(b[1]) + 1), f"{detections.classes[int(l)]} {s:.2f}", fill=c)
    return img
