"""Gather a folder of beetle-free photographs for ``vinescout detect synth --photo-dir``.

It copies scikit-image's sample photos (the default training photos) and, when given the
root of extracted Debian wallpaper packages, one image per wallpaper (the largest size of
each; the ``images_dark`` variants and previews of a wallpaper are skipped as near copies):

    mkdir -p /tmp/wallpapers && cd /tmp/wallpapers
    apt-get download gnome-backgrounds mate-backgrounds plasma-workspace-wallpapers \\
        ukui-wallpapers sway-backgrounds lomiri-wallpapers lomiri-wallpapers-16.04 lomiri-wallpapers-20.04
    for f in *.deb; do dpkg-deb -x "$f" root; done
    python scripts/collect_photos.py --debian-root /tmp/wallpapers/root --out data/photos

None of these photos is one of the held-out photos of ``benchmarks/false_alarms.py``
(``vinescout.detection.photos.folder_photos`` refuses a folder that holds one). The
licences are those of the packages (GPL, LGPL, CC BY-SA): fine for training data, not to
be redistributed without their notices.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

SUFFIXES = (".jpg", ".jpeg", ".png", ".webp")


def debian_wallpapers(root: Path) -> list[Path]:
    """One file per wallpaper under ``root/usr/share/{backgrounds,wallpapers}``."""
    picked: dict[Path, Path] = {}
    for base in (root / "usr/share/backgrounds", root / "usr/share/wallpapers"):
        for p in sorted(base.rglob("*")) if base.is_dir() else []:
            if not p.is_file() or p.suffix.lower() not in SUFFIXES or "images_dark" in p.parts \
                    or p.stem == "screenshot":  # a Plasma wallpaper's preview: a small copy of it
                continue
            # a Plasma wallpaper is a folder of sizes (Name/contents/images/WxH.png): keep the largest
            key = p.parents[2] if p.parent.name == "images" and p.parent.parent.name == "contents" else p
            if key not in picked or p.stat().st_size > picked[key].stat().st_size:
                picked[key] = p
    return sorted(picked.values())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--debian-root", type=Path, default=None, help="where the wallpaper .deb files were extracted")
    a = ap.parse_args(argv)

    from vinescout.detection.photos import TRAIN_PHOTOS, photo_path
    from vinescout.errors import VinescoutError

    # everything checked before the first file is copied, so a bad call leaves no half folder
    if a.debian_root is not None and not a.debian_root.is_dir():
        print(f"error: --debian-root {a.debian_root}: not a folder", file=sys.stderr)
        return 2
    if a.out.exists() and not a.out.is_dir():
        print(f"error: --out {a.out}: exists and is not a folder", file=sys.stderr)
        return 2
    try:
        copies = [(photo_path(pkg, rel), f"{pkg}_{Path(rel).name}") for pkg, rel in TRAIN_PHOTOS]
    except VinescoutError as exc:  # scikit-image missing
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if a.debian_root is not None:
        copies += [(p, "_".join(p.relative_to(a.debian_root).parts[3:]) or p.name)
                   for p in debian_wallpapers(a.debian_root)]
    a.out.mkdir(parents=True, exist_ok=True)
    for src, name in copies:
        shutil.copyfile(src, a.out / name)
    print(f"{len(copies)} photos in {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
