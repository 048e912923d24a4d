"""The detection package's Python surface: records holding arrays compare by identity and
switches are passed by name (the package-wide scans are in ``tests/test_public_api.py``)."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest


def _records():
    from vinescout.detection.datasets import Sample
    from vinescout.detection.evaluate import Prediction
    from vinescout.detection.runtime import Detections

    two, none = np.zeros((2, 4), np.float32), np.zeros((0, 4), np.float32)
    return [
        (Detections(two, np.ones(2), np.zeros(2, int), ("a",)), Detections(none, np.ones(0), np.zeros(0, int), ("a",))),
        (Prediction(two, np.ones(2), np.zeros(2, int)), Prediction(two.copy(), np.ones(2), np.zeros(2, int))),
        (Sample(Path("a.png"), 64, 48, two, np.zeros(2, int)), Sample(Path("a.png"), 64, 48, none, np.zeros(0, int))),
    ]


@pytest.mark.parametrize("a, b", _records(), ids=lambda r: type(r).__name__)
def test_array_records_compare_by_identity(a, b):
    assert (a == b) is False and (a != b) is True  # no "truth value of an array is ambiguous"
    assert a.__eq__(a) is True and [b, a].count(a) == 1 and len({a, b}) == 2


@pytest.mark.parametrize("call", [
    "vinescout.detection.train.train(None, True)",
    "vinescout.detection.evaluate.predict_detector(None, [], True)",
    "vinescout.detection.export.quantize_int8('a', 'b', ['c'], False)",
    "vinescout.detection.export.export_all(None, 'o', ['c'], ('a',), (320, 240), False)",
])
def test_a_switch_by_position_is_refused(call):
    importlib.import_module(call.split("(")[0].rsplit(".", 1)[0])
    with pytest.raises(TypeError, match="positional argument"):
        eval(call, {"vinescout": importlib.import_module("vinescout")})

