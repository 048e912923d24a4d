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
    input + output activations + the node's weights, plus the input image. Every tensor
    counts at the size it is stored in at run time: a QDQ convolution reads the uint8
    tensor before its DequantizeLinear and writes the uint8 tensor after its
    QuantizeLinear, its weights are int8 and its bias int32; layers left in float32 (the
    CPU int8 model's stem) count 4 bytes per element. The input image counts as an 8-bit
    camera frame for int8 models. Q/DQ and shape nodes are not layers.
    """
    import onnx
    from onnx import numpy_helper, shape_inference

    m = onnx.load(str(path))
    meta = {p.key: p.value for p in m.metadata_props}
    precision = meta.get("precision", "fp32")
    inits = {t.name: numpy_helper.to_array(t) for t in m.graph.initializer}
    weight_bytes = sum(a.nbytes for a in inits.values())
    mi = shape_inference.infer_shapes(m)
    sizes: dict[str, int] = {}  # tensor -> bytes
    for vi in list(mi.graph.value_info) + list(mi.graph.input) + list(mi.graph.output):
        tt = vi.type.tensor_type
        dims = [d.dim_value for d in tt.shape.dim]
        if dims and all(d > 0 for d in dims):
            itemsize = onnx.helper.tensor_dtype_to_np_dtype(tt.elem_type).itemsize
            sizes[vi.name] = int(np.prod(dims)) * itemsize
    producers = {o: n for n in m.graph.node for o in n.output}
    consumers: dict[str, list] = {}
    for n in m.graph.node:
        for t in n.input:
            consumers.setdefault(t, []).append(n)

    def stored_input(name: str) -> str:
        """The tensor behind DequantizeLinear / Cast / Identity chains."""
        for _ in range(4):
            p = producers.get(name)
            if name in inits or p is None or p.op_type not in ("DequantizeLinear", "Cast", "Identity"):
                break
            name = p.input[0]
        return name

    def input_bytes(name: str) -> int:
        name = stored_input(name)
        return int(inits[name].nbytes) if name in inits else sizes.get(name, 0)

    def output_bytes(name: str) -> int:
        users = consumers.get(name, [])
        if users and all(u.op_type == "QuantizeLinear" for u in users):
            return sizes.get(users[0].output[0], 0)
        return sizes.get(name, 0)

    image = next(iter(m.graph.input))
    image_elems = int(np.prod([d.dim_value for d in image.type.tensor_type.shape.dim]))
    layer_ops = {"Conv", "QLinearConv", "ConvInteger", "Gemm", "MatMul", "QLinearMatMul"}
    peak, peak_node = 0, None
    for n in m.graph.node:
        if n.op_type not in layer_ops:
            continue
        total = sum(input_bytes(x) for x in n.input if x) + sum(output_bytes(o) for o in n.output)
        if total > peak:
            peak, peak_node = total, n.name
    image_bytes = image_elems * {"fp32": 4, "fp16": 2, "int8": 1}.get(precision, 4)  # an 8-bit camera frame for int8
    return {"weights_kb": weight_bytes / 1024, "peak_kb": (peak + image_bytes) / 1024, "peak_layer": peak_node,
            "file_kb": Path(path).stat().st_size / 1024, "precision": precision,
            "float_stem_blocks": int(meta.get("float_stem_blocks", 0))}


def table6(rows: Sequence[Mapping]) -> str:
    """Network | data type | input | weights [kB] | peak memory [kB] | latency [ms] | mAP."""
    head = f"{'Network':<22}{'Data type':<11}{'Input size':<13}{'Weights [kB]':>13}{'Memory [kB]*':>14}{'Latency [ms]':>14}{'mAP':>7}"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{'SSDLite-MobileNetV3':<22}{r['precision']:<11}{r['input']:<13}{r['weights_kb']:>13.0f}"
                     f"{r['peak_kb']:>14.0f}{r['latency_ms']:>14.2f}{_fmt(r.get('map50', -1)):>7}")
    lines.append("* input and output tensors and weights of the largest layer, plus the input image (the paper's definition).")
    return "\n".join(lines)


DEPLOY_PRECISIONS = ("fp32", "fp16", "int8", "int8_all")
"""The files of ``detect export`` the deployment table compares (int8_all optional)."""


class ExportRecordWarning(UserWarning):
    """An export folder whose export.json records the files' sizes but not their sha256
    (written before the digests were kept): only the sizes could be checked."""


def check_export_record(model_dir: str | Path) -> None:
    """Refuse an export folder whose files are not the ones its export.json says it wrote.

    ``detect export`` writes its files and export.json as one set; a folder whose
    ``detector_*.onnx`` come from several exports (a file copied in from another, one
    left missing, an int8-all model beside a record of an export without it) would give
    a table that no single export has. Each recorded file must be present with its
    recorded size and sha256, and no ``detector_<precision>.onnx`` may be present that
    the record does not list. A folder without export.json (:func:`vinescout.detection.export.export_all`
    writes none) has nothing to check against; an export.json without digests has only
    its sizes checked (:class:`ExportRecordWarning`)."""
    import warnings

    from vinescout.detection.errors import ModelError
    from vinescout.io import read_json
    from vinescout.provenance import file_sha256

    model_dir = Path(model_dir)
    record = model_dir / "export.json"
    if not record.is_file():
        return
    meta = read_json(record, error=ModelError)
    files = meta.get("files") if isinstance(meta, dict) else None
    if not isinstance(files, dict) or not files:
        raise ModelError(f"{record}: 'files' must map each precision to the file written "
                         "({'path': ..., 'bytes': ...}), as `vinescout detect export` writes it")
    sizes: dict[str, int] = {}
    for key, entry in files.items():
        if not (isinstance(entry, dict) and isinstance(entry.get("path"), str)
                and isinstance(entry.get("bytes"), int) and not isinstance(entry.get("bytes"), bool)):
            raise ModelError(f"{record}: files.{key} must be {{'path': <text>, 'bytes': <whole number>}}, "
                             f"got {entry!r}")
        sizes[Path(entry["path"]).name] = entry["bytes"]
    digests = meta.get("sha256")
    if digests is not None and not (isinstance(digests, dict)
                                    and all(isinstance(v, str) for v in digests.values())):
        raise ModelError(f"{record}: 'sha256' must map file names to hex digests, got {digests!r}")
    for p in DEPLOY_PRECISIONS:
        name = f"detector_{p}.onnx"
        if (model_dir / name).is_file() and name not in sizes:
            raise ModelError(f"{model_dir / name}: not a file of the export {record} records (it lists "
                             f"{', '.join(sorted(sizes))}): the folder mixes exports; export again into an "
                             "empty folder, or remove the file")
    for name, size in sizes.items():
        f = model_dir / name
        if not f.is_file():
            raise ModelError(f"{f}: missing, but {record} records it as written by the export; export again")
        got = f.stat().st_size
        if got != size:
            raise ModelError(f"{f}: {got} bytes, but {record} records {size}: the file is not the one that export "
                             "wrote (the folder mixes exports); export again into an empty folder")
    if digests is None:
        warnings.warn(ExportRecordWarning(
            f"{record} records no sha256 of its files (an export from an earlier version): only their sizes were "
            "checked; export again to have their content checked"), stacklevel=2)
        return
    for name, want in digests.items():
        f = model_dir / name
        if name not in sizes and not f.is_file():
            continue  # a recorded extra (the model.pt copy) that was removed: the report does not read it
        got = file_sha256(f)
        if got != want:
            raise ModelError(f"{f}: sha256 {got[:16]}..., but {record} records {want[:16]}...: the file is not the "
                             "one that export wrote (the folder mixes exports); export again into an empty folder")


def deployment_rows(model_dir: str | Path, samples: Sequence, *, threads: int = 2, runs: int = 50,
                    rounds: int = 3, check_record: bool = True) -> list[dict]:
    """One Table 6 row per exported precision in ``model_dir``: weights and peak-layer
    memory, input size, COCO mAP@0.5 (per class and size) on ``samples``, and latency
    (median of ``runs`` frames, best of ``rounds`` interleaved rounds after every
    evaluation, so no model is timed while another warms up). The files must be those
    the folder's export.json records (:func:`check_export_record`; ``check_record=False``
    for a caller that checked already)."""
    from vinescout.detection.bench import _time, best_of_rounds
    from vinescout.detection.evaluate import coco_map, predict_detector
    from vinescout.detection.runtime import Detector, preprocess

    model_dir = Path(model_dir)
    if check_record:
        check_export_record(model_dir)
    rows, dets = [], {}
    for p in DEPLOY_PRECISIONS:
        f = model_dir / f"detector_{p}.onnx"
        if p == "int8_all" and not f.is_file():
            continue  # optional: written by `detect export` unless --no-int8-all
        det = dets[p] = Detector(f, threads=threads)
        res = coco_map(samples, predict_detector(det, samples), det.classes)
        rows.append({**onnx_memory(f), "precision": p.replace("_", "-"),
                     "input": f"{det.input_wh[0]}x{det.input_wh[1]}x3", "map50": res["map50"],
                     "per_class": res["per_class"], "per_size": res["per_size"]})
    x, _ = preprocess(samples[0].image, dets["fp32"].input_wh)
    lat = best_of_rounds({p: (lambda d=d: _time(lambda: d.raw(x), runs, 10)) for p, d in dets.items()}, rounds)
    for row, p in zip(rows, dets):
        row.update(latency_ms=lat[p]["median_ms"], fps=lat[p]["fps"])
    return rows

