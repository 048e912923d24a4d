"""Anchors, box decoding and non-maximum suppression in numpy.

This is the part of SSDLite that stays outside the exported network (the paper's
deployment tool could not run NMS), so the runtime needs no torch. It reproduces
torchvision's SSD post-processing: default boxes of ``DefaultBoxGenerator([[2, 3]] * 6,
scales=...)`` (SSDLite's own ``min_ratio=0.2, max_ratio=0.95`` unless a model says
otherwise), box-coder weights (10, 10, 5, 5), clipping, softmax scores, per-class score
threshold and top-k, class-wise NMS at IoU 0.55, 300 detections.

Anchor scales. Scale ``s_k`` of feature map ``k`` is a default box's side as a share of
the input's width and height (``s_k * W`` by ``s_k * H`` before the aspect ratios), and
``sqrt(s_k * s_{k+1})`` the map's second square box; so ``NUM_MAPS + 1`` numbers. SSDLite's
own scales make the smallest box 64 x 48 px at 320 x 240: a beetle much smaller than that
matches no default box well, and training on small boxes alone does not teach the model to
find it. ``ANCHOR_PRESETS["small"]`` starts at 16 x 12 px.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from vinescout.errors import VinescoutError

BOX_WEIGHTS = (10.0, 10.0, 5.0, 5.0)
BBOX_XFORM_CLIP = math.log(1000.0 / 16)


NUM_MAPS = 6
"""SSDLite's feature maps (strides 16, 32, then four stride-2 extra blocks)."""
ASPECT_RATIOS = (2, 3)
STANDARD_SCALES: tuple[float, ...] = tuple(0.2 + (0.95 - 0.2) * k / (NUM_MAPS - 1) for k in range(NUM_MAPS)) + (1.0,)
"""torchvision SSDLite's scales (``min_ratio=0.2, max_ratio=0.95``, computed as it does, bit for bit)."""
ANCHOR_PRESETS: dict[str, tuple[float, ...]] = {
    "standard": STANDARD_SCALES,
    "small": (0.05, 0.1, 0.2, 0.35, 0.55, 0.8, 1.0),
}
"""Named anchor scales: ``standard`` (SSDLite's, the shipped model's), ``small`` (smallest
default box 16 x 12 px at 320 x 240, for beetles of 10-30 px)."""


@dataclass(frozen=True)
class PostprocessConfig:
    score_thresh: float = 0.001
    nms_thresh: float = 0.55
    topk_candidates: int = 300
    detections_per_img: int = 300


def feature_map_sizes(input_hw: tuple[int, int], num_maps: int = 6) -> list[tuple[int, int]]:
    """Grid sizes of SSDLite's six heads: strides 16 and 32 in MobileNetV3, then four
    stride-2 extra blocks (each a 3x3/2 conv with padding 1, i.e. ceil(n / 2))."""
    h, w = input_hw
    for _ in range(4):
        h, w = math.ceil(h / 2), math.ceil(w / 2)
    sizes = [(h, w)]
    while len(sizes) < num_maps:
        h, w = math.ceil(h / 2), math.ceil(w / 2)
        sizes.append((h, w))
    return sizes


def default_boxes(input_hw: tuple[int, int], scales: Sequence[float] = STANDARD_SCALES,
                  aspect_ratios: tuple[int, ...] = ASPECT_RATIOS) -> np.ndarray:
    """All anchors as (A, 4) xyxy pixels, in the order the head emits its predictions
    (map by map; per cell, the anchor shapes). ``scales``: ``NUM_MAPS + 1`` shares of the input."""
    h, w = input_hw
    if len(scales) != NUM_MAPS + 1:
        raise VinescoutError(f"anchor scales: expected {NUM_MAPS + 1} numbers (one per feature map and the last one), "
                         f"got {len(scales)}")
    out = []
    for k, (fh, fw) in enumerate(feature_map_sizes(input_hw, NUM_MAPS)):
        s, s_next = scales[k], scales[k + 1]
        shapes = [(s, s), (math.sqrt(s * s_next),) * 2]
        for ar in aspect_ratios:
            r = math.sqrt(ar)
            shapes += [(s * r, s / r), (s / r, s * r)]
        wh = np.clip(np.asarray(shapes, np.float32), 0.0, 1.0)  # (S, 2) relative (w, h)
        cy, cx = np.meshgrid((np.arange(fh, dtype=np.float32) + 0.5) / fh, (np.arange(fw, dtype=np.float32) + 0.5) / fw,
                             indexing="ij")
        centers = np.stack([cx.ravel(), cy.ravel()], axis=1)  # (cells, 2)
        c = np.repeat(centers, len(shapes), axis=0)
        sz = np.tile(wh, (fh * fw, 1))
        scale = np.asarray([w, h], np.float32)
        out.append(np.concatenate([(c - 0.5 * sz) * scale, (c + 0.5 * sz) * scale], axis=1))
    return np.concatenate(out, axis=0).astype(np.float32)


def decode(rel: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """Box regressions (A, 4) relative to anchors (A, 4 xyxy) -> boxes (A, 4 xyxy)."""
    wx, wy, ww, wh = BOX_WEIGHTS
    aw = anchors[:, 2] - anchors[:, 0]
    ah = anchors[:, 3] - anchors[:, 1]
    ax = anchors[:, 0] + 0.5 * aw
    ay = anchors[:, 1] + 0.5 * ah
    dx, dy = rel[:, 0] / wx, rel[:, 1] / wy
    dw = np.minimum(rel[:, 2] / ww, BBOX_XFORM_CLIP)
    dh = np.minimum(rel[:, 3] / wh, BBOX_XFORM_CLIP)
    cx, cy = dx * aw + ax, dy * ah + ay
    pw, ph = np.exp(dw) * aw, np.exp(dh) * ah
    return np.stack([cx - 0.5 * pw, cy - 0.5 * ph, cx + 0.5 * pw, cy + 0.5 * ph], axis=1)


def softmax(x: np.ndarray, axis: int = -1) -> np.ndarray:
    e = np.exp(x - x.max(axis=axis, keepdims=True))
    return e / e.sum(axis=axis, keepdims=True)


def nms(boxes: np.ndarray, scores: np.ndarray, iou_thresh: float) -> np.ndarray:
    """Greedy NMS; indices kept, by decreasing score (suppresses IoU > ``iou_thresh``)."""
    order = np.argsort(-scores, kind="stable")
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    keep = []
    while order.size:
        i = order[0]
        keep.append(i)
        rest = order[1:]
        xx1 = np.maximum(boxes[i, 0], boxes[rest, 0])
        yy1 = np.maximum(boxes[i, 1], boxes[rest, 1])
        xx2 = np.minimum(boxes[i, 2], boxes[rest, 2])
        yy2 = np.minimum(boxes[i, 3], boxes[rest, 3])
        inter = np.clip(xx2 - xx1, 0, None) * np.clip(yy2 - yy1, 0, None)
        with np.errstate(invalid="ignore", divide="ignore"):  # two zero-area boxes: 0 / 0
            iou = inter / (areas[i] + areas[rest] - inter)
        # suppress only what overlaps more than the threshold: an undefined IoU (NaN, two
        # boxes clipped to nothing at the image edge) suppresses nothing, as torchvision's nms
        order = rest[~(iou > iou_thresh)]
    return np.asarray(keep, dtype=np.int64)


def postprocess(bbox_regression: np.ndarray, cls_logits: np.ndarray, anchors: np.ndarray, input_hw: tuple[int, int],
                cfg: PostprocessConfig = PostprocessConfig()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One image's raw outputs (A, 4), (A, C+1) -> boxes (N, 4) in input pixels, scores,
    0-based labels; sorted by decreasing score."""
    h, w = input_hw
    boxes = decode(bbox_regression.astype(np.float32), anchors)
    boxes[:, 0::2] = np.clip(boxes[:, 0::2], 0, w)
    boxes[:, 1::2] = np.clip(boxes[:, 1::2], 0, h)
    probs = softmax(cls_logits.astype(np.float32), axis=1)
    all_b, all_s, all_l = [], [], []
    for label in range(1, probs.shape[1]):
        sc = probs[:, label]
        idx = np.nonzero(sc > cfg.score_thresh)[0]
        if idx.size > cfg.topk_candidates:
            idx = idx[np.argsort(-sc[idx], kind="stable")[: cfg.topk_candidates]]
        all_b.append(boxes[idx])
        all_s.append(sc[idx])
        all_l.append(np.full(idx.size, label - 1, np.int64))
    b = np.concatenate(all_b) if all_b else np.zeros((0, 4), np.float32)
    s = np.concatenate(all_s) if all_s else np.zeros(0, np.float32)
    l = np.concatenate(all_l) if all_l else np.zeros(0, np.int64)
    keep = []
    for label in np.unique(l):
        m = np.nonzero(l == label)[0]
        keep.append(m[nms(b[m], s[m], cfg.nms_thresh)])
    if keep:
        k = np.concatenate(keep)
        k = k[np.argsort(-s[k], kind="stable")][: cfg.detections_per_img]
    else:
        k = np.zeros(0, np.int64)
    return b[k], s[k], l[k]
