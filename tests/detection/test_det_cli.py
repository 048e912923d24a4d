import json

import pytest
from typer.testing import CliRunner

from vinescout.cli import app

runner = CliRunner()


def _json(result):
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_info_json_contract():
    r = _json(runner.invoke(app, ["detect", "info", "--json"]))
    assert {"params", "macs", "input_wh", "num_classes", "coco_reference"} <= set(r)
    assert {"params", "macs"} <= set(r["coco_reference"])
    assert r["params"] == 2_234_240 and r["input_wh"] == [320, 240] and r["num_classes"] == 3
    assert r["coco_reference"]["params"] == 3_440_060


def test_synth_and_eval_json_contract(tmp_path, onnx_dir):
    res = runner.invoke(app, ["detect", "synth", "--n", "3", "--seed", "77", "--out", str(tmp_path / "d")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "d" / "annotations.json").exists()
    r = _json(runner.invoke(app, ["detect", "eval", "--model", str(onnx_dir / "detector_int8.onnx"),
                                  "--data", str(tmp_path / "d"), "--json", "--out", str(tmp_path / "ev")]))
    assert {"map50", "per_class", "per_size"} <= set(r)
    assert set(r["per_size"]) == {"small", "medium", "large"}
    assert set(r["per_class"]) == {"popillia_japonica", "cetonia_aurata", "phyllopertha_horticola"}
    for f in ("eval.json", "table4.txt", "pr_curves.png", "confusion.png"):
        assert (tmp_path / "ev" / f).exists()
    meta = json.loads((tmp_path / "ev" / "eval.json").read_text())
    assert "versions" in meta and "config" in meta


def test_predict_draws(tmp_path, onnx_dir, synth_dir):
    img = sorted((synth_dir / "images").glob("*.jpg"))[0]
    res = runner.invoke(app, ["detect", "predict", str(img), "--out", str(tmp_path), "--model",
                              str(onnx_dir / "detector_fp32.onnx"), "--score", "0.05"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / f"{img.stem}_det.png").exists() and (tmp_path / "detections.json").exists()


def test_eval_errors_name_the_file(tmp_path):
    res = runner.invoke(app, ["detect", "eval", "--model", str(tmp_path / "nope.onnx"), "--data", str(tmp_path)])
    assert res.exit_code == 2 and "nope.onnx" in res.output
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "annotations.json").write_text('{"images": [], "annotations": [], "categories": []}')
    res = runner.invoke(app, ["detect", "eval", "--model", "demo", "--data", str(empty)])
    if "demo model is not installed" not in res.output:
        assert res.exit_code == 2 and "annotations.json" in res.output and "empty" in res.output


def test_demo_model_eval_contract(tmp_path):
    from vinescout.detection.runtime import demo_model_path

    try:
        demo_model_path()
    except ValueError:
        pytest.skip("demo model not installed")
    runner.invoke(app, ["detect", "synth", "--n", "4", "--seed", "5", "--out", str(tmp_path)])
    r = _json(runner.invoke(app, ["detect", "eval", "--model", "demo", "--data", str(tmp_path), "--json"]))
    assert {"map50", "per_class", "per_size"} <= set(r)


def test_bench_json_contract():
    r = _json(runner.invoke(app, ["detect", "bench", "--json", "--runs", "3", "--warmup", "1"]))
    assert set(r) == {"torch_fp32", "ort_fp32", "ort_fp16", "ort_int8"}
    assert all(v > 0 for v in r.values())


def test_bench_throughput_mode_and_bad_mode():
    r = _json(runner.invoke(app, ["detect", "bench", "--mode", "throughput", "--json", "--runs", "2", "--warmup", "1"]))
    assert set(r) == {"torch_fp32", "ort_fp32", "ort_fp16", "ort_int8"} and all(v > 0 for v in r.values())
    bad = runner.invoke(app, ["detect", "bench", "--mode", "fastest"])
    assert bad.exit_code == 2 and "--mode" in bad.output


def test_report_table6(tmp_path, onnx_dir, synth_dir):
    r = _json(runner.invoke(app, ["detect", "report", "--model-dir", str(onnx_dir), "--data", str(synth_dir),
                                  "--runs", "2", "--json", "--out", str(tmp_path)]))
    assert [row["precision"] for row in r] == ["fp32", "fp16", "int8", "int8-all"]
    w = {row["precision"]: row["weights_kb"] for row in r}
    assert w["fp16"] < 0.6 * w["fp32"] and w["int8"] < 0.4 * w["fp32"]
    assert all(row["peak_kb"] > 320 * 240 * 3 / 1024 for row in r)
    text = (tmp_path / "table6.txt").read_text()
    assert "Memory [kB]" in text and "int8" in text


def test_demo_model_metadata():
    import json as _json_mod

    from vinescout.detection.runtime import DEMO_METADATA, Detector, demo_model_path

    try:
        p = demo_model_path()
    except ValueError:
        pytest.skip("demo model not installed")
    meta = _json_mod.loads((p.parent / DEMO_METADATA).read_text())
    assert "synthetic" in meta["note"] and meta["classes"] == list(Detector("demo").classes)
    assert {"recipe", "seed", "evaluation", "versions", "input_wh"} <= set(meta)
    assert p.stat().st_size < 5e6
    # the shipped file is the CPU int8 model, and its recorded evaluation keeps the bounds
    model_meta = {q.key: q.value for q in __import__("onnx").load(str(p)).metadata_props}
    assert model_meta["precision"] == "int8" and model_meta["float_stem_blocks"] == "2"
    maps = {r["precision"]: r["map50"] for r in meta["evaluation"]["rows"]}
    assert maps["int8"] >= max(0.79, maps["fp32"] - 0.02)
