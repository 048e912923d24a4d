"""Detector throughput at 320x240, batch 1: torch eager and ONNX Runtime fp32 / fp16 / int8.

    python benchmarks/bench_detector.py [--model-dir DIR] [--threads 2] [--runs 100] [--modes latency,throughput]
                                        [--int8-study --calib DATA] [--out results.json]

Latency mode runs one frame at a time on ``--threads`` intra-op threads; throughput mode
runs ``--threads`` frames at once, one thread each. Ratios are against ``ort_fp32`` of the
same mode and run. Without ``--model-dir`` a random-weight model is exported (speed does
not depend on the weights). The result JSON records the machine, versions and settings
next to the numbers.
"""

from __future__ import annotations

import argparse


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model-dir", default=None)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3, help="interleaved rounds per backend; the best round is kept")
    ap.add_argument("--modes", default="latency,throughput")
    ap.add_argument("--out", default=None)
    ap.add_argument("--int8-study", action="store_true", help="also time the int8 variants (needs --model-dir and --calib)")
    ap.add_argument("--calib", default=None, help="dataset for int8 calibration in the study")
    a = ap.parse_args()

    from vinescout.detection.bench import MODES, benchmark
    from vinescout.io import atomic_write_json
    from vinescout.provenance import DETECTION_PACKAGES, run_record

    modes = [m.strip() for m in a.modes.split(",") if m.strip()]
    if not modes or any(m not in MODES for m in modes):
        ap.error(f"--modes takes a comma-separated subset of {', '.join(MODES)}")
    if a.int8_study and not (a.model_dir and a.calib):
        ap.error("--int8-study needs --model-dir and --calib")
    res = run_record(vars(a), packages=DETECTION_PACKAGES, inputs={"model_dir": a.model_dir, "calib": a.calib})
    for mode in modes:
        r = benchmark(a.model_dir, threads=a.threads, runs=a.runs, warmup=a.warmup, mode=mode, rounds=a.repeats)
        best = {k: v["fps"] for k, v in r["detail"].items()}
        res[mode] = {"fps": best, "vs_ort_fp32": {k: v / best["ort_fp32"] for k, v in best.items()},
                     "detail": r["detail"]}
        print(f"{mode} ({a.threads} threads, best of {a.repeats}):")
        for k, v in best.items():
            print(f"  {k:<13} {v:8.1f} fps   x{v / best['ort_fp32']:.2f} vs ort_fp32")
    if a.int8_study:
        from pathlib import Path

        from vinescout.detection.bench import int8_study
        from vinescout.detection.datasets import read_dataset, split

        train_s, _ = split(read_dataset(a.calib).samples)
        res["int8_study"] = int8_study(Path(a.model_dir) / "detector_fp32.onnx", [s.image for s in train_s[:64]], a.threads)
        print(f"int8 study (median ms, best of 3 interleaved rounds, {a.threads} threads unless noted):")
        for k, v in res["int8_study"].items():
            print(f"  {k:<64} {v['median_ms']:7.3f} ms  x{v['speedup_vs_fp32']:.2f}")
    if a.out:
        atomic_write_json(a.out, res)


if __name__ == "__main__":
    main()
