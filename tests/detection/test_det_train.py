import csv

import pytest
import torch

from vinescout.detection.train import TrainingError, TrainConfig, lr_at, recipe, train


def _cfg(data, out, epochs):
    return recipe("demo", data=str(data), out=str(out), epochs=epochs, batch_size=2, max_steps_per_epoch=1,
                  warmup_epochs=1.0, seed=5, threads=None)


def test_resume_equals_uninterrupted_run(synth_dir, tmp_path):
    train(_cfg(synth_dir, tmp_path / "full", 2), progress=False)
    train(_cfg(synth_dir, tmp_path / "part", 1), progress=False)  # "interrupted" after epoch 1
    cfg = _cfg(synth_dir, tmp_path / "part", 2)
    train(cfg, resume=True, progress=False)
    a = torch.load(tmp_path / "full" / "last.pt", weights_only=True)
    b = torch.load(tmp_path / "part" / "last.pt", weights_only=True)
    assert a["epoch"] == b["epoch"] == 2
    for k, v in a["model"].items():
        torch.testing.assert_close(v, b["model"][k], msg=k)
    rows = list(csv.DictReader((tmp_path / "part" / "log.csv").open()))
    assert [r["epoch"] for r in rows] == ["1", "2"]
    assert {"loss", "lr", "bbox_regression", "classification", "val_map50"} <= set(rows[0])
    import json

    from vinescout.detection.train import load_trained

    result = json.loads((tmp_path / "part" / "result.json").read_text())
    assert result["epochs_done"] == 2 and result["final"]["epoch"] == 2
    assert result["final"]["loss"] == pytest.approx(float(rows[-1]["loss"]))
    config = json.loads((tmp_path / "part" / "config.json").read_text())
    assert config["num_train"] + config["num_val"] == 6 and config["config"]["epochs"] == 2
    model, classes, wh = load_trained(tmp_path / "part" / "model.pt")  # the final weights, loadable on their own
    assert classes == cfg.classes and wh == (320, 240)
    for k, v in model.state_dict().items():
        torch.testing.assert_close(v, b["model"][k], msg=k)


def test_paper_recipe_is_the_default():
    c = TrainConfig()
    assert (c.optimizer, c.lr, c.momentum, c.weight_decay, c.warmup_epochs, c.min_lr, c.epochs) == \
        ("sgd", 2.5e-4, 0.9, 5e-4, 10.0, 5e-5, 300)


def test_lr_schedule_warmup_then_cosine_to_min():
    c = TrainConfig(epochs=20, warmup_epochs=10)
    spe = 4
    lrs = [lr_at(s, spe, c) for s in range(20 * spe)]
    assert lrs[0] == pytest.approx(2.5e-6)
    assert max(lrs) == pytest.approx(2.5e-4)
    assert lrs.index(max(lrs)) == 40
    assert lrs[-1] == pytest.approx(5e-5, rel=0.01)
    assert all(a <= b for a, b in zip(lrs[:40], lrs[1:41]))
    assert all(a >= b for a, b in zip(lrs[40:], lrs[41:]))


def test_unknown_recipe_and_setting():
    from vinescout.errors import VinescoutError

    with pytest.raises(VinescoutError, match="unknown recipe 'fast'; known: paper, demo"):
        recipe("fast")
    with pytest.raises(VinescoutError, match="unknown training setting 'epoch'"):
        recipe("demo", epoch=3)  # a typo must not be ignored


@pytest.mark.parametrize("field, value, words", [
    ("epochs", 0, "epochs must be a whole number >= 1"),
    ("batch_size", 1, "batch_size must be a whole number >= 2"),
    ("lr", float("nan"), "lr must be a finite number > 0"),
    ("lr", float("inf"), "lr must be a finite number > 0"),
    ("min_lr", 1.0, "min_lr must be a finite number >= 0 and <= 0.002"),
    ("momentum", -0.1, "momentum must be a finite number >= 0"),
    ("train_frac", 0.0, "train_frac must be a finite number > 0"),
    ("input_wh", (100000, 100000), "input_wh 100000x100000 is outside the supported range"),
    ("optimizer", "adam", "optimizer must be 'sgd' or 'adamw'"),
])
def test_bad_settings_are_refused_before_any_work(tmp_path, synth_dir, field, value, words):
    from vinescout.detection.errors import OptionError

    cfg = recipe("demo", data=str(synth_dir), out=str(tmp_path / "run"), **{field: value})
    with pytest.raises(OptionError, match=__import__("re").escape(words)):
        train(cfg, progress=False)
    assert not (tmp_path / "run").exists()  # nothing written, no untrained model


def test_a_dataset_without_boxes_is_not_trained_on(tmp_path):
    import json

    from PIL import Image

    from vinescout.detection.errors import DatasetError

    (tmp_path / "d" / "images").mkdir(parents=True)
    images = []
    for i in range(6):
        Image.new("RGB", (64, 48), (90, 140, 60)).save(tmp_path / "d" / "images" / f"{i}.jpg")
        images.append({"id": i + 1, "file_name": f"images/{i}.jpg"})
    (tmp_path / "d" / "annotations.json").write_text(json.dumps(
        {"images": images, "annotations": [], "categories": [{"id": 1, "name": "popillia_japonica"}]}))
    with pytest.raises(DatasetError, match="holds no annotated box"):
        train(_cfg(tmp_path / "d", tmp_path / "run", 1), progress=False)
    assert not (tmp_path / "run").exists()


def test_cli_eval_and_export_of_a_trained_model(synth_dir, tmp_path):
    import json

    from typer.testing import CliRunner

    from vinescout.cli import app

    train(_cfg(synth_dir, tmp_path / "run", 1), progress=False)
    runner = CliRunner()
    r = runner.invoke(app, ["detect", "eval", "--model", str(tmp_path / "run" / "model.pt"), "--data", str(synth_dir), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["backend"] == "torch_fp32"
    r = runner.invoke(app, ["detect", "export", "--model", str(tmp_path / "run" / "model.pt"), "--calib", str(synth_dir),
                            "--out", str(tmp_path / "exp"), "--calib-n", "2"])
    assert r.exit_code == 0, r.output
    meta = json.loads((tmp_path / "exp" / "export.json").read_text())
    assert set(meta["files"]) == {"fp32", "fp16", "int8", "int8_all"}
    for k, f in meta["files"].items():
        assert __import__("pathlib").Path(f["path"]).stat().st_size == f["bytes"]
    assert (tmp_path / "exp" / "model.pt").read_bytes() == (tmp_path / "run" / "model.pt").read_bytes()
    from vinescout.detection.runtime import Detector

    assert Detector(tmp_path / "exp" / "detector_int8.onnx", threads=1).precision == "int8"


def test_bad_or_missing_device_is_a_clear_error_before_any_work(synth_dir, tmp_path):
    from vinescout.detection.train import check_device

    check_device("cpu")
    with pytest.raises(ValueError, match="'cpu', 'cuda' or 'cuda:N'"):
        check_device("gpu0")
    if torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA device"):
            check_device(f"cuda:{torch.cuda.device_count()}")
    else:
        cfg = TrainConfig(data=str(synth_dir), out=str(tmp_path / "run"), epochs=1, device="cuda")
        with pytest.raises(ValueError, match="no CUDA GPU"):
            train(cfg, progress=False)
        assert not (tmp_path / "run").exists()  # nothing written


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_cuda_training_step_and_cpu_reload(synth_dir, tmp_path):
    from vinescout.detection.train import load_trained

    cfg = TrainConfig(data=str(synth_dir), out=str(tmp_path), epochs=1, batch_size=2, max_steps_per_epoch=2,
                      device="cuda", augment=False)
    res = train(cfg, progress=False)
    assert res["epochs_done"] == 1
    model = load_trained(tmp_path / "model.pt")[0]  # a CUDA-trained model loads on the CPU
    assert next(model.parameters()).device.type == "cpu"


def test_init_fine_tunes_from_a_vinescout_model(synth_dir, tmp_path):
    import json

    train(_cfg(synth_dir, tmp_path / "base", 1), progress=False)
    base = torch.load(tmp_path / "base" / "model.pt", weights_only=True)["model"]
    cfg = _cfg(synth_dir, tmp_path / "ft", 1)
    cfg.init, cfg.lr, cfg.min_lr, cfg.seed = str(tmp_path / "base" / "model.pt"), 1e-12, 0.0, 9
    train(cfg, progress=False)
    ft = torch.load(tmp_path / "ft" / "model.pt", weights_only=True)["model"]
    from vinescout.detection.model import build_model

    fresh = build_model().state_dict()
    params = [k for k in base if "running" not in k and "num_batches" not in k]
    for k in params:  # a step of 1e-12 leaves the starting weights: the init's, class head included
        torch.testing.assert_close(ft[k], base[k], atol=1e-6, rtol=0, msg=k)
    assert any(not torch.allclose(fresh[k], base[k]) for k in params if "classification_head" in k)
    inputs = json.loads((tmp_path / "ft" / "config.json").read_text())["provenance"]["inputs"]
    from vinescout.provenance import file_sha256

    assert inputs["init"]["sha256"] == file_sha256(tmp_path / "base" / "model.pt")


def test_init_is_refused_when_it_does_not_fit(synth_dir, tmp_path):
    from vinescout.detection.errors import ModelError, OptionError

    train(_cfg(synth_dir, tmp_path / "base", 1), progress=False)
    ck = torch.load(tmp_path / "base" / "model.pt", weights_only=True)
    cfg = _cfg(synth_dir, tmp_path / "run", 1)
    cfg.init = str(tmp_path / "base" / "model.pt")
    cfg.pretrained = str(tmp_path / "base" / "model.pt")
    with pytest.raises(OptionError, match="either init .* or pretrained"):
        train(cfg, progress=False)
    cfg.pretrained = None
    torch.save({**ck, "classes": ["a", "b", "c"]}, tmp_path / "other.pt")
    cfg.init = str(tmp_path / "other.pt")
    with pytest.raises(ModelError, match=r"other.pt: trained for classes \['a', 'b', 'c'\]"):
        train(cfg, progress=False)
    torch.save(ck["model"], tmp_path / "bare.pt")
    cfg.init = str(tmp_path / "bare.pt")
    with pytest.raises(ModelError, match="bare.pt: not a vinescout checkpoint.*--pretrained"):
        train(cfg, progress=False)
    assert not (tmp_path / "run").exists()


def test_empty_negatives_switch_reaches_the_loss(tmp_path):
    """On a set with beetle-free images, the switch changes the training loss; off, it is
    torchvision's loss (which ignores those images), and the run records which."""
    import json

    from vinescout.detection.synth import SynthConfig, generate

    data = tmp_path / "half_empty"
    generate(6, 4, data, SynthConfig(empty_prob=0.5))
    ann = json.loads((data / "annotations.json").read_text())
    with_box = {a["image_id"] for a in ann["annotations"]}
    assert 0 < len(with_box) < len(ann["images"])  # the set really mixes empty and annotated images
    losses = {}
    for on in (True, False):
        cfg = recipe("demo", data=str(data), out=str(tmp_path / f"run_{on}"), epochs=1, batch_size=4,
                     max_steps_per_epoch=1, seed=5, empty_negatives=on, train_frac=1.0)
        train(cfg, progress=False)
        losses[on] = float(next(csv.DictReader((tmp_path / f"run_{on}" / "log.csv").open()))["classification"])
        assert json.loads((tmp_path / f"run_{on}" / "config.json").read_text())["config"]["empty_negatives"] is on
    assert losses[True] > losses[False]


def test_anchor_scales_are_trained_recorded_and_resumed(synth_dir, tmp_path):
    import json

    from vinescout.detection.errors import ModelError
    from vinescout.detection.model import anchor_scales
    from vinescout.detection.postprocess import ANCHOR_PRESETS, STANDARD_SCALES
    from vinescout.detection.train import load_trained

    small = ANCHOR_PRESETS["small"]
    cfg = _cfg(synth_dir, tmp_path / "run", 1)
    cfg.anchor_scales = "small"
    train(cfg, progress=False)
    assert tuple(torch.load(tmp_path / "run" / "model.pt", weights_only=True)["anchor_scales"]) == small
    assert tuple(json.loads((tmp_path / "run" / "config.json").read_text())["config"]["anchor_scales"]) == small
    for name in ("model.pt", "last.pt"):
        assert anchor_scales(load_trained(tmp_path / "run" / name)[0]) == small
    again = _cfg(synth_dir, tmp_path / "run", 2)  # anchor scales left at the standard ones
    with pytest.raises(TrainingError, match=r"last\.pt: .*anchor_scales: checkpoint \[0\.05, .*asked \[0\.2, "):
        train(again, resume=True, progress=False)
    again.anchor_scales = list(small)
    train(again, resume=True, progress=False)
    assert torch.load(tmp_path / "run" / "last.pt", weights_only=True)["epoch"] == 2
    old = torch.load(tmp_path / "run" / "model.pt", weights_only=True)
    del old["anchor_scales"]
    torch.save(old, tmp_path / "old.pt")  # a model.pt from before the scales were recorded
    assert anchor_scales(load_trained(tmp_path / "old.pt")[0]) == STANDARD_SCALES


def test_cli_refuses_unknown_anchor_scales(synth_dir, tmp_path):
    from typer.testing import CliRunner

    from vinescout.cli import app

    r = CliRunner().invoke(app, ["detect", "train", "--data", str(synth_dir), "--out", str(tmp_path / "run"),
                                 "--anchors", "tiny"])
    assert r.exit_code == 2 and "anchor scales 'tiny' is neither a preset (standard, small)" in r.output
    assert not (tmp_path / "run").exists()
