"""The same vectors on the emulated STM32F405 (QEMU netduinoplus2), and the build's
RAM against the budget. A representative subset here; all vectors in
``vinescout reproduce onboard-timing``."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.onboard.conftest import need
from vinescout.onboard.vectors import differences, from_output, reference, representative


@pytest.fixture(scope="module")
def mcu():
    need("arm-none-eabi-gcc", "qemu-system-arm")


def test_emulated_mcu_equals_python(mcu, vectors, native_out):
    from vinescout.experiments.onboard_timing import run_on_mcu

    sub = representative(vectors)
    out, build = run_on_mcu(sub, timeout_s=120)
    assert [v.name for v, o in zip(sub, out) if differences(from_output(o), reference(v))] == []
    index = {v.name: i for i, v in enumerate(vectors)}
    for v, o in zip(sub, out):  # bit for bit what the native build gives, timing aside
        n = native_out[index[v.name]]
        for field in ("status", "cost", "expanded", "generated", "classes", "cells", "waypoints"):
            assert np.array_equal(o[field], n[field]), (v.name, field)
    frames = np.array([int(v.record["kind"]) == 0 for v in sub])
    assert (out["ticks_search"] > 0).all() and (out["ticks_map"][frames] > 0).all()
    assert (out["ticks_search"] < 0xFFFFFFFF).all()


def test_build_fits_the_ram_budget(mcu):
    from vinescout.onboard.build import RAM_BUDGET_BYTES, arm_build

    b = arm_build()
    assert 0 < b.stack_bytes < 2048 and "vs_search" in b.stack_by_function
    assert b.total_ram_bytes <= RAM_BUDGET_BYTES
    assert b.flash_bytes > 15000  # code and the geometry tables


def test_reproduce_onboard_timing_contract(mcu, tmp_path, monkeypatch, vectors):
    import vinescout.experiments.onboard_timing as ot
    from vinescout.cli import app

    monkeypatch.setattr(ot, "all_vectors", lambda: representative(vectors, per_source=6))
    out = tmp_path / "exists"
    out.mkdir()
    r = CliRunner().invoke(app, ["reproduce", "onboard-timing", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    rec = json.loads(r.stdout)  # nothing else on standard output
    assert rec["vectors"] == rec["identical"] == len(representative(vectors, per_source=6))
    for m in ("W", "S"):
        assert 0 < rec[m]["median_ms"] <= rec[m]["p95_ms"] <= rec[m]["max_ms"] < 170
    assert rec["w_over_s_max"] >= 1
    for name in ("onboard_timing.json", "onboard_timing.md", "onboard_timing.png"):
        assert (out / name).stat().st_size > 0
    md = (out / "onboard_timing.md").read_text()
    assert "instructions, not cycles" in md and "VS_HEAP_D=4" in md
