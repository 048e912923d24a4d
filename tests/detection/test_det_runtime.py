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
