import json

import numpy as np
import onnx
import pytest
import torch

from vinescout.detection.export import OUTPUT_NAMES
from vinescout.detection.graph_rewrite import decompose_hard_activations
from vinescout.detection.runtime import Detector, preprocess


def test_onnx_pipeline_equals_torch(random_model, onnx_dir, synth_dir):
    img = sorted((synth_dir / "images").glob("*.jpg"))[0]
    x, _ = preprocess(img, (320, 240))
    with torch.no_grad():
        ref = random_model([torch.from_numpy(x[0])])[0]
    det = Detector(onnx_dir / "detector_fp32.onnx", threads=1)
    got = det.detect(img, score_thresh=0.001)
    assert len(got) == len(ref["boxes"]) > 0
    np.testing.assert_allclose(got.boxes, ref["boxes"].numpy(), atol=1e-2)
    np.testing.assert_array_equal(got.labels + 1, ref["labels"].numpy())
    np.testing.assert_allclose(got.scores, ref["scores"].numpy(), atol=1e-4)


@pytest.mark.parametrize("precision", ["fp32", "fp16", "int8"])
def test_exports_are_valid_with_expected_outputs(onnx_dir, precision):
    path = onnx_dir / f"detector_{precision}.onnx"
    m = onnx.load(str(path))
    onnx.checker.check_model(m)
    assert tuple(o.name for o in m.graph.output) == OUTPUT_NAMES
    meta = {p.key: p.value for p in m.metadata_props}
    assert meta["precision"] == precision and json.loads(meta["input_wh"]) == [320, 240]
    det = Detector(path, threads=1)
    reg, logits = det.raw(preprocess(np.zeros((240, 320, 3), np.uint8), det.input_wh)[0])
    assert reg.shape == (1, 2454, 4) and logits.shape == (1, 2454, 4) and reg.dtype == np.float32
    if precision == "int8":
        ops = {n.op_type for n in m.graph.node}
        assert "QuantizeLinear" in ops and "HardSwish" not in ops
        assert path.stat().st_size < 0.4 * (onnx_dir / "detector_fp32.onnx").stat().st_size


def test_fp16_and_int8_stay_close_to_fp32(onnx_dir, synth_dir):
    img = sorted((synth_dir / "images").glob("*.jpg"))[1]
    x, _ = preprocess(img, (320, 240))
    outs = {p: Detector(onnx_dir / f"detector_{p}.onnx", threads=1).raw(x) for p in ("fp32", "fp16", "int8")}
    ref = outs["fp32"][1]
    assert np.abs(outs["fp16"][1] - ref).max() < 0.05 * np.abs(ref).max()
    assert np.corrcoef(outs["int8"][1].ravel(), ref.ravel())[0, 1] > 0.9


def test_hardswish_decomposition_is_exact(onnx_dir):
    import onnxruntime as ort

    m = onnx.load(str(onnx_dir / "detector_fp32.onnx"))
    assert any(n.op_type == "HardSwish" for n in m.graph.node)
    d = decompose_hard_activations(onnx.load(str(onnx_dir / "detector_fp32.onnx")))
    assert not any(n.op_type in ("HardSwish", "HardSigmoid") for n in d.graph.node)
    x = np.random.default_rng(0).random((1, 3, 240, 320), dtype=np.float32)
    a = ort.InferenceSession(m.SerializeToString(), providers=["CPUExecutionProvider"]).run(None, {"image": x})
    b = ort.InferenceSession(d.SerializeToString(), providers=["CPUExecutionProvider"]).run(None, {"image": x})
    for u, v in zip(a, b):
        np.testing.assert_allclose(u, v, atol=1e-4, rtol=1e-4)
