"""A checkpoint is a pickle: loading one must never run code that it names."""

from __future__ import annotations

import builtins

import pytest
import torch
from typer.testing import CliRunner


class _Payload:
    """Unpickles as a call to ``exec`` that writes a marker file."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (builtins.exec, (f"open({self.marker!r}, 'w').write('ran')",))


def _evil_checkpoint(path, marker):
    torch.save({"model": {"w": torch.zeros(1)}, "optimizer": {}, "epoch": 1, "x": _Payload(marker)}, path)
    return path


def test_the_payload_is_real(tmp_path):
    """Guard for the tests below: an unrestricted load does run this file's code."""
    marker = tmp_path / "ran.txt"
    torch.load(_evil_checkpoint(tmp_path / "evil.pt", marker), weights_only=False)
    assert marker.read_text() == "ran"


def test_load_trained_refuses_code_and_runs_none(tmp_path):
    from vinescout.detection.train import load_trained

    marker = tmp_path / "ran.txt"
    with pytest.raises(ValueError, match="refused to load"):
        load_trained(_evil_checkpoint(tmp_path / "model.pt", marker))
    assert not marker.exists()


def test_pretrained_backbone_refuses_code(tmp_path):
    from vinescout.detection.model import build_model

    marker = tmp_path / "ran.txt"
    with pytest.raises(ValueError, match="refused to load"):
        build_model(pretrained=_evil_checkpoint(tmp_path / "coco.pth", marker))
    assert not marker.exists()


def test_resume_refuses_code(tmp_path, synth_dir):
    from vinescout.detection.train import recipe, train

    out = tmp_path / "run"
    out.mkdir()
    marker = tmp_path / "ran.txt"
    _evil_checkpoint(out / "last.pt", marker)
    cfg = recipe("demo", data=str(synth_dir), out=str(out), epochs=2, batch_size=2, max_steps_per_epoch=1)
    with pytest.raises(ValueError, match="refused to load"):
        train(cfg, resume=True, progress=False)
    assert not marker.exists()


def test_cli_eval_of_a_malicious_model_exits_2_without_running_it(tmp_path, synth_dir):
    from vinescout.cli import app

    marker = tmp_path / "ran.txt"
    evil = _evil_checkpoint(tmp_path / "model.pt", marker)
    r = CliRunner().invoke(app, ["detect", "eval", "--data", str(synth_dir), "--model", str(evil), "--split", "all"])
    assert r.exit_code == 2, r.output
    assert "refused to load" in r.output and str(evil) in r.output
    assert not marker.exists()


def test_wrong_architecture_is_a_clear_error(tmp_path):
    from vinescout.detection.train import load_trained

    p = tmp_path / "other.pt"
    torch.save({"model": {"conv.weight": torch.zeros(3, 3)}}, p)
    with pytest.raises(ValueError, match="does not fit"):
        load_trained(p)
