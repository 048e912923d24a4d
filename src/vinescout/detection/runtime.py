"""The detector the mission calls: an exported ONNX model on ONNX Runtime, numpy
post-processing, no torch needed.

A model file is checked against :mod:`vinescout.detection.model_format` (names, metadata,
declared sizes within the documented limits) before ONNX Runtime allocates anything for it.
"""

from __future__ import annotations

import hashlib
import math
import numbers
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Sequence

import numpy as np

from vinescout.detection.errors import ModelError, OptionError
from vinescout.detection.images import ImageInput, load_image, preprocess
from vinescout.detection.model_format import (
    INPUT_NAME,
    OUTPUT_NAMES,
    load_proto,
    read_spec,
)
from vinescout.detection.postprocess import (
    PostprocessConfig,
    default_boxes,
    postprocess,
)

__all__ = ["DEMO_METADATA", "DEMO_MODEL", "DEMO_NOTE", "Detections", "Detector", "ImageInput", "ModelError",
           "SHIPPED_MODELS", "demo_model_path", "load_image", "preprocess", "resolve_model"]

DEMO_MODEL = "detector_int8.onnx"
DEMO_METADATA = "detector_int8.json"
DEMO_NOTE = "the shipped demo model: synthetic-data weights, not for real fields"
GRAPH_LEVELS = ("none", "basic", "extended", "all")


SHIPPED_MODELS: dict[str, str] = {"demo": DEMO_MODEL, "demo-small": "detector_small_int8.onnx"}
"""The models shipped in the package, by the name that loads them: ``demo`` (SSDLite's
standard default boxes; synthetic mAP@0.5 0.96) and ``demo-small`` (the ``small`` anchor
scales, for beetles of 12-24 px: the mission's cameras). Each has its metadata JSON
beside it (same stem)."""


def demo_model_path(name: str = "demo") -> Path:
    """A shipped synthetic-data int8 model (see its ``.json`` beside it in ``vinescout/data``)."""
    if name not in SHIPPED_MODELS:
        raise ModelError(f"no shipped model is called {name!r}; shipped: {', '.join(SHIPPED_MODELS)}")
    p = Path(str(resources.files("vinescout") / "data" / SHIPPED_MODELS[name]))
    if not p.is_file():
        raise ModelError(f"the {name} model is not installed: {p}")
    return p


def resolve_model(model: str | os.PathLike) -> Path:
    """A shipped model's path for its name (``demo``, ``demo-small``), else ``model`` as a path."""
    return demo_model_path(str(model)) if str(model) in SHIPPED_MODELS else Path(model)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def is_demo_model(path: str | os.PathLike) -> bool:
    """Whether ``path`` is one of the shipped models (the file itself or a byte-identical copy)."""
    p = Path(path)
    for name in SHIPPED_MODELS:
        try:
            demo = demo_model_path(name)
        except ModelError:
            continue
        if p.resolve() == demo.resolve():
            return True
        if p.is_file() and p.stat().st_size == demo.stat().st_size and _sha256(p) == _sha256(demo):
            return True
    return False


def check_threshold(name: str, value: float) -> float:
    """A score or IoU threshold: a finite number in [0, 1], else :class:`OptionError`."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or not 0 <= value <= 1:
        raise OptionError(f"{name} must be a number from 0 to 1, got {value!r}")
    return float(value)


@dataclass(frozen=True, eq=False)
class Detections:
    """Boxes (x1, y1, x2, y2) in pixels of the input image, scores and labels (0-based),
    sorted by decreasing score. Compared by identity (arrays have no single truth value)."""

    boxes: np.ndarray
    scores: np.ndarray
    labels: np.ndarray
    classes: tuple[str, ...]

    @property
    def names(self) -> list[str]:
        return [self.classes[i] for i in self.labels.tolist()]

    def __len__(self) -> int:
        return len(self.scores)

    def to_list(self) -> list[dict]:
        return [{"box": [round(float(v), 2) for v in b], "class": self.classes[int(l)], "score": round(float(s), 4)}
                for b, l, s in zip(self.boxes, self.labels, self.scores)]


class Detector:
    """Beetle detector on ONNX Runtime.

    ``Detector("demo")`` loads the shipped int8 model (synthetic-data weights, not for real
    fields); any file written by ``vinescout detect export`` works. ``detect(image)``
    returns :class:`Detections`; :meth:`describe` says which model is in use.
    """

    def __init__(self, model: str | os.PathLike = "demo", threads: int | None = 2, score_thresh: float = 0.4,
                 nms_thresh: float = 0.55, providers: Sequence[str] | None = None,
                 graph_optimization: str = "all") -> None:
        if threads is not None and (isinstance(threads, bool) or not isinstance(threads, numbers.Integral) or threads < 0):
            raise OptionError(f"threads must be a whole number >= 0 (0 or None: ONNX Runtime's default), got {threads!r}")
        if graph_optimization not in GRAPH_LEVELS:
            raise OptionError(f"graph_optimization must be one of {', '.join(GRAPH_LEVELS)}, got {graph_optimization!r}")
        self.post = PostprocessConfig(score_thresh=check_threshold("score_thresh", score_thresh),
                                      nms_thresh=check_threshold("nms_thresh", nms_thresh))
        path = resolve_model(model)
        proto = load_proto(path)
        spec = read_spec(proto, path)  # every declared size is checked before anything is allocated
        self.path = path
        self.classes: tuple[str, ...] = spec.classes
        self.input_wh: tuple[int, int] = spec.input_wh
        self.precision = spec.precision
        self.is_demo = is_demo_model(path)
        self.session = _session(proto, path, threads, graph_optimization, providers)
        w, h = self.input_wh
        self.anchor_scales: tuple[float, ...] = spec.anchor_scales
        self.anchors = default_boxes((h, w), spec.anchor_scales)

    def describe(self) -> str:
        """Which model runs: its path and precision, and whether it is the shipped demo model."""
        return f"{self.path} ({self.precision}{', ' + DEMO_NOTE if self.is_demo else ''})"

    def __repr__(self) -> str:
        return f"Detector(path={str(self.path)!r}, precision={self.precision!r}, demo={self.is_demo})"

    def raw(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Network outputs for a preprocessed (1, 3, H, W) batch."""
        reg, logits = self.session.run(list(OUTPUT_NAMES), {INPUT_NAME: x})
        return reg, logits

    def _check_outputs(self, reg: np.ndarray, logits: np.ndarray) -> None:
        """Shapes the metadata promised and finite values: a broken file must not pass as 'no beetles'."""
        a, c = len(self.anchors), len(self.classes) + 1
        if reg.shape != (1, a, 4) or logits.shape != (1, a, c):
            raise ModelError(f"{self.path}: outputs have shapes {list(reg.shape)} and {list(logits.shape)}, "
                             f"expected [1, {a}, 4] and [1, {a}, {c}] for its metadata")
        if not (np.isfinite(reg).all() and np.isfinite(logits).all()):
            raise ModelError(f"{self.path}: the network's outputs hold NaN or infinity (broken weights?)")

    def detect(self, image: ImageInput, score_thresh: float | None = None) -> Detections:
        x, (w0, h0) = preprocess(image, self.input_wh)
        reg, logits = self.raw(x)
        self._check_outputs(reg, logits)
        cfg = self.post if score_thresh is None else PostprocessConfig(
            score_thresh=check_threshold("score_thresh", score_thresh), nms_thresh=self.post.nms_thresh)
        w, h = self.input_wh
        boxes, scores, labels = postprocess(reg[0], logits[0], self.anchors, (h, w), cfg)
        boxes = boxes * np.asarray([w0 / w, h0 / h, w0 / w, h0 / h], np.float32)
        return Detections(boxes.astype(np.float32), scores.astype(np.float32), labels, self.classes)

    __call__ = detect


def _session(proto, path: Path, threads: int | None, graph_optimization: str, providers: Sequence[str] | None):
    import onnxruntime as ort

    so = ort.SessionOptions()
    if threads:
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
    so.graph_optimization_level = {"none": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
                                   "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
                                   "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
                                   "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL}[graph_optimization]
    so.log_severity_level = 3
    try:
        return ort.InferenceSession(proto.SerializeToString(), so, providers=list(providers or ["CPUExecutionProvider"]))
    except Exception as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"{path}: ONNX Runtime cannot load it ({first})") from None
