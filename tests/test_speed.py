"""Maximum detectable obstacle speed (paper: 4.5-19.5 m/s up to 0.65 m) and its heat map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vinescout.sensing.speed import (
    PAPER_DISTANCES,
    PAPER_RANGE,
    PAPER_SIDES,
    max_detectable_speed,
    speed_grid,
    view_width,
)
from vinescout.sensing.tof import ToFSpec


def test_hand_computed_point():
    # 15 Hz * (2 * 0.5 m * tan(31.5 deg) + 0.2 m)
    assert max_detectable_speed(0.5, 0.2) == pytest.approx(15 * (math.tan(math.radians(31.5)) + 0.2))
    assert max_detectable_speed(0.5, 0.2) == pytest.approx(12.192, abs=1e-3)
    # straight across the 45 deg axis: 15 * (2 * 0.5 * tan(22.5 deg) + 0.2) = 9.213
    assert max_detectable_speed(0.5, 0.2, crossing="axis") == pytest.approx(9.2132, abs=1e-4)
    assert max_detectable_speed(0.5, 0.2, n_frames=2) == pytest.approx(12.192 / 2, abs=1e-3)
    assert view_width(1.0, crossing="axis") == pytest.approx(2 * math.tan(math.radians(22.5)))


def test_monotonic_in_distance_and_size():
    d = np.linspace(0.05, 0.65, 13)
    o = np.linspace(0.01, 0.6, 12)
    v = speed_grid(d, o)
    assert v.shape == (12, 13)
    assert np.all(np.diff(v, axis=1) > 0)  # farther: wider view
    assert np.all(np.diff(v, axis=0) > 0)  # bigger: longer overlap


def test_broadcasting_and_validation():
    v = max_detectable_speed(np.array([0.2, 0.4, 0.6])[:, None], np.array([0.1, 0.3]))
    assert v.shape == (3, 2)
    # v = f (2 d tan(63 deg / 2) + O): 15 * (0.6 tan 31.5 deg + 0.1), element by element
    assert float(max_detectable_speed(0.3, 0.1)) == pytest.approx(15 * (0.6 * np.tan(np.radians(31.5)) + 0.1), rel=1e-3)
    for (i, j), x in np.ndenumerate(v):
        assert x == pytest.approx(float(max_detectable_speed([0.2, 0.4, 0.6][i], [0.1, 0.3][j])))
    with pytest.raises(ValueError, match="finite"):
        max_detectable_speed(np.nan, 0.1)
    with pytest.raises(ValueError):
        max_detectable_speed(-0.1, 0.1)
    with pytest.raises(ValueError):
        max_detectable_speed(0.1, 0.1, crossing="sideways")
    # slower sensor, slower objects
    assert max_detectable_speed(0.5, 0.2, ToFSpec(rate_hz=7.5)) == pytest.approx(12.192 / 2, abs=1e-3)


def test_paper_range_reproduced():
    v = speed_grid(PAPER_DISTANCES, PAPER_SIDES)
    assert PAPER_DISTANCES.max() == pytest.approx(0.65)
    lo, hi = PAPER_RANGE
    assert v.min() == pytest.approx(lo, abs=0.1)
    assert v.max() == pytest.approx(hi, abs=0.1)


def test_heatmap_png(tmp_path):
    from vinescout.viz.speed import save_speed_heatmap

    out = save_speed_heatmap(tmp_path / "speed.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    assert not list(tmp_path.glob(".*.tmp"))
