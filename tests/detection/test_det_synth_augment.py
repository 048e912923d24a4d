import json

import numpy as np
import torch

from vinescout.detection.augment import DetectionDataset, train_transforms
from vinescout.detection.datasets import Sample, read_coco
from vinescout.detection.synth import SynthConfig, generate, make_image


def test_generator_is_deterministic_and_valid(tmp_path):
    a = generate(5, 9, tmp_path / "a")
    b = generate(5, 9, tmp_path / "b")
    ja, jb = json.loads(a.read_text()), json.loads(b.read_text())
    assert ja["annotations"] == jb["annotations"]
    img_a = np.asarray(__import__("PIL.Image", fromlist=["Image"]).open(tmp_path / "a" / ja["images"][0]["file_name"]))
    img_b = np.asarray(__import__("PIL.Image", fromlist=["Image"]).open(tmp_path / "b" / jb["images"][0]["file_name"]))
    assert np.array_equal(img_a, img_b)
    ds = read_coco(a)  # refuses any invalid annotation
    assert len(ds.samples) == 5


def test_box_sizes_span_the_papers_range():
    fracs, classes = [], set()
    for i in range(60):
        img, objs = make_image(np.random.default_rng([4, i]), SynthConfig())
        assert img.size == (320, 240)
        for box, c in objs:
            fracs.append((box[2] - box[0]) * (box[3] - box[1]) / (320 * 240))
            classes.add(c)
    assert classes == {0, 1, 2}
    assert min(fracs) < 0.03 and max(fracs) > 0.25 and max(fracs) <= 0.5


def test_augmentation_keeps_boxes_on_the_object(tmp_path):
    from PIL import Image

    arr = np.zeros((240, 320, 3), np.uint8)
    arr[40:100, 200:300] = 255  # a white object
    p = tmp_path / "obj.png"
    Image.fromarray(arr).save(p)
    s = Sample(p, 320, 240, np.array([[200, 40, 300, 100]], np.float32), np.array([1]))
    ds = DetectionDataset([s], train_transforms())
    for seed in range(12):
        torch.manual_seed(seed)
        img, tgt = ds[0]
        assert img.shape == (3, 240, 320)
        (b,) = tgt["boxes"].round().int().tolist()
        lum = img.mean(0)
        inside = lum[b[1] + 2:b[3] - 2, b[0] + 2:b[2] - 2].mean()
        mask = torch.ones_like(lum, dtype=torch.bool)
        mask[max(0, b[1] - 2):b[3] + 2, max(0, b[0] - 2):b[2] + 2] = False
        assert inside > lum[mask].mean() + 0.2, seed
        assert tgt["labels"].tolist() == [2]  # torch label = class + 1
