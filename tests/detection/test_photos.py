"""Real-photo backgrounds and the false-alarm count: the training and held-out photo sets
never share a file, photo crops are seeded, ``photo_prob=0`` leaves the generator's stream
alone, and false alarms are exactly the detections above each threshold."""

from __future__ import annotations

import numpy as np
import pytest

from vinescout.detection import photos
from vinescout.detection.errors import OptionError
from vinescout.detection.photos import HELD_OUT_PHOTOS, TRAIN_PHOTOS, held_out_frames, photo_background
from vinescout.detection.synth import SynthConfig, make_image


def test_held_out_photos_are_never_training_photos():
    assert not set(HELD_OUT_PHOTOS) & set(TRAIN_PHOTOS)
    assert {pkg for pkg, _ in HELD_OUT_PHOTOS}.isdisjoint({pkg for pkg, _ in TRAIN_PHOTOS})
    names = lambda s: {rel.rsplit("/", 1)[-1] for _, rel in s}  # noqa: E731
    assert not names(HELD_OUT_PHOTOS) & names(TRAIN_PHOTOS)


def test_photo_background_is_seeded_and_sized():
    a = photo_background(np.random.default_rng(3), 320, 240)
    b = photo_background(np.random.default_rng(3), 320, 240)
    c = photo_background(np.random.default_rng(4), 320, 240)
    assert a.size == (320, 240) and a.mode == "RGB"
    assert np.array_equal(np.asarray(a), np.asarray(b))
    assert not np.array_equal(np.asarray(a), np.asarray(c))


def test_held_out_frames_tile_every_photo_at_every_scale():
    frames = held_out_frames(320, 240, scales=(1.0, 0.5))
    assert all(f.image.size == (320, 240) for f in frames)
    for pkg, rel in HELD_OUT_PHOTOS:
        name = rel.rsplit("/", 1)[-1]
        h, w = photos.load_photo(pkg, rel).shape[:2]
        for s in (1.0, 0.5):
            boxes = [f.box for f in frames if f.photo == name and f.scale == s]
            assert boxes, (name, s)
            # together the windows cover the part of the photo a window of this size can reach
            x1 = max(b[2] for b in boxes)
            y1 = max(b[3] for b in boxes)
            assert x1 == pytest.approx(w, abs=1) or y1 == pytest.approx(h, abs=1)
            assert all(0 <= b[0] < b[2] <= w and 0 <= b[1] < b[3] <= h for b in boxes)
    # a smaller scale means more, overlapping windows
    n = {s: sum(f.scale == s for f in frames) for s in (1.0, 0.5)}
    assert n[0.5] > n[1.0]


def test_a_missing_package_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(photos.importlib.util, "find_spec", lambda name: None)
    photos.load_photo.cache_clear()
    try:
        with pytest.raises(OptionError, match="scikit-image"):
            photos.photo_path("skimage", "data/astronaut.png")
    finally:
        photos.load_photo.cache_clear()


def test_photo_prob_zero_keeps_the_leaf_generator_stream():
    """The photo draw is only made when photos are asked for: every earlier image, and so
    every earlier data set and test set, is unchanged."""
    for i in range(3):
        img_a, obj_a = make_image(np.random.default_rng([5, i]), SynthConfig())
        img_b, obj_b = make_image(np.random.default_rng([5, i]), SynthConfig(photo_prob=0.0, photo_empty_prob=0.9))
        assert np.array_equal(np.asarray(img_a), np.asarray(img_b)) and obj_a == obj_b


def test_photo_negatives_hold_no_beetle_and_photo_positives_do():
    neg = SynthConfig(photo_prob=1.0, photo_empty_prob=1.0)
    pos = SynthConfig(photo_prob=1.0, photo_empty_prob=0.0)
    for i in range(4):
        img, objs = make_image(np.random.default_rng([1, i]), neg)
        assert objs == []
        img, objs = make_image(np.random.default_rng([1, i]), pos)
        assert objs
    with pytest.raises(OptionError, match="photo_prob"):
        SynthConfig(photo_prob=1.5)


def test_photo_backgrounds_are_photos_not_drawn_leaves():
    """Drawn leaves are green-dominated; a sample of photo backgrounds is not."""
    leaf = [np.asarray(make_image(np.random.default_rng([2, i]), SynthConfig(empty_prob=1.0))[0], float)
            for i in range(6)]
    photo = [np.asarray(make_image(np.random.default_rng([2, i]), SynthConfig(photo_prob=1.0, photo_empty_prob=1.0))[0],
                        float) for i in range(6)]
    green = lambda a: (a[..., 1] > a[..., 0]).mean()  # noqa: E731
    assert min(green(a) for a in leaf) > 0.9
    assert np.mean([green(a) for a in photo]) < 0.7


def test_false_alarms_are_the_detections_above_each_threshold(demo_detector):
    from vinescout.detection.evaluate import false_alarms

    frames = [f.image for f in held_out_frames(320, 240, scales=(0.6,))][:6]
    got = {fa.threshold: fa for fa in false_alarms(demo_detector, frames, (0.5, 0.05))}
    assert got[0.05].detections > got[0.5].detections  # the thresholds really filter
    for t in (0.05, 0.5):
        direct = [len(demo_detector.detect(f, score_thresh=t)) for f in frames]
        fa = got[t]
        assert fa.frames == len(frames)
        assert fa.detections == sum(direct)
        assert fa.frames_with_any == sum(d > 0 for d in direct)
        assert sum(fa.per_class.values()) == fa.detections
        assert fa.per_frame == pytest.approx(sum(direct) / len(frames))
    with pytest.raises(OptionError):
        false_alarms(demo_detector, frames, (1.5,))
    with pytest.raises(OptionError):
        false_alarms(demo_detector, [], (0.5,))
