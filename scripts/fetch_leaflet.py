#!/usr/bin/env python3
"""Fetch the pinned Leaflet release from the npm registry into the viewer's package data.

The mission viewer's page must work offline from a file, so Leaflet ships inside the
Python package (``src/vinescout/viewer/static/leaflet/``) and the output of this script
is committed: a ``pip install`` needs no npm. Run it again only to change the version:

    python scripts/fetch_leaflet.py            # writes the files of LEAFLET_VERSION
    python scripts/fetch_leaflet.py --check    # verifies the committed files against the tarball

It uses ``npm pack`` (the ordinary client, with whatever registry npm is set up for),
checks the tarball against the pinned integrity hash, and copies only the built
distribution (``dist/leaflet.js``, ``dist/leaflet.css``, ``dist/images/*``) and the
licence.
"""

from __future__ import annotations

import argparse
import base64
import hashlib
import json
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

LEAFLET_VERSION = "1.9.4"
LEAFLET_INTEGRITY = "sha512-nxS1ynzJOmOlHp+iL3FyWqK89GtNL8U8rvlMOsQdTTssxZwCXh8N2NB3GDQOL+YR3XnWyZAxwQixURb+FA74PA=="
"""npm's ``integrity`` of leaflet-1.9.4.tgz: a tarball that differs is refused."""

DEST = Path(__file__).resolve().parents[1] / "src" / "vinescout" / "viewer" / "static" / "leaflet"
FILES = {
    "package/dist/leaflet.js": "leaflet.js",
    "package/dist/leaflet.css": "leaflet.css",
    "package/LICENSE": "LICENSE",
    "package/dist/images/layers.png": "images/layers.png",
    "package/dist/images/layers-2x.png": "images/layers-2x.png",
    "package/dist/images/marker-icon.png": "images/marker-icon.png",
    "package/dist/images/marker-icon-2x.png": "images/marker-icon-2x.png",
    "package/dist/images/marker-shadow.png": "images/marker-shadow.png",
}


def _integrity(data: bytes) -> str:
    return "sha512-" + base64.b64encode(hashlib.sha512(data).digest()).decode("ascii")


def fetch_tarball(workdir: Path) -> bytes:
    """The release tarball through ``npm pack``, checked against ``LEAFLET_INTEGRITY``."""
    if shutil.which("npm") is None:
        sys.exit("error: npm is not installed (apt-get install npm); it is needed only to refresh Leaflet")
    proc = subprocess.run(["npm", "pack", f"leaflet@{LEAFLET_VERSION}", "--json", "--pack-destination",
                           str(workdir)], capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        sys.exit(f"error: npm pack leaflet@{LEAFLET_VERSION} failed: {proc.stderr.strip()}")
    name = json.loads(proc.stdout)[0]["filename"]
    data = (workdir / name).read_bytes()
    got = _integrity(data)
    if got != LEAFLET_INTEGRITY:
        sys.exit(f"error: {name} has integrity {got}, expected {LEAFLET_INTEGRITY}")
    return data


def members(data: bytes, workdir: Path) -> dict[str, bytes]:
    """The files of ``FILES`` out of the tarball, by destination name."""
    path = workdir / "leaflet.tgz"
    path.write_bytes(data)
    out: dict[str, bytes] = {}
    with tarfile.open(path, "r:gz") as tar:
        for src, dst in FILES.items():
            f = tar.extractfile(src)
            if f is None:
                sys.exit(f"error: {src} is not a file in the tarball")
            out[dst] = f.read()
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare the committed files with the release")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        files = members(fetch_tarball(Path(tmp)), Path(tmp))
    if args.check:
        bad = [dst for dst, blob in files.items() if not (DEST / dst).is_file() or (DEST / dst).read_bytes() != blob]
        if bad:
            print(f"differ from leaflet {LEAFLET_VERSION}: {', '.join(bad)}", file=sys.stderr)
            return 1
        print(f"{DEST} matches leaflet {LEAFLET_VERSION}")
        return 0
    for dst, blob in files.items():
        (DEST / dst).parent.mkdir(parents=True, exist_ok=True)
        (DEST / dst).write_bytes(blob)
    (DEST / "VERSION").write_text(f"leaflet {LEAFLET_VERSION} {LEAFLET_INTEGRITY}\n", encoding="ascii")
    print(f"wrote leaflet {LEAFLET_VERSION} to {DEST}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
