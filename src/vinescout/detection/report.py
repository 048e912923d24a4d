"""Text tables in the paper's layouts: Table 4 (AP per class x relative box size) and
Table 6 (deployment: memory, peak layer memory, latency, mAP per precision)."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from vinescout.detection.classes import DISPLAY_NAMES


def _fmt(v: float) -> str:
    return "  n/a" if v is None or v < 0 else f"{v:5.2f}"


def table4(result: Mapping) -> str:
    """Rows = classes, columns = small / medium / large, plus the overall row and column."""
    sizes = ("small", "medium", "large")
    lines = [f"{'Configuration':<26}{'small':>8}{'medium':>8}{'large':>8}{'all':>8}", "-" * 58]
    for cls, row in result["per_class_size"].items():
        name = DISPLAY_NAMES.get(cls, cls)
        lines.append(f"{name:<26}" + "".join(f"{_fmt(row[s]):>8}" for s in sizes) + f"{_fmt(result['per_class'][cls]):>8}")
    lines.append("-" * 58)
    lines.append(f"{'all classes':<26}" + "".join(f"{_fmt(result['per_size'][s]):>8}" for s in sizes)
                 + f"{_fmt(result['map50']):>8}")
    return "\n".join(lines)


def onnx_memory(path: str | Path) -> dict:
    """Weights memory and the paper's peak-layer memory for an ONNX model.

    Peak = max over compute nodes (Conv, Gemm, MatMul and their quantized forms) of
    input + output activations + the node's weights, plus the input image, in the bytes
    of the model's data type (fp16 = 2, int8 = 1 per element; activations counted at
    the element size of the model's weights). Q/DQ and shape nodes are not layers.
    """
    import onnx
    from onnx import numpy_helper, shape_inference

    m = onnx.load(str(path))
    meta = {p.key: p.value for p in m.metadata_props}
    precision = meta.get("precision", "fp32")
    act_bytes = {"fp32": 4, "fp16": 2, "int8": 1}.get(precision, 4)
    inits = {t.name: t for t in m.graph.initializer}
    weight_bytes = 0
    for t in m.graph.initializer:
        a = numpy_helper.to_array(t)
        weight_bytes += a.nbytes
    mi = shape_inference.infer_shapes(m)
    shapes: dict[str, int] = {}
    for vi in list(mi.graph.value_info) + list(mi.graph.input) + list(mi.graph.output):
        dims = [d.dim_value for d in vi.type.tensor_type.shape.dim]
        if dims and all(d > 0 for d in dims):
            shapes[vi.name] = int(np.prod(dims))
    # trace through DequantizeLinear / Cast to the stored weight tensor
    producers = {o: n for n in m.graph.node for o in n.output}

    def weight_elems(name: str) -> int:
        seen = 0
        while name not in inits and name in producers and producers[name].op_type in ("DequantizeLinear", "Cast", "Identity"):
            name = producers[name].input[0]
            seen += 1
            if seen > 4:
                break
        return int(np.prod(numpy_helper.to_array(inits[name]).shape)) if name in inits else 0

    image_elems = 0
    for i in m.graph.input:
        dims = [d.dim_value for d in i.type.tensor_type.shape.dim]
        image_elems = int(np.prod(dims))
    layer_ops = {"Conv", "QLinearConv", "ConvInteger", "Gemm", "MatMul", "QLinearMatMul"}
    peak, peak_node = 0, None
    for n in m.graph.node:
        if n.op_type not in layer_ops:
            continue
        w_el = sum(weight_elems(x) for x in n.input[1:])
        act_in = shapes.get(n.input[0], 0) if n.input[0] not in inits else 0
        act_out = sum(shapes.get(o, 0) for o in n.output)
        total = (act_in + act_out + w_el) * act_bytes
        if total > peak:
            peak, peak_node = total, n.name
    image_bytes = image_elems * (1 if precision == "int8" else act_bytes)  # an 8-bit camera frame for int8
    return {"weights_kb": weight_bytes / 1024, "peak_kb": (peak + image_bytes) / 1024, "peak_layer": peak_node,
            "file_kb": Path(path).stat().st_size / 1024, "precision": precision}


def table6(rows: Sequence[Mapping]) -> str:
    """Network | data type | input | weights [kB] | peak memory [kB] | latency [ms] | mAP."""
    head = f"{'Network':<22}{'Data type':<11}{'Input size':<13}{'Weights [kB]':>13}{'Memory [kB]*':>14}{'Latency [ms]':>14}{'mAP':>7}"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{'SSDLite-MobileNetV3':<22}{r['precision']:<11}{r['input']:<13}{r['weights_kb']:>13.0f}"
                     f"{r['peak_kb']:>14.0f}{r['latency_ms']:>14.2f}{_fmt(r.get('map50', -1)):>7}")
    lines.append("* input and output tensors and weights of the largest layer, plus the input image (the paper's definition).")
    return "\n".join(lines)
