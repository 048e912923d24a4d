"""Shared tiny fixtures: a few synthetic images, a random model with realistic activations,
and its ONNX exports (built once per test session)."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("onnxruntime")


@pytest.fixture(scope="session")
def synth_dir(tmp_path_factory) -> Path:
    from vinescout.detection.synth import generate

    d = tmp_path_factory.mktemp("synth")
    generate(6, 123, d)
    return d


@pytest.fixture(scope="session")
def random_model():
    from vinescout.detection.bench import calibrated_random_model

    return calibrated_random_model(seed=0)


@pytest.fixture(scope="session")
def onnx_dir(tmp_path_factory, random_model, synth_dir) -> Path:
    from vinescout.detection.export import export_all

    d = tmp_path_factory.mktemp("onnx")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        export_all(random_model, d, sorted((synth_dir / "images").glob("*.jpg"))[:4])
    return d


@pytest.fixture(scope="session")
def demo_detector():
    """The shipped demo model on ONNX Runtime (in the package; never skipped)."""
    from vinescout.detection import Detector

    return Detector("demo", threads=1)
