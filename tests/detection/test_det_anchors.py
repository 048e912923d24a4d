"""Default-box scales: the same anchors in torch, in the file's metadata and in the runtime."""

from __future__ import annotations

import copy
import json
import warnings

import numpy as np
import onnx
import pytest
import torch

from vinescout.detection.errors import ModelError
from vinescout.detection.model import anchor_scales, build_model, set_anchor_scales
from vinescout.detection.model_format import check_anchor_scales
from vinescout.detection.postprocess import ANCHOR_PRESETS, STANDARD_SCALES, default_boxes
from vinescout.detection.runtime import Detector, preprocess

SMALL = ANCHOR_PRESETS["small"]


def _torch_anchors(model) -> np.ndarray:
    from torchvision.models.detection.image_list import ImageList

    x = torch.zeros(1, 3, 240, 320)
    with torch.no_grad():
        feats = list(model.backbone(x).values())
    return model.anchor_generator(ImageList(x, [(240, 320)]), feats)[0].numpy()


def test_standard_scales_are_torchvision_ssdlites_own():
    from torchvision.models.detection import ssdlite320_mobilenet_v3_large

    ref = ssdlite320_mobilenet_v3_large(weights=None, weights_backbone=None, num_classes=4)
    assert tuple(ref.anchor_generator.scales) == STANDARD_SCALES
    assert anchor_scales(build_model()) == STANDARD_SCALES


@pytest.mark.parametrize("scales", ["small", (0.03, 0.08, 0.2, 0.3, 0.5, 0.7, 0.9)])
def test_numpy_anchors_follow_the_models_scales(scales):
    model = build_model(anchor_scales=scales).eval()
    want = check_anchor_scales(scales if isinstance(scales, str) else list(scales), "test")
    assert anchor_scales(model) == want
    np.testing.assert_allclose(default_boxes((240, 320), want), _torch_anchors(model), atol=1e-4)


def test_small_preset_starts_at_16_by_12_pixels():
    boxes = default_boxes((240, 320), SMALL)
    wh = boxes[:, 2:] - boxes[:, :2]
    np.testing.assert_allclose(wh[0], [16, 12], rtol=1e-5)  # the first map's first (square-share) box
    std = default_boxes((240, 320))
    np.testing.assert_allclose((std[0, 2:] - std[0, :2]), [64, 48], rtol=1e-5)
    assert len(boxes) == len(std) == 2454


@pytest.mark.parametrize("value, words", [
    ([0.1, 0.2], "must be 7 numbers"),
    ([0.2, 0.2, 0.3, 0.4, 0.5, 0.6, 1.0], "increase strictly"),
    ([0.005, 0.1, 0.2, 0.3, 0.4, 0.5, 1.0], r"each in \[0.01, 1\]"),
    ([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 1.5], r"each in \[0.01, 1\]"),
    ([float("nan"), 0.2, 0.3, 0.4, 0.5, 0.6, 1.0], "increase strictly"),
    ([True, 0.2, 0.3, 0.4, 0.5, 0.6, 1.0], "must be 7 numbers"),
    ("tiny", "neither a preset"),
    ("0.1,0.2,x", "neither a preset"),
])
def test_bad_scales_are_refused_by_name(value, words):
    with pytest.raises(ModelError, match=f"where: .*{words}"):
        check_anchor_scales(value, "where")


def test_scales_typed_on_a_command_line():
    assert check_anchor_scales(" small", "cli") == SMALL
    assert check_anchor_scales("0.05,0.1,0.2,0.35,0.55,0.8,1", "cli") == SMALL


@pytest.fixture(scope="module")
def small_model(random_model):
    model = copy.deepcopy(random_model)
    set_anchor_scales(model, "small")
    return model


@pytest.fixture(scope="module")
def small_onnx(tmp_path_factory, small_model, synth_dir):
    from vinescout.detection.export import export_all

    d = tmp_path_factory.mktemp("onnx_small")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        export_all(small_model, d, sorted((synth_dir / "images").glob("*.jpg"))[:2])
    return d


def test_small_anchors_survive_export_and_equal_torch(small_model, small_onnx, synth_dir):
    img = sorted((synth_dir / "images").glob("*.jpg"))[0]
    x, _ = preprocess(img, (320, 240))
    with torch.no_grad():
        ref = small_model([torch.from_numpy(x[0])])[0]
    det = Detector(small_onnx / "detector_fp32.onnx", threads=1)
    assert det.anchor_scales == SMALL
    got = det.detect(img, score_thresh=0.001)
    assert len(got) == len(ref["boxes"]) > 0
    np.testing.assert_allclose(got.boxes, ref["boxes"].numpy(), atol=1e-2)
    np.testing.assert_array_equal(got.labels + 1, ref["labels"].numpy())


@pytest.mark.parametrize("name", ["fp32", "fp16", "int8", "int8_all"])
def test_every_precision_carries_the_scales(small_onnx, name):
    path = small_onnx / f"detector_{name}.onnx"
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    assert tuple(json.loads(meta["anchor_scales"])) == SMALL
    assert Detector(path, threads=1).anchor_scales == SMALL


def test_a_file_from_before_the_key_has_standard_scales(onnx_dir, tmp_path):
    m = onnx.load(str(onnx_dir / "detector_fp32.onnx"))
    kept = [(p.key, p.value) for p in m.metadata_props if p.key != "anchor_scales"]
    del m.metadata_props[:]
    for k, v in kept:
        p = m.metadata_props.add()
        p.key, p.value = k, v
    onnx.save(m, str(tmp_path / "old.onnx"))
    det = Detector(tmp_path / "old.onnx", threads=1)
    assert det.anchor_scales == STANDARD_SCALES
    np.testing.assert_array_equal(det.anchors, default_boxes((240, 320)))


@pytest.mark.parametrize("value, words", [("[0.1, 0.2]", "must be 7 numbers"), ("not json", "not valid JSON"),
                                          ('"tiny"', "neither a preset")])
def test_bad_scales_in_a_file_are_refused(onnx_dir, tmp_path, value, words):
    m = onnx.load(str(onnx_dir / "detector_fp32.onnx"))
    for p in m.metadata_props:
        if p.key == "anchor_scales":
            p.value = value
    onnx.save(m, str(tmp_path / "bad.onnx"))
    with pytest.raises(ModelError, match=f"bad.onnx.*{words}"):
        Detector(tmp_path / "bad.onnx", threads=1)
