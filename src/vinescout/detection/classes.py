"""The three beetle classes, in the order the model's labels use (label 0 = first class)."""

from __future__ import annotations

CLASSES: tuple[str, ...] = ("popillia_japonica", "cetonia_aurata", "phyllopertha_horticola")
"""Class names; the model's class ``i`` (0-based) is ``CLASSES[i]``; torch label ``i + 1``."""

DISPLAY_NAMES: dict[str, str] = {
    "popillia_japonica": "Popillia japonica",
    "cetonia_aurata": "Cetonia aurata",
    "phyllopertha_horticola": "Phyllopertha horticola",
}

PEST_CLASSES: frozenset[str] = frozenset({"popillia_japonica"})
"""Only Popillia japonica is the quarantine pest; the other two are look-alikes."""

INPUT_WH: tuple[int, int] = (320, 240)
"""Native network input, width x height (the paper's 320x240x3)."""
