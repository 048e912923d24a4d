import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper
from PIL import Image

from vinescout.detection.runtime import Detector, ModelError


@pytest.fixture(scope="module")
def det(onnx_dir):
    return Detector(onnx_dir / "detector_int8.onnx", threads=1, score_thresh=0.0)


def test_array_and_path_give_the_same(det, synth_dir):
    p = sorted((synth_dir / "images").glob("*.jpg"))[2]
    a = det.detect(p, score_thresh=0.01)
    b = det.detect(np.asarray(Image.open(p).convert("RGB")), score_thresh=0.01)
    c = det.detect(np.asarray(Image.open(p).convert("RGB"), np.float32) / 255.0, score_thresh=0.01)
    np.testing.assert_allclose(a.boxes, b.boxes)
    assert a.names == b.names and len(c) == len(a)
    assert all(n in det.classes for n in a.names)


def test_boxes_in_original_pixels(det, synth_dir):
    p = sorted((synth_dir / "images").glob("*.jpg"))[0]
    big = np.asarray(Image.open(p).convert("RGB").resize((640, 480)))
    d_small, d_big = det.detect(p, score_thresh=0.01), det.detect(big, score_thresh=0.01)
    assert len(d_big) and d_big.boxes[:, 2].max() <= 640 and d_big.boxes[:, 3].max() <= 480
    assert d_big.boxes[:, 2].max() > 320 or d_small.boxes[:, 2].max() < 160


def test_bad_images(det, tmp_path):
    corrupt = tmp_path / "corrupt.jpg"
    corrupt.write_bytes(b"\xff\xd8\xff\xe0 definitely not finished")
    with pytest.raises(ValueError, match="corrupt.jpg"):
        det.detect(corrupt)
    txt = tmp_path / "notes.txt"
    txt.write_text("hello")
    with pytest.raises(ValueError, match="notes.txt"):
        det.detect(txt)
    with pytest.raises(FileNotFoundError, match="absent.png"):
        det.detect(tmp_path / "absent.png")
    with pytest.raises(ValueError, match="shape"):
        det.detect(np.zeros((240, 320, 4), np.uint8))
    with pytest.raises(ValueError, match="shape"):
        det.detect(np.zeros((240, 320), np.uint8))
    gray = tmp_path / "gray.png"
    Image.new("L", (320, 240), 128).save(gray)
    det.detect(gray)  # a grayscale file is converted, not rejected


def test_bad_models(tmp_path, onnx_dir):
    with pytest.raises(ModelError, match="missing.onnx"):
        Detector(tmp_path / "missing.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"\x00\x01garbage")
    with pytest.raises(ModelError, match="junk.onnx"):
        Detector(junk)
    x = helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 3])
    foreign = tmp_path / "foreign.onnx"
    onnx.save(helper.make_model(helper.make_graph([helper.make_node("Relu", ["x"], ["y"])], "g", [x], [y])), foreign)
    with pytest.raises(ModelError, match="foreign.onnx.*outputs"):
        Detector(foreign)
    # right names but not written by our exporter (no metadata)
    m = onnx.load(str(onnx_dir / "detector_fp32.onnx"))
    del m.metadata_props[:]
    nometa = tmp_path / "nometa.onnx"
    onnx.save(m, nometa)
    with pytest.raises(ModelError, match="metadata"):
        Detector(nometa)
    # an extra, unexpected output
    m = onnx.load(str(onnx_dir / "detector_fp32.onnx"))
    m.graph.output.append(helper.make_tensor_value_info(m.graph.node[0].output[0], TensorProto.FLOAT, None))
    extra = tmp_path / "extra.onnx"
    onnx.save(m, extra)
    with pytest.raises(ModelError, match="extra.onnx"):
        Detector(extra)


def _tiny_detector_model(path, input_wh="[320, 240]", classes='["a", "b", "c"]', precision="fp32", dims=None):
    """A few hundred bytes with our input/output names and metadata, claiming whatever it is told."""
    dims = dims or ["n", 3, "h", "w"]
    x = helper.make_tensor_value_info("image", TensorProto.FLOAT, dims)
    reg = helper.make_tensor_value_info("bbox_regression", TensorProto.FLOAT, None)
    cls = helper.make_tensor_value_info("cls_logits", TensorProto.FLOAT, None)
    nodes = [helper.make_node("Identity", ["image"], ["bbox_regression"]), helper.make_node("Identity", ["image"], ["cls_logits"])]
    m = helper.make_model(helper.make_graph(nodes, "g", [x], [reg, cls]), opset_imports=[helper.make_opsetid("", 17)],
                          ir_version=9)
    for k, v in {"format": "vinescout-ssdlite-raw/1", "classes": classes, "input_wh": input_wh, "precision": precision}.items():
        if v is not None:
            p = m.metadata_props.add()
            p.key, p.value = k, v
    onnx.save(m, path)
    return path


def test_model_metadata_is_checked_before_anything_is_allocated(tmp_path):
    """A tiny file claiming a 100000 x 100000 input used to make the runtime allocate its anchors (GBs)."""
    import tracemalloc

    huge = _tiny_detector_model(tmp_path / "huge.onnx", input_wh="[100000, 100000]")
    assert huge.stat().st_size < 1000
    tracemalloc.start()
    try:
        with pytest.raises(ModelError, match=r"huge\.onnx.*input_wh 100000x100000.*MAX_INPUT_PIXELS"):
            Detector(huge)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 20e6


@pytest.mark.parametrize("field, kwargs, words", [
    ("input_wh", {"input_wh": "[320]"}, "input_wh must be [width, height]"),
    ("input_wh", {"input_wh": "[320.5, 240]"}, "whole pixels"),
    ("input_wh", {"input_wh": "[8, 8]"}, "at least 32"),
    ("input_wh", {"input_wh": "not json"}, "'input_wh' is not valid JSON"),
    ("input_wh", {"input_wh": None}, "metadata lacks 'input_wh'"),
    ("classes", {"classes": None}, "metadata lacks 'classes'"),
    ("classes", {"classes": "[]"}, "classes must be a non-empty list"),
    ("classes", {"classes": '{"a": 1}'}, "classes must be a non-empty list"),
    ("classes", {"classes": '["a", "a"]'}, "repeated names"),
    ("classes", {"classes": '["a", 3]'}, "class names"),
    ("precision", {"precision": "fp64"}, "precision must be one of fp32, fp16, int8"),
    ("shape", {"dims": [1, 3, 480, 640]}, "'image' is declared [1, 3, 480, 640]"),
])
def test_bad_model_metadata_names_file_and_field(tmp_path, field, kwargs, words):
    p = _tiny_detector_model(tmp_path / f"bad_{field}.onnx", **kwargs)
    with pytest.raises(ModelError) as exc:
        Detector(p)
    assert f"bad_{field}.onnx" in str(exc.value) and words in str(exc.value)


def test_sixteen_bit_png_is_scaled_not_saturated(tmp_path, det):
    from vinescout.detection.images import load_image

    ramp = np.tile(np.linspace(0, 65535, 320).round().astype(np.uint16), (240, 1))
    p = tmp_path / "ramp16.png"
    Image.fromarray(ramp).save(p)
    assert Image.open(p).mode == "I;16"
    rgb = load_image(p)
    assert rgb.dtype == np.uint8 and rgb.shape == (240, 320, 3)
    np.testing.assert_array_equal(rgb[0, :, 0], np.round(ramp[0] / 257).astype(np.uint8))  # /257: 65535 -> 255
    assert rgb[0, 0, 0] == 0 and rgb[0, -1, 0] == 255 and 120 < rgb.mean() < 135  # Pillow's convert gave ~254
    np.testing.assert_array_equal(load_image(ramp[:, :, None].repeat(3, axis=2)), rgb)  # uint16 arrays alike
    assert len(det.detect(p, score_thresh=0.01)) == len(det.detect(rgb, score_thresh=0.01))


def test_exif_orientation_boxes_follow_the_upright_photo(tmp_path, det, synth_dir):
    src = Image.open(sorted((synth_dir / "images").glob("*.jpg"))[0]).convert("RGB")
    upright = np.asarray(src)
    stored = src.transpose(Image.Transpose.ROTATE_90)  # what orientation 6 turns clockwise back to upright
    exif = stored.getexif()
    exif[0x0112] = 6
    p = tmp_path / "phone.png"
    stored.save(p, exif=exif.tobytes())
    a, b = det.detect(p, score_thresh=0.05), det.detect(upright, score_thresh=0.05)
    assert len(a) == len(b) > 0
    np.testing.assert_allclose(a.boxes, b.boxes, atol=1e-3)


def test_huge_image_is_refused_with_the_limit_and_how_to_raise_it(tmp_path, det, monkeypatch):
    import struct
    import zlib

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    bomb = tmp_path / "bomb.png"  # a 30000 x 30000 header, 65 bytes on disk
    bomb.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 30000, 30000, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"")) + chunk(b"IEND", b""))
    from vinescout.detection.errors import ImageError

    with pytest.raises(ImageError, match=r"bomb\.png: image is 900,000,000 pixels, more than the limit of 100,000,000 "
                                         r"pixels; to read it, raise VINESCOUT_MAX_IMAGE_PIXELS"):
        det.detect(bomb)
    small = tmp_path / "small.png"
    Image.new("RGB", (320, 240)).save(small)
    monkeypatch.setenv("VINESCOUT_MAX_IMAGE_PIXELS", "50000")
    with pytest.raises(ImageError, match="76,800 pixels, more than the limit of 50,000"):
        det.detect(small)
    monkeypatch.setenv("VINESCOUT_MAX_IMAGE_PIXELS", "76800")
    det.detect(small)


def test_describe_says_which_model_and_whether_it_is_the_demo(tmp_path, det, onnx_dir):
    import shutil

    from vinescout.detection.runtime import demo_model_path

    assert det.describe() == f"{onnx_dir / 'detector_int8.onnx'} (int8)" and not det.is_demo
    copy = tmp_path / "renamed.onnx"
    shutil.copyfile(demo_model_path(), copy)
    d = Detector(copy, threads=1)
    assert d.is_demo and d.describe() == f"{copy} (int8, the shipped demo model: synthetic-data weights, not for real fields)"


def test_detection_modules_import_without_cycles():
    """Every import between detection modules, lazy ones included, forms no cycle (export <-> runtime was one)."""
    import ast
    import pathlib

    import vinescout.detection as pkg

    root = pathlib.Path(pkg.__file__).parent
    graph = {}
    for f in root.glob("*.py"):
        deps = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("vinescout.detection."):
                deps.add(node.module.split(".")[2])
        graph[f.stem] = deps

    def visit(m, path):
        assert m not in path, f"import cycle: {' -> '.join(path + [m])}"
        for d in graph.get(m, ()):
            visit(d, path + [m])

    for m in graph:
        visit(m, [])
    assert "runtime" not in graph["export"] and "export" not in graph["runtime"]


def test_outputs_that_break_the_contract_are_errors_not_empty_results(tmp_path):
    """A file whose outputs do not have the promised shapes, or hold NaN, must not pass as 'no beetle'."""
    from onnx import numpy_helper

    echo = Detector(_tiny_detector_model(tmp_path / "echo.onnx"), threads=1)  # returns the image itself
    with pytest.raises(ModelError, match=r"echo\.onnx: outputs have shapes \[1, 3, 240, 320\]"):
        echo.detect(np.zeros((240, 320, 3), np.uint8))
    x = helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, 240, 320])
    outs = [helper.make_tensor_value_info(n, TensorProto.FLOAT, [1, 2454, 4]) for n in ("bbox_regression", "cls_logits")]
    nan = numpy_helper.from_array(np.full((1, 2454, 4), np.nan, np.float32), "nan")
    nodes = [helper.make_node("ReduceMax", ["image"], ["m"], keepdims=0),
             helper.make_node("Mul", ["m", "nan"], ["bbox_regression"]), helper.make_node("Mul", ["m", "nan"], ["cls_logits"])]
    m = helper.make_model(helper.make_graph(nodes, "g", [x], outs, [nan]), opset_imports=[helper.make_opsetid("", 17)],
                          ir_version=9)
    for k, v in {"format": "vinescout-ssdlite-raw/1", "classes": '["a", "b", "c"]', "input_wh": "[320, 240]",
                 "precision": "fp32"}.items():
        p = m.metadata_props.add()
        p.key, p.value = k, v
    onnx.save(m, tmp_path / "nan.onnx")
    with pytest.raises(ModelError, match=r"nan\.onnx: the network's outputs hold NaN"):
        Detector(tmp_path / "nan.onnx", threads=1).detect(np.zeros((240, 320, 3), np.uint8))


def test_thresholds_and_threads_are_checked(onnx_dir):
    from vinescout.errors import VinescoutError

    for kwargs, words in (({"score_thresh": float("nan")}, "score_thresh must be a number from 0 to 1"),
                          ({"nms_thresh": 1.5}, "nms_thresh must be a number from 0 to 1"),
                          ({"threads": -1}, "threads must be a whole number >= 0"),
                          ({"graph_optimization": "max"}, "graph_optimization must be one of")):
        with pytest.raises(VinescoutError, match=words):
            Detector(onnx_dir / "detector_fp32.onnx", **kwargs)


def test_model_file_size_limit(onnx_dir, monkeypatch):
    import vinescout.detection.model_format as mf

    monkeypatch.setattr(mf, "MAX_MODEL_BYTES", 1000)
    with pytest.raises(ModelError, match=r"detector_fp32\.onnx: .* bytes, more than the limit of 1,000 bytes.*MAX_MODEL_BYTES"):
        Detector(onnx_dir / "detector_fp32.onnx")
