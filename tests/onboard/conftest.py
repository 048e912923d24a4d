"""Fixtures of the onboard tests: the vectors, their float32 references and the builds."""

from __future__ import annotations

import shutil

import pytest

from vinescout.onboard.vectors import all_vectors, reference


def need(*tools: str) -> None:
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        pytest.skip(f"not installed: {', '.join(missing)} (.ci/run installs them)")


@pytest.fixture(scope="session")
def vectors():
    return all_vectors()


@pytest.fixture(scope="session")
def refs32(vectors):
    return [reference(v) for v in vectors]


@pytest.fixture(scope="session")
def native_out(vectors):
    need("cc")
    from vinescout.onboard import run_records
    from vinescout.onboard.vectors import pack

    return run_records(pack(vectors))
