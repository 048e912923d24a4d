from pathlib import Path

import numpy as np
import pytest

from vinescout.detection.datasets import Sample
from vinescout.detection.errors import DatasetError
from vinescout.detection.evaluate import (
    Prediction,
    coco_dicts,
    coco_map,
    confusion_matrix,
)

CLASSES = ("popillia_japonica", "cetonia_aurata", "phyllopertha_horticola")


def _s(name, boxes, labels, w=100, h=100):
    return Sample(Path(name), w, h, np.asarray(boxes, np.float32).reshape(-1, 4), np.asarray(labels, np.int64))


def _p(boxes, scores, labels):
    return Prediction(np.asarray(boxes, np.float32).reshape(-1, 4), np.asarray(scores, np.float32), np.asarray(labels))


def test_map_hand_computed():
    # one class, two GT; detections by score: TP (0.9), FP (0.8), TP (0.7)
    # precision/recall: (1, .5), (.5, .5), (2/3, 1) -> interpolated precision is 1 for
    # recall <= 0.5 (51 of COCO's 101 points) and 2/3 above (50 points).
    samples = [_s("a.jpg", [[10, 10, 40, 40]], [0]), _s("b.jpg", [[50, 50, 90, 90]], [0])]
    preds = [_p([[10, 10, 40, 40], [60, 0, 90, 20]], [0.9, 0.8], [0, 0]), _p([[51, 51, 90, 90]], [0.7], [0])]
    r = coco_map(samples, preds, CLASSES)
    expected = (51 * 1.0 + 50 * 2 / 3) / 101
    assert r["map50"] == pytest.approx(expected, abs=1e-6)
    assert r["per_class"]["popillia_japonica"] == pytest.approx(expected, abs=1e-6)
    assert r["per_class"]["cetonia_aurata"] is None  # no GT of that class: undefined, not pycocotools' -1
    assert r["no_ground_truth"] == ["cetonia_aurata", "phyllopertha_horticola"]
    # GT areas: 9 % (small) and 16 % (medium) of the 100x100 image
    assert r["per_size"]["small"] == pytest.approx(1.0)
    assert r["per_size"]["large"] is None
    # small bucket: GT a, TP 0.9 and FP 0.8 (6 %); medium: GT b, TP 0.7 (the rest is out of range, ignored)
    assert r["per_class_size"]["popillia_japonica"] == {"small": pytest.approx(1.0), "medium": pytest.approx(1.0),
                                                        "large": None}
    assert -1 not in _all_cells(r)


def test_wrong_class_is_a_miss_and_a_confusion():
    samples = [_s("a.jpg", [[10, 10, 60, 60]], [0])]
    preds = [_p([[10, 10, 60, 60]], [0.95], [2])]
    r = coco_map(samples, preds, CLASSES)
    assert r["per_class"]["popillia_japonica"] == 0.0
    cm = confusion_matrix(samples, preds, 3)
    assert cm[0, 2] == 1 and cm.sum() == 1


def _random_case(seed=0, n=12):
    rng = np.random.default_rng(seed)
    samples, preds = [], []
    for i in range(n):
        w, h = 320, 240
        k = rng.integers(1, 4)
        boxes, labels = [], []
        for _ in range(k):
            frac = np.exp(rng.uniform(np.log(0.01), np.log(0.45)))
            bw, bh = np.sqrt(frac * w * h) * 1.2, np.sqrt(frac * w * h) / 1.2
            x, y = rng.uniform(0, w - bw), rng.uniform(0, h - bh)
            boxes.append([x, y, x + bw, y + bh])
            labels.append(int(rng.integers(0, 3)))
        samples.append(_s(f"{i}.jpg", boxes, labels, w, h))
        pb = np.asarray(boxes) + rng.normal(0, 6, (k, 4))
        pl = np.where(rng.random(k) < 0.8, labels, rng.integers(0, 3, k))
        extra = rng.uniform(0, 200, (2, 2))
        pb = np.vstack([pb, np.hstack([extra, extra + 60])])
        preds.append(_p(pb, rng.random(len(pb)), np.concatenate([pl, rng.integers(0, 3, 2)])))
    return samples, preds


def test_size_buckets_equal_a_direct_pycocotools_run():
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    samples, preds = _random_case()
    ours = coco_map(samples, preds, CLASSES, backend="faster")
    ours_pc = coco_map(samples, preds, CLASSES, backend="pycocotools")
    gt, dets = coco_dicts(samples, preds, CLASSES)
    cgt = COCO()
    cgt.dataset = gt
    cgt.createIndex()
    ev = COCOeval(cgt, cgt.loadRes(dets), "bbox")
    ev.params.iouThrs = np.array([0.5])
    ev.params.areaRng = [[0, 1], [0, 0.1], [0.1, 0.25], [0.25, 1]]  # fractions of the image (NOTES)
    ev.evaluate()
    ev.accumulate()
    ev.summarize()
    # stats[0] = AP@[iouThrs] all areas, stats[3..5] = small / medium / large
    assert ours["map50"] == pytest.approx(ev.stats[0], abs=1e-6)
    for k, idx in (("small", 3), ("medium", 4), ("large", 5)):
        assert ours["per_size"][k] == pytest.approx(ev.stats[idx], abs=1e-6)
        assert ours_pc["per_size"][k] == pytest.approx(ev.stats[idx], abs=1e-6)
    assert 0 < ours["map50"] < 1


def _all_cells(r):
    cells = [r["map50"], *r["per_class"].values(), *r["per_size"].values()]
    return cells + [v for row in r["per_class_size"].values() for v in row.values()]


def test_empty_inputs():
    with pytest.raises(DatasetError, match="empty"):
        coco_map([], [], CLASSES)
    r = coco_map([_s("a.jpg", [[1, 1, 20, 20]], [0])], [_p([], [], [])], CLASSES)
    assert r["map50"] == 0.0 and r["per_class"]["popillia_japonica"] == 0.0  # GT and nothing found: 0
    assert r["per_class"]["cetonia_aurata"] is None and r["per_size"]["large"] is None  # no GT: undefined
    none = coco_map([_s("a.jpg", [], [])], [_p([[1, 1, 9, 9]], [0.9], [0])], CLASSES)
    assert none["map50"] is None and none["no_ground_truth"] == list(CLASSES) and -1 not in _all_cells(none)


def test_table4_layout():
    from vinescout.detection.report import table4

    samples, preds = _random_case(1)
    text = table4(coco_map(samples, preds, CLASSES))
    lines = text.splitlines()
    assert lines[0].split() == ["Configuration", "small", "medium", "large", "all"]
    assert lines[2].startswith("Popillia japonica") and "Phyllopertha horticola" in text


def test_count_found_claims_one_true_box_per_detection():
    from vinescout.detection.evaluate import count_found

    truth = [[0, 0, 10, 10], [20, 0, 30, 10]]
    assert count_found(truth, [[1, 1, 11, 11]]) == 1                      # IoU 0.68
    assert count_found(truth, [[1, 1, 11, 11], [0, 0, 10, 10]]) == 1      # the second finds nothing left
    assert count_found(truth, [[4, 4, 6, 6]]) == 1                       # tiny: IoU 0.04, centre inside
    assert count_found(truth, [[40, 40, 50, 50]]) == 0
    assert count_found(truth, [[1, 1, 11, 11], [21, 1, 31, 11]]) == 2
    assert count_found([], [[0, 0, 1, 1]]) == 0 and count_found(truth, []) == 0
