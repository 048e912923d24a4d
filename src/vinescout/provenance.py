"""What produced a result: package version, code revision, platform and the content hash
of every input file, written beside it. One schema for every command (``provenance``);
``run_record`` adds the configuration and seed around it."""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import os
import platform
import subprocess
from collections.abc import Mapping
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any

InputFiles = Mapping[str, str | os.PathLike | None]
"""Input files by role (``{"world": "field.geojson"}``); None entries are left out."""


DETECTION_PACKAGES = ("numpy", "torch", "torchvision", "onnxruntime", "onnx")
"""The versions recorded beside every detector result (training, export, evaluation)."""


def package_version() -> str:
    try:
        return metadata.version("vinescout")
    except metadata.PackageNotFoundError:  # running from a source tree without install
        return "0+unknown"


@lru_cache(maxsize=1)
def git_revision() -> str | None:
    """The source checkout's commit (with ``-dirty``), or None outside a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=12"],
            cwd=here, capture_output=True, text=True, timeout=5, check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def package_versions(names: tuple[str, ...]) -> dict[str, str | None]:
    """Installed versions of the named distributions (None where not installed)."""
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def machine_info() -> dict[str, str]:
    return {"platform": platform.platform(), "processor": platform.processor(), "python": platform.python_version()}


def utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def file_sha256(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes, read in chunks (inputs may be large)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def input_file(path: str | os.PathLike) -> dict[str, Any]:
    """What identifies an input: its path as given, size and content hash (the path alone
    does not: the file may change between runs)."""
    p = Path(path)
    if p.is_dir():  # a data set: its listing (names and sizes), not every image's content
        files = sorted(f for f in p.rglob("*") if f.is_file())
        listing = "\n".join(f"{f.relative_to(p).as_posix()}\t{f.stat().st_size}" for f in files)
        return {"path": str(path), "files": len(files), "bytes": sum(f.stat().st_size for f in files),
                "listing_sha256": hashlib.sha256(listing.encode("utf-8")).hexdigest()}
    return {"path": str(path), "bytes": p.stat().st_size, "sha256": file_sha256(p)}


def input_files(inputs: InputFiles | None) -> dict[str, dict[str, Any]]:
    return {role: input_file(p) for role, p in (inputs or {}).items() if p is not None}


def provenance(packages: tuple[str, ...] = ("numpy",), *, inputs: InputFiles | None = None) -> dict:
    """Code version (package + git revision), key dependency versions, machine, time and
    the input files by role with their content hashes."""
    return {
        "vinescout": package_version(),
        "git": git_revision(),
        "packages": package_versions(packages),
        "machine": machine_info(),
        "created_utc": utc_now(),
        "inputs": input_files(inputs),
    }


def run_record(config: object, *, packages: tuple[str, ...] = ("numpy",), inputs: InputFiles | None = None) -> dict:
    """``{"config", "seed", "provenance"}`` for a run configured by a dataclass or mapping
    (the seed is the config's ``seed`` field, None where it has none)."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        conf = dataclasses.asdict(config)
    else:
        conf = dict(config)  # type: ignore[call-overload]
    return {"config": conf, "seed": conf.get("seed"), "provenance": provenance(packages, inputs=inputs)}
