"""What `detect train` and `detect report` may be trusted with: a resume continues only the
run it names (same settings, same data, more epochs), a diverging or failed fresh run
destroys nothing, settings that do not do what they say are recorded honestly and
warned about, and a report describes the files of one export."""

from __future__ import annotations

import csv
import json
import shutil
import warnings
from pathlib import Path

import pytest
import torch
from test_det_train import _cfg
from typer.testing import CliRunner

from vinescout.cli import app
from vinescout.detection.train import TrainConfig, TrainingError, TrainWarning, train
from vinescout.provenance import file_sha256

runner = CliRunner()


def _state(folder: Path) -> dict[str, tuple[int, int, str]]:
    """Each file's inode, modification time and sha256: a rewrite with the same bytes shows too."""
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns, file_sha256(p)) for p in sorted(folder.iterdir())}


def _quiet_train(cfg: TrainConfig, **kw) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TrainWarning)
        return train(cfg, progress=False, **kw)


@pytest.fixture(scope="module")
def one_epoch(tmp_path_factory, synth_dir) -> Path:
    """A complete one-epoch run (demo recipe, seed 5, batch 2, one step), copied by each test."""
    out = tmp_path_factory.mktemp("one_epoch") / "run"
    _quiet_train(_cfg(synth_dir, out, 1))
    return out


def _copy(run: Path, tmp_path: Path, name: str = "run") -> Path:
    return Path(shutil.copytree(run, tmp_path / name))


def _stop_at_step(monkeypatch, first: int) -> None:
    """Interrupt (Ctrl-C) the run when it reaches global step ``first``."""
    from vinescout.detection import train as train_mod

    real = train_mod.lr_at

    def lr_at(step, spe, cfg):
        if step >= first:
            raise KeyboardInterrupt
        return real(step, spe, cfg)

    monkeypatch.setattr(train_mod, "lr_at", lr_at)


# ---------------------------------------------------------------- resume: the same run or none


def test_resume_refuses_other_settings_listing_each_before_writing(one_epoch, synth_dir, tmp_path):
    run = _copy(one_epoch, tmp_path)
    before = _state(run)
    cfg = _cfg(synth_dir, run, 2)
    cfg.lr, cfg.seed, cfg.batch_size, cfg.optimizer = 0.1, 6, 3, "sgd"
    cfg.input_wh, cfg.augment, cfg.max_steps_per_epoch = (160, 120), False, 2
    with pytest.raises(TrainingError) as err:
        _quiet_train(cfg, resume=True)
    msg = str(err.value)
    for words in ("optimizer: checkpoint 'adamw', asked 'sgd'", "lr: checkpoint 0.002, asked 0.1",
                  "seed: checkpoint 5, asked 6", "batch_size: checkpoint 2, asked 3",
                  "input_wh: checkpoint [320, 240], asked [160, 120]", "augment: checkpoint True, asked False",
                  "max_steps_per_epoch: checkpoint 1, asked 2"):
        assert words in msg, msg
    assert "(7 difference(s))" in msg and "start afresh without --resume" in msg and str(run / "last.pt") in msg
    assert _state(run) == before  # config.json included: nothing written before the refusal
    paper = _cfg(synth_dir, run, 2)
    paper.recipe = "paper"
    with pytest.raises(TrainingError, match="recipe: checkpoint 'demo', asked 'paper'"):
        _quiet_train(paper, resume=True)
    started = _cfg(synth_dir, run, 2)
    started.init = str(one_epoch / "model.pt")  # the run started from scratch, not from this model
    with pytest.raises(TrainingError, match=r"\(1 difference\(s\)\): init: checkpoint none, asked sha256 "
                                            + file_sha256(one_epoch / "model.pt")[:16]):
        _quiet_train(started, resume=True)
    assert _state(run) == before


def test_resume_compares_the_data_by_content_not_by_path(one_epoch, synth_dir, tmp_path):
    from PIL import Image

    from vinescout.detection.synth import generate

    run = _copy(one_epoch, tmp_path)
    before = _state(run)
    other = tmp_path / "other"
    generate(6, 9, other)
    with pytest.raises(TrainingError) as err:
        _quiet_train(_cfg(other, run, 2), resume=True)
    assert "data annotations: checkpoint sha256" in str(err.value) and "data images: checkpoint sha256" in str(err.value)
    touched = Path(shutil.copytree(synth_dir, tmp_path / "touched"))
    img = sorted((touched / "images").glob("*.jpg"))[0]
    pixels = Image.open(img).convert("RGB")
    pixels.putpixel((0, 0), (255, 0, 255))
    pixels.save(img, quality=100)  # same name, same size in pixels: only the content differs
    with pytest.raises(TrainingError) as err:
        _quiet_train(_cfg(touched, run, 2), resume=True)
    assert "data images: checkpoint sha256" in str(err.value) and "data annotations" not in str(err.value)
    assert _state(run) == before


def test_an_older_checkpoint_is_checked_against_its_config_json(one_epoch, synth_dir, tmp_path):
    """last.pt written before it recorded the data's digests: those of the config.json of
    the same run stand in; without one, the data cannot be checked and resume is refused."""
    from vinescout.detection.synth import generate

    run = _copy(one_epoch, tmp_path)
    ck = torch.load(run / "last.pt", weights_only=True)
    del ck["inputs"]
    torch.save(ck, run / "last.pt")
    other = tmp_path / "other"
    generate(6, 9, other)
    recorded = json.loads((run / "config.json").read_text())["provenance"]["inputs"]["data"]["images"]["sha256"]
    with pytest.raises(TrainingError, match=f"data images: checkpoint sha256 {recorded[:16]}"):
        _quiet_train(_cfg(other, run, 2), resume=True)
    (run / "config.json").unlink()
    with pytest.raises(TrainingError, match="records no digest of its training data"):
        _quiet_train(_cfg(synth_dir, run, 2), resume=True)


def test_resume_takes_only_the_allowed_changes_and_more_epochs(one_epoch, synth_dir, tmp_path):
    run = _copy(one_epoch, tmp_path)
    moved = Path(shutil.copytree(synth_dir, tmp_path / "moved"))  # the same data elsewhere
    cfg = _cfg(moved, run, 2)
    cfg.threads, cfg.val_every, cfg.device = 1, 1, "cpu"
    res = _quiet_train(cfg, resume=True)
    assert res["epochs_done"] == 2 and torch.load(run / "last.pt", weights_only=True)["epoch"] == 2
    assert json.loads((run / "config.json").read_text())["config"]["val_every"] == 1

    before = _state(run)
    with pytest.raises(TrainingError, match=r"already done 2 epochs, more than the 1 asked .*--epochs above 2"):
        _quiet_train(_cfg(synth_dir, run, 1), resume=True)
    assert _state(run) == before
    with pytest.warns(TrainWarning, match=r"already complete \(2 of 2 epochs.*nothing rewritten"):
        done = train(_cfg(synth_dir, run, 2), resume=True, progress=False)
    assert _state(run) == before
    stored = json.loads((run / "result.json").read_text())["final"]
    assert done["final"] == stored and type(done["final"]["epoch"]) is int and type(done["final"]["loss"]) is float

    (run / "model.pt").unlink()  # stopped between the last checkpoint and the final files
    (run / "result.json").unlink()
    finished = _quiet_train(_cfg(synth_dir, run, 2), resume=True)
    assert finished["final"] == stored  # read back from log.csv with the numbers' own types
    assert all(type(finished["final"][k]) is int for k in ("epoch", "steps"))
    assert all(type(finished["final"][k]) is float for k in ("lr", "loss", "time_s", "val_map50"))
    assert json.loads((run / "result.json").read_text())["final"] == stored
    assert _state(run)["last.pt"] == before["last.pt"]
    saved = torch.load(run / "model.pt", weights_only=True)["model"]
    for k, v in torch.load(run / "last.pt", weights_only=True)["model"].items():
        torch.testing.assert_close(saved[k], v, msg=k)


def test_the_log_is_read_back_typed_and_must_fit_the_checkpoint(tmp_path):
    from vinescout.detection.train import _read_log

    log = tmp_path / "log.csv"
    log.write_text("epoch,steps,lr,loss,val_map50\n1,3,2e-05,14.5,\n2,3,0.002,12.25,0.5\n3,3,0.001,11.0,\n")
    assert _read_log(log, 2) == [{"epoch": 1, "steps": 3, "lr": 2e-05, "loss": 14.5},
                                 {"epoch": 2, "steps": 3, "lr": 0.002, "loss": 12.25, "val_map50": 0.5}]
    with pytest.raises(TrainingError, match=r"holds the epochs \[1, 2, 3\] but .*last.pt ends at epoch 4"):
        _read_log(log, 4)
    log.write_text("epoch,steps,lr,loss\n1,3,2e-05,lots\n")
    with pytest.raises(TrainingError, match=r"log.csv:2: loss must be a number, got 'lots'"):
        _read_log(log, 1)


def test_cli_resume_with_other_settings_is_one_error_line(one_epoch, synth_dir, tmp_path):
    run = _copy(one_epoch, tmp_path)
    before = _state(run)
    r = runner.invoke(app, ["detect", "train", "--data", str(synth_dir), "--out", str(run), "--recipe", "demo",
                            "--epochs", "2", "--batch-size", "2", "--max-steps-per-epoch", "1", "--seed", "5",
                            "--lr", "0.5", "--no-progress", "--resume"])
    assert r.exit_code == 2 and r.stdout == "", r.output
    errors = [line for line in r.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and "lr: checkpoint 0.002, asked 0.5" in errors[0] and "Traceback" not in r.output
    assert _state(run) == before


# ---------------------------------------------------------------- a failed fresh run destroys nothing


def test_a_diverging_or_interrupted_fresh_run_leaves_the_previous_run(one_epoch, synth_dir, tmp_path, monkeypatch):
    run = _copy(one_epoch, tmp_path)
    (run / "notes.txt").write_text("mine")
    before = _state(run)
    cfg = _cfg(synth_dir, run, 1)
    cfg.lr, cfg.max_steps_per_epoch = 1e30, 2
    with pytest.raises(TrainingError, match=r"diverged at epoch 1 step 2 of 2 .*the loss is not finite .*"
                                            r"lower --lr than 1e\+30 .*is left as it was"):
        _quiet_train(cfg)
    assert _state(run) == before
    cfg.max_steps_per_epoch = 1  # one huge step: finite weights, overflowing outputs, no next loss to show it
    with pytest.raises(TrainingError, match=r"diverged at epoch 1 step 1 of 1 .*outputs are no longer finite"):
        _quiet_train(cfg)
    assert _state(run) == before
    _stop_at_step(monkeypatch, 0)
    with pytest.raises(KeyboardInterrupt):
        _quiet_train(_cfg(synth_dir, run, 1))
    assert _state(run) == before


def test_cli_diverging_run_is_one_error_line(synth_dir, tmp_path):
    r = runner.invoke(app, ["detect", "train", "--data", str(synth_dir), "--out", str(tmp_path / "run"), "--recipe",
                            "demo", "--epochs", "1", "--batch-size", "2", "--max-steps-per-epoch", "2", "--lr", "1e30",
                            "--no-progress"])
    assert r.exit_code == 2 and "Traceback" not in r.output, r.output
    assert r.stderr.splitlines()[-1].startswith("error: training diverged at epoch 1 step 2 of 2")
    assert not (tmp_path / "run").exists()


def test_a_fresh_run_replaces_the_previous_one_whole_at_its_first_checkpoint(one_epoch, synth_dir, tmp_path,
                                                                             monkeypatch):
    run = _copy(one_epoch, tmp_path)
    (run / "notes.txt").write_text("mine")
    cfg = _cfg(synth_dir, run, 2)
    cfg.seed = 6
    _stop_at_step(monkeypatch, 1)  # in epoch 2, after the first checkpoint
    with pytest.raises(KeyboardInterrupt):
        _quiet_train(cfg)
    assert sorted(p.name for p in run.iterdir()) == ["config.json", "last.pt", "log.csv", "notes.txt"]
    assert json.loads((run / "config.json").read_text())["config"]["seed"] == 6
    assert torch.load(run / "last.pt", weights_only=True)["config"]["seed"] == 6
    assert [r["epoch"] for r in csv.DictReader((run / "log.csv").open())] == ["1"]

    started = _copy(one_epoch, tmp_path, "from_own_model")  # the model it starts from is kept
    model_sha = file_sha256(started / "model.pt")
    cfg = _cfg(synth_dir, started, 2)
    cfg.init = str(started / "model.pt")
    with pytest.raises(KeyboardInterrupt):
        _quiet_train(cfg)
    assert sorted(p.name for p in started.iterdir()) == ["config.json", "last.pt", "log.csv", "model.pt"]
    assert file_sha256(started / "model.pt") == model_sha
    assert json.loads((started / "config.json").read_text())["provenance"]["inputs"]["init"]["sha256"] == model_sha


# ---------------------------------------------------------------- settings that do not do what they say


def test_a_batch_larger_than_the_data_is_recorded_as_used(synth_dir, tmp_path):
    cfg = _cfg(synth_dir, tmp_path / "run", 1)
    cfg.batch_size = 64
    with pytest.warns(TrainWarning, match=r"batch_size 64 is more than the (\d+) training images"):
        train(cfg, progress=False)
    meta = json.loads((tmp_path / "run" / "config.json").read_text())
    assert meta["config"]["batch_size"] == meta["num_train"] < 64 and meta["batch_size_asked"] == 64
    assert torch.load(tmp_path / "run" / "last.pt", weights_only=True)["config"]["batch_size"] == meta["num_train"]
    assert cfg.batch_size == 64  # the caller's config is left as given
    with pytest.warns(TrainWarning, match="already complete"):  # the same asked batch resumes the same run
        train(cfg, resume=True, progress=False)


@pytest.mark.parametrize("epochs, warmup, warns", [(1, 1.0, True), (2, 1.0, False), (1, 0.75, False),
                                                   (5, 10.0, True), (11, 10.0, False)])
def test_a_run_ending_inside_its_warmup_is_warned_about(epochs, warmup, warns):
    from vinescout.detection.train import _warn_short_warmup, lr_at

    cfg = TrainConfig(epochs=epochs, warmup_epochs=warmup)
    spe = 4
    reaches = max(lr_at(s, spe, cfg) for s in range(epochs * spe)) == pytest.approx(cfg.lr)
    assert reaches is not warns  # the warning says exactly when the peak is never reached
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        _warn_short_warmup(cfg, spe)
    assert len(got) == warns
    if warns:
        peak = lr_at(epochs * spe - 1, spe, cfg)
        msg = str(got[0].message)
        assert issubclass(got[0].category, TrainWarning)
        assert f"climbs only to {peak:.3g}" in msg and f"never to the peak lr {cfg.lr:.3g}" in msg
        assert f"{warmup:g} epoch(s) = {round(warmup * spe)} step(s)" in msg and f"= {epochs * spe} step(s)" in msg


# ---------------------------------------------------------------- report: the files of one export


@pytest.fixture
def exported(tmp_path, monkeypatch, onnx_dir, random_model, synth_dir):
    """`detect export` into a folder (the ONNX files taken from the session's exports instead
    of converted again), and a second export of another model without int8-all."""
    from vinescout.detection import export

    def copies(model, folder, calib_images, *args, int8_all=True, **kwargs):
        names = {"fp32", "fp16", "int8"} | ({"int8_all"} if int8_all else set())
        return {p: Path(shutil.copy(onnx_dir / f"detector_{p}.onnx", Path(folder))) for p in sorted(names)}

    monkeypatch.setattr(export, "write_exports", copies)
    torch.save({"model": random_model.state_dict()}, tmp_path / "m.pt")
    other = {k: v + 1 if v.is_floating_point() else v for k, v in random_model.state_dict().items()}
    torch.save({"model": other}, tmp_path / "other.pt")
    for name, model, extra in (("a", "m.pt", []), ("b", "other.pt", ["--no-int8-all"])):
        r = runner.invoke(app, ["detect", "export", "--model", str(tmp_path / model), "--calib", str(synth_dir),
                                "--calib-n", "2", "--out", str(tmp_path / name), *extra])
        assert r.exit_code == 0, r.output
    return tmp_path / "a", tmp_path / "b"


def _report(folder: Path, synth_dir: Path):
    return runner.invoke(app, ["detect", "report", "--model-dir", str(folder), "--data", str(synth_dir), "--runs", "1"])


def test_export_records_the_sha256_of_every_file_it_wrote(exported):
    from vinescout.detection.report import check_export_record

    a, b = exported
    digests = json.loads((a / "export.json").read_text())["sha256"]
    assert set(digests) == {"detector_fp32.onnx", "detector_fp16.onnx", "detector_int8.onnx",
                            "detector_int8_all.onnx", "model.pt"}
    assert all(digests[p.name] == file_sha256(p) for p in a.iterdir() if p.name != "export.json")
    check_export_record(a)
    check_export_record(b)


def test_report_refuses_a_folder_mixing_exports(exported, synth_dir, tmp_path):
    a, b = exported
    cases = []
    same_size = Path(shutil.copytree(a, tmp_path / "same_size"))
    data = bytearray((same_size / "detector_fp16.onnx").read_bytes())
    data[-1] ^= 0xFF  # another file of exactly the recorded size
    (same_size / "detector_fp16.onnx").write_bytes(bytes(data))
    cases.append((same_size, "detector_fp16.onnx: sha256"))
    extra = Path(shutil.copytree(b, tmp_path / "extra"))
    shutil.copy(a / "detector_int8_all.onnx", extra)
    cases.append((extra, "detector_int8_all.onnx: not a file of the export"))
    missing = Path(shutil.copytree(a, tmp_path / "missing"))
    (missing / "detector_int8.onnx").unlink()
    cases.append((missing, "detector_int8.onnx: missing, but"))
    other_model = Path(shutil.copytree(a, tmp_path / "other_model"))
    shutil.copy(b / "model.pt", other_model / "model.pt")
    cases.append((other_model, "model.pt: sha256"))
    for folder, words in cases:
        r = _report(folder, synth_dir)
        assert r.exit_code == 2 and r.stdout == "", r.output
        assert r.stderr.startswith("error: ") and words in r.stderr and str(folder) in r.stderr, r.output


def test_an_export_record_without_digests_has_its_sizes_checked(exported):
    from vinescout.detection.errors import ModelError
    from vinescout.detection.report import ExportRecordWarning, check_export_record

    a, _ = exported
    meta = json.loads((a / "export.json").read_text())
    del meta["sha256"]
    (a / "export.json").write_text(json.dumps(meta))
    with pytest.warns(ExportRecordWarning, match="records no sha256 of its files"):
        check_export_record(a)
    (a / "detector_fp32.onnx").write_bytes(b"short")
    with pytest.raises(ModelError, match=r"detector_fp32.onnx: 5 bytes, but .*export.json records \d+"):
        check_export_record(a)


def test_an_older_checkpoint_recording_the_asked_batch_resumes_with_it():
    """A checkpoint written before the used batch was recorded holds the asked one: what
    counts is the batch the steps use, at most the training images."""
    import dataclasses

    from vinescout.detection.train import check_same_run

    inputs = {"data annotations": {"sha256": "a"}, "data images": {"sha256": "b"}, "init": None, "pretrained": None}
    cfg = TrainConfig(batch_size=5)
    ck = {"config": {**dataclasses.asdict(cfg), "batch_size": 64}, "inputs": inputs}
    check_same_run(Path("last.pt"), ck, cfg, inputs, 5)
    with pytest.raises(TrainingError, match=r"batch_size: checkpoint 10, asked 5"):
        check_same_run(Path("last.pt"), ck, cfg, inputs, 10)
