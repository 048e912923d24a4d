"""Precision-recall curves, the confusion matrix and drawn detections (matplotlib / PIL)."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from vinescout.detection.classes import DISPLAY_NAMES

COLOURS = ((230, 60, 40), (40, 120, 230), (240, 200, 30))


def _save_fig(fig, path: Path) -> Path:
    from vinescout.io import atomic_write

    atomic_write(path, lambda p: fig.savefig(p, format=path.suffix.lstrip(".") or "png", dpi=120, bbox_inches="tight"))
    return path


def plot_pr_curves(result: Mapping, path: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4))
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
    out = _save_fig(fig, Path(path))
    plt.close(fig)
    return out


def plot_confusion(matrix: np.ndarray, classes: Sequence[str], path: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [DISPLAY_NAMES.get(c, c) for c in classes]
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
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
    out = _save_fig(fig, Path(path))
    plt.close(fig)
    return out


def draw_detections(rgb: np.ndarray, detections, path: str | Path) -> Path:
    """Boxes, class names and scores drawn over the image (written as PNG/JPEG by suffix)."""
    from PIL import Image, ImageDraw

    from vinescout.io import atomic_write

    img = Image.fromarray(rgb)
    d = ImageDraw.Draw(img)
    for b, l, s in zip(detections.boxes, detections.labels, detections.scores):
        c = COLOURS[int(l) % len(COLOURS)]
        d.rectangle([float(v) for v in b], outline=c, width=2)
        d.text((float(b[0]) + 2, float(b[1]) + 1), f"{detections.classes[int(l)]} {s:.2f}", fill=c)
    path = Path(path)
    fmt = "JPEG" if path.suffix.lower() in (".jpg", ".jpeg") else "PNG"
    atomic_write(path, lambda p: img.save(p, format=fmt))
    return path
