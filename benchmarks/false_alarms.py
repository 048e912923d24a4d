"""False alarms per frame of a detector on real photographs that hold no beetle.

    python benchmarks/false_alarms.py [--model demo] [--baseline PATH] [--train-frames 200]
                                      [--seed 0] [--out r.json]

Three sets of beetle-free 320x240 frames:

- ``held-out photos``: scikit-learn's and matplotlib's sample photos (china, flower,
  grace_hopper), tiled at three crop scales (``vinescout.detection.photos.held_out_frames``);
  never used in training. This is the number the target speaks of: at most 0.05 false
  alarms per frame at score >= 0.5.
- ``training photos``: seeded random crops of scikit-image's sample photos, the backgrounds
  the demo model's training set is laid on (how well it learnt what it saw).
- ``drawn leaves``: the synthetic generator's leaf backgrounds with no beetle.

``--baseline PATH`` runs a second model on the same frames and prints the ratio of false
alarms (model / baseline), e.g. ``--model runs/export_photo/detector_int8.onnx --baseline
demo`` for a model trained with real-photo backgrounds against the shipped one
(docs/detection.md). Seeded; writes nothing unless ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

TARGET = 0.05
THRESHOLDS = (0.3, 0.5)


def frame_sets(w: int, h: int, n_train: int, seed: int) -> dict[str, list]:
    from vinescout.detection.photos import held_out_frames, photo_background
    from vinescout.detection.synth import draw_background

    rng = np.random.default_rng([seed, 1])
    leaves_rng = np.random.default_rng([seed, 2])
    return {
        "held-out photos": [f.image for f in held_out_frames(w, h)],
        "training photos": [photo_background(rng, w, h) for _ in range(n_train)],
        "drawn leaves": [draw_background(leaves_rng, w, h) for _ in range(n_train)],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="demo")
    ap.add_argument("--baseline", default=None, help="a second model to compare with on the same frames")
    ap.add_argument("--train-frames", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    if a.train_frames < 1 or a.seed < 0:
        ap.error("--train-frames must be >= 1 and --seed >= 0")

    from vinescout.detection import Detector
    from vinescout.detection.evaluate import false_alarms

    try:
        models = {"model": Detector(a.model, threads=a.threads)}
        if a.baseline:
            models["baseline"] = Detector(a.baseline, threads=a.threads)
        w, h = models["model"].input_wh
        sets = frame_sets(w, h, a.train_frames, a.seed)
    except ValueError as exc:  # the project's errors: a missing model, a missing photo package
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from vinescout.provenance import DETECTION_PACKAGES, provenance

    result: dict = {"models": {k: d.describe() for k, d in models.items()}, "target_per_frame_at_0.5": TARGET,
                    "seed": a.seed, "train_frames": a.train_frames, "sets": {},
                    "provenance": provenance(DETECTION_PACKAGES, inputs={k: d.path for k, d in models.items()})}
    for role, det in models.items():
        print(f"{role}: {det.describe()}")
    print(f"\n| frames | n | {' | '.join(f'{role} FA/frame @{t}' for role in models for t in THRESHOLDS)} |"
          + (" model/baseline @0.5 |" if a.baseline else ""))
    print("|---|---|" + "---|" * (len(models) * len(THRESHOLDS) + (1 if a.baseline else 0)))
    for name, frames in sets.items():
        row = {role: [fa.to_dict() for fa in false_alarms(det, frames, THRESHOLDS)] for role, det in models.items()}
        result["sets"][name] = row
        cells = [f"{fa['per_frame']:.3f}" for role in models for fa in row[role]]
        line = f"| {name} | {len(frames)} | " + " | ".join(cells) + " |"
        if a.baseline:
            m, b = row["model"][-1]["detections"], row["baseline"][-1]["detections"]
            line += f" {m / b:.3f} |" if b else " n/a |"
        print(line)
    held = result["sets"]["held-out photos"]["model"][-1]["per_frame"]
    verdict = "meets" if held <= TARGET else "misses"
    print(f"\nheld-out photos at score >= 0.5: {held:.3f} false alarms per frame ({verdict} the target {TARGET})")
    if a.out:
        from vinescout.io import atomic_write_json

        atomic_write_json(a.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
