"""What produced a result: package version, code revision and platform, written beside it."""

from __future__ import annotations

import datetime as _dt
import platform
import subprocess
from functools import lru_cache
from importlib import metadata
from pathlib import Path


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


def provenance(packages: tuple[str, ...] = ("numpy",)) -> dict:
    """Code version (package + git revision), key dependency versions, machine, time."""
    return {
        "vinescout": package_version(),
        "git": git_revision(),
        "packages": package_versions(packages),
        "machine": machine_info(),
        "created_utc": utc_now(),
    }
