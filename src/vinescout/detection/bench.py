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
from vinescout.detection.errors import OptionError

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


def _throughput(fns: list[Callable[[], object]], runs: int, warmup: int) -> dict:
    """Frames per second of independent single-threaded runners working at once, one per
    stream (ONNX Runtime and torch release the GIL while they run, so the Python threads
    run truly in parallel)."""
    import threading

    streams = len(fns)
    for fn in fns:
        for _ in range(warmup):
            fn()
    barrier = threading.Barrier(streams + 1)

    def work(fn) -> None:
        barrier.wait()
        for _ in range(runs):
            fn()

    pool = [threading.Thread(target=work, args=(fn,)) for fn in fns]
    for t in pool:
        t.start()
    barrier.wait()
    t0 = time.perf_counter()
    for t in pool:
        t.join()
    wall = time.perf_counter() - t0
    return {"fps": streams * runs / wall, "median_ms": wall / runs * 1e3, "streams": streams, "runs": runs}


def best_of_rounds(measures: dict[str, Callable[[], dict]], rounds: int) -> dict[str, dict]:
    """Run every measurement ``rounds`` times, interleaved, and keep each one's best (highest
    fps) result: a burst of load on the machine then does not favour one of them."""
    out: dict[str, dict] = {}
    for _ in range(rounds):
        for k, measure in measures.items():
            r = measure()
            if k not in out or r["fps"] > out[k]["fps"]:
                out[k] = r
    return out


MODES = ("latency", "throughput")


def benchmark(model_dir: str | Path | None = None, threads: int = 2, runs: int = 50, warmup: int = 10,
              calib_images: list | None = None, mode: str = "latency", rounds: int = 3) -> dict:
    """fps per backend. ``model_dir`` holds ``model.pt`` and ``detector_{fp32,fp16,int8}.onnx``
    (from ``vinescout detect export``, optionally ``detector_int8_all.onnx``); without it a
    random-weight model is exported to a temporary folder (speed does not depend on the
    weights' values).

    ``mode="latency"``: one frame at a time, ``threads`` intra-op threads per frame.
    ``mode="throughput"``: ``threads`` frames at a time, one thread each (a camera stream
    processed by ``threads`` workers); ``median_ms`` is then the wall time per frame and worker.
    Backends are timed in ``rounds`` interleaved rounds of ``runs`` frames; the best round counts.
    """
    import torch

    from vinescout.detection.model import RawSSD
    from vinescout.detection.runtime import Detector

    if mode not in MODES:
        raise OptionError(f"mode must be one of {MODES}, got {mode!r}")
    for name, v, lo in (("threads", threads, 1), ("runs", runs, 1), ("warmup", warmup, 0), ("rounds", rounds, 1)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise OptionError(f"{name} must be a whole number >= {lo}, got {v!r}")
    torch.set_num_threads(threads if mode == "latency" else 1)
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
            files = {p: d / f"detector_{p}.onnx" for p in ("fp32", "fp16", "int8", "int8_all")}
            if not files["int8_all"].is_file():
                del files["int8_all"]
        x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
        xt = torch.from_numpy(x)

        def torch_runner() -> Callable[[], None]:
            raw = RawSSD(model).eval()

            def run() -> None:
                with torch.inference_mode():
                    raw(xt)
            return run

        def ort_runner(path: Path, n_threads: int) -> Callable[[], object]:
            det = Detector(path, threads=n_threads)
            return lambda: det.raw(x)

        if mode == "latency":
            runners = {"torch_fp32": torch_runner()} | {f"ort_{p}": ort_runner(f, threads) for p, f in files.items()}
            measures = {k: (lambda fn=fn: _time(fn, runs, warmup)) for k, fn in runners.items()}
        else:
            pools = {"torch_fp32": [torch_runner() for _ in range(threads)]}
            pools |= {f"ort_{p}": [ort_runner(f, 1) for _ in range(threads)] for p, f in files.items()}
            measures = {k: (lambda fns=fns: _throughput(fns, runs, warmup)) for k, fns in pools.items()}
        out = best_of_rounds(measures, rounds)
    return {"fps": {k: round(out[k]["fps"], 2) for k in BACKENDS}, "detail": out, "threads": threads, "mode": mode,
            "rounds": rounds,
            "input_wh": [w, h], "batch": 1, "int8_over_fp32": out["ort_int8"]["fps"] / out["ort_fp32"]["fps"],
            "what": "backbone + head (post-processing excluded) for every backend"}


INT8_VARIANTS: dict[str, dict] = {
    "quantize_static as is (HardSwish in float)": {"decompose_hardswish": False, "pad_depthwise": False,
                                                    "float_stem_blocks": 0},
    "+ HardSwish as Add/Clip/Mul, /6 folded (int8_all)": {"pad_depthwise": False, "float_stem_blocks": 0},
    "+ depthwise channels padded to 16": {"float_stem_blocks": 0},
    "+ stem and first block in float32 (shipped int8)": {},
    "shipped, per-tensor weights": {"per_channel": False},
    "shipped, QOperator format": {"quant_format": "qop"},
    "shipped, uint8 weights": {"weight_type": "uint8"},
}
KNOCKOUT = "diagnostic: HardSwish replaced by ReLU (another network)"


def _hardswish_as_relu(src: Path, dst: Path) -> Path:
    """Not the same function: shows what HardSwish costs in int8 (ReLU fuses into the conv)."""
    import onnx

    m = onnx.load(str(src))
    for n in m.graph.node:
        if n.op_type == "HardSwish":
            n.op_type = "Relu"
    onnx.save(m, str(dst))
    return dst


def int8_study(fp32_onnx: str | Path, calib_images: list, threads: int = 2, runs: int = 60, warmup: int = 15,
               rounds: int = 3) -> dict:
    """Latency of int8 variants against fp32 on ONNX Runtime: what keeps int8 from being faster.

    Every variant is timed ``rounds`` times, interleaved with the others, and the best median
    is kept, so a burst of load on the machine does not favour one variant.
    """
    import onnxruntime as ort

    from vinescout.detection.export import quantize_int8

    x = np.random.default_rng(0).random((1, 3, INPUT_WH[1], INPUT_WH[0]), dtype=np.float32)

    def session(path: Path, level: str = "all", n_threads: int = threads):
        so = ort.SessionOptions()
        so.intra_op_num_threads, so.inter_op_num_threads, so.log_severity_level = n_threads, 1, 3
        so.graph_optimization_level = {"all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
                                       "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED}[level]
        return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])

    with tempfile.TemporaryDirectory() as tmp:
        files = {"fp32": Path(fp32_onnx)}
        for name, kw in INT8_VARIANTS.items():
            files[name] = quantize_int8(fp32_onnx, Path(tmp) / f"v{len(files)}.onnx", calib_images, **kw)
        relu = _hardswish_as_relu(Path(fp32_onnx), Path(tmp) / "relu_fp32.onnx")
        files[KNOCKOUT + ", fp32"] = relu
        files[KNOCKOUT + ", int8"] = quantize_int8(relu, Path(tmp) / "relu_int8.onnx", calib_images)
        shipped = "+ stem and first block in float32 (shipped int8)"
        sessions = {k: session(f) for k, f in files.items()}
        for lvl, nt in (("extended", threads), ("all", 1)):
            for name in ("fp32", shipped):
                sessions[f"{name} @ {lvl}, {nt} thread(s)"] = session(files[name], lvl, nt)
        best = best_of_rounds({k: (lambda s=s: _time(lambda: s.run(None, {"image": x}), runs, warmup))
                               for k, s in sessions.items()}, rounds)
    base = {k: best["fp32" if "@" not in k else k.replace(shipped, "fp32")]["median_ms"] for k in best}
    base[KNOCKOUT + ", int8"] = best[KNOCKOUT + ", fp32"]["median_ms"]
    return {k: {"median_ms": round(v["median_ms"], 3), "speedup_vs_fp32": round(base[k] / v["median_ms"], 3)}
            for k, v in best.items()}
