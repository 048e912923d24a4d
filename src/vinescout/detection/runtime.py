"""The detector the mission calls: an exported ONNX model on ONNX Runtime, numpy
post-processing, no torch needed."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Sequence, Union

import numpy as np

from vinescout.detection.export import FORMAT_TAG, INPUT_NAME, OUTPUT_NAMES
from vinescout.detection.postprocess import (
    PostprocessConfig,
    default_boxes,
    postprocess,
)

ImageInput = Union[str, os.PathLike, np.ndarray, "PIL.Image.Image"]  # noqa: F821

DEMO_MODEL = "detector_int8.onnx"
DEMO_METADATA = "detector_int8.json"


class ModelError(ValueError):
    """A model file that is missing, unreadable or not one of ours."""


def demo_model_path() -> Path:
    """The shipped synthetic-data int8 model (see ``data/detector_int8.json``)."""
    p = Path(str(resources.files("vinescout") / "data" / DEMO_MODEL))
    if not p.is_file():
        raise ModelError(f"the demo model is not installed: {p}")
    return p


def resolve_model(model: str | os.PathLike) -> Path:
    return demo_model_path() if str(model) == "demo" else Path(model)


@dataclass(frozen=True)
class Detections:
    """Boxes (x1, y1, x2, y2) in pixels of the input image, scores and labels (0-based),
    sorted by decreasing score."""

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


def load_image(image: ImageInput) -> np.ndarray:
    """RGB uint8 (H, W, 3) from a path, PIL image or array; clear errors for bad input."""
    from PIL import Image, UnidentifiedImageError

    if isinstance(image, (str, os.PathLike)):
        p = Path(image)
        if not p.is_file():
            raise FileNotFoundError(f"image not found: {p}")
        try:
            with Image.open(p) as im:
                im.load()
                return np.asarray(im.convert("RGB"))  # grayscale / palette / RGBA files become RGB
        except (OSError, UnidentifiedImageError, SyntaxError) as exc:
            raise ValueError(f"{p}: not a readable image ({exc})") from exc
    if hasattr(image, "convert") and hasattr(image, "size"):
        return np.asarray(image.convert("RGB"))  # type: ignore[union-attr]
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"expected an RGB image array of shape (H, W, 3), got shape {arr.shape}")
    if arr.shape[0] < 2 or arr.shape[1] < 2:
        raise ValueError(f"image too small: {arr.shape}")
    if arr.dtype == np.uint8:
        return arr
    if np.issubdtype(arr.dtype, np.floating):
        if not np.isfinite(arr).all():
            raise ValueError("image array contains NaN or inf")
        scale = 255.0 if arr.max() <= 1.0 else 1.0
        return np.clip(arr * scale, 0, 255).round().astype(np.uint8)
    if np.issubdtype(arr.dtype, np.integer):
        return np.clip(arr, 0, 255).astype(np.uint8)
    raise ValueError(f"unsupported image dtype {arr.dtype}")


def preprocess(image: ImageInput, input_wh: tuple[int, int]) -> tuple[np.ndarray, tuple[int, int]]:
    """(1, 3, H, W) float32 in [0, 1] at the network size, and the original (W, H)."""
    from PIL import Image

    rgb = load_image(image)
    h0, w0 = rgb.shape[:2]
    w, h = input_wh
    if (w0, h0) != (w, h):
        rgb = np.asarray(Image.fromarray(rgb).resize((w, h), Image.BILINEAR))
    x = np.ascontiguousarray(rgb.transpose(2, 0, 1)[None], dtype=np.float32) / 255.0
    return x, (w0, h0)


class Detector:
    """Beetle detector on ONNX Runtime.

    ``Detector("demo")`` loads the shipped int8 model; any file written by
    ``vinescout detect export`` works. ``detect(image)`` returns :class:`Detections`.
    """

    def __init__(self, model: str | os.PathLike = "demo", threads: int | None = 2, score_thresh: float = 0.4,
                 nms_thresh: float = 0.55, providers: Sequence[str] | None = None,
                 graph_optimization: str = "all") -> None:
        import onnx
        import onnxruntime as ort

        path = resolve_model(model)
        if not path.is_file():
            raise ModelError(f"model file not found: {path}")
        try:
            proto = onnx.load(str(path), load_external_data=False)
        except Exception as exc:
            raise ModelError(f"{path}: not an ONNX model ({exc})") from exc
        meta = {p.key: p.value for p in proto.metadata_props}
        outs = [o.name for o in proto.graph.output]
        ins = [i.name for i in proto.graph.input if i.name not in {t.name for t in proto.graph.initializer}]
        if tuple(outs) != OUTPUT_NAMES or ins != [INPUT_NAME]:
            raise ModelError(f"{path}: not a vinescout detector: expected input {INPUT_NAME!r} and outputs "
                             f"{list(OUTPUT_NAMES)}, found inputs {ins} and outputs {outs}")
        if meta.get("format") != FORMAT_TAG:
            raise ModelError(f"{path}: missing vinescout metadata (format {meta.get('format')!r}, expected {FORMAT_TAG!r})")
        self.path = path
        self.classes: tuple[str, ...] = tuple(json.loads(meta["classes"]))
        self.input_wh: tuple[int, int] = tuple(json.loads(meta["input_wh"]))  # type: ignore[assignment]
        self.precision = meta.get("precision", "?")
        self.post = PostprocessConfig(score_thresh=score_thresh, nms_thresh=nms_thresh)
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
            self.session = ort.InferenceSession(proto.SerializeToString(), so, providers=list(providers or ["CPUExecutionProvider"]))
        except Exception as exc:
            raise ModelError(f"{path}: ONNX Runtime cannot load it ({exc})") from exc
        w, h = self.input_wh
        self.anchors = default_boxes((h, w))
        shapes = {o.name: o.shape for o in self.session.get_outputs()}
        n_anchor = shapes["bbox_regression"][1]
        if isinstance(n_anchor, int) and n_anchor != len(self.anchors):
            raise ModelError(f"{path}: {n_anchor} box outputs but {len(self.anchors)} anchors at {w}x{h}")
        n_lab = shapes["cls_logits"][2]
        if isinstance(n_lab, int) and n_lab != len(self.classes) + 1:
            raise ModelError(f"{path}: {n_lab} class logits but {len(self.classes)} classes + background in metadata")

    def raw(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Network outputs for a preprocessed (1, 3, H, W) batch."""
        reg, logits = self.session.run(list(OUTPUT_NAMES), {INPUT_NAME: x})
        return reg, logits

    def detect(self, image: ImageInput, score_thresh: float | None = None) -> Detections:
        x, (w0, h0) = preprocess(image, self.input_wh)
        reg, logits = self.raw(x)
        cfg = self.post if score_thresh is None else PostprocessConfig(score_thresh=score_thresh, nms_thresh=self.post.nms_thresh)
        w, h = self.input_wh
        boxes, scores, labels = postprocess(reg[0], logits[0], self.anchors, (h, w), cfg)
        boxes = boxes * np.asarray([w0 / w, h0 / h, w0 / w, h0 / h], np.float32)
        return Detections(boxes.astype(np.float32), scores.astype(np.float32), labels, self.classes)

    __call__ = detect
