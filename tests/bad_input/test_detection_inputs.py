"""Bad input to ``vinescout detect``, as a careless or hostile user gives it.

Each case builds a small malformed file or option value in ``tmp_path`` and gives the
exit code and the words its message must contain. A refused case ends with exactly one
``error: ...`` line (after any counted ``warning: ...`` lines) and no traceback; an
accepted one must not print pycocotools' ``-1`` as a result. The property tests below feed
the three dataset readers random malformed input: they return a dataset or raise the
project's error type, never anything else.
"""

from __future__ import annotations

import json
import struct
import tempfile
import warnings
import zlib
from pathlib import Path
from typing import Callable

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from PIL import Image
from typer.testing import CliRunner

from vinescout.cli import app
from vinescout.errors import VinescoutError

pytest.importorskip("onnxruntime")

CLASSES = ("popillia_japonica", "cetonia_aurata", "phyllopertha_horticola")
W, H = 64, 48
CASES: list = []


def case(exit_code: int, *words: str, env: dict[str, str] | None = None) -> Callable:
    """Register a builder ``tmp_path -> argv after 'detect'`` with its expected outcome."""

    def register(build: Callable[[Path], list[str]]) -> Callable:
        CASES.append(pytest.param(build, exit_code, words, env or {}, id=build.__name__.lstrip("_")))
        return build

    return register


# ---------------------------------------------------------------- builders


def _image(path: Path, size: tuple[int, int] = (W, H)) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.new("RGB", size, (90, 140, 60)).save(path)
    return path


def _ann(i: int, image_id: int = 1, bbox=(5, 5, 20, 15), category_id: int = 1) -> dict:
    return {"id": i, "image_id": image_id, "category_id": category_id, "bbox": list(bbox)}


def _coco(tmp: Path, anns=None, images=None, cats=None, on_disk: int | None = None, **top) -> Path:
    """A COCO folder: ``images`` entries (default two), ``on_disk`` of them written as files."""
    images = images if images is not None else [{"id": k + 1, "file_name": f"images/{k}.png", "width": W, "height": H}
                                                for k in range(2)]
    for im in images[:on_disk] if on_disk is not None else images:
        if isinstance(im, dict) and isinstance(im.get("file_name"), str):
            _image(tmp / "d" / im["file_name"])
    doc = {"images": images, "annotations": anns if anns is not None else [_ann(1), _ann(2, 2, category_id=2)],
           "categories": cats if cats is not None else [{"id": k + 1, "name": c} for k, c in enumerate(CLASSES)], **top}
    (tmp / "d").mkdir(exist_ok=True)
    (tmp / "d" / "annotations.json").write_text(json.dumps(doc, indent=2))
    return tmp / "d"


def _eval(data: Path, *extra: str) -> list[str]:
    return ["eval", "--model", "demo", "--data", str(data), *extra]


def _yolo(tmp: Path, labels: dict[str, str], images=("a", "b"), classes_txt: str | None = None) -> Path:
    root = tmp / "y"
    for stem in images:
        _image(root / "images" / f"{stem}.png")
    (root / "labels").mkdir(parents=True, exist_ok=True)
    for stem, text in labels.items():
        (root / "labels" / f"{stem}.txt").write_text(text)
    if classes_txt is not None:
        (root / "classes.txt").write_text(classes_txt)
    return root


VOC_OK = ("<annotation>\n  <filename>a.png</filename>\n  <size><width>64</width><height>48</height></size>\n"
          "  <object>\n    <name>popillia_japonica</name>\n"
          "    <bndbox><xmin>5</xmin><ymin>5</ymin><xmax>30</xmax><ymax>20</ymax></bndbox>\n  </object>\n</annotation>\n")


def _voc(tmp: Path, xml: str) -> Path:
    root = tmp / "v"
    _image(root / "JPEGImages" / "a.png")
    (root / "Annotations").mkdir(parents=True)
    (root / "Annotations" / "a.xml").write_text(xml)
    return root


def _png_header(path: Path, w: int, h: int) -> Path:
    """A PNG that declares w x h pixels in a few dozen bytes (nothing is ever decoded)."""

    def chunk(t: bytes, d: bytes) -> bytes:
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"")) + chunk(b"IEND", b""))
    return path


def _onnx(path: Path, input_wh: str = "[320, 240]", classes: str = json.dumps(CLASSES)) -> Path:
    """Our input/output names and metadata around two Identity nodes, claiming what it is told."""
    import onnx
    from onnx import TensorProto, helper

    x = helper.make_tensor_value_info("image", TensorProto.FLOAT, ["n", 3, "h", "w"])
    outs = [helper.make_tensor_value_info(n, TensorProto.FLOAT, None) for n in ("bbox_regression", "cls_logits")]
    nodes = [helper.make_node("Identity", ["image"], [o.name]) for o in outs]
    m = helper.make_model(helper.make_graph(nodes, "g", [x], outs))
    for k, v in {"format": "vinescout-ssdlite-raw/1", "classes": classes, "input_wh": input_wh, "precision": "fp32"}.items():
        p = m.metadata_props.add()
        p.key, p.value = k, v
    onnx.save(m, path)
    return path


# ---------------------------------------------------------------- COCO


@case(2, "annotations.json:", "unknown_class", "category_id 9", "--skip-invalid")
def _coco_class_id_out_of_range(tmp):
    return _eval(_coco(tmp, anns=[_ann(1), _ann(2, category_id=9)]))


@case(2, "negative_size", "annotation id 2", "negative width")
def _coco_negative_width(tmp):
    return _eval(_coco(tmp, anns=[_ann(1), _ann(2, bbox=(30, 5, -10, 10))]))


@case(2, "38 invalid", "38 missing_image (38 image(s) with 0 annotation(s))", "first:", "images/2.png")
def _coco_38_of_40_images_missing(tmp):
    ims = [{"id": k + 1, "file_name": f"images/{k}.png", "width": W, "height": H} for k in range(40)]
    return _eval(_coco(tmp, images=ims, on_disk=2))


@case(2, "annotations.json:3", "not valid JSON")
def _coco_not_json(tmp):
    (tmp / "annotations.json").write_text('{\n  "images": [\n    {"id": 1,,}\n  ]\n}\n')
    return _eval(tmp / "annotations.json")


ONE_LINE = ('{"images": [{"id": 1, "file_name": "images/0.png", "width": 64, "height": 48}], '
            '"annotations": [{"id": 1, "image_id": 1 "category_id": 1, "bbox": [5, 5, 20, 15]}], "categories": []}')
ONE_LINE_COLUMN = ONE_LINE.index('"category_id"') + 1  # where the comma is missing


@case(2, f"annotations.json:1:{ONE_LINE_COLUMN}: not valid JSON", f"column {ONE_LINE_COLUMN}",
      f"character {ONE_LINE_COLUMN} of {len(ONE_LINE)}", '"image_id": 1 >>>"category_id"')
def _coco_one_long_line_not_json(tmp):
    (tmp / "annotations.json").write_text(ONE_LINE)  # as many tools write COCO: no line breaks
    return _eval(tmp / "annotations.json")


@case(2, "annotations.json", "a COCO file is a JSON object", "got a JSON list")
def _coco_top_level_list(tmp):
    (tmp / "annotations.json").write_text("[1, 2, 3]")
    return _eval(tmp / "annotations.json")


@case(2, "COCO field 'categories' is missing", "expected a list")
def _coco_missing_categories(tmp):
    (tmp / "annotations.json").write_text(json.dumps({"images": [], "annotations": []}))
    return _eval(tmp / "annotations.json")


@case(2, "COCO field 'annotations' is missing", '"annotations": []')
def _coco_missing_annotations(tmp):
    (tmp / "annotations.json").write_text(json.dumps({"images": [], "categories": []}))
    return _eval(tmp / "annotations.json")


@case(2, "COCO field 'images' must be a list, got dict")
def _coco_images_not_a_list(tmp):
    (tmp / "annotations.json").write_text(json.dumps({"images": {}, "annotations": [], "categories": []}))
    return _eval(tmp / "annotations.json")


@case(2, "empty dataset", "'images' lists no image")
def _coco_no_images(tmp):
    return _eval(_coco(tmp, images=[], anns=[]))


@case(2, "bad_format", "'bbox' must be [x, y, width, height]", "annotation id 2")
def _coco_bbox_three_numbers(tmp):
    return _eval(_coco(tmp, anns=[_ann(1), _ann(2, bbox=(1, 2, 3))]))


@case(2, "bad_format", "'bbox' must be [x, y, width, height]")
def _coco_bbox_strings(tmp):
    return _eval(_coco(tmp, anns=[_ann(1), _ann(2, bbox=("1", "2", "3", "4"))]))


@case(2, "unknown_image", "image_id 77 is not the id of a valid entry")
def _coco_unknown_image_id(tmp):
    return _eval(_coco(tmp, anns=[_ann(1), _ann(2, image_id=77)]))


@case(2, "non_finite", "NaN or infinite")
def _coco_nan_coordinate(tmp):
    d = _coco(tmp)
    p = d / "annotations.json"
    p.write_text(p.read_text().replace('"bbox": [\n        5,', '"bbox": [\n        NaN,', 1))
    return _eval(d)


@case(2, "images[0] (id 1): 'width' must be a positive whole number of pixels", "got 'abc'")
def _coco_width_not_a_number(tmp):
    return _eval(_coco(tmp, images=[{"id": 1, "file_name": "images/0.png", "width": "abc", "height": H},
                                    {"id": 2, "file_name": "images/1.png", "width": W, "height": H}]))


@case(2, "annotations.json", "nested too deeply")
def _coco_deep_nesting(tmp):
    (tmp / "annotations.json").write_text("[" * 100_000 + "]" * 100_000)
    return _eval(tmp / "annotations.json")


@case(2, "not valid JSON", "4300")
def _coco_integer_of_5000_digits(tmp):
    (tmp / "annotations.json").write_text('{"images": [' + "1" * 5000 + "]}")
    return _eval(tmp / "annotations.json")


@case(2, "annotations.json", "not UTF-8 text")
def _coco_not_utf8(tmp):
    (tmp / "annotations.json").write_bytes(b'{"images": ["\xff\xfe"]}')
    return _eval(tmp / "annotations.json")


@case(2, "size_mismatch", "declared size 640x480 but 0.png is 64x48")
def _coco_declared_size_differs(tmp):
    return _eval(_coco(tmp, images=[{"id": 1, "file_name": "images/0.png", "width": 640, "height": 480},
                                    {"id": 2, "file_name": "images/1.png", "width": W, "height": H}]))


@case(2, "unreadable_image", "broken.png", "not a readable image")
def _coco_unreadable_image(tmp):
    d = _coco(tmp, images=[{"id": 1, "file_name": "images/0.png"}, {"id": 2, "file_name": "images/broken.png"}],
              on_disk=1)
    (d / "images" / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
    return _eval(d)


@case(2, "out_of_image", "outside the 64x48 image")
def _coco_box_outside_image(tmp):
    return _eval(_coco(tmp, anns=[_ann(1), _ann(2, bbox=(50, 40, 30, 30))]))


@case(2, "image_too_large", "more than the limit of 100,000,000 pixels", "VINESCOUT_MAX_IMAGE_PIXELS")
def _coco_image_of_30000_squared(tmp):
    d = _coco(tmp, images=[{"id": 1, "file_name": "images/0.png"}, {"id": 2, "file_name": "images/big.png"}], on_disk=1)
    _png_header(d / "images" / "big.png", 30000, 30000)
    return _eval(d)


@case(0, "warning:", "skipped 1 annotation(s) and 0 image(s)", "1 unknown_class", "mAP@0.5 =")
def _coco_skip_invalid_counts_and_goes_on(tmp):
    return _eval(_coco(tmp, anns=[_ann(1), _ann(2, 2, category_id=2), _ann(3, category_id=9)]), "--skip-invalid")


@case(2, "warning:", "skipped 2 annotation(s)", "no ground-truth box", "mAP@0.5 is undefined")
def _coco_skip_invalid_leaving_no_ground_truth(tmp):
    return _eval(_coco(tmp, anns=[_ann(1, category_id=9), _ann(2, 2, bbox=(5, 5, -3, 4))]), "--skip-invalid")


@case(0, "no ground truth for class cetonia_aurata", "no ground truth for class phyllopertha_horticola", "n/a")
def _coco_class_without_ground_truth(tmp):
    return _eval(_coco(tmp, anns=[_ann(1), _ann(2, 2)]))


@case(2, "categories[0]", "expected {'id': <int>, 'name': <text>}")
def _coco_bad_category_entry(tmp):
    return _eval(_coco(tmp, cats=[{"id": "one", "name": "popillia_japonica"}]))


@case(2, "unknown_class", "'ladybird' is not one of")
def _coco_category_name_not_a_class(tmp):
    return _eval(_coco(tmp, cats=[{"id": 1, "name": "ladybird"}, {"id": 2, "name": "cetonia_aurata"}]))


@case(2, "--split", "bogus", "all", "train", "test")
def _eval_unknown_split(tmp):
    return _eval(_coco(tmp), "--split", "bogus")


# ---------------------------------------------------------------- YOLO


@case(2, "a.txt:1: unknown_class: class id 7 is outside 0..2")
def _yolo_class_id_out_of_range(tmp):
    return _eval(_yolo(tmp, {"a": "7 0.5 0.5 0.2 0.2\n", "b": "0 0.5 0.5 0.2 0.2\n"}))


@case(2, "a.txt:2: bad_format", "class id 'abc' is not a whole number")
def _yolo_class_not_an_integer(tmp):
    return _eval(_yolo(tmp, {"a": "0 0.5 0.5 0.2 0.2\nabc 0.5 0.5 0.2 0.2\n"}))


@case(2, "a.txt:1", "expected 5 fields 'class cx cy w h', got 4")
def _yolo_four_fields(tmp):
    return _eval(_yolo(tmp, {"a": "0 0.5 0.5 0.2\n"}))


@case(2, "a.txt:1", "segmentation polygons are not read")
def _yolo_polygon_line(tmp):
    return _eval(_yolo(tmp, {"a": "0 0.1 0.1 0.5 0.1 0.5 0.5 0.1 0.5\n"}))


@case(2, "not fractions of the image size", "pixel values need converting")
def _yolo_pixel_coordinates(tmp):
    return _eval(_yolo(tmp, {"a": "0 32 24 10 10\n"}))


@case(2, "a.txt:1: negative_size")
def _yolo_negative_width(tmp):
    return _eval(_yolo(tmp, {"a": "0 0.5 0.5 -0.2 0.2\n"}))


@case(2, "a.txt:1: non_finite")
def _yolo_nan(tmp):
    return _eval(_yolo(tmp, {"a": "0 nan 0.5 0.2 0.2\n"}))


@case(2, "classes.txt", "lists no class names", "line k = class id k")
def _yolo_empty_classes_txt(tmp):
    return _eval(_yolo(tmp, {"a": "0 0.5 0.5 0.2 0.2\n"}, classes_txt="\n\n"))


@case(2, "labels", "holds no .txt label files", "point --data at the split's own folder")
def _yolo_nested_split_folders(tmp):
    root = _yolo(tmp, {})
    (root / "labels" / "train").mkdir()
    (root / "labels" / "train" / "a.txt").write_text("0 0.5 0.5 0.2 0.2\n")
    return _eval(root)


@case(2, "c.txt", "missing_image", "c.jpg")
def _yolo_label_without_image(tmp):
    return _eval(_yolo(tmp, {"a": "0 0.5 0.5 0.2 0.2\n", "c": "0 0.5 0.5 0.2 0.2\n"}))


@case(2, "a YOLO dataset needs an images/ folder")
def _yolo_without_images_folder(tmp):
    (tmp / "y" / "labels").mkdir(parents=True)
    (tmp / "y" / "labels" / "a.txt").write_text("0 0.5 0.5 0.2 0.2\n")
    return _eval(tmp / "y")


@case(2, "a.txt", "label file unreadable", "an empty label would mean 'no beetle'")
def _yolo_label_not_utf8(tmp):
    root = _yolo(tmp, {"b": "0 0.5 0.5 0.2 0.2\n"})
    (root / "labels" / "a.txt").write_bytes(b"0 0.5 0.5 \xff\xfe\n")
    return _eval(root)


# ---------------------------------------------------------------- Pascal VOC


@case(2, "a.xml:", "unreadable XML")
def _voc_malformed_xml(tmp):
    return _eval(_voc(tmp, VOC_OK.replace("</object>", "")))


@case(2, "a.xml:1", "<size><width> must be a positive whole number of pixels, got 'abc'")
def _voc_width_not_a_number(tmp):
    return _eval(_voc(tmp, VOC_OK.replace("<width>64</width>", "<width>abc</width>")))


@case(2, "a.xml:4", "object 1: <bndbox><xmin> must be a number of pixels, got 'x'")
def _voc_bndbox_not_a_number(tmp):
    return _eval(_voc(tmp, VOC_OK.replace("<xmin>5</xmin>", "<xmin>x</xmin>")))


@case(2, "a.xml:4", "<object> without a <name>")
def _voc_object_without_name(tmp):
    return _eval(_voc(tmp, VOC_OK.replace("<name>popillia_japonica</name>", "")))


@case(2, "a.xml:4: unknown_class", "'ladybird' is not one of")
def _voc_unknown_name(tmp):
    return _eval(_voc(tmp, VOC_OK.replace("popillia_japonica", "ladybird")))


@case(2, "a.xml", "DOCTYPE/ENTITY declarations are not accepted")
def _voc_entity_expansion(tmp):
    bomb = '<?xml version="1.0"?>\n<!DOCTYPE a [<!ENTITY x "xxxxxxxxxx"><!ENTITY y "&x;&x;&x;&x;&x;&x;">]>\n'
    return _eval(_voc(tmp, bomb + VOC_OK.replace("popillia_japonica", "&y;")))


@case(2, "a.xml:1", "root element is <html>, expected <annotation>")
def _voc_wrong_root(tmp):
    return _eval(_voc(tmp, "<html><body/></html>"))


@case(2, "Annotations", "empty dataset: no .xml annotation files")
def _voc_no_xml(tmp):
    (tmp / "v" / "Annotations").mkdir(parents=True)
    return _eval(tmp / "v")


# ---------------------------------------------------------------- dataset paths


@case(2, "dataset not found", "nowhere")
def _data_missing(tmp):
    return _eval(tmp / "nowhere")


@case(2, "notes.txt", "a dataset file must be a COCO .json")
def _data_is_a_text_file(tmp):
    (tmp / "notes.txt").write_text("hello")
    return _eval(tmp / "notes.txt")


@case(2, "no annotations.json (COCO), labels/ (YOLO) or Annotations/ (VOC) found")
def _data_empty_folder(tmp):
    (tmp / "empty").mkdir()
    return _eval(tmp / "empty")


# ---------------------------------------------------------------- options


def _train(tmp: Path, *extra: str) -> list[str]:
    return ["train", "--data", str(_coco(tmp)), "--out", str(tmp / "run"), "--no-progress", *extra]


@case(2, "--epochs", "greater than or equal to 1")
def _train_zero_epochs(tmp):
    return _train(tmp, "--epochs", "0")


@case(2, "--batch-size", "greater than or equal to 2")
def _train_zero_batch(tmp):
    return _train(tmp, "--batch-size", "0")


@case(2, "--batch-size", "greater than or equal to 2")
def _train_batch_of_one(tmp):
    return _train(tmp, "--batch-size", "1")


@case(2, "--lr", "must be a finite number above 0, got nan")
def _train_lr_nan(tmp):
    return _train(tmp, "--lr", "nan")


@case(2, "--lr", "must be a finite number above 0, got inf")
def _train_lr_inf(tmp):
    return _train(tmp, "--lr", "inf")


@case(2, "--lr", "must be a finite number above 0, got -0.1")
def _train_lr_negative(tmp):
    return _train(tmp, "--lr", "-0.1")


@case(2, "--recipe", "fast")
def _train_unknown_recipe(tmp):
    return _train(tmp, "--recipe", "fast")


@case(2, "device must be 'cpu', 'cuda' or 'cuda:N', got 'gpu0'")
def _train_bad_device(tmp):
    return _train(tmp, "--device", "gpu0")


@case(2, "annotations.json", "unknown_class", "--skip-invalid")
def _train_refuses_invalid_annotations(tmp):
    return ["train", "--data", str(_coco(tmp, anns=[_ann(1, category_id=9)])), "--out", str(tmp / "run"), "--no-progress"]


@case(2, "--score", "must be a finite number at least 0 and at most 1, got nan")
def _predict_score_nan(tmp):
    return ["predict", str(_image(tmp / "a.png")), "--out", str(tmp / "p"), "--score", "nan"]


@case(2, "--score", "got 1.5")
def _predict_score_above_one(tmp):
    return ["predict", str(_image(tmp / "a.png")), "--out", str(tmp / "p"), "--score", "1.5"]


@case(2, "--threads", "greater than or equal to 1")
def _eval_zero_threads(tmp):
    return _eval(_coco(tmp), "--threads", "0")


@case(2, "--width", "greater than or equal to 32")
def _synth_tiny_width(tmp):
    return ["synth", "--n", "1", "--width", "2", "--out", str(tmp / "s")]


@case(2, "--n", "greater than or equal to 1")
def _synth_zero_images(tmp):
    return ["synth", "--n", "0", "--out", str(tmp / "s")]


@case(2, "--seed", "greater than or equal to 0")
def _synth_negative_seed(tmp):
    return ["synth", "--n", "1", "--seed", "-3", "--out", str(tmp / "s")]


@case(2, "--width/--height", "input_wh 100000x100000 is outside the supported range")
def _info_huge_input(tmp):
    return ["info", "--width", "100000", "--height", "100000"]


@case(2, "--calib-n", "greater than or equal to 1")
def _export_zero_calibration_images(tmp):
    return ["export", "--model", str(tmp / "m.pt"), "--calib", str(tmp), "--out", str(tmp / "e"), "--calib-n", "0"]


# ---------------------------------------------------------------- images


@case(0, "model: ", "the shipped demo model: synthetic-data weights, not for real fields", ": nothing")
def _predict_sixteen_bit_png(tmp):
    import numpy as np

    Image.fromarray(np.full((H, W), 40000, np.uint16)).save(tmp / "gray16.png")
    return ["predict", str(tmp / "gray16.png"), "--out", str(tmp / "p")]


@case(2, "big.png: image is 900,000,000 pixels, more than the limit of 100,000,000 pixels",
      "VINESCOUT_MAX_IMAGE_PIXELS")
def _predict_image_of_30000_squared(tmp):
    return ["predict", str(_png_header(tmp / "big.png", 30000, 30000)), "--out", str(tmp / "p")]


@case(2, "more than the limit of 1,000 pixels", env={"VINESCOUT_MAX_IMAGE_PIXELS": "1000"})
def _predict_past_a_lowered_limit(tmp):
    return ["predict", str(_image(tmp / "a.png")), "--out", str(tmp / "p")]


@case(2, "VINESCOUT_MAX_IMAGE_PIXELS='lots'", "expected a positive whole number", env={"VINESCOUT_MAX_IMAGE_PIXELS": "lots"})
def _predict_bad_pixel_limit(tmp):
    return ["predict", str(_image(tmp / "a.png")), "--out", str(tmp / "p")]


@case(2, "corrupt.jpg", "not a readable image")
def _predict_corrupt_jpeg(tmp):
    (tmp / "corrupt.jpg").write_bytes(b"\xff\xd8\xff\xe0 not finished")
    return ["predict", str(tmp / "corrupt.jpg"), "--out", str(tmp / "p")]


@case(2, "image not found", "absent.png")
def _predict_missing_image(tmp):
    return ["predict", str(tmp / "absent.png"), "--out", str(tmp / "p")]


@case(2, "notes.txt", "not a readable image")
def _predict_text_file(tmp):
    (tmp / "notes.txt").write_text("hello")
    return ["predict", str(tmp / "notes.txt"), "--out", str(tmp / "p")]


# ---------------------------------------------------------------- models


@case(2, "huge.onnx", "input_wh 100000x100000 is outside the supported range", "MAX_INPUT_PIXELS")
def _model_claiming_a_huge_input(tmp):
    return ["predict", str(_image(tmp / "a.png")), "--out", str(tmp / "p"), "--model",
            str(_onnx(tmp / "huge.onnx", input_wh="[100000, 100000]"))]


@case(2, "cls.onnx", "classes must be a non-empty list of class names")
def _model_with_bad_classes(tmp):
    return ["eval", "--model", str(_onnx(tmp / "cls.onnx", classes='{"a": 1}')), "--data", str(_coco(tmp))]


@case(2, "wh.onnx", "metadata 'input_wh' is not valid JSON")
def _model_with_unparsable_input_wh(tmp):
    return ["predict", str(_image(tmp / "a.png")), "--out", str(tmp / "p"), "--model",
            str(_onnx(tmp / "wh.onnx", input_wh="320x240"))]


@case(2, "junk.onnx", "not an ONNX model")
def _model_junk_bytes(tmp):
    (tmp / "junk.onnx").write_bytes(b"\x00\x01garbage")
    return ["predict", str(_image(tmp / "a.png")), "--out", str(tmp / "p"), "--model", str(tmp / "junk.onnx")]


@case(2, "empty.onnx: empty file (0 bytes)")
def _model_empty_file(tmp):
    (tmp / "empty.onnx").write_bytes(b"")
    return ["predict", str(_image(tmp / "a.png")), "--out", str(tmp / "p"), "--model", str(tmp / "empty.onnx")]


@case(2, "one.png: image too small: 1x1 pixels")
def _predict_one_pixel_image(tmp):
    return ["predict", str(_image(tmp / "one.png", (1, 1))), "--out", str(tmp / "p")]


@case(2, "model file not found", "nope.onnx")
def _model_missing(tmp):
    return ["predict", str(_image(tmp / "a.png")), "--out", str(tmp / "p"), "--model", str(tmp / "nope.onnx")]


@case(2, "other.pt", "checkpoint does not fit the detector", "1 unexpected key (conv.weight)", "missing keys (backbone.")
def _checkpoint_of_another_architecture(tmp):
    import torch

    torch.save({"model": {"conv.weight": torch.zeros(3, 3)}}, tmp / "other.pt")
    return ["eval", "--model", str(tmp / "other.pt"), "--data", str(_coco(tmp))]


@case(2, "two.pt: checkpoint does not fit the detector for 3 classes", "12 shape mismatches",
      "head.classification_head.module_list.0.1.weight: 18x672x1x1 in the checkpoint vs 24x672x1x1")
def _checkpoint_for_two_classes_claiming_three(tmp):
    import torch

    from vinescout.detection.model import build_model

    torch.save({"model": build_model(2).state_dict(), "classes": list(CLASSES)}, tmp / "two.pt")
    return ["eval", "--model", str(tmp / "two.pt"), "--data", str(_coco(tmp))]


@case(2, "wide.pt: checkpoint", "input_wh 100000x100000 is outside the supported range")
def _checkpoint_claiming_a_huge_input(tmp):
    import torch

    torch.save({"model": {}, "input_wh": [100000, 100000]}, tmp / "wide.pt")
    return ["eval", "--model", str(tmp / "wide.pt"), "--data", str(_coco(tmp))]


@case(2, "refused to load", "evil.pt")
def _checkpoint_with_pickled_code(tmp):
    import builtins

    import torch

    class Payload:
        def __reduce__(self):
            return (builtins.exec, (f"open({str(tmp / 'ran.txt')!r}, 'w').write('ran')",))

    torch.save({"model": {}, "x": Payload()}, tmp / "evil.pt")
    return ["eval", "--model", str(tmp / "evil.pt"), "--data", str(_coco(tmp))]


@case(2, "notes.pt: not a torch checkpoint", "neither torch's zip format nor a pickle")
def _text_file_as_checkpoint(tmp):
    (tmp / "notes.pt").write_text("weights are on the other disk\n")
    return ["eval", "--model", str(tmp / "notes.pt"), "--data", str(_coco(tmp))]


@case(2, "model.onnx: not a torch checkpoint", "not training")
def _onnx_model_to_fine_tune(tmp):
    (tmp / "model.onnx").write_bytes(b"\x08\x07\x12\x07pytorch")  # an ONNX protobuf's first fields
    return ["train", "--data", str(_coco(tmp)), "--out", str(tmp / "run"), "--init", str(tmp / "model.onnx")]


@case(2, "trained for classes", "but this run trains")
def _init_for_other_classes(tmp):
    import torch

    from vinescout.detection.model import build_model

    torch.save({"model": build_model(2).state_dict(), "classes": ["a", "b"]}, tmp / "two.pt")
    return ["train", "--data", str(_coco(tmp)), "--out", str(tmp / "run"), "--init", str(tmp / "two.pt")]


# ---------------------------------------------------------------- output folders (refused before any work)


def _a_file(tmp: Path) -> str:
    (tmp / "afile").write_text("not a folder\n")
    return str(tmp / "afile")


@case(2, "--out", "afile: exists and is not a folder")
def _synth_out_is_a_file(tmp):
    return ["synth", "--n", "1", "--out", _a_file(tmp)]


@case(2, "--out", "afile: exists and is not a folder")
def _train_out_is_a_file(tmp):
    return ["train", "--data", str(_coco(tmp)), "--recipe", "demo", "--epochs", "1", "--out", _a_file(tmp)]


@case(2, "--out /dev/null: exists and is not a folder")
def _eval_out_is_dev_null(tmp):
    return _eval(_coco(tmp), "--out", "/dev/null")


@case(2, "--out", "cannot create files there")
def _eval_out_where_no_file_can_be_made(tmp):
    if not Path("/proc/self").exists():  # a read-only folder does not stop root; /proc stops everyone
        pytest.skip("no /proc here")
    return _eval(_coco(tmp), "--out", "/proc/vinescout-out")


@case(2, "--out", "afile: exists and is not a folder")
def _predict_out_is_a_file(tmp):
    return ["predict", str(_image(tmp / "a.png")), "--out", _a_file(tmp)]


@case(2, "--out", "is a file, not a folder")
def _export_out_under_a_file(tmp):
    return ["export", "--model", str(tmp / "m.pt"), "--calib", str(tmp), "--out", _a_file(tmp) + "/sub"]


@case(2, "--out", "afile: exists and is not a folder")
def _report_out_is_a_file(tmp):
    return ["report", "--model-dir", str(tmp), "--data", str(_coco(tmp)), "--out", _a_file(tmp)]


@case(2, "--out", "afile: exists and is not a folder")
def _package_out_is_a_file(tmp):
    return ["package", "--export-dir", str(tmp), "--report", str(tmp / "r.json"), "--run", str(tmp),
            "--out", _a_file(tmp)]


@case(2, "confusion.png: is a folder, but the results need this name for a file")
def _eval_result_name_taken_by_a_folder(tmp):
    (tmp / "ev" / "confusion.png").mkdir(parents=True)
    return _eval(_coco(tmp), "--out", str(tmp / "ev"))


@case(2, "images: is a file, but the results need this name for a folder")
def _synth_images_is_a_file(tmp):
    (tmp / "s").mkdir()
    (tmp / "s" / "images").write_text("")
    return ["synth", "--n", "1", "--out", str(tmp / "s")]


@case(2, "a.png", "b/a.png", "would both be drawn as a_det.png")
def _predict_two_images_of_one_name(tmp):
    return ["predict", str(_image(tmp / "a.png")), str(_image(tmp / "b" / "a.png")), "--out", str(tmp / "p")]


# ---------------------------------------------------------------- the corpus test


def _check_output(result, exit_code: int, words, tmp: Path) -> None:
    out = result.output
    assert result.exit_code == exit_code, out
    assert "Traceback" not in out and not (result.exception and not isinstance(result.exception, SystemExit)), out
    for w in words:
        assert w in out, f"{w!r} not in {out!r}"
    if exit_code == 0:
        assert "-1.0" not in out and "= -1" not in out  # pycocotools' "no data" is never a result
    if exit_code == 2:
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        assert lines[-1].startswith("error: ") and all(line.startswith(("error: ", "warning: ")) for line in lines), out
        assert sum(line.startswith("error: ") for line in lines) == 1, out
    assert not (tmp / "ran.txt").exists()  # no code from a model file ever runs


@pytest.mark.parametrize("build, exit_code, words, env", CASES)
def test_bad_detection_input(tmp_path, monkeypatch, build, exit_code, words, env):
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    argv = build(tmp_path)
    result = CliRunner().invoke(app, ["detect", *argv])
    _check_output(result, exit_code, words, tmp_path)


def test_the_corpus_is_large():
    assert len(CASES) >= 60


# ---------------------------------------------------------------- properties of the readers

PROPERTY = settings(max_examples=80, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
JSON_LEAF = (st.none() | st.booleans() | st.integers(-3, 5) | st.integers() | st.floats()
             | st.text(max_size=6) | st.sampled_from(["images/a.png", "popillia_japonica", "", "1"]))
JSON_ANY = st.recursive(JSON_LEAF, lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=6), c, max_size=4),
                        max_leaves=12)


def _maybe(valid, other=JSON_ANY):
    """Mostly a plausible value, sometimes anything: deep checks are reached, and every guard is tried."""
    return st.one_of(valid, valid, valid, other)


COCO_IMAGE = st.fixed_dictionaries({"id": _maybe(st.integers(0, 3)), "file_name": _maybe(st.sampled_from(["images/a.png", "images/zz.png", "a.png"])),
                                    "width": _maybe(st.sampled_from([W, 0, -5, 1.5, 1e300])),
                                    "height": _maybe(st.sampled_from([H, 0, 100]))})
COCO_ANN = st.fixed_dictionaries({"id": JSON_LEAF, "image_id": _maybe(st.integers(0, 3)), "category_id": _maybe(st.integers(0, 4)),
                                  "bbox": _maybe(st.lists(st.one_of(st.floats(), st.integers(-100, 100)), min_size=3, max_size=5))})
COCO_CAT = st.fixed_dictionaries({"id": _maybe(st.integers(0, 4)), "name": _maybe(st.sampled_from(CLASSES + ("ladybird",)))})
COCO_DOC = _maybe(st.fixed_dictionaries({"images": _maybe(st.lists(_maybe(COCO_IMAGE), min_size=1, max_size=3)),
                                         "annotations": _maybe(st.lists(_maybe(COCO_ANN), min_size=1, max_size=4)),
                                         "categories": _maybe(st.lists(_maybe(COCO_CAT), min_size=1, max_size=3))}))


def _read_quietly(read: Callable, *args, **kwargs) -> None:
    """The reader returns a dataset or raises the project's error type, nothing else."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for skip in (False, True):
            try:
                ds = read(*args, skip_invalid=skip, **kwargs)
            except VinescoutError as exc:
                assert str(exc) and "\n" not in str(exc)
            else:
                assert ds.samples and all(len(s.boxes) == len(s.labels) for s in ds.samples)
                assert skip or not ds.issues  # without skip_invalid nothing is dropped


@PROPERTY
@example(doc={"images": [{"id": 1, "file_name": "images/a.png", "width": "64"}], "categories": [{"id": 1, "name": "x"}],
              "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": 5}]}, indent=None, raw=None)
@example(doc={"images": [{"id": True, "file_name": ["images/a.png"]}], "annotations": [7, {"bbox": [1, 2, 3, 1e400]}],
              "categories": [{"id": 1.5}]}, indent=2, raw=None)
@given(doc=COCO_DOC, indent=st.sampled_from([None, 1, 2]), raw=_maybe(st.none(), st.text(max_size=40)))
def test_coco_reader_never_raises_anything_else(doc, indent, raw):
    from vinescout.detection.datasets import read_coco

    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        _image(root / "images" / "a.png")
        text = raw if raw is not None else json.dumps(doc, indent=indent)
        (root / "annotations.json").write_text(text)
        _read_quietly(read_coco, root / "annotations.json")


YOLO_TOKEN = st.sampled_from(["0", "1", "2", "7", "-1", "0.5", "0.25", "1.5", "nan", "inf", "-0.2", "abc", "1e400",
                              "0.0", "99999999999", "1" * 30, "0x10"]) | st.text(max_size=4)
YOLO_CLASS = _maybe(st.sampled_from(["0", "1", "2", "7", "-1"]), YOLO_TOKEN)
YOLO_COORD = _maybe(st.sampled_from(["0.5", "0.25", "0.1", "0.9", "0", "1.5", "-0.2"]), YOLO_TOKEN)
YOLO_LINE = _maybe(st.tuples(YOLO_CLASS, YOLO_COORD, YOLO_COORD, YOLO_COORD, YOLO_COORD).map(" ".join),
                   st.lists(YOLO_TOKEN, max_size=7).map(" ".join))
YOLO_FILE = _maybe(st.lists(YOLO_LINE, min_size=1, max_size=5).map("\n".join), st.binary(max_size=30))


@PROPERTY
@example(labels={"a": "abc 0.5 0.5 0.2 0.2\n0.5 0.5 0.5 0.2 0.2\n1e400 0.5 0.5 0.2 0.2"}, classes_txt=None, images={"a"})
@example(labels={"a": b"\xff\xfe0 0.5", "b": "0 1e400 0.5 0.2 0.2"}, classes_txt="", images={"b"})
@given(labels=st.dictionaries(st.sampled_from(["a", "b", "c"]), YOLO_FILE, min_size=1, max_size=3),
       classes_txt=st.one_of(st.none(), st.none(), st.text(max_size=30), st.just("a\nb\na\n"), st.just("\n".join(CLASSES))),
       images=st.sets(st.sampled_from(["a", "b"]), min_size=1))
def test_yolo_reader_never_raises_anything_else(labels, classes_txt, images):
    from vinescout.detection.datasets import read_yolo

    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        (root / "images").mkdir()
        for stem in images:
            _image(root / "images" / f"{stem}.png")
        (root / "labels").mkdir()
        for stem, content in labels.items():
            p = root / "labels" / f"{stem}.txt"
            p.write_bytes(content) if isinstance(content, bytes) else p.write_text(content)
        if classes_txt is not None:
            (root / "classes.txt").write_text(classes_txt)
        _read_quietly(read_yolo, root, classes=CLASSES)


XML_TEXT = st.sampled_from(["5", "30", "64", "0", "-4", "abc", "", "1e400", "nan", "popillia_japonica", "ladybird",
                            "a.png", "<", "&amp;"]) | st.text(max_size=5)


@st.composite
def voc_documents(draw) -> str:
    from xml.sax.saxutils import escape

    raw = draw(st.integers(0, 4)) == 0  # mostly well-formed XML, so that the fields themselves are exercised

    def el(tag: str) -> str:
        text = draw(XML_TEXT)
        return f"<{tag}>{text if raw else escape(text)}</{tag}>" if draw(st.integers(0, 3)) else ""

    objs = "".join(f"<object>{el('name')}<bndbox>{el('xmin')}{el('ymin')}{el('xmax')}{el('ymax')}</bndbox></object>"
                   for _ in range(draw(st.integers(0, 3))))
    root = draw(st.sampled_from(["annotation", "annotation", "other"]))
    body = f"<{root}>{el('filename')}<size>{el('width')}{el('height')}</size>{objs}</{root}>"
    prefix = draw(st.sampled_from(["", "", '<?xml version="1.0"?>\n', '<!DOCTYPE a [<!ENTITY x "y">]>\n']))
    return prefix + (body if draw(st.integers(0, 5)) else body[: draw(st.integers(0, len(body)))])


@PROPERTY
@example(doc="<annotation><size><width>abc</width><height>1e400</height></size></annotation>")
@example(doc="<annotation><object><name>x</name><bndbox><xmin>nan</xmin></bndbox></object><object/></annotation>")
@given(doc=_maybe(voc_documents(), st.text(max_size=40)))
def test_voc_reader_never_raises_anything_else(doc):
    from vinescout.detection.datasets import read_voc

    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        _image(root / "JPEGImages" / "a.png")
        (root / "Annotations").mkdir()
        (root / "Annotations" / "a.xml").write_text(doc)
        _read_quietly(read_voc, root)
