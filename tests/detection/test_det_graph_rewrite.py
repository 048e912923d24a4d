"""The ONNX rewrites behind the fast int8 model compute the same function as the export."""

import json

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from vinescout.detection import graph_rewrite as gr
from vinescout.detection.export import stem_cut_tensor


def _run(model, x):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.log_severity_level = 3
    s = ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"])
    return s.run(None, {s.get_inputs()[0].name: x})


@pytest.fixture(scope="module")
def fp32(onnx_dir):
    return onnx.load(str(onnx_dir / "detector_fp32.onnx"))


@pytest.fixture(scope="module")
def image():
    return np.random.default_rng(1).random((1, 3, 240, 320), dtype=np.float32)


def _depthwise_channels(model) -> list[int]:
    inits = {t.name: t for t in model.graph.initializer}
    out = []
    for n in model.graph.node:
        g = next((a.i for a in n.attribute if a.name == "group"), 1)
        if n.op_type == "Conv" and g > 1 and inits[n.input[1]].dims[1] == 1:
            out.append(g)
    return out


def test_export_folds_the_input_scale_into_the_first_conv(fp32):
    ops = [n.op_type for n in fp32.graph.node]
    assert "Div" not in ops and ops.count("Sub") == 1  # the mean stays: zero padding happens after it


def test_fold_input_scale_is_exact_with_padding():
    rng = np.random.default_rng(0)
    w = rng.normal(size=(4, 3, 3, 3)).astype(np.float32)
    mean, std = np.array([0.4, 0.5, 0.6], np.float32), np.array([0.2, 0.25, 0.3], np.float32)
    nodes = [helper.make_node("Sub", ["x", "m"], ["c"]), helper.make_node("Div", ["c", "s"], ["n"]),
             helper.make_node("Conv", ["n", "w"], ["y"], pads=[1, 1, 1, 1], strides=[2, 2])]
    inits = [numpy_helper.from_array(mean.reshape(1, 3, 1, 1), "m"), numpy_helper.from_array(std.reshape(1, 3, 1, 1), "s"),
             numpy_helper.from_array(w, "w")]
    g = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, 9, 11])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 4, 5, 6])], inits)
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)], ir_version=9)
    x = rng.random((1, 3, 9, 11), dtype=np.float32)
    ref = _run(m, x)[0]
    assert gr.fold_input_scale(m) == 1 and [n.op_type for n in m.graph.node] == ["Sub", "Conv"]
    np.testing.assert_allclose(_run(m, x)[0], ref, rtol=1e-5, atol=1e-5)


def test_depthwise_padding_is_exact_and_aligns_every_depthwise_conv(fp32, image):
    m = onnx.ModelProto()
    m.CopyFrom(fp32)
    before = _depthwise_channels(m)
    assert sorted(c for c in before if c % 16) == [72, 72, 120, 120, 184, 184, 200]
    assert gr.pad_depthwise_channels(m) == 7
    after = _depthwise_channels(m)
    assert all(c % 16 == 0 for c in after) and [-(-c // 16) * 16 for c in before] == after
    for a, b in zip(_run(fp32, image), _run(m, image)):
        np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-4)


def test_depthwise_padding_leaves_channels_it_cannot_follow():
    """A depthwise output that is a graph output cannot grow: nothing is padded."""
    w = np.ones((8, 1, 3, 3), np.float32)
    g = helper.make_graph([helper.make_node("Conv", ["x", "w"], ["y"], group=8, pads=[1, 1, 1, 1])], "g",
                          [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 8, 5, 5])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 8, 5, 5])],
                          [numpy_helper.from_array(w, "w")])
    m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)], ir_version=9)
    assert gr.pad_depthwise_channels(m) == 0 and _depthwise_channels(m) == [8]


def test_squeeze_excite_add_folds_into_the_fc2_bias(fp32, image):
    m = onnx.ModelProto()
    m.CopyFrom(fp32)
    m = gr.decompose_hard_activations(m)
    adds = sum(n.op_type == "Add" for n in m.graph.node)
    ref = _run(m, image)
    assert gr.fold_constant_add_into_bias(m) == 8  # one HardSigmoid per SE block
    assert sum(n.op_type == "Add" for n in m.graph.node) == adds - 8
    for a, b in zip(ref, _run(m, image)):
        np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-4)


def test_cpu_int8_keeps_the_stem_float_and_int8_all_quantizes_every_conv(onnx_dir):
    def float_convs(path):
        m = onnx.load(str(path))
        prod = {o: n for n in m.graph.node for o in n.output}
        convs = [n for n in m.graph.node if n.op_type == "Conv"]
        return m, [n.name for n in convs if prod.get(n.input[1]) is None], len(convs)

    m, floats, total = float_convs(onnx_dir / "detector_int8.onnx")
    meta = {p.key: p.value for p in m.metadata_props}
    assert meta["float_stem_blocks"] == "2" and meta["precision"] == "int8"
    assert len(floats) == 3 and all("features.0.0/" in n or "features.0.1/" in n for n in floats) and total == 98
    _, floats_all, total_all = float_convs(onnx_dir / "detector_int8_all.onnx")
    assert floats_all == [] and total_all == 98


def test_stem_cut_of_a_foreign_graph_is_a_clear_error():
    g = helper.make_graph([helper.make_node("Relu", ["x"], ["y"], name="relu")], "g",
                          [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])])
    with pytest.raises(ValueError, match="not a vinescout SSDLite export"):
        stem_cut_tensor(helper.make_model(g), 2)


def test_peak_memory_counts_the_stored_size_of_each_tensor(onnx_dir):
    from vinescout.detection.report import onnx_memory

    mem = {p: onnx_memory(onnx_dir / f"detector_{p}.onnx") for p in ("fp32", "fp16", "int8", "int8_all")}
    # the same layer is the largest in fp32, fp16 and all-int8, at 4, 2 and 1 byte per element
    assert mem["fp32"]["peak_layer"] == mem["fp16"]["peak_layer"] == mem["int8_all"]["peak_layer"]
    assert mem["fp16"]["peak_kb"] == pytest.approx(mem["fp32"]["peak_kb"] / 2, rel=1e-3)
    assert mem["int8_all"]["peak_kb"] == pytest.approx(mem["fp16"]["peak_kb"] / 2, rel=1e-3)
    # the CPU model's float32 stem is its largest layer
    assert "features.0.1/" in mem["int8"]["peak_layer"] and mem["int8"]["peak_kb"] > mem["int8_all"]["peak_kb"]
    assert json.dumps(mem)  # plain data


def test_export_with_an_impossible_stem_writes_nothing(random_model, synth_dir, tmp_path):
    from vinescout.detection.export import export_all

    with pytest.raises(ValueError, match="blocks 0..13"):
        export_all(random_model, tmp_path, sorted((synth_dir / "images").glob("*.jpg"))[:2], float_stem_blocks=99)
    assert list(tmp_path.iterdir()) == []
