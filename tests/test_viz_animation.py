"""Episode GIFs: frame count and size, motion between frames, the frame cap, atomic writes."""

from __future__ import annotations

import math
import os
import warnings

import numpy as np
import pytest
from PIL import Image, ImageSequence

from tests.sim.conftest import aisle_world, straight_plan
from vinescout.sim import EpisodeConfig, run_episode
from vinescout.viz import animation
from vinescout.viz.animation import (FIGSIZE_WITH_MAP, FIGSIZE_WORLD_ONLY, FrameCapWarning, plan_frames,
                                     save_episode_gif)

DPI = 40  # small frames keep the tests quick


@pytest.fixture(scope="module")
def episode():
    """W routes around one barrel in the aisle (about 12.6 s), maps every 0.2 s."""
    world = aisle_world(barrels=((5.0, 1.85),))
    plan = straight_plan(0.5, 12.5, 1.4, spacing=3.0)
    result = run_episode(world, plan, "W", seed=0, config=EpisodeConfig(record_maps_every_s=0.2))
    assert result.maps and result.replans >= 1
    return world, plan, result


def _frames(path) -> list[np.ndarray]:
    with Image.open(path) as im:
        return [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]


def _expected_frames(result, step: float) -> int:
    """One frame every ``step`` s strictly before the end, plus the last sample."""
    return math.ceil(result.flight_time_s / step - 1e-9) + 1


def _fov_centroid_x(frame: np.ndarray) -> float:
    """Mean column of the yellow field-of-view wedge inside the world panel."""
    h, w, _ = frame.shape
    panel = frame[int(0.10 * h): int(0.78 * h), : w // 2].astype(int)
    r, g, b = panel[..., 0], panel[..., 1], panel[..., 2]
    yellow = (r > 200) & (g > 190) & (b < 215) & (r - b > 40)
    assert yellow.sum() > 20, "no field-of-view wedge found"
    return float(np.nonzero(yellow)[1].mean())


def test_gif_has_the_expected_frames_of_the_expected_size(episode, tmp_path):
    world, plan, result = episode
    target = tmp_path / "episode.gif"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no frame cap hit, nothing else to warn about
        out = save_episode_gif(target, world, result, plan, fps=10, speedup=4, dpi=DPI)
    assert out == target and os.listdir(tmp_path) == ["episode.gif"]
    frames = _frames(target)
    assert len(frames) == _expected_frames(result, 0.4)
    size = (round(FIGSIZE_WITH_MAP[1] * DPI), round(FIGSIZE_WITH_MAP[0] * DPI), 3)
    assert all(f.shape == size for f in frames)
    with Image.open(target) as im:
        assert im.info["duration"] == 100 and im.info["loop"] == 0


def test_frames_follow_the_flight(episode, tmp_path):
    world, plan, result = episode
    target = save_episode_gif(tmp_path / "e.gif", world, result, plan, fps=10, speedup=4, dpi=DPI)
    frames = _frames(target)
    # the drone flies east along the aisle: its field of view moves right in the world panel
    xs = [_fov_centroid_x(frames[k]) for k in (1, len(frames) // 2, len(frames) - 2)]
    assert xs[0] + 20 < xs[1] < xs[2] - 20, xs
    # the local-map image (below both titles) shows newer maps as time goes on
    h, w, _ = frames[0].shape
    a, b = (frames[k][int(0.12 * h):, w // 2:].astype(int) for k in (5, 20))
    assert (abs(a - b).max(axis=-1) > 40).sum() > 50  # more than palette rounding: cells changed class


def test_without_maps_only_the_world_panel_is_drawn(episode, tmp_path):
    world, plan, _ = episode
    result = run_episode(world, plan, "W", seed=0)
    assert result.maps == ()
    frames = _frames(save_episode_gif(tmp_path / "e.gif", world, result, None, fps=10, speedup=8, dpi=DPI))
    assert len(frames) == _expected_frames(result, 0.8)
    assert frames[0].shape == (round(FIGSIZE_WORLD_ONLY[1] * DPI), round(FIGSIZE_WORLD_ONLY[0] * DPI), 3)


def test_a_small_window_follows_the_drone(episode, tmp_path):
    world, plan, result = episode  # 16 m long: a 3 m window must move with the drone
    frames = _frames(save_episode_gif(tmp_path / "e.gif", world, result, plan, speedup=8, dpi=DPI, window_m=3.0))
    xs = [_fov_centroid_x(frames[k]) for k in (3, len(frames) // 2)]
    assert abs(xs[0] - xs[1]) < 10, xs  # the view moves, the drone stays near the centre


def test_the_frame_cap_subsamples_and_says_so(episode, tmp_path):
    world, plan, result = episode
    requested = _expected_frames(result, 0.1)
    with pytest.warns(FrameCapWarning, match=rf"{requested} frames .* kept 7 evenly spaced, dropped {requested - 7}"):
        target = save_episode_gif(tmp_path / "e.gif", world, result, plan, fps=10, speedup=1, max_frames=7, dpi=DPI)
    assert len(_frames(target)) == 7
    fp = plan_frames(result.trajectory[:, 0], 10, 1, 7)
    assert fp.requested == requested and fp.dropped == requested - 7
    assert fp.indices[0] == 0 and fp.indices[-1] == len(result.trajectory) - 1  # start and end kept


def test_rates_that_would_repeat_samples_are_refused(episode, tmp_path):
    world, plan, result = episode
    with pytest.raises(ValueError, match="exceed the trajectory"):
        save_episode_gif(tmp_path / "e.gif", world, result, plan, fps=50, speedup=0.5)
    with pytest.raises(ValueError, match="max_frames"):
        save_episode_gif(tmp_path / "e.gif", world, result, plan, max_frames=1)
    assert os.listdir(tmp_path) == []


def test_a_failing_write_leaves_no_partial_file(episode, tmp_path, monkeypatch):
    world, plan, result = episode
    target = tmp_path / "e.gif"
    written = []

    def half_then_fail(path, frames, duration_ms):
        path.write_bytes(b"GIF89a" + bytes(1000))  # a truncated file, then the disk fills up
        written.append(path)
        raise OSError("No space left on device")

    monkeypatch.setattr(animation, "_write_gif", half_then_fail)
    with pytest.raises(OSError, match="No space"):
        save_episode_gif(target, world, result, plan, dpi=DPI)
    assert written and written[0].parent == tmp_path and written[0] != target
    assert os.listdir(tmp_path) == []


def test_a_failure_midway_through_the_frames_keeps_the_old_file(episode, tmp_path, monkeypatch):
    world, plan, result = episode
    target = tmp_path / "e.gif"
    target.write_bytes(b"old")
    real_frame = animation._Animation.frame
    calls = []

    def fails_on_the_fifth(self, i, *, last):
        calls.append(i)
        if len(calls) == 5:
            raise RuntimeError("renderer failed")
        return real_frame(self, i, last=last)

    monkeypatch.setattr(animation._Animation, "frame", fails_on_the_fifth)
    with pytest.raises(RuntimeError, match="renderer failed"):
        save_episode_gif(target, world, result, plan, dpi=DPI)
    assert len(calls) == 5
    assert os.listdir(tmp_path) == ["e.gif"] and target.read_bytes() == b"old"


def test_barrels_and_posts_are_drawn_as_one_collection_each(episode):
    from matplotlib.collections import EllipseCollection, PatchCollection
    from matplotlib.figure import Figure

    world, plan, _ = episode
    ax = Figure().add_subplot()
    animation._draw_static_world(ax, world, plan)
    ellipses = [c for c in ax.collections if isinstance(c, EllipseCollection)]
    assert world.barrels
    assert [len(c.get_offsets()) for c in ellipses] == [n for n in (len(world.posts), len(world.barrels)) if n]
    assert not [c for c in ax.collections if isinstance(c, PatchCollection)]  # not one patch per barrel


def test_a_frame_plan_compares_by_identity_not_by_its_array():
    a = plan_frames(np.arange(0.0, 10.0, 0.1), 10, 4.0, 100)
    assert a == a and a != plan_frames(np.arange(0.0, 10.0, 0.1), 10, 4.0, 100)  # no ambiguous array truth value
