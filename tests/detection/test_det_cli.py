import json
import math

import numpy as np
import pytest
from PIL import Image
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


@pytest.mark.parametrize("args, words", [
    ([], "4 labels instead of 91; 320x240 pixels instead of 320x320 cut MACs"),
    (["--width", "320", "--height", "320"], "the same 320x320 pixels"),
    (["--width", "640", "--height", "480"], "640x480 pixels instead of 320x320 add MACs"),
])
def test_info_text_describes_the_input_size_asked(args, words):
    res = runner.invoke(app, ["detect", "info", *args])
    assert res.exit_code == 0, res.output
    assert words in res.stdout


def test_synth_and_eval_json_contract(tmp_path, onnx_dir):
    res = runner.invoke(app, ["detect", "synth", "--n", "3", "--seed", "77", "--out", str(tmp_path / "d")])
    assert res.exit_code == 0, res.output
    coco = json.loads((tmp_path / "d" / "annotations.json").read_text())
    assert len(coco["images"]) == 3 and all((tmp_path / "d" / im["file_name"]).is_file() for im in coco["images"])
    r = _json(runner.invoke(app, ["detect", "eval", "--model", str(onnx_dir / "detector_int8.onnx"),
                                  "--data", str(tmp_path / "d"), "--json", "--out", str(tmp_path / "ev")]))
    assert {"map50", "per_class", "per_size", "no_ground_truth", "demo"} <= set(r) and r["demo"] is False
    assert set(r["per_size"]) == {"small", "medium", "large"}
    assert set(r["per_class"]) == {"popillia_japonica", "cetonia_aurata", "phyllopertha_horticola"}
    assert all(v is None or 0 <= v <= 1 for v in [r["map50"], *r["per_class"].values(), *r["per_size"].values()])
    assert [c for c, v in r["per_class"].items() if v is None] == r["no_ground_truth"]  # undefined exactly where no GT
    meta = json.loads((tmp_path / "ev" / "eval.json").read_text())
    assert "provenance" in meta and "config" in meta and meta["result"]["map50"] == r["map50"]
    cm = np.asarray(meta["confusion"])
    assert cm.shape == (4, 4) and cm[:3].sum() == len(coco["annotations"])  # every GT box: found, confused or missed
    table = (tmp_path / "ev" / "table4.txt").read_text().splitlines()
    assert table[0].split() == ["Configuration", "small", "medium", "large", "all"] and len(table) == 7
    for f in ("pr_curves.png", "confusion.png"):
        with Image.open(tmp_path / "ev" / f) as im:
            assert im.format == "PNG" and min(im.size) > 100


def test_synth_box_sizes_and_counts_follow_the_options(tmp_path):
    """Small beetles for training a small-object detector: every box within the asked share
    of the image area (the sprite's box after rotation: a few pixels of rounding), at most
    --max-objects per image; the config recorded; min above max refused by name."""
    out = tmp_path / "small"
    res = runner.invoke(app, ["detect", "synth", "--n", "12", "--seed", "3", "--out", str(out), "--empty", "0",
                              "--min-box-area", "0.002", "--max-box-area", "0.004", "--max-objects", "6"])
    assert res.exit_code == 0, res.output
    coco = json.loads((out / "annotations.json").read_text())
    area = np.array([a["bbox"][2] * a["bbox"][3] for a in coco["annotations"]]) / (320 * 240)
    assert len(area) > 12 and area.min() > 0.0015 and area.max() < 0.005
    per_image = np.bincount([a["image_id"] for a in coco["annotations"]])
    assert per_image.max() <= 6 and per_image.max() > 3
    assert coco["info"]["config"]["min_area_frac"] == 0.002 and coco["info"]["config"]["max_objects"] == 6
    bad = runner.invoke(app, ["detect", "synth", "--n", "2", "--out", str(tmp_path / "bad"),
                              "--min-box-area", "0.05", "--max-box-area", "0.01"])
    assert bad.exit_code == 2 and "min_area_frac" in bad.output and "Traceback" not in bad.output
    assert not (tmp_path / "bad" / "annotations.json").exists()
    # boxes bigger than the share beetles may cover together would all be left out: no beetle at all
    big = runner.invoke(app, ["detect", "synth", "--n", "2", "--out", str(tmp_path / "big"),
                              "--min-box-area", "0.9", "--max-box-area", "1.0"])
    assert big.exit_code == 2 and "min_area_frac must be at most 0.6" in big.output


def test_predict_draws_and_names_the_model(tmp_path, onnx_dir, synth_dir):
    img = sorted((synth_dir / "images").glob("*.jpg"))[0]
    model = onnx_dir / "detector_fp32.onnx"
    res = runner.invoke(app, ["detect", "predict", str(img), "--out", str(tmp_path), "--model", str(model),
                              "--score", "0.05"])
    assert res.exit_code == 0, res.output
    assert res.stdout.splitlines()[0] == f"model: {model} (fp32)"
    saved = json.loads((tmp_path / "detections.json").read_text())
    assert saved["model"] == str(model) and saved["precision"] == "fp32" and saved["demo_model"] is False
    dets = saved["detections"][str(img)]
    assert dets and all(d["score"] >= 0.05 for d in dets)
    with Image.open(img) as src, Image.open(tmp_path / f"{img.stem}_det.png") as drawn:
        a, b = np.asarray(src.convert("RGB")), np.asarray(drawn.convert("RGB"))
    assert a.shape == b.shape
    x1, y1, x2, y2 = (int(round(v)) for v in dets[0]["box"])
    x1, y1 = min(max(x1, 0), a.shape[1] - 1), min(max(y1, 0), a.shape[0] - 1)
    assert (a[y1, x1:x2] != b[y1, x1:x2]).any()  # the top edge of the first box is drawn


def test_eval_errors_name_the_file(tmp_path, onnx_dir):
    res = runner.invoke(app, ["detect", "eval", "--model", str(tmp_path / "nope.onnx"), "--data", str(tmp_path)])
    assert res.exit_code == 2 and "nope.onnx" in res.output
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "annotations.json").write_text('{"images": [], "annotations": [], "categories": []}')
    res = runner.invoke(app, ["detect", "eval", "--model", str(onnx_dir / "detector_int8.onnx"), "--data", str(empty)])
    assert res.exit_code == 2, res.output
    assert "annotations.json" in res.output and "empty dataset" in res.output and "lists no image" in res.output


def test_demo_model_eval_contract(tmp_path):
    from vinescout.detection.runtime import demo_model_path

    demo_model_path()  # shipped with the package: its absence is a failure, not a skip
    runner.invoke(app, ["detect", "synth", "--n", "4", "--seed", "5", "--out", str(tmp_path)])
    r = _json(runner.invoke(app, ["detect", "eval", "--model", "demo", "--data", str(tmp_path), "--json"]))
    assert {"map50", "per_class", "per_size"} <= set(r) and r["demo"] is True
    assert r["map50"] > 0.5  # synthetic images like the ones it was trained on
    text = runner.invoke(app, ["detect", "eval", "--model", "demo", "--data", str(tmp_path)])
    assert "synthetic-data weights, not for real fields" in text.stdout.splitlines()[0]


@pytest.fixture(scope="module")
def bench_dir(tmp_path_factory, random_model, onnx_dir):
    """A `detect export`-like folder (model.pt + ONNX files) for the random model, built once."""
    import shutil

    import torch

    d = tmp_path_factory.mktemp("bench")
    torch.save({"model": random_model.state_dict()}, d / "model.pt")
    for f in onnx_dir.glob("detector_*.onnx"):
        shutil.copyfile(f, d / f.name)
    return d


def _ratio_line(output: str) -> float:
    line = next(l for l in output.splitlines() if l.startswith("int8 / fp32"))
    return float(line.split("=")[1].split("x")[0])


def test_bench_json_contract(bench_dir):
    r = _json(runner.invoke(app, ["detect", "bench", "--model-dir", str(bench_dir), "--json", "--runs", "3",
                                  "--warmup", "1"]))
    assert set(r) == {"torch_fp32", "ort_fp32", "ort_fp16", "ort_int8"}
    assert all(isinstance(v, float) and math.isfinite(v) and v > 0 for v in r.values())


def test_benchmark_records_what_it_timed(bench_dir):
    """The numbers are derived from the timings they claim: fps = 1 / median, the requested run
    count, p90 >= median, and the int8/fp32 ratio from the same two measurements."""
    from vinescout.detection.bench import BACKENDS, benchmark

    res = benchmark(bench_dir, threads=1, runs=3, warmup=0, rounds=1)
    for k in BACKENDS:
        d = res["detail"][k]
        assert d["runs"] == 3 and d["p90_ms"] >= d["median_ms"] > 0
        assert math.isclose(d["fps"], 1000.0 / d["median_ms"], rel_tol=1e-9)
        assert res["fps"][k] == round(d["fps"], 2)
    assert math.isclose(res["int8_over_fp32"], res["detail"]["ort_int8"]["fps"] / res["detail"]["ort_fp32"]["fps"])
    assert res["threads"] == 1 and res["mode"] == "latency" and res["input_wh"] == [320, 240]


def test_bench_throughput_mode_and_bad_mode(bench_dir):
    res = runner.invoke(app, ["detect", "bench", "--model-dir", str(bench_dir), "--mode", "throughput", "--threads", "2",
                              "--runs", "2", "--warmup", "1"])
    assert res.exit_code == 0, res.output
    fps = {l.split()[0]: float(l.split()[1]) for l in res.stdout.splitlines() if " fps " in l}
    assert set(fps) >= {"torch_fp32", "ort_fp32", "ort_fp16", "ort_int8"}
    assert "[throughput, 2 threads" in res.stdout
    assert math.isclose(_ratio_line(res.stdout), fps["ort_int8"] / fps["ort_fp32"], abs_tol=0.011)
    bad = runner.invoke(app, ["detect", "bench", "--mode", "fastest"])
    assert bad.exit_code == 2 and "--mode" in bad.output


def test_report_table6(tmp_path, onnx_dir, synth_dir):
    r = _json(runner.invoke(app, ["detect", "report", "--model-dir", str(onnx_dir), "--data", str(synth_dir),
                                  "--runs", "2", "--json", "--out", str(tmp_path)]))
    assert [row["precision"] for row in r] == ["fp32", "fp16", "int8", "int8-all"]
    w = {row["precision"]: row["weights_kb"] for row in r}
    assert w["fp16"] < 0.6 * w["fp32"] and w["int8"] < 0.4 * w["fp32"]
    assert all(row["peak_kb"] > 320 * 240 * 3 / 1024 for row in r)
    assert all(math.isclose(row["fps"], 1000.0 / row["latency_ms"]) for row in r)
    text = (tmp_path / "table6.txt").read_text()
    assert "Memory [kB]" in text and "int8" in text
    saved = json.loads((tmp_path / "deploy.json").read_text())
    assert [row["precision"] for row in saved["rows"]] == ["fp32", "fp16", "int8", "int8-all"]


def test_demo_model_metadata():
    import json as _json_mod

    from vinescout.detection.runtime import DEMO_METADATA, Detector, demo_model_path

    p = demo_model_path()  # shipped with the package: its absence is a failure, not a skip
    meta = _json_mod.loads((p.parent / DEMO_METADATA).read_text())
    det = Detector("demo")
    assert "synthetic" in meta["note"] and meta["classes"] == list(det.classes)
    assert det.is_demo and "not for real fields" in det.describe() and "demo=True" in repr(det)
    assert {"recipe", "seed", "evaluation", "versions", "input_wh"} <= set(meta)
    assert p.stat().st_size < 5e6
    # the shipped file is the CPU int8 model, and its recorded evaluation keeps the bounds
    model_meta = {q.key: q.value for q in __import__("onnx").load(str(p)).metadata_props}
    assert model_meta["precision"] == "int8" and model_meta["float_stem_blocks"] == "2"
    maps = {r["precision"]: r["map50"] for r in meta["evaluation"]["rows"]}
    assert maps["int8"] >= max(0.79, maps["fp32"] - 0.02)
    # the false-alarm benchmark recorded for it: <= 0.05 per unseen real-photo frame at 0.5,
    # with synthetic mAP >= 0.95, measured on the same file (its sha256)
    fa = meta["false_alarms"]
    at = {r["threshold"]: r for r in fa["sets"]["held-out photos"]["model"]}
    assert at[0.5]["frames"] >= 100 and at[0.5]["per_frame"] <= 0.05 and maps["int8"] >= 0.95
    from vinescout.provenance import file_sha256

    assert fa["provenance"]["inputs"]["model"]["sha256"] == file_sha256(p)


def _fake_run(run, data, epochs_s, init=None, **conf):
    """A training folder in the schema `detect train` writes (run_record, log.csv)."""
    from vinescout.provenance import DETECTION_PACKAGES, run_record

    run.mkdir(parents=True)
    (run / "model.pt").write_bytes(b"weights of " + run.name.encode())
    cfg = {"classes": ["a"], "input_wh": [320, 240], "data": str(data), "init": init, "recipe": "demo", **conf}
    meta = run_record({**cfg, "seed": 0}, packages=DETECTION_PACKAGES, inputs={"init": init})
    (run / "config.json").write_text(json.dumps({**meta, "num_train": 1, "num_val": 1}))
    (run / "log.csv").write_text("epoch,time_s\n" + "".join(f"{k + 1},{t}\n" for k, t in enumerate(epochs_s)))
    return run


def _package_inputs(tmp_path, onnx_dir):
    import shutil

    from vinescout.provenance import run_record

    exp = tmp_path / "export"
    exp.mkdir()
    shutil.copy(onnx_dir / "detector_int8.onnx", exp / "detector_int8.onnx")
    (exp / "export.json").write_text(json.dumps({"config": {"calib_n": 4}}))
    rep = tmp_path / "deploy.json"
    rep.write_text(json.dumps({**run_record({"data": "test"}), "rows": []}))
    return exp, rep


@pytest.mark.parametrize("text, words", [
    ("[" * 100000 + "]" * 100000, "nested too deeply"),
    ('{"rows": [{"map50": NaN}]}', "NaN is not a JSON number"),
    ("[1, 2]", "must be a JSON object"),
])
def test_package_inputs_are_read_bounded_and_strict(tmp_path, text, words):
    from vinescout.detection.errors import OptionError
    from vinescout.detection.package import read_json

    (tmp_path / "r.json").write_text(text)
    with pytest.raises(OptionError, match="r.json") as err:
        read_json(tmp_path / "r.json", "the report")
    assert words in str(err.value) and "the report" in str(err.value)
    with pytest.raises(OptionError, match="the report not found"):
        read_json(tmp_path / "absent.json", "the report")


def test_package_records_the_training_data_and_the_false_alarms(tmp_path, onnx_dir, synth_dir):
    """The demo model's metadata says how its training images were made (generator seed and
    settings, read from the data set) and carries the false-alarm benchmark given to it."""
    exp, rep = _package_inputs(tmp_path, onnx_dir)
    run = _fake_run(tmp_path / "run", synth_dir, [2.5])
    fa = tmp_path / "fa.json"
    fa.write_text(json.dumps({"sets": {"held-out photos": {}}}))
    out = tmp_path / "pkg"
    res = runner.invoke(app, ["detect", "package", "--export-dir", str(exp), "--report", str(rep), "--run", str(run),
                              "--out", str(out), "--false-alarms", str(fa)])
    assert res.exit_code == 0, res.output
    meta = json.loads((out / "detector_int8.json").read_text())
    assert meta["training_data"]["seed"] == 123 and meta["training_data"]["config"]["photo_prob"] == 0.0
    assert meta["false_alarms"] == {"sets": {"held-out photos": {}}}
    assert meta["train_machine"] == json.loads((run / "config.json").read_text())["provenance"]["machine"]
    assert meta["evaluation"]["machine"]["python"] and meta["epochs"] == 1 and meta["train_time_s"] == 2.5
    assert (out / "detector_int8.onnx").read_bytes() == (exp / "detector_int8.onnx").read_bytes()
    assert sorted(p.name for p in out.iterdir()) == ["detector_int8.json", "detector_int8.onnx"]


def test_package_follows_the_fine_tuning_chain(tmp_path, onnx_dir, synth_dir):
    """A model fine-tuned with --init records every run behind it, oldest first, with the
    total epochs and time; a chain that loops is refused."""
    exp, rep = _package_inputs(tmp_path, onnx_dir)
    a = _fake_run(tmp_path / "a", synth_dir, [10.0, 20.0], lr=2e-3)
    b = _fake_run(tmp_path / "b", synth_dir, [5.0], init=str(a / "model.pt"), lr=3e-4, empty_negatives=True)
    c = _fake_run(tmp_path / "c", synth_dir, [1.0, 1.5], init=str(b / "model.pt"), lr=3e-4)
    res = runner.invoke(app, ["detect", "package", "--export-dir", str(exp), "--report", str(rep), "--run", str(c),
                              "--out", str(tmp_path / "pkg")])
    assert res.exit_code == 0, res.output
    meta = json.loads((tmp_path / "pkg" / "detector_int8.json").read_text())
    assert [r["run"] for r in meta["lineage"]] == [str(a), str(b), str(c)]
    assert [r["epochs"] for r in meta["lineage"]] == [2, 1, 2] and meta["epochs"] == 5
    assert meta["train_time_s"] == 37.5 and len(meta["train_log"]) == 2
    assert [r["empty_negatives"] for r in meta["lineage"]] == [False, True, False]  # absent: the old loss
    from vinescout.provenance import file_sha256

    assert meta["lineage"][1]["init"]["sha256"] == file_sha256(a / "model.pt") and meta["lineage"][0]["init"] is None
    # a run whose start is its own model: refused as a loop, nothing written
    loop = _fake_run(tmp_path / "loop", synth_dir, [1.0], init=str(tmp_path / "loop" / "model.pt"))
    res = runner.invoke(app, ["detect", "package", "--export-dir", str(exp), "--report", str(rep), "--run", str(loop),
                              "--out", str(tmp_path / "pkg2")])
    assert res.exit_code == 2 and "--init chain loops" in res.output, res.output
    assert not (tmp_path / "pkg2").exists()


def test_small_demo_model_and_the_lens_chosen_for_it():
    """The shipped demo-small model: the small anchor scales, its recorded benchmarks, and
    the mission's default lens and score read off its recorded detectability curve (the
    first length with recall >= 0.8 at the mission's score is DETECTABLE_LENGTH_PX)."""
    from vinescout.detection.postprocess import ANCHOR_PRESETS
    from vinescout.detection.runtime import Detector, demo_model_path
    from vinescout.mission.explore import DetectionSettings
    from vinescout.provenance import file_sha256
    from vinescout.sensing.camera import DETECTABLE_LENGTH_PX

    p = demo_model_path("demo-small")
    meta = json.loads(p.with_suffix(".json").read_text())
    det = Detector("demo-small", threads=1)
    assert det.is_demo and det.anchor_scales == ANCHOR_PRESETS["small"] and det.precision == "int8"
    assert "synthetic" in meta["note"] and meta["file"] == p.name and meta["classes"] == list(det.classes)
    assert p.stat().st_size == meta["bytes"] < 5e6
    fa = meta["false_alarms"]
    assert fa["provenance"]["inputs"]["model"]["sha256"] == file_sha256(p)
    at = {r["threshold"]: r for r in fa["sets"]["held-out photos"]["model"]}
    assert at[0.5]["per_frame"] <= 0.05
    curve = meta["detectability"]
    assert curve["config"]["score"] == DetectionSettings().score and DetectionSettings().model == "demo-small"
    first = min(r["length_px"] for r in curve["rows"] if r["recall"] >= 0.8)
    assert first == DETECTABLE_LENGTH_PX
    with pytest.raises(Exception, match="no shipped model is called 'demo-tiny'; shipped: demo, demo-small"):
        demo_model_path("demo-tiny")


def test_package_as_the_small_demo_model(tmp_path, onnx_dir, synth_dir):
    exp, rep = _package_inputs(tmp_path, onnx_dir)
    run = _fake_run(tmp_path / "run", synth_dir, [2.5])
    curve = tmp_path / "curve.json"
    curve.write_text(json.dumps({"rows": [{"length_px": 16.0, "recall": 0.9}]}))
    out = tmp_path / "pkg"
    res = runner.invoke(app, ["detect", "package", "--export-dir", str(exp), "--report", str(rep), "--run", str(run),
                              "--out", str(out), "--name", "demo-small", "--detectability", str(curve)])
    assert res.exit_code == 0, res.output
    assert sorted(q.name for q in out.iterdir()) == ["detector_small_int8.json", "detector_small_int8.onnx"]
    meta = json.loads((out / "detector_small_int8.json").read_text())
    assert meta["file"] == "detector_small_int8.onnx" and meta["detectability"]["rows"][0]["recall"] == 0.9
    res = runner.invoke(app, ["detect", "package", "--export-dir", str(exp), "--report", str(rep), "--run", str(run),
                              "--out", str(tmp_path / "pkg2"), "--name", "small"])
    assert res.exit_code == 2 and "--name must be one of demo, demo-small, got 'small'" in res.output
    assert not (tmp_path / "pkg2").exists()
