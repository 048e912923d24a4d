"""The exported model's contract, shared by the exporter (which writes it) and the runtime
(which checks it before allocating anything).

The graph takes ``image``, float32 (1, 3, H, W) RGB in [0, 1], and returns
``bbox_regression`` (1, A, 4) and ``cls_logits`` (1, A, C + 1). Its metadata holds
``format``, ``classes`` (a JSON list of names), ``input_wh`` (a JSON ``[W, H]``),
``precision`` and ``anchor_scales`` (a JSON list of the default boxes' scales,
:mod:`vinescout.detection.postprocess`; a file without it, as written before the key
existed, has SSDLite's standard scales). A file's claims are checked against the limits below: a tiny file whose
metadata claims a 100000 x 100000 input would otherwise make the runtime allocate
anchors and buffers for it.
"""

from __future__ import annotations

import json
import numbers
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from vinescout.detection.errors import ModelError
from vinescout.detection.postprocess import ANCHOR_PRESETS, NUM_MAPS, STANDARD_SCALES

FORMAT_TAG = "vinescout-ssdlite-raw/1"
INPUT_NAME = "image"
OUTPUT_NAMES = ("bbox_regression", "cls_logits")
PRECISIONS = ("fp32", "fp16", "int8")

MIN_INPUT_SIDE = 32
"""Smallest input side in pixels (the backbone downsamples by 32 before its extra layers)."""
MAX_INPUT_PIXELS = 2048 * 2048
"""Largest input W x H a model may declare (the network runs at 320 x 240; 4.2 MP needs ~1 GB of activations)."""
MAX_CLASSES = 1000
MAX_MODEL_BYTES = 512 * 1024 * 1024
"""Largest ONNX file read (the shipped model is 2.9 MB, fp32 exports 9 MB)."""
ANCHORS_PER_CELL = 6


@dataclass(frozen=True)
class ModelSpec:
    """What a model file declares, after validation."""

    classes: tuple[str, ...]
    input_wh: tuple[int, int]
    precision: str
    metadata: dict[str, str]
    anchor_scales: tuple[float, ...] = STANDARD_SCALES


def check_input_wh(value: object, where: str) -> tuple[int, int]:
    """``[W, H]`` as two whole numbers within the documented limits, else :class:`ModelError`."""
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in value)):
        raise ModelError(f"{where}: input_wh must be [width, height] in whole pixels, got {value!r}")
    w, h = value
    if min(w, h) < MIN_INPUT_SIDE or w * h > MAX_INPUT_PIXELS:
        raise ModelError(f"{where}: input_wh {w}x{h} is outside the supported range: each side at least "
                         f"{MIN_INPUT_SIDE} px and at most {MAX_INPUT_PIXELS:,} pixels in all "
                         "(vinescout.detection.model_format.MAX_INPUT_PIXELS)")
    return int(w), int(h)


def check_classes(value: object, where: str) -> tuple[str, ...]:
    """1 to :data:`MAX_CLASSES` distinct, non-empty names, else :class:`ModelError`."""
    if not isinstance(value, (list, tuple)) or not value or not all(isinstance(c, str) and c.strip() for c in value):
        raise ModelError(f"{where}: classes must be a non-empty list of class names, got {str(value)[:80]}")
    if len(value) > MAX_CLASSES:
        raise ModelError(f"{where}: classes lists {len(value)} names, more than the limit of {MAX_CLASSES}")
    if len(set(value)) != len(value):
        raise ModelError(f"{where}: classes has repeated names: {sorted({c for c in value if value.count(c) > 1})}")
    return tuple(value)


MIN_ANCHOR_SCALE = 0.01
"""Smallest anchor scale accepted (3 x 2 px at 320 x 240; smaller would be a typo)."""


def check_anchor_scales(value: object, where: str) -> tuple[float, ...]:
    """A preset name or ``NUM_MAPS + 1`` increasing numbers in [MIN_ANCHOR_SCALE, 1], else :class:`ModelError`."""
    if isinstance(value, str):  # a preset, or numbers separated by commas (as typed on a command line)
        if value.strip() in ANCHOR_PRESETS:
            return ANCHOR_PRESETS[value.strip()]
        try:
            value = [float(v) for v in value.split(",")]
        except ValueError:
            raise ModelError(f"{where}: anchor scales {value[:80]!r} is neither a preset ({', '.join(ANCHOR_PRESETS)}) "
                             f"nor {NUM_MAPS + 1} numbers separated by commas") from None
    if (not isinstance(value, (list, tuple)) or len(value) != NUM_MAPS + 1
            or not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in value)):
        raise ModelError(f"{where}: anchor_scales must be {NUM_MAPS + 1} numbers (one per feature map, then the "
                         f"last map's upper scale) or a preset ({', '.join(ANCHOR_PRESETS)}), got {str(value)[:80]}")
    scales = tuple(float(v) for v in value)
    if not all(MIN_ANCHOR_SCALE <= v <= 1.0 for v in scales) or any(b <= a for a, b in zip(scales, scales[1:])):
        raise ModelError(f"{where}: anchor_scales must increase strictly, each in [{MIN_ANCHOR_SCALE}, 1] "
                         f"(shares of the input's sides), got {list(scales)}")
    return scales


def _json_field(meta: dict[str, str], key: str, where: str) -> object:
    if key not in meta:
        raise ModelError(f"{where}: metadata lacks {key!r} (files written by `vinescout detect export` have it)")
    try:
        return json.loads(meta[key])
    except (ValueError, RecursionError):
        raise ModelError(f"{where}: metadata {key!r} is not valid JSON: {meta[key][:80]!r}") from None


def anchor_count(input_wh: tuple[int, int]) -> int:
    """Number of anchors SSDLite emits at this input size (as ``postprocess.default_boxes`` makes them)."""
    from vinescout.detection.postprocess import feature_map_sizes

    w, h = input_wh
    return sum(fh * fw for fh, fw in feature_map_sizes((h, w))) * ANCHORS_PER_CELL


def _dims(value_info) -> list[int | None]:
    """Declared dimensions (``None`` where symbolic or absent)."""
    shape = value_info.type.tensor_type.shape
    return [d.dim_value if d.HasField("dim_value") else None for d in shape.dim]


def _check_graph(proto, where: str) -> None:
    outs = [o.name for o in proto.graph.output]
    inits = {t.name for t in proto.graph.initializer}
    ins = [i.name for i in proto.graph.input if i.name not in inits]
    if tuple(outs) != OUTPUT_NAMES or ins != [INPUT_NAME]:
        raise ModelError(f"{where}: not a vinescout detector: expected input {INPUT_NAME!r} and outputs "
                         f"{list(OUTPUT_NAMES)}, found inputs {ins} and outputs {outs}")


def _check_shapes(proto, spec: ModelSpec, where: str) -> None:
    """Declared tensor shapes agree with the metadata (fixed dims only; symbolic ones are free)."""
    w, h = spec.input_wh
    graph_in = next(i for i in proto.graph.input if i.name == INPUT_NAME)
    expect = {INPUT_NAME: [1, 3, h, w], OUTPUT_NAMES[0]: [1, anchor_count(spec.input_wh), 4],
              OUTPUT_NAMES[1]: [1, anchor_count(spec.input_wh), len(spec.classes) + 1]}
    for vi in [graph_in, *proto.graph.output]:
        got = _dims(vi)
        want = expect[vi.name]
        if got and (len(got) != len(want) or any(g is not None and g != e for g, e in zip(got, want))):
            shown = ["?" if g is None else g for g in got]
            raise ModelError(f"{where}: {vi.name!r} is declared {shown} but the metadata (input_wh {w}x{h}, "
                             f"{len(spec.classes)} classes) implies {want}")


def load_proto(path: Path):
    """The ONNX protobuf, after checking that the file exists and is of a sane size."""
    import onnx

    if not path.is_file():
        raise ModelError(f"model file not found: {path}")
    size = path.stat().st_size
    if size == 0:  # protobuf reads an empty file as an empty model
        raise ModelError(f"{path}: empty file (0 bytes), not an ONNX model")
    if size > MAX_MODEL_BYTES:
        raise ModelError(f"{path}: {size:,} bytes, more than the limit of {MAX_MODEL_BYTES:,} bytes for a model file "
                         "(vinescout.detection.model_format.MAX_MODEL_BYTES)")
    try:
        return onnx.load(str(path), load_external_data=False)
    except Exception as exc:
        raise ModelError(f"{path}: not an ONNX model ({type(exc).__name__}: {exc})") from None


def read_spec(proto, where: str | Path) -> ModelSpec:
    """Validate a loaded ONNX model's inputs, outputs, metadata and declared shapes."""
    where = str(where)
    _check_graph(proto, where)
    meta = {p.key: p.value for p in proto.metadata_props}
    if meta.get("format") != FORMAT_TAG:
        raise ModelError(f"{where}: missing vinescout metadata (format {meta.get('format')!r}, expected {FORMAT_TAG!r})")
    classes = check_classes(_json_field(meta, "classes", where), f"{where}: metadata")
    input_wh = check_input_wh(_json_field(meta, "input_wh", where), f"{where}: metadata")
    precision = meta.get("precision")
    if precision not in PRECISIONS:
        raise ModelError(f"{where}: metadata precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    scales = (check_anchor_scales(_json_field(meta, "anchor_scales", where), f"{where}: metadata")
              if "anchor_scales" in meta else STANDARD_SCALES)
    spec = ModelSpec(classes, input_wh, precision, meta, scales)
    _check_shapes(proto, spec, where)
    return spec


def set_metadata(model, classes: Sequence[str], input_wh: tuple[int, int], precision: str,
                 anchor_scales: Sequence[float] = STANDARD_SCALES, **extra: str) -> None:
    """Write the contract's metadata into an ONNX model (checked like a reader would)."""
    where = "export"
    meta = {"format": FORMAT_TAG, "classes": json.dumps(list(check_classes(list(classes), where))),
            "input_wh": json.dumps(list(check_input_wh([int(v) for v in input_wh], where))),
            "precision": precision,
            "anchor_scales": json.dumps(list(check_anchor_scales(anchor_scales, where))), **extra}
    if precision not in PRECISIONS:
        raise ModelError(f"{where}: precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    del model.metadata_props[:]
    for k, v in meta.items():
        p = model.metadata_props.add()
        p.key, p.value = k, v
