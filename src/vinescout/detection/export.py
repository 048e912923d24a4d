"""ONNX export of backbone + head (raw regressions and logits), and fp16 / int8 variants.

The exported graph takes ``image``: float32 (1, 3, H, W) RGB in [0, 1] and returns
``bbox_regression`` (1, A, 4) and ``cls_logits`` (1, A, C+1). Anchors, decoding and NMS
are in :mod:`vinescout.detection.postprocess`. Class names and input size travel in the
ONNX metadata so a model file is self-describing (:mod:`vinescout.detection.model_format`
holds that contract; the runtime checks it).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from vinescout.detection.classes import CLASSES, INPUT_WH
from vinescout.detection.errors import ModelError, OptionError
from vinescout.detection.images import preprocess
from vinescout.detection.model_format import (
    FORMAT_TAG,
    INPUT_NAME,
    OUTPUT_NAMES,
    load_proto,
    read_spec,
    set_metadata,
)

__all__ = ["FORMAT_TAG", "INPUT_NAME", "OUTPUT_NAMES", "calibration_batches", "convert_fp16", "export_all", "export_names",
           "export_onnx", "quantize_int8", "write_exports"]


def _source_spec(src: str | Path):
    """The source ONNX model and its checked metadata (a hand-edited file fails here, by name)."""
    m = load_proto(Path(src))
    return m, read_spec(m, src)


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

    from vinescout.detection.model import RawSSD, anchor_scales

    raw = RawSSD(model).eval()
    w, h = input_wh
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(raw, (torch.zeros(1, 3, h, w),), buf, input_names=[INPUT_NAME], output_names=list(OUTPUT_NAMES),
                          opset_version=opset, dynamo=False, do_constant_folding=True)
    m = onnx.load_from_string(buf.getvalue())
    from vinescout.detection.graph_rewrite import fold_input_scale

    fold_input_scale(m)  # exact: the normalisation's "/ std" lives in the first conv's weights
    set_metadata(m, classes, input_wh, "fp32", anchor_scales=anchor_scales(model))
    return _save_onnx(m, Path(path))


def convert_fp16(src: str | Path, dst: str | Path) -> Path:
    """Weights and activations in float16, float32 input/output kept for the caller."""
    from onnxconverter_common import float16

    m, spec = _source_spec(src)
    with warnings.catch_warnings():  # "number truncated to 1e-07" for tiny weights: expected in fp16
        warnings.simplefilter("ignore")
        m16 = float16.convert_float_to_float16(m, keep_io_types=True)
    set_metadata(m16, spec.classes, spec.input_wh, "fp16", anchor_scales=spec.anchor_scales)
    return _save_onnx(m16, Path(dst))


def calibration_batches(images: Iterable[str | Path], input_wh: tuple[int, int] = INPUT_WH) -> list[np.ndarray]:
    """Preprocessed (1, 3, H, W) arrays, exactly as the runtime prepares a frame."""
    return [preprocess(p, input_wh)[0] for p in images]


FLOAT_STEM_BLOCKS = 2  # stem convolution + first inverted-residual block stay float32 in the CPU int8 model


def stem_cut_tensor(model, blocks: int) -> str:
    """The tensor entering backbone block ``blocks`` (node names follow torchvision's modules:
    ``/backbone/features.0/features.0.<k>/...``); everything it depends on is "the stem"."""
    import re

    key = f"/backbone/features.0/features.0.{blocks}/"
    for n in model.graph.node:
        if key in n.name:
            return n.input[0]
    found = {int(m.group(1)) for n in model.graph.node if (m := re.search(r"/backbone/features\.0/features\.0\.(\d+)/", n.name))}
    if not found:
        raise ModelError("the graph has no '/backbone/features.0/features.0.<k>/' nodes: not a vinescout SSDLite export")
    raise OptionError(f"float_stem_blocks={blocks}: the backbone's first stage has blocks 0..{max(found)}, "
                     f"so at most {max(found)} can stay float")


def quantize_int8(src: str | Path, dst: str | Path, calib_images: Sequence[str | Path], *, per_channel: bool = True,
                  quant_format: str = "qdq", decompose_hardswish: bool = True, calibrate_method: str = "minmax",
                  weight_type: str = "int8", fold_scale: bool = True, pad_depthwise: bool = True,
                  float_stem_blocks: int = FLOAT_STEM_BLOCKS, reduce_range: bool = True) -> Path:
    """Static post-training int8 quantization with ONNX Runtime, calibrated on images.

    The defaults are the fastest exact configuration on ONNX Runtime's CPU provider (each
    step measured in docs/detection.md, "What stops int8"):

    * ``decompose_hardswish``: ONNX Runtime has no int8 HardSwish/HardSigmoid kernels, so
      the quantizer would leave them in float with dequantize/quantize pairs around every
      one; as Add/Clip/Mul they run on int8 (``fold_scale`` moves their ``/ 6`` into the
      next convolutions, the SE blocks' ``+ 3`` goes into the fc2 bias).
    * ``pad_depthwise``: zero channels up to a multiple of 16 route every depthwise
      convolution to the fast symmetric int8 kernel.
    * ``float_stem_blocks``: the stem convolution (3 input channels) and the first block
      (16-channel depthwise) stay float32, where ONNX Runtime's NCHWc kernels with fused
      HardSwish beat its int8 ones; 0 quantizes every layer (smallest peak memory, the
      configuration of a microcontroller target).
    * ``reduce_range``: weights on 7 bits. ONNX Runtime's u8 x s8 kernels on x86 CPUs
      without VNNI (AVX2, AVX-512 without VNNI) add pairs of products in int16, which
      8-bit weights can saturate: the same file then computes other numbers on such a
      CPU (a random model's int8 logits correlate 0.81-0.86 with fp32 on an AVX2 EPYC
      where a VNNI Xeon gives > 0.9; 0.92 with 7-bit weights). 7 bits give every x86 CPU
      the same result, at a small cost in precision.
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

    from vinescout.detection import graph_rewrite as gr

    if not calib_images:
        raise OptionError("int8 calibration needs at least one image")
    m, spec = _source_spec(src)
    wh = spec.input_wh
    gr.fold_input_scale(m)  # no-op for files written by export_onnx, which already folds it
    if pad_depthwise:
        gr.pad_depthwise_channels(m)
    gr.name_nodes(m.graph)
    cut = stem_cut_tensor(m, float_stem_blocks) if float_stem_blocks > 0 else None
    stem = gr.ancestors(m.graph, cut) if cut else set()
    if decompose_hardswish:
        m = gr.decompose_hard_activations(m, fold_scale=fold_scale, keep=stem)
        gr.fold_constant_add_into_bias(m)
    batches = calibration_batches(calib_images, wh)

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
        exclude: list[str] = []
        if cut:  # pre-processing may rename or inline nodes: find the stem again by its output
            p = onnx.load(str(pre))
            gr.name_nodes(p.graph)
            exclude = sorted(gr.ancestors(p.graph, cut))
            onnx.save(p, str(pre))
        out = Path(tmp) / "q.onnx"
        quantize_static(str(pre), str(out), _Reader(),
                        quant_format=QuantFormat.QDQ if quant_format == "qdq" else QuantFormat.QOperator,
                        per_channel=per_channel, activation_type=QuantType.QUInt8,
                        weight_type=QuantType.QInt8 if weight_type == "int8" else QuantType.QUInt8,
                        nodes_to_exclude=exclude, reduce_range=reduce_range,
                        calibrate_method={"minmax": CalibrationMethod.MinMax, "entropy": CalibrationMethod.Entropy,
                                          "percentile": CalibrationMethod.Percentile}[calibrate_method])
        q = onnx.load(str(out))
    set_metadata(q, spec.classes, wh, "int8", anchor_scales=spec.anchor_scales,
                 float_stem_blocks=str(int(float_stem_blocks)))
    return _save_onnx(q, Path(dst))


def export_names(*, int8_all: bool = True) -> list[str]:
    """The ONNX files :func:`export_all` writes."""
    return [f"detector_{p}.onnx" for p in ("fp32", "fp16", "int8", *(("int8_all",) if int8_all else ()))]


def write_exports(model, folder: str | Path, calib_images: Sequence[str | Path], classes: Sequence[str] = CLASSES,
                  input_wh: tuple[int, int] = INPUT_WH, *, per_channel: bool = True, decompose_hardswish: bool = True,
                  pad_depthwise: bool = True, float_stem_blocks: int = FLOAT_STEM_BLOCKS,
                  int8_all: bool = True) -> dict[str, Path]:
    """The ONNX files of :func:`export_all`, each written straight into ``folder`` (a
    staging folder: a failure leaves the files written before it there)."""
    stage = Path(folder)
    fp32 = export_onnx(model, stage / "detector_fp32.onnx", classes, input_wh)
    files = {"fp32": fp32, "fp16": convert_fp16(fp32, stage / "detector_fp16.onnx")}
    files["int8"] = quantize_int8(fp32, stage / "detector_int8.onnx", calib_images, per_channel=per_channel,
                                  decompose_hardswish=decompose_hardswish, pad_depthwise=pad_depthwise,
                                  float_stem_blocks=float_stem_blocks)
    if int8_all:
        files["int8_all"] = quantize_int8(fp32, stage / "detector_int8_all.onnx", calib_images,
                                          per_channel=per_channel, decompose_hardswish=decompose_hardswish,
                                          pad_depthwise=False, float_stem_blocks=0)
    return files


def export_all(model, out_dir: str | Path, calib_images: Sequence[str | Path], classes: Sequence[str] = CLASSES,
               input_wh: tuple[int, int] = INPUT_WH, *, per_channel: bool = True, decompose_hardswish: bool = True,
               pad_depthwise: bool = True, float_stem_blocks: int = FLOAT_STEM_BLOCKS,
               int8_all: bool = True) -> dict[str, Path]:
    """fp32, fp16 and int8 ONNX files in ``out_dir``, written as one set: all of them or none.

    ``detector_int8.onnx`` is the CPU model (stem in float32, depthwise channels padded);
    with ``int8_all`` also ``detector_int8_all.onnx``: every layer int8 and no padding, the
    configuration whose memory figures compare with a microcontroller deployment. They are
    built in a temporary folder, then written into ``out_dir`` with
    :func:`vinescout.detection.outputs.write_set`; other files there are left alone.
    """
    import tempfile

    from vinescout.detection.outputs import check_targets, move_writer, write_set

    out = Path(out_dir)
    check_targets(out, export_names(int8_all=int8_all))  # before the work, not after it
    with tempfile.TemporaryDirectory(prefix="vinescout-export-") as tmp:
        files = write_exports(model, tmp, calib_images, classes, input_wh, per_channel=per_channel,
                              decompose_hardswish=decompose_hardswish, pad_depthwise=pad_depthwise,
                              float_stem_blocks=float_stem_blocks, int8_all=int8_all)
        write_set(out, {f.name: move_writer(f) for f in files.values()}, optional=export_names(int8_all=True))
    return {k: out / f.name for k, f in files.items()}
