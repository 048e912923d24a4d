"""The ``detect`` commands' output: a bad ``--out`` fails before any work, each command's
files appear whole or not at all, and every result records what it was made from."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from vinescout.cli import app
from vinescout.provenance import file_sha256

runner = CliRunner()


def _listing(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _no_work(monkeypatch) -> None:
    """Every entry into the work of a command fails loudly (exit 1 with a traceback, not 2)."""
    from vinescout.detection import cli as dcli
    from vinescout.detection import synth, train
    from vinescout.detection.runtime import Detector

    def work(*args, **kwargs):
        raise AssertionError("the work started before --out was checked")

    monkeypatch.setattr(dcli, "_load_predictor", work)
    monkeypatch.setattr(dcli, "_samples", work)
    monkeypatch.setattr(Detector, "__init__", work)
    monkeypatch.setattr(synth, "make_image", work)
    monkeypatch.setattr(train, "train", work)
    monkeypatch.setattr(train, "load_trained", work)


@pytest.mark.parametrize("argv", [
    ["synth", "--n", "2"],
    ["train", "--data", "{d}", "--recipe", "demo", "--epochs", "1"],
    ["eval", "--data", "{d}"],
    ["predict", "{img}"],
    ["export", "--model", "{d}/m.pt", "--calib", "{d}"],
    ["report", "--model-dir", "{d}", "--data", "{d}"],
], ids=lambda a: a[0])
@pytest.mark.parametrize("bad", ["a file", "/dev/null", "under a file"])
def test_a_bad_out_fails_before_any_work(tmp_path, monkeypatch, synth_dir, argv, bad):
    _no_work(monkeypatch)
    (tmp_path / "afile").write_text("")
    out = {"a file": str(tmp_path / "afile"), "/dev/null": "/dev/null", "under a file": str(tmp_path / "afile/x")}[bad]
    img = min((synth_dir / "images").glob("*.jpg"))
    args = [a.format(d=synth_dir, img=img) for a in argv]
    res = runner.invoke(app, ["detect", *args, "--out", out])
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith("error: --out ") and "Traceback" not in res.output


def _eval(data: Path, out: Path, *extra: str):
    return runner.invoke(app, ["detect", "eval", "--model", "demo", "--data", str(data), "--out", str(out), *extra])


EVAL_SET = {"eval.json", "table4.txt", "pr_curves.png", "confusion.png"}


def test_eval_writes_its_set_whole_or_not_at_all(tmp_path, monkeypatch, synth_dir):
    out = tmp_path / "ev"
    (out / "confusion.png").mkdir(parents=True)  # the last file's name is taken: nothing may be written
    (out / "notes.txt").write_text("mine")
    with monkeypatch.context() as m:
        _no_work(m)  # and it is refused before the evaluation, not after it
        res = _eval(synth_dir, out)
    assert res.exit_code == 2 and "confusion.png: is a folder" in res.stderr, res.output
    assert sorted(p.name for p in out.iterdir()) == ["confusion.png", "notes.txt"]
    (out / "confusion.png").rmdir()

    assert _eval(synth_dir, out).exit_code == 0
    before = _listing(out)
    assert set(before) == EVAL_SET | {"notes.txt"}

    from vinescout.detection import plots

    class Full:
        def savefig(self, *args, **kwargs):
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(plots, "confusion_figure", lambda *a: Full())  # the last file fails as it is written
    res = _eval(synth_dir, out, "--split", "train")  # other results than the set in place
    assert res.exit_code == 2 and "confusion.png" in res.stderr and "No space left" in res.stderr, res.output
    assert _listing(out) == before  # the earlier set, byte for byte, and no temporary files
    assert sorted(p.name for p in out.iterdir()) == sorted(before)


def test_eval_records_the_model_and_the_data_content(tmp_path, synth_dir):
    from vinescout.detection.runtime import demo_model_path

    assert _eval(synth_dir, tmp_path / "ev").exit_code == 0
    inputs = json.loads((tmp_path / "ev" / "eval.json").read_text())["provenance"]["inputs"]
    assert inputs["model"]["sha256"] == file_sha256(demo_model_path())
    data = inputs["data"]
    assert data["path"] == str(synth_dir) and data["listing_sha256"]
    assert data["annotations"]["files"] == 1 and data["images"]["files"] == 6
    assert data["annotations"]["bytes"] == (synth_dir / "annotations.json").stat().st_size


def test_data_digest_follows_the_content_not_the_listing(tmp_path):
    """An image changed in place (same name and size) changes the images digest."""
    import shutil

    from vinescout.detection.datasets import provenance_input, read_dataset
    from vinescout.detection.synth import generate

    generate(3, 1, tmp_path / "a")
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    a = provenance_input(tmp_path / "a", read_dataset(tmp_path / "a"))
    b = provenance_input(tmp_path / "b", read_dataset(tmp_path / "b"))
    assert {k: a[k] for k in ("annotations", "images")} == {k: b[k] for k in ("annotations", "images")}
    img = min((tmp_path / "b" / "images").glob("*.jpg"))
    raw = bytearray(img.read_bytes())
    raw[-3] ^= 0xFF  # inside the JPEG's last scan: still the same name and size
    img.write_bytes(bytes(raw))
    c = provenance_input(tmp_path / "b", read_dataset(tmp_path / "b"))
    assert c["listing_sha256"] == b["listing_sha256"] and c["annotations"] == b["annotations"]
    assert c["images"]["sha256"] != b["images"]["sha256"]


def test_predict_writes_one_set_with_provenance(tmp_path, synth_dir):
    from vinescout.detection.runtime import demo_model_path

    imgs = sorted((synth_dir / "images").glob("*.jpg"))[:2]
    out = tmp_path / "p"
    (out / "detections.json").mkdir(parents=True)
    res = runner.invoke(app, ["detect", "predict", *map(str, imgs), "--out", str(out)])
    assert res.exit_code == 2 and "detections.json: is a folder" in res.stderr, res.output
    assert "model:" not in res.stdout  # refused before the model was loaded
    assert [p.name for p in out.iterdir()] == ["detections.json"]
    (out / "detections.json").rmdir()
    res = runner.invoke(app, ["detect", "predict", *map(str, imgs), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == sorted(["detections.json", *(f"{p.stem}_det.png" for p in imgs)])
    saved = json.loads((out / "detections.json").read_text())
    inputs = saved["provenance"]["inputs"]
    assert inputs["model"]["sha256"] == file_sha256(demo_model_path())
    assert [inputs[f"image_{k}"]["sha256"] for k in (1, 2)] == [file_sha256(p) for p in imgs]
    assert set(saved["detections"]) == {str(p) for p in imgs}


def test_predict_again_into_the_same_folder_drops_the_earlier_drawings_only(tmp_path, synth_dir):
    """A second ``predict`` into the folder: the first run's drawing that it does not redraw
    goes with the new set (detections.json lists every drawing beside it), a file the first
    run did not write stays."""
    imgs = sorted((synth_dir / "images").glob("*.jpg"))[:2]
    out = tmp_path / "p"
    assert runner.invoke(app, ["detect", "predict", str(imgs[0]), "--out", str(out)]).exit_code == 0
    (out / "mine_det.png").write_bytes(b"the user's")
    res = runner.invoke(app, ["detect", "predict", str(imgs[1]), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == sorted(["detections.json", "mine_det.png", f"{imgs[1].stem}_det.png"])
    assert set(json.loads((out / "detections.json").read_text())["detections"]) == {str(imgs[1])}
    (out / "detections.json").write_text("not json")  # not predict's: nothing is removed on its word
    assert runner.invoke(app, ["detect", "predict", str(imgs[0]), "--out", str(out)]).exit_code == 0
    assert f"{imgs[1].stem}_det.png" in {p.name for p in out.iterdir()}


def test_synth_replaces_its_set_whole_or_leaves_it(tmp_path, monkeypatch):
    from vinescout.detection import synth

    out = tmp_path / "s"
    res = runner.invoke(app, ["detect", "synth", "--n", "3", "--seed", "1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    (out / "notes.txt").write_text("mine")
    before = _listing(out)
    assert sum(k.startswith("images/") for k in before) == 3

    real, made = synth.make_image, []

    def fails_on_the_third(rng, cfg):
        made.append(1)
        if len(made) == 3:
            raise OSError(28, "No space left on device")
        return real(rng, cfg)

    monkeypatch.setattr(synth, "make_image", fails_on_the_third)
    res = runner.invoke(app, ["detect", "synth", "--n", "4", "--seed", "2", "--out", str(out)])
    assert res.exit_code == 2, res.output
    assert _listing(out) == before and sorted(p.name for p in out.iterdir()) == ["annotations.json", "images",
                                                                                 "notes.txt"]
    monkeypatch.setattr(synth, "make_image", real)
    res = runner.invoke(app, ["detect", "synth", "--n", "2", "--seed", "2", "--out", str(out)])
    assert res.exit_code == 0, res.output
    after = _listing(out)
    coco = json.loads(after["annotations.json"])
    # the new images only: none of seed 1's stays beside them; the other file is left alone
    assert sorted(k for k in after if k.startswith("images/")) == sorted(im["file_name"] for im in coco["images"])
    assert after["notes.txt"] == b"mine" and sorted(p.name for p in out.iterdir()) == ["annotations.json", "images",
                                                                                       "notes.txt"]


def test_export_all_checks_its_names_before_the_work(tmp_path, monkeypatch, random_model):
    from vinescout.detection import export
    from vinescout.errors import VinescoutError

    def fake(name):
        def write(*args, **kwargs):
            dst = Path(args[1])
            dst.write_bytes(name.encode())
            return dst
        return write

    for fn in ("export_onnx", "convert_fp16", "quantize_int8"):
        monkeypatch.setattr(export, fn, fake(fn))
    (tmp_path / "detector_int8.onnx").mkdir()
    with pytest.raises(VinescoutError, match="detector_int8.onnx: is a folder"):
        export.export_all(random_model, tmp_path, ["x.jpg"])
    assert [p.name for p in tmp_path.iterdir()] == ["detector_int8.onnx"]
    (tmp_path / "detector_int8.onnx").rmdir()
    (tmp_path / "detector_int8_all.onnx").write_bytes(b"an earlier export's")
    files = export.export_all(random_model, tmp_path, ["x.jpg"], int8_all=False)
    assert sorted(files) == ["fp16", "fp32", "int8"] and all(f.parent == tmp_path for f in files.values())
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(export.export_names(int8_all=False))


def test_export_cli_writes_models_copy_and_record_as_one_set(tmp_path, monkeypatch, random_model, synth_dir):
    import torch

    from vinescout.detection import export

    def fake(model, folder, calib_images, *args, **kwargs):
        files = {}
        for p in ("fp32", "fp16", "int8"):
            files[p] = Path(folder) / f"detector_{p}.onnx"
            files[p].write_bytes(p.encode())
        return files

    monkeypatch.setattr(export, "write_exports", fake)
    torch.save({"model": random_model.state_dict()}, tmp_path / "m.pt")
    out = tmp_path / "exp"
    argv = ["detect", "export", "--model", str(tmp_path / "m.pt"), "--calib", str(synth_dir), "--calib-n", "2",
            "--out", str(out), "--no-int8-all"]
    (out / "export.json").mkdir(parents=True)
    res = runner.invoke(app, argv)
    assert res.exit_code == 2 and "export.json: is a folder" in res.stderr, res.output
    assert [p.name for p in out.iterdir()] == ["export.json"]
    (out / "export.json").rmdir()
    (out / "detector_int8_all.onnx").write_bytes(b"an earlier export's")  # not of this set: removed
    res = runner.invoke(app, argv)
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == sorted([*export.export_names(int8_all=False), "model.pt",
                                                             "export.json"])
    meta = json.loads((out / "export.json").read_text())
    assert meta["files"]["int8"] == {"path": str(out / "detector_int8.onnx"), "bytes": 4}
    inputs = meta["provenance"]["inputs"]
    assert inputs["model"]["sha256"] == file_sha256(tmp_path / "m.pt") == file_sha256(out / "model.pt")
    assert inputs["calib"]["images"]["files"] == 6


def test_report_checks_its_names_before_the_work(tmp_path, monkeypatch, onnx_dir, synth_dir):
    from vinescout.detection import report

    def work(*args, **kwargs):
        raise AssertionError("the work started before the output names were checked")

    monkeypatch.setattr(report, "deployment_rows", work)
    (tmp_path / "table6.txt").mkdir()
    res = runner.invoke(app, ["detect", "report", "--model-dir", str(onnx_dir), "--data", str(synth_dir),
                              "--out", str(tmp_path)])
    assert res.exit_code == 2 and "table6.txt: is a folder" in res.stderr, res.output


def _cfg(data, out, **kw):
    from vinescout.detection.train import recipe

    return recipe("demo", data=str(data), out=str(out), epochs=1, batch_size=2, max_steps_per_epoch=1,
                  warmup_epochs=1.0, seed=5, threads=None, **kw)


def _stop_at_the_first_step(monkeypatch) -> None:
    from vinescout.detection import train

    def stop(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(train, "lr_at", stop)


def test_a_fresh_run_stopped_in_its_first_epoch_leaves_an_earlier_run_as_it_was(tmp_path, monkeypatch, synth_dir):
    """Interrupted in its first epoch, a fresh run into an earlier run's folder has written
    nothing: the earlier run's files are all there, unchanged (its first checkpoint is
    what replaces them, as one set)."""
    from vinescout.detection.train import train

    out = tmp_path / "run"
    out.mkdir()
    for name in ("model.pt", "result.json", "last.pt", "log.csv", "config.json"):
        (out / name).write_text(f"{name} from an earlier run")
    (out / "notes.txt").write_text("mine")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    _stop_at_the_first_step(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        train(_cfg(synth_dir, out), progress=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_fresh_run_keeps_the_model_it_starts_from(tmp_path, monkeypatch, synth_dir, random_model):
    import torch

    from vinescout.detection.train import train

    out = tmp_path / "run"
    out.mkdir()
    torch.save({"model": random_model.state_dict()}, out / "model.pt")
    digest = file_sha256(out / "model.pt")
    (out / "last.pt").write_text("from an earlier run")
    _stop_at_the_first_step(monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        train(_cfg(synth_dir, out, init=str(out / "model.pt")), progress=False)
    assert sorted(p.name for p in out.iterdir()) == ["last.pt", "model.pt"]
    assert file_sha256(out / "model.pt") == digest


def test_train_checks_its_names_before_the_work(tmp_path, monkeypatch, synth_dir):
    from vinescout.detection import datasets
    from vinescout.detection.train import train
    from vinescout.errors import VinescoutError

    def work(*args, **kwargs):
        raise AssertionError("the work started before the output names were checked")

    monkeypatch.setattr(datasets, "read_dataset", work)
    (tmp_path / "run" / "last.pt").mkdir(parents=True)
    with pytest.raises(VinescoutError, match="last.pt: is a folder"):
        train(_cfg(synth_dir, tmp_path / "run"), progress=False)
