"""ONNX export of backbone + head (raw regressions and logits), and fp16 / int8 variants.

The exported graph takes ``image``: float32 (1, 3, H, W) RGB in [0, 1] and returns
``bbox_regression`` (1, A, 4) and ``cls_logits`` (1, A, C+1). Anchors, decoding and NMS
are in :mod:`vinescout.detection.postprocess`. Class names and input size travel in the
ONNX metadata so a model file is self-describing.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from vinescout.detection.classes import CLASSES, INPUT_WH

FORMAT_TAG = "vinescout-ssdlite-raw/1"
INPUT_NAME = "image"
OUTPUT_NAMES = ("bbox_regression", "cls_logits")


def _set_metadata(model, classes: Sequence[str], input_wh: tuple[int, int], precision: str) -> None:
    meta = {"format": FORMAT_TAG, "classes": json.dumps(list(classes)), "input_wh": json.dumps(list(input_wh)),
            "precision": precision}
    del model.metadata_props[:]
    for k, v in meta.items():
        p = model.metadata_props.add()
        p.key, p.value = k, v


def _save_onnx(model, path: Path) -> Path:
    import onnx

    from vinescout.io import atomic_write_bytes

    onnx.checker.check_model(model)
    return atomic_write_bytes(path, model.SerializeToString())


def export_onnx(model, path: str | Path, classes: Sequence[str] = CLASSES, input_wh: tuple[int, int] = INPUT_WH,
                opset: int = 17) -> Path:
    """float32 ONNX of backbone + head, batch 1, fixed H x W."""
    import io

    import onnx
    import torch

    from vinescout.detection.model import RawSSD

    raw = RawSSD(model).eval()
    w, h = input_wh
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(raw, (torch.zeros(1, 3, h, w),), buf, input_names=[INPUT_NAME], output_names=list(OUTPUT_NAMES),
                          opset_version=opset, dynamo=False, do_constant_folding=True)
    m = onnx.load_from_string(buf.getvalue())
    _set_metadata(m, classes, input_wh, "fp32")
    return _save_onnx(m, Path(path))


def convert_fp16(src: str | Path, dst: str | Path) -> Path:
    """Weights and activations in float16, float32 input/output kept for the caller."""
    import onnx
    from onnxconverter_common import float16

    m = onnx.load(str(src))
    meta = {p.key: p.value for p in m.metadata_props}
    with warnings.catch_warnings():  # "number truncated to 1e-07" for tiny weights: expected in fp16
        warnings.simplefilter("ignore")
        m16 = float16.convert_float_to_float16(m, keep_io_types=True)
    _set_metadata(m16, json.loads(meta["classes"]), tuple(json.loads(meta["input_wh"])), "fp16")
    return _save_onnx(m16, Path(dst))


def calibration_batches(images: Iterable[str | Path], input_wh: tuple[int, int] = INPUT_WH) -> list[np.ndarray]:
    """Preprocessed (1, 3, H, W) arrays, exactly as the runtime prepares a frame."""
    from vinescout.detection.runtime import preprocess

    return [preprocess(p, input_wh)[0] for p in images]


def quantize_int8(src: str | Path, dst: str | Path, calib_images: Sequence[str | Path], per_channel: bool = True,
                  quant_format: str = "qdq", decompose_hardswish: bool = True, calibrate_method: str = "minmax",
                  float_depthwise: bool = False, weight_type: str = "int8", fold_scale: bool = True) -> Path:
    """Static post-training int8 quantization with ONNX Runtime, calibrated on images.

    ``decompose_hardswish``: ONNX Runtime has no int8 HardSwish/HardSigmoid kernels, so the
    quantizer leaves them in float with dequantize/quantize pairs around every one (a third of
    the run time). Rewriting ``HardSwish(x)`` as ``x * Clip(x + 3, 0, 6) / 6`` and
    ``HardSigmoid(x)`` as ``Clip(x + 3, 0, 6) / 6`` lets Add/Mul/Clip run on int8
    (QLinearAdd/QLinearMul), the same function on every input.
    """
    import tempfile

    import onnx
    from onnxruntime.quantization import (
        CalibrationDataReader,
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quantize_static,
    )
    from onnxruntime.quantization.shape_inference import quant_pre_process

    if not calib_images:
        raise ValueError("int8 calibration needs at least one image")
    m = onnx.load(str(src))
    meta = {p.key: p.value for p in m.metadata_props}
    wh = tuple(json.loads(meta["input_wh"]))
    if decompose_hardswish:
        m = decompose_hard_activations(m, fold_scale=fold_scale)
    batches = calibration_batches(calib_images, wh)  # type: ignore[arg-type]
    exclude = []
    if float_depthwise:  # ORT's int8 depthwise kernel is slower than its fp32 one on x86
        for n in m.graph.node:
            if not n.name:
                n.name = f"{n.op_type}_{len(exclude)}_{id(n)}"
            groups = [a.i for a in n.attribute if a.name == "group"]
            if n.op_type == "Conv" and groups and groups[0] > 1:
                exclude.append(n.name)

    class _Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self._it = iter(batches)

        def get_next(self):
            x = next(self._it, None)
            return None if x is None else {INPUT_NAME: x}

    with tempfile.TemporaryDirectory() as tmp:
        pre = Path(tmp) / "pre.onnx"
        onnx.save(m, str(Path(tmp) / "in.onnx"))
        quant_pre_process(str(Path(tmp) / "in.onnx"), str(pre), skip_symbolic_shape=True)
        out = Path(tmp) / "q.onnx"
        quantize_static(str(pre), str(out), _Reader(),
                        quant_format=QuantFormat.QDQ if quant_format == "qdq" else QuantFormat.QOperator,
                        per_channel=per_channel, activation_type=QuantType.QUInt8,
                        weight_type=QuantType.QInt8 if weight_type == "int8" else QuantType.QUInt8,
                        nodes_to_exclude=exclude,
                        calibrate_method={"minmax": CalibrationMethod.MinMax, "entropy": CalibrationMethod.Entropy,
                                          "percentile": CalibrationMethod.Percentile}[calibrate_method])
        q = onnx.load(str(out))
    _set_metadata(q, json.loads(meta["classes"]), wh, "int8")  # type: ignore[arg-type]
    return _save_onnx(q, Path(dst))


def decompose_hard_activations(model, fold_scale: bool = True):
    """Replace HardSwish / HardSigmoid nodes with Add, Clip, Mul (quantizable) equivalents.

    ``fold_scale``: the ``/ 6`` of each decomposed activation is moved into the weights of
    the convolutions downstream (every path to them is linear: pooling, ReLU, products
    with an unscaled tensor), which removes half of the element-wise products.
    """
    import onnx
    from onnx import helper, numpy_helper

    g = model.graph
    consts = {"vs_three": 3.0, "vs_zero": 0.0, "vs_six": 6.0, "vs_sixth": 1.0 / 6.0}
    names = {i.name for i in g.initializer}
    for k, v in consts.items():
        if k not in names:
            g.initializer.append(numpy_helper.from_array(np.array(v, dtype=np.float32), k))
    new_nodes = []
    for n in g.node:
        if n.op_type == "HardSigmoid":
            attrs = {a.name: helper.get_attribute_value(a) for a in n.attribute}
            if abs(attrs.get("alpha", 0.2) - 1 / 6) > 1e-6 or abs(attrs.get("beta", 0.5) - 0.5) > 1e-6:
                new_nodes.append(n)  # not the MobileNet variant; keep as is
                continue
        if n.op_type in ("HardSwish", "HardSigmoid"):
            x, y = n.input[0], n.output[0]
            p = n.name or y
            new_nodes += [helper.make_node("Add", [x, "vs_three"], [p + "_p3"], name=p + "_add"),
                          helper.make_node("Clip", [p + "_p3", "vs_zero", "vs_six"], [p + "_r6"], name=p + "_clip")]
            if n.op_type == "HardSwish":
                new_nodes += [helper.make_node("Mul", [x, p + "_r6"], [p + "_xr"], name=p + "_mul"),
                              helper.make_node("Mul", [p + "_xr", "vs_sixth"], [y], name=p + "_div")]
            else:
                new_nodes.append(helper.make_node("Mul", [p + "_r6", "vs_sixth"], [y], name=p + "_div"))
        else:
            new_nodes.append(n)
    del g.node[:]
    g.node.extend(new_nodes)
    if fold_scale:
        _fold_sixths(model)
    onnx.checker.check_model(model)
    return model


_LINEAR_PASS = {"GlobalAveragePool", "AveragePool", "MaxPool", "Relu", "Reshape", "Flatten", "Transpose", "Squeeze",
                "Unsqueeze", "Identity"}


def _downstream_convs(g, tensor: str) -> list | None:
    """Conv weights that absorb a constant factor on ``tensor``, or None if some path is
    not linear up to a Conv (then the factor must stay explicit)."""
    consumers: dict[str, list] = {}
    for n in g.node:
        for i, t in enumerate(n.input):
            consumers.setdefault(t, []).append((n, i))
    outputs = {o.name for o in g.output}
    inits = {t.name for t in g.initializer}
    plan, stack, seen = [], [tensor], set()
    while stack:
        t = stack.pop()
        if t in outputs:
            return None
        for n, i in consumers.get(t, []):
            key = (n.name, i)
            if key in seen:
                return None
            seen.add(key)
            if n.op_type == "Conv" and i == 0:
                w = n.input[1]
                if w not in inits or len(consumers.get(w, [])) != 1:
                    return None
                plan.append(w)
            elif n.op_type in _LINEAR_PASS and i == 0:
                stack.append(n.output[0])
            elif n.op_type == "Mul" and n.input[0] != n.input[1]:
                stack.append(n.output[0])
            else:
                return None
    return plan


def _fold_sixths(model) -> int:
    """Remove ``Mul(t, 1/6)`` nodes whose factor can live in downstream Conv weights."""
    from onnx import numpy_helper

    g = model.graph
    folded = 0
    while True:
        for n in g.node:
            if n.op_type == "Mul" and n.input[1] == "vs_sixth":
                plan = _downstream_convs(g, n.output[0])
                if plan is not None:
                    break
        else:
            return folded
        src, dst = n.input[0], n.output[0]
        inits = {t.name: t for t in g.initializer}
        for w in plan:
            arr = numpy_helper.to_array(inits[w]) * np.float32(1.0 / 6.0)
            inits[w].CopyFrom(numpy_helper.from_array(arr.astype(np.float32), w))
        g.node.remove(n)
        for m in g.node:
            for i, t in enumerate(m.input):
                if t == dst:
                    m.input[i] = src
        folded += 1


def export_all(model, out_dir: str | Path, calib_images: Sequence[str | Path], classes: Sequence[str] = CLASSES,
               input_wh: tuple[int, int] = INPUT_WH, per_channel: bool = True, decompose_hardswish: bool = True) -> dict[str, Path]:
    """fp32, fp16 and int8 ONNX files in ``out_dir``."""
    out = Path(out_dir)
    fp32 = export_onnx(model, out / "detector_fp32.onnx", classes, input_wh)
    fp16 = convert_fp16(fp32, out / "detector_fp16.onnx")
    int8 = quantize_int8(fp32, out / "detector_int8.onnx", calib_images, per_channel=per_channel,
                         decompose_hardswish=decompose_hardswish)
    return {"fp32": fp32, "fp16": fp16, "int8": int8}
