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


# -- a folder of one's own photos -------------------------------------------------------


def _solid(path, rgb, size=(200, 150)):
    from PIL import Image

    Image.new("RGB", size, rgb).save(path)
    return path


def test_folder_photos_are_the_backgrounds_and_are_recorded(tmp_path):
    """With a folder, every photo background is cut from its photos (here one red and one
    blue picture: each negative is all red or all blue, and both occur), and the data set
    names each photo with its sha256."""
    import json

    from vinescout.detection.synth import generate
    from vinescout.provenance import file_sha256

    d = tmp_path / "photos"
    (d / "sub").mkdir(parents=True)
    red = _solid(d / "red.png", (220, 20, 20))
    blue = _solid(d / "sub" / "blue.jpg", (20, 20, 220))
    (d / "notes.txt").write_text("not a photo")
    entries = photos.folder_photos(str(d))
    assert entries == ((photos.FOLDER, str(red)), (photos.FOLDER, str(blue)))
    cfg = SynthConfig(photo_prob=1.0, photo_empty_prob=1.0, photo_dir=str(d), blur_prob=0.0)
    seen = set()
    for i in range(12):
        img, objs = make_image(np.random.default_rng([9, i]), cfg)
        a = np.asarray(img, float).reshape(-1, 3).mean(0)
        assert objs == []
        seen.add("red" if a[0] > 2 * a[2] else "blue" if a[2] > 2 * a[0] else "other")
    assert seen == {"red", "blue"}
    coco = json.loads(generate(2, 0, tmp_path / "out", cfg).read_text())
    assert coco["info"]["config"]["photo_dir"] == str(d)
    assert coco["info"]["photos"] == [{"photo": str(red), "sha256": file_sha256(red)},
                                      {"photo": str(blue), "sha256": file_sha256(blue)}]


def test_a_large_folder_photo_is_shrunk_when_loaded(tmp_path):
    p = _solid(tmp_path / "big.png", (10, 200, 10), size=(4000, 1000))
    arr = photos.load_photo(photos.FOLDER, str(p))
    assert arr.shape == (400, photos.PHOTO_LONG_SIDE, 3)


def test_bad_photo_folders_are_refused_naming_the_reason(tmp_path):
    import shutil

    with pytest.raises(OptionError, match="not found"):
        photos.folder_photos(str(tmp_path / "nope"))
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "a.txt").write_text("x")
    with pytest.raises(OptionError, match="no photo in it"):
        photos.folder_photos(str(empty))
    bad = tmp_path / "bad"
    bad.mkdir()
    _solid(bad / "ok.png", (1, 2, 3))
    (bad / "broken.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
    with pytest.raises(OptionError, match="broken.jpg.*not a readable image"):
        photos.folder_photos(str(bad))
    tiny = tmp_path / "tiny"
    tiny.mkdir()
    _solid(tiny / "t.png", (1, 2, 3), size=(40, 10))
    with pytest.raises(OptionError, match="t.png is 40x10 pixels"):
        photos.folder_photos(str(tiny))
    leak = tmp_path / "leak"
    leak.mkdir()
    shutil.copyfile(photos.photo_path(*HELD_OUT_PHOTOS[0]), leak / "renamed.jpg")
    with pytest.raises(OptionError, match="renamed.jpg is one of the held-out photos"):
        photos.folder_photos(str(leak))
    with pytest.raises(OptionError, match="photo_prob is 0"):
        SynthConfig(photo_dir=str(bad))


def test_synth_cli_takes_a_photo_folder(tmp_path):
    import json

    from typer.testing import CliRunner

    from vinescout.cli import app

    d = tmp_path / "p"
    d.mkdir()
    _solid(d / "g.png", (30, 160, 40))
    ok = CliRunner().invoke(app, ["detect", "synth", "--n", "2", "--out", str(tmp_path / "o"), "--photo-dir", str(d),
                                  "--photo-backgrounds", "1", "--empty", "0.5"])
    assert ok.exit_code == 0, ok.output
    cfg = json.loads((tmp_path / "o" / "annotations.json").read_text())["info"]["config"]
    assert cfg["photo_dir"] == str(d) and cfg["empty_prob"] == 0.5 and cfg["photo_prob"] == 1.0
    bad = CliRunner().invoke(app, ["detect", "synth", "--n", "2", "--out", str(tmp_path / "o2"),
                                   "--photo-dir", str(tmp_path / "missing"), "--photo-backgrounds", "0.5"])
    assert bad.exit_code == 2 and "photo folder" in bad.output and "not found" in bad.output
    assert not (tmp_path / "o2" / "annotations.json").exists()


def test_collect_photos_script_picks_one_image_per_wallpaper_and_refuses_before_copying(tmp_path):
    """scripts/collect_photos.py: the largest size of a Plasma wallpaper, no dark variant or
    preview, plain backgrounds as they are; a bad --out or --debian-root copies nothing."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("collect_photos",
                                                  Path(__file__).parents[2] / "scripts" / "collect_photos.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    root = tmp_path / "root"
    imgs = root / "usr/share/wallpapers/Kite/contents/images"
    imgs.mkdir(parents=True)
    _solid(imgs / "800x600.png", (1, 2, 3), size=(80, 60))
    big = _solid(imgs / "1600x1200.png", (1, 2, 3), size=(400, 300))
    dark = root / "usr/share/wallpapers/Kite/contents/images_dark"
    dark.mkdir()
    _solid(dark / "1600x1200.png", (0, 0, 0))
    _solid(root / "usr/share/wallpapers/Kite/contents/screenshot.png", (1, 2, 3))
    (root / "usr/share/backgrounds").mkdir(parents=True)
    plain = _solid(root / "usr/share/backgrounds" / "dune.jpg", (200, 180, 120))
    assert mod.debian_wallpapers(root) == sorted([big, plain])
    out = tmp_path / "out"
    assert mod.main(["--out", str(out), "--debian-root", str(root)]) == 0
    assert len(list(out.iterdir())) == len(TRAIN_PHOTOS) + 2
    assert mod.main(["--out", str(tmp_path / "none"), "--debian-root", str(tmp_path / "missing")]) == 2
    assert not (tmp_path / "none").exists()
    (tmp_path / "file").write_text("x")
    assert mod.main(["--out", str(tmp_path / "file")]) == 2
