"""Frames per second at 320x240, batch 1: torch eager and ONNX Runtime fp32 / fp16 / int8.

All backends run in one process with the same thread count and the same input, one after
the other, so their ratios are comparable even when the absolute numbers move with load.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np

from vinescout.detection.classes import CLASSES, INPUT_WH

BACKENDS = ("torch_fp32", "ort_fp32", "ort_fp16", "ort_int8")


def _time(fn: Callable[[], object], n: int, warmup: int) -> dict:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    med = statistics.median(ts)
    return {"fps": 1.0 / med, "median_ms": med * 1e3, "p90_ms": float(np.percentile(ts, 90)) * 1e3, "runs": n}


def calibrated_random_model(seed: int = 0, input_wh: tuple[int, int] = INPUT_WH):
    """A randomly initialised model whose BatchNorm statistics come from one batch of noise,
    so activations are of a realistic scale (a fresh model's eval-mode outputs vanish)."""
    import torch

    from vinescout.detection.model import RawSSD, build_model

    torch.manual_seed(seed)
    model = build_model(len(CLASSES), input_wh)
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.momentum = None
            m.reset_running_stats()
    w, h = input_wh
    with torch.no_grad():
        RawSSD(model).train()(torch.rand(4, 3, h, w))
    return model.eval()


def benchmark(model_dir: str | Path | None = None, threads: int = 2, runs: int = 50, warmup: int = 10,
              calib_images: list | None = None) -> dict:
    """fps per backend. ``model_dir`` holds ``model.pt`` and ``detector_{fp32,fp16,int8}.onnx``
    (from ``vinescout detect export``); without it a random-weight model is exported to a
    temporary folder (speed does not depend on the weights' values)."""
    import torch

    from vinescout.detection.model import RawSSD
    from vinescout.detection.runtime import Detector

    torch.set_num_threads(threads)
    w, h = INPUT_WH
    with tempfile.TemporaryDirectory() as tmp:
        if model_dir is None:
            from vinescout.detection.export import export_all
            from vinescout.detection.synth import generate

            model = calibrated_random_model()
            if not calib_images:
                generate(16, 12345, Path(tmp) / "calib")
                calib_images = sorted((Path(tmp) / "calib" / "images").glob("*.jpg"))
            files = export_all(model, tmp, calib_images)
        else:
            from vinescout.detection.train import load_trained

            d = Path(model_dir)
            model = load_trained(d / "model.pt")[0]
            files = {p: d / f"detector_{p}.onnx" for p in ("fp32", "fp16", "int8")}
        x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
        raw = RawSSD(model).eval()
        xt = torch.from_numpy(x)

        def torch_run() -> None:
            with torch.inference_mode():
                raw(xt)

        out = {"torch_fp32": _time(torch_run, runs, warmup)}
        for p in ("fp32", "fp16", "int8"):
            det = Detector(files[p], threads=threads)
            out[f"ort_{p}"] = _time(lambda det=det: det.raw(x), runs, warmup)
    return {"fps": {k: round(v["fps"], 2) for k, v in out.items()}, "detail": out, "threads": threads,
            "input_wh": [w, h], "batch": 1, "int8_over_fp32": out["ort_int8"]["fps"] / out["ort_fp32"]["fps"],
            "what": "backbone + head (post-processing excluded) for every backend"}


INT8_VARIANTS: dict[str, dict] = {
    "qdq_per_channel_keep_hardswish": {"decompose_hardswish": False},
    "qdq_per_channel_decomposed": {"fold_scale": False},
    "qdq_per_channel_decomposed_folded": {},
    "qdq_per_tensor_decomposed_folded": {"per_channel": False},
    "qoperator_per_channel_decomposed_folded": {"quant_format": "qop"},
    "qdq_float_depthwise": {"float_depthwise": True},
}


def int8_study(fp32_onnx: str | Path, calib_images: list, threads: int = 2, runs: int = 60, warmup: int = 15) -> dict:
    """Latency of int8 variants against fp32 on ONNX Runtime: what keeps int8 from being faster."""
    import onnxruntime as ort

    from vinescout.detection.export import quantize_int8

    x = np.random.default_rng(0).random((1, 3, INPUT_WH[1], INPUT_WH[0]), dtype=np.float32)

    def session(path: Path, level: str = "all", n_threads: int = threads):
        so = ort.SessionOptions()
        so.intra_op_num_threads, so.inter_op_num_threads, so.log_severity_level = n_threads, 1, 3
        so.graph_optimization_level = {"all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
                                       "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED}[level]
        return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])

    out: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        files = {"fp32": Path(fp32_onnx)}
        for name, kw in INT8_VARIANTS.items():
            files[name] = quantize_int8(fp32_onnx, Path(tmp) / f"{name}.onnx", calib_images, **kw)
        for name, f in files.items():
            s = session(f)
            out[name] = _time(lambda s=s: s.run(None, {"image": x}), runs, warmup)
        for lvl, nt in (("extended", threads), ("all", 1)):
            for name in ("fp32", "qdq_per_channel_decomposed_folded"):
                s = session(files[name], lvl, nt)
                out[f"{name}@{lvl},{nt}thr"] = _time(lambda s=s: s.run(None, {"image": x}), runs, warmup)
    base = out["fp32"]["median_ms"]
    return {k: {"median_ms": round(v["median_ms"], 3), "speedup_vs_fp32": round(base / v["median_ms"], 3)} for k, v in out.items()}
