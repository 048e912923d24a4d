import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vinescout.detection.datasets import (
    DatasetError,
    DatasetWarning,
    Sample,
    read_coco,
    read_dataset,
    read_voc,
    read_yolo,
    split,
)

CLASSES = ("popillia_japonica", "cetonia_aurata", "phyllopertha_horticola")
OBJECTS = {  # image name -> [(x1, y1, x2, y2, class index)]
    "a": [(10, 20, 110, 90, 0), (200, 100, 300, 230, 2)],
    "b": [(0, 0, 320, 240, 1)],
    "c": [],
}


def _images(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name in OBJECTS:
        Image.new("RGB", (320, 240), (90, 140, 60)).save(folder / f"{name}.jpg")


def _write_coco(root: Path, extra_anns=(), extra_images=()) -> Path:
    _images(root / "images")
    images = [{"id": i + 1, "file_name": f"images/{n}.jpg", "width": 320, "height": 240} for i, n in enumerate(OBJECTS)]
    images += list(extra_images)
    anns = []
    for i, objs in enumerate(OBJECTS.values()):
        for x1, y1, x2, y2, c in objs:
            anns.append({"id": len(anns) + 1, "image_id": i + 1, "category_id": c + 1, "bbox": [x1, y1, x2 - x1, y2 - y1]})
    anns += list(extra_anns)
    cats = [{"id": k + 1, "name": n} for k, n in enumerate(CLASSES)]
    p = root / "annotations.json"
    p.write_text(json.dumps({"images": images, "annotations": anns, "categories": cats}, indent=2))
    return p


def _write_yolo(root: Path) -> Path:
    _images(root / "images")
    (root / "labels").mkdir(parents=True)
    for n, objs in OBJECTS.items():
        lines = [f"{c} {(x1 + x2) / 640} {(y1 + y2) / 480} {(x2 - x1) / 320} {(y2 - y1) / 240}" for x1, y1, x2, y2, c in objs]
        (root / "labels" / f"{n}.txt").write_text("\n".join(lines) + "\n")
    return root


def _write_voc(root: Path) -> Path:
    _images(root / "JPEGImages")
    (root / "Annotations").mkdir(parents=True)
    for n, objs in OBJECTS.items():
        objx = "".join(f"  <object>\n    <name>{CLASSES[c]}</name>\n    <bndbox><xmin>{x1}</xmin><ymin>{y1}</ymin>"
                       f"<xmax>{x2}</xmax><ymax>{y2}</ymax></bndbox>\n  </object>\n" for x1, y1, x2, y2, c in objs)
        (root / "Annotations" / f"{n}.xml").write_text(
            f"<annotation>\n  <filename>{n}.jpg</filename>\n  <size><width>320</width><height>240</height><depth>3</depth></size>\n{objx}</annotation>\n")
    return root


def _key(samples):
    return {s.image.stem: (s.width, s.height, np.round(s.boxes, 3).tolist(), s.labels.tolist()) for s in samples}


def test_three_formats_give_the_same_records(tmp_path):
    coco = read_coco(_write_coco(tmp_path / "coco"))
    yolo = read_yolo(_write_yolo(tmp_path / "yolo"))
    voc = read_voc(_write_voc(tmp_path / "voc"))
    assert not coco.issues and not yolo.issues and not voc.issues
    assert _key(coco.samples) == _key(yolo.samples) == _key(voc.samples)
    assert _key(coco.samples)["a"] == (320, 240, [[10, 20, 110, 90], [200, 100, 300, 230]], [0, 2])
    for d in ("coco", "yolo", "voc"):
        assert _key(read_dataset(tmp_path / d).samples) == _key(coco.samples)


def test_coco_validation_reports_file_and_line(tmp_path):
    (tmp_path / "images").mkdir()
    (tmp_path / "images" / "broken.jpg").write_bytes(b"this is not a jpeg")
    bad = [
        {"id": 100, "image_id": 1, "category_id": 1, "bbox": [300, 200, 50, 50]},  # out of image
        {"id": 101, "image_id": 1, "category_id": 1, "bbox": [10, 10, 0, 20]},  # zero area
        {"id": 102, "image_id": 1, "category_id": 9, "bbox": [10, 10, 20, 20]},  # unknown class
        {"id": 103, "image_id": 1, "category_id": 1, "bbox": [50, 10, -20, 20]},  # negative width
    ]
    extra_images = [{"id": 10, "file_name": "images/missing.jpg", "width": 320, "height": 240},
                    {"id": 11, "file_name": "images/broken.jpg", "width": 320, "height": 240}]
    p = _write_coco(tmp_path, bad, extra_images)
    with pytest.warns(DatasetWarning, match="skipped 4 annotation") as rec:
        ds = read_coco(p, skip_invalid=True)
    assert "1 missing_image" in str(rec[0].message) and "1 negative_size" in str(rec[0].message)
    kinds = {i.kind for i in ds.issues}
    assert kinds == {"out_of_image", "zero_area", "unknown_class", "negative_size", "missing_image", "unreadable_image"}
    lines = p.read_text().splitlines()
    for issue in ds.issues:
        assert issue.file == p and issue.line >= 1
        assert lines[issue.line - 1].strip() == "{"  # points at the opening of the offending entry
        assert str(p) in str(issue)
    out = next(i for i in ds.issues if i.kind == "out_of_image")
    assert '"id": 100' in "\n".join(lines[out.line - 1:out.line + 3]) and "annotation id 100" in out.message
    assert len(ds.samples) == 3 and len(ds.samples[0].boxes) == 2  # skipped, the rest kept
    with pytest.raises(DatasetError) as exc:
        read_coco(p)  # the default refuses
    assert len(exc.value.issues) == 6 and any("missing.jpg" in str(i) for i in exc.value.issues)
    msg = str(exc.value)
    assert "\n" not in msg and "--skip-invalid" in msg and "6 invalid" in msg
    first = min(exc.value.issues, key=lambda i: i.line)
    assert f"first: {first}" in msg and "missing.jpg" in str(first)  # the first in file order is named


def test_coco_line_numbers_ignore_nested_keys_of_the_same_name(tmp_path):
    _images(tmp_path / "images")
    doc = {"info": {"annotations": [{"decoy": 1}]},  # same key and length as the real list, nested
           "images": [{"id": 1, "file_name": "images/a.jpg", "width": 320, "height": 240}],
           "annotations": [{"id": 5, "image_id": 1, "category_id": 1, "bbox": [10, 10, -5, 5]}],
           "categories": [{"id": 1, "name": CLASSES[0]}]}
    p = tmp_path / "annotations.json"
    p.write_text(json.dumps(doc, indent=2))
    with pytest.raises(DatasetError) as exc:
        read_coco(p)
    (issue,) = exc.value.issues
    assert p.read_text().splitlines()[issue.line - 1].strip() == "{" and '"id": 5' in p.read_text().splitlines()[issue.line]


def test_yolo_and_voc_validation_lines(tmp_path):
    root = _write_yolo(tmp_path / "y")
    (root / "labels" / "a.txt").write_text("0 0.5 0.5 0.2 0.2\n7 0.5 0.5 0.2 0.2\n0 0.95 0.5 0.3 0.2\nnonsense\n"
                                           "0 0.5 0.5 -0.1 0.2\n0 160 120 32 24\nx 0.5 0.5 0.2 0.2\n")
    with pytest.raises(DatasetError, match=r"a\.txt:2: unknown_class: class id 7 is outside 0\.\.2"):
        read_yolo(root)
    with pytest.warns(DatasetWarning):
        ds = read_yolo(root, skip_invalid=True)
    got = sorted((i.line, i.kind) for i in ds.issues)
    assert got == [(2, "unknown_class"), (3, "out_of_image"), (4, "bad_format"), (5, "negative_size"),
                   (6, "bad_format"), (7, "bad_format")]
    assert all(i.file.name == "a.txt" for i in ds.issues)
    assert "fractions of the image size" in next(i.message for i in ds.issues if i.line == 6)
    assert "not a whole number" in next(i.message for i in ds.issues if i.line == 7)
    voc = _write_voc(tmp_path / "v")
    xml = voc / "Annotations" / "a.xml"
    xml.write_text(xml.read_text().replace("<name>popillia_japonica</name>", "<name>ladybird</name>"))
    with pytest.warns(DatasetWarning):
        ds = read_voc(voc, skip_invalid=True)
    (issue,) = ds.issues
    assert issue.kind == "unknown_class" and issue.line == 4 and issue.file == xml and "ladybird" in issue.message


def test_yolo_class_ids_follow_classes_txt_by_name(tmp_path):
    """classes.txt in another order than the model's classes: ids are mapped by name, not by position."""
    root = _write_yolo(tmp_path / "y")
    order = [CLASSES[2], CLASSES[0], CLASSES[1]]
    (root / "classes.txt").write_text("\n".join(order) + "\n")
    (root / "labels" / "a.txt").write_text("1 0.5 0.5 0.2 0.2\n0 0.5 0.5 0.4 0.4\n")
    ds = read_yolo(root, classes=CLASSES)
    a = next(s for s in ds.samples if s.image.stem == "a")
    assert a.labels.tolist() == [0, 2]
    assert ds.classes == CLASSES


def test_missing_images_are_refused_or_counted(tmp_path):
    p = _write_coco(tmp_path, extra_images=[{"id": 10 + k, "file_name": f"images/gone_{k}.jpg"} for k in range(38)])
    with pytest.raises(DatasetError, match="38 missing_image"):
        read_coco(p)
    with pytest.warns(DatasetWarning, match=r"skipped 0 annotation\(s\) and 38 image\(s\)"):
        ds = read_coco(p, skip_invalid=True)
    assert len(ds.samples) == 3 and len(ds.issues) == 38


def test_exif_orientation_is_applied_to_sizes_and_pixels(tmp_path):
    """A portrait phone photo stored as landscape pixels + orientation 6: the reader reports the
    upright size, and the runtime's pixels are upright, so a box drawn on the upright photo fits."""
    from vinescout.detection.images import image_size, load_image

    arr = np.zeros((240, 320, 3), np.uint8)
    arr[:40, :60] = 255  # white block top-left of the stored pixels
    im = Image.fromarray(arr)
    exif = im.getexif()
    exif[0x0112] = 6  # rotate 90 degrees clockwise to display
    (tmp_path / "images").mkdir()
    im.save(tmp_path / "images" / "phone.jpg", exif=exif.tobytes(), quality=95)
    assert image_size(tmp_path / "images" / "phone.jpg") == (240, 320)
    up = load_image(tmp_path / "images" / "phone.jpg")
    assert up.shape == (320, 240, 3)
    assert up[5:55, 205:235].mean() > 250 and up[:, :180].mean() < 5  # the block is now top-right, 40 x 60
    ann = {"images": [{"id": 1, "file_name": "images/phone.jpg", "width": 240, "height": 320}],
           "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [200, 0, 40, 60]}],
           "categories": [{"id": 1, "name": CLASSES[0]}]}
    (tmp_path / "annotations.json").write_text(json.dumps(ann))
    (s,) = read_coco(tmp_path / "annotations.json").samples
    assert (s.width, s.height) == (240, 320) and s.boxes.tolist() == [[200, 0, 240, 60]]
    ann["images"][0].update(width=320, height=240)  # the stored (sideways) size
    (tmp_path / "annotations.json").write_text(json.dumps(ann))
    with pytest.raises(DatasetError, match="EXIF orientation"):
        read_coco(tmp_path / "annotations.json")


def test_empty_dataset_is_an_error(tmp_path):
    p = tmp_path / "annotations.json"
    p.write_text(json.dumps({"images": [], "annotations": [], "categories": []}))
    with pytest.raises(DatasetError, match="empty dataset: 'images' lists no image"):
        read_coco(p)
    with pytest.raises(DatasetError, match="not found"):
        read_coco(tmp_path / "nothing.json")


def test_select_split_refuses_unknown_names():
    from vinescout.detection.datasets import select_split
    from vinescout.detection.errors import OptionError

    samples = [Sample(Path(f"img_{i}.jpg"), 320, 240, np.zeros((0, 4), np.float32), np.zeros(0, np.int64)) for i in range(50)]
    train, test = select_split(samples, "train"), select_split(samples, "test")
    assert sorted(s.image.name for s in train + test) == sorted(s.image.name for s in samples) and train and test
    assert select_split(samples, "all") == samples
    with pytest.raises(OptionError, match="split must be one of all, train, test, got 'bogus'"):
        select_split(samples, "bogus")


def test_split_is_deterministic_and_order_free():
    samples = [Sample(Path(f"img_{i}.jpg"), 320, 240, np.zeros((0, 4), np.float32), np.zeros(0, np.int64)) for i in range(500)]
    tr1, te1 = split(samples)
    tr2, te2 = split(list(reversed(samples)))
    assert {s.image for s in tr1} == {s.image for s in tr2} and {s.image for s in te1} == {s.image for s in te2}
    assert 0.75 < len(tr1) / 500 < 0.85
    assert not ({s.image for s in tr1} & {s.image for s in te1})
    tr3, _ = split(samples, seed=1)
    assert {s.image for s in tr3} != {s.image for s in tr1}
