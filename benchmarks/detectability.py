"""Recall of the shipped demo detector against the apparent size of a beetle.

    python benchmarks/detectability.py [--frames 60] [--empty 200] [--seed 0] [--score 0.5]
                                       [--lengths 4,6,8,...] [--blur SIGMA] [--model demo] [--out r.json]

For each apparent body length (pixels, head to abdomen tip) it renders ``--frames``
320x240 frames with 1-3 Popillia japonica at random places and headings
(``vinescout.detection.synth.render_scene``, light varied over make_image's ranges), and
as many frames with 1-3 look-alikes only (Cetonia aurata, Phyllopertha horticola); plus
``--empty`` frames with no beetle. A true Popillia counts as found when an unused Popillia
detection with score >= ``--score`` overlaps it with IoU >= 0.3 or has its centre inside
its box (greedy, highest score first). Columns:

- ``recall``: found / true Popillia (with a 95 % Wilson interval);
- ``any-class``: the same, matching a detection of any class (seen but maybe misnamed);
- ``lookalike FA/frame``: Popillia detections per look-alike frame (false hotspot seeds).

The empty frames give Popillia false alarms per frame with no beetle at all. Seeded: the
same arguments print the same table, and a length's frames do not depend on the other
lengths asked for. Writes nothing unless ``--out``.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

DEFAULT_LENGTHS = (4, 6, 8, 12, 16, 20, 24, 32, 40, 56, 80)
POPILLIA = "popillia_japonica"
LOOKALIKES = ("cetonia_aurata", "phyllopertha_horticola")
IOU_MATCH = 0.3


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, c - h), min(1.0, c + h))


def light(rng: np.random.Generator) -> tuple[float, float, float]:
    """Brightness, contrast and colour factors over make_image's ranges."""
    return (float(rng.uniform(0.6, 1.35)), float(rng.uniform(0.7, 1.3)), float(rng.uniform(0.75, 1.25)))


def place(rng: np.random.Generator, classes: list[str], length: float, w: int, h: int):
    """Scene objects wholly inside the frame whose (rotated) boxes do not overlap."""
    from vinescout.detection.synth import SceneObject, outline_scale

    out: list = []
    for cls in classes:
        r = 0.5 * outline_scale(cls) * length * math.sqrt(2)  # half-diagonal: bounds any heading
        if 2 * r + 2 > min(w, h):
            r = 0.5 * outline_scale(cls) * length  # big beetle: keep only its unrotated box inside
        for _ in range(50):
            u, v = rng.uniform(r + 1, w - r - 1), rng.uniform(r + 1, h - r - 1)
            if all(math.hypot(u - o.u, v - o.v) > r + rr for o, rr in out):
                out.append((SceneObject(cls, float(u), float(v), float(length), float(rng.uniform(0, 360))), r))
                break
    return [o for o, _ in out]


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60, help="frames per length and per set (Popillia, look-alikes)")
    ap.add_argument("--empty", type=int, default=200, help="frames with no beetle (false alarms)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--score", type=float, default=0.5, help="detection score threshold")
    ap.add_argument("--lengths", default=",".join(map(str, DEFAULT_LENGTHS)), help="apparent body lengths, px")
    ap.add_argument("--blur", type=float, default=None, help="Gaussian blur radius (px) over every frame")
    ap.add_argument("--model", default="demo")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=None, help="write the table and config as JSON here")
    a = ap.parse_args(argv)
    try:
        lengths = [float(x) for x in a.lengths.split(",") if x.strip()]
    except ValueError:
        ap.error(f"--lengths takes comma-separated numbers, got {a.lengths!r}")
    if not lengths or any(not (math.isfinite(x) and x > 0) for x in lengths):
        ap.error("--lengths must be positive numbers")
    if a.frames < 1 or a.empty < 0 or a.seed < 0:
        ap.error("--frames must be >= 1, --empty and --seed >= 0")

    from vinescout.detection.evaluate import count_found
    from vinescout.detection.runtime import Detector
    from vinescout.detection.synth import render_scene
    from vinescout.provenance import git_revision, machine_info, package_versions, utc_now

    det = Detector(a.model, threads=a.threads, score_thresh=a.score)
    w, h = det.input_wh
    config = {k: v for k, v in vars(a).items() if k != "out"} | {"lengths": lengths, "iou_match": IOU_MATCH,
                                                                   "frame_wh": [w, h], "model_file": det.describe()}
    print("detectability:", ", ".join(f"{k}={v}" for k, v in config.items()))
    pop = det.classes.index(POPILLIA)

    def run(rng: np.random.Generator, objects):
        img, truth = render_scene(rng, objects, w, h, blur=a.blur, light=light(rng))
        d = det.detect(img)
        boxes = [np.asarray(b) for b, c in truth if c == pop]
        pop_det = [b for b, l in zip(d.boxes, d.labels) if l == pop]
        return boxes, pop_det, list(d.boxes)

    rows = []
    for length in lengths:
        key = int(round(length * 1000))  # a length's frames do not depend on the rest of --lengths
        n_true = found = found_any = fa_look = 0
        for f in range(a.frames):
            rng = np.random.default_rng([a.seed, key, 0, f])
            objs = place(rng, [POPILLIA] * int(rng.integers(1, 4)), length, w, h)
            boxes, pop_det, all_det = run(rng, objs)
            n_true += len(boxes)
            found += count_found(boxes, pop_det, IOU_MATCH)
            found_any += count_found(boxes, all_det, IOU_MATCH)
            rng = np.random.default_rng([a.seed, key, 1, f])
            objs = place(rng, [LOOKALIKES[int(k)] for k in rng.integers(0, 2, int(rng.integers(1, 4)))], length, w, h)
            _, pop_det, _ = run(rng, objs)
            fa_look += len(pop_det)
        lo, hi = wilson(found, n_true)
        rows.append({"length_px": length, "n_true": n_true, "recall": found / n_true, "recall_ci95": [lo, hi],
                     "recall_any_class": found_any / n_true, "lookalike_fa_per_frame": fa_look / a.frames})
    fa_empty = 0
    for f in range(a.empty):
        rng = np.random.default_rng([a.seed, 0, 2, f])
        _, pop_det, _ = run(rng, [])
        fa_empty += len(pop_det)
    empty_rate = fa_empty / a.empty if a.empty else math.nan

    print(f"{'length px':>9}  {'n':>4}  {'recall':>6}  {'95% CI':>13}  {'any-class':>9}  {'lookalike FA/frame':>18}")
    for r in rows:
        lo, hi = r["recall_ci95"]
        print(f"{r['length_px']:9g}  {r['n_true']:4d}  {r['recall']:6.2f}  [{lo:4.2f}, {hi:4.2f}]  "
              f"{r['recall_any_class']:9.2f}  {r['lookalike_fa_per_frame']:18.2f}")
    print(f"empty frames: {fa_empty} Popillia false alarms in {a.empty} frames ({empty_rate:.3f} per frame)")
    for target in (0.5, 0.8):
        first = next((r["length_px"] for r in rows if r["recall"] >= target), None)
        print(f"recall >= {target}: from {first:g} px" if first is not None else f"recall >= {target}: not reached")
    result = {"config": config, "rows": rows, "empty_fa_per_frame": empty_rate,
              "versions": {**package_versions(("vinescout", "onnxruntime", "numpy", "pillow")), "git": git_revision()},
              "machine": machine_info(), "time_utc": utc_now()}
    if a.out:
        from vinescout.io import atomic_write_json

        atomic_write_json(a.out, result)
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
