"""Real photographs that ship inside other packages: training backgrounds and unseen test frames.

No photograph of a vineyard ships with any package, but a detector trained only on drawn
leaves fires on almost any real texture. Two disjoint sets are used:

* :data:`TRAIN_PHOTOS` (scikit-image's sample photos) become backgrounds behind synthetic
  beetles and beetle-free negative frames (:class:`vinescout.detection.synth.SynthConfig`
  ``photo_prob``).
* :data:`HELD_OUT_PHOTOS` (scikit-learn's and matplotlib's sample photos) are never used in
  training; :func:`held_out_frames` tiles them into detector frames on which false alarms
  per frame are measured (``benchmarks/false_alarms.py``). None of them holds a beetle.

Files are read straight from the installed packages' data folders (found without importing
the packages), so nothing is downloaded. A folder of one's own photographs with no beetle in
them (canopy, soil, sky of the field to be flown) replaces the sample photos
(:func:`folder_photos`, ``SynthConfig.photo_dir``, ``vinescout detect synth --photo-dir``):
the synthetic beetles are then laid on, and the negatives cut from, those photographs.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image

from vinescout.detection.errors import ImageError, OptionError

TRAIN_PHOTOS: tuple[tuple[str, str], ...] = tuple(("skimage", f"data/{n}") for n in (
    "astronaut.png", "brick.png", "camera.png", "chelsea.png", "coffee.png", "coins.png", "grass.png",
    "gravel.png", "hubble_deep_field.jpg", "ihc.png", "moon.png", "motorcycle_left.png",
    "motorcycle_right.png", "retina.jpg", "rocket.jpg"))
"""(package, path inside it) of the photos used as training backgrounds and negatives."""

HELD_OUT_PHOTOS: tuple[tuple[str, str], ...] = (
    ("sklearn", "datasets/images/china.jpg"),
    ("sklearn", "datasets/images/flower.jpg"),
    ("matplotlib", "mpl-data/sample_data/grace_hopper.jpg"),
)
"""Photos never used in training, from other packages, for the false-alarm benchmark."""

_INSTALL = {"skimage": "scikit-image", "sklearn": "scikit-learn", "matplotlib": "matplotlib"}

FOLDER = "folder"
"""The ``package`` of a photo entry that is a file of a user's folder (``rel`` is its path)."""
PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png", ".webp", ".bmp", ".tif", ".tiff")
MAX_FOLDER_PHOTOS = 10_000
"""Most photos :func:`folder_photos` takes from one folder (each is read whole when first drawn)."""
PHOTO_LONG_SIDE = 1600
"""Folder photos are shrunk to this many pixels on their long side when loaded: the
smallest crop drawn (a quarter of the largest) still has about 320 px across, and a
hundred 24-megapixel photos fit in memory (about 4 MB each once loaded)."""
PHOTO_CACHE = 192
"""Photos kept loaded (the most recently drawn): at most about 1 GB of folder photos. A
larger folder still works, reading a photo again when it is drawn after it was dropped."""


def photo_path(package: str, rel: str) -> Path:
    """Where an installed package keeps one of its sample photos; a clear error if it is absent."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise OptionError(f"real-photo frames need the package {_INSTALL.get(package, package)!r} "
                          f"(pip install 'vinescout[detection]')")
    p = Path(next(iter(spec.submodule_search_locations))) / rel
    if not p.is_file():
        raise OptionError(f"{p}: sample photo missing from the installed {_INSTALL.get(package, package)}")
    return p


@lru_cache(maxsize=PHOTO_CACHE)
def load_photo(package: str, rel: str) -> np.ndarray:
    """One photo as an RGB uint8 array (grey photos are repeated over the channels): a
    package's sample photo, or (``package`` :data:`FOLDER`) a folder photo read upright and
    shrunk to :data:`PHOTO_LONG_SIDE`."""
    if package == FOLDER:
        from vinescout.detection.images import load_image

        img = Image.fromarray(load_image(rel))
        if max(img.size) > PHOTO_LONG_SIDE:
            f = PHOTO_LONG_SIDE / max(img.size)
            img = img.resize((max(1, round(img.size[0] * f)), max(1, round(img.size[1] * f))), Image.BILINEAR)
        return np.asarray(img, dtype=np.uint8)
    with Image.open(photo_path(package, rel)) as im:
        return np.asarray(im.convert("RGB"), dtype=np.uint8)


@lru_cache(maxsize=8)
def folder_photos(folder: str, min_side: int = 32) -> tuple[tuple[str, str], ...]:
    """The photos of ``folder`` (and its subfolders) as photo entries, sorted by path.

    Every file is checked up front (header only), so a bad one is named before any image
    is written: not a readable image, past the pixel limit, or smaller than ``min_side``
    on a side. A file identical to one of the held-out photos is refused, since the
    false-alarm benchmark must measure photos that training never saw.
    """
    from vinescout.detection.images import image_size

    root = Path(folder)
    if not root.is_dir():
        raise OptionError(f"photo folder {root}: {'not a folder' if root.exists() else 'not found'}")
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES)
    if not files:
        raise OptionError(f"photo folder {root}: no photo in it (looked for {', '.join(PHOTO_SUFFIXES)})")
    if len(files) > MAX_FOLDER_PHOTOS:
        raise OptionError(f"photo folder {root}: {len(files)} photos, more than the limit of {MAX_FOLDER_PHOTOS}")
    held = _held_out_hashes()
    for p in files:
        try:
            w, h = image_size(p)
        except FileNotFoundError as exc:
            raise OptionError(str(exc)) from None
        except ImageError as exc:
            raise OptionError(f"photo folder: {exc}") from None
        if min(w, h) < min_side:
            raise OptionError(f"photo folder: {p} is {w}x{h} pixels; a background photo needs at least "
                              f"{min_side} on each side")
        if held and _sha256(str(p)) in held:
            raise OptionError(f"photo folder: {p} is one of the held-out photos ({', '.join(sorted(held.values()))}) "
                              "that the false-alarm benchmark keeps unseen; remove it from the folder")
    return tuple((FOLDER, str(p)) for p in files)


@lru_cache(maxsize=MAX_FOLDER_PHOTOS)
def _sha256(path: str) -> str:
    """A photo's sha256, read once per process: the folder check and the data set's
    manifest both need it."""
    from vinescout.provenance import file_sha256

    return file_sha256(path)


def _held_out_hashes() -> dict[str, str]:
    """sha256 -> name of each held-out photo whose package is installed."""
    out = {}
    for pkg, rel in HELD_OUT_PHOTOS:
        try:
            out[_sha256(str(photo_path(pkg, rel)))] = Path(rel).name
        except OptionError:
            continue
    return out


def photo_manifest(entries: tuple[tuple[str, str], ...]) -> list[dict]:
    """Name and sha256 of each photo of a set, for the provenance of a data set made from it."""
    out = []
    for pkg, rel in entries:
        path = rel if pkg == FOLDER else str(photo_path(pkg, rel))
        out.append({"photo": rel if pkg == FOLDER else f"{pkg}:{rel}", "sha256": _sha256(path)})
    return out


def photo_background(rng: np.random.Generator, w: int, h: int,
                     photos: tuple[tuple[str, str], ...] = TRAIN_PHOTOS) -> Image.Image:
    """A random crop of a random photo of ``photos`` (random scale, mirrored half the time)
    resized to ``w`` × ``h``."""
    arr = load_photo(*photos[int(rng.integers(0, len(photos)))])
    ph, pw = arr.shape[:2]
    cw = _largest_crop_width(pw, ph, w, h) * float(rng.uniform(0.25, 1.0))
    ch = cw / (w / h)
    x0 = float(rng.uniform(0, pw - cw))
    y0 = float(rng.uniform(0, ph - ch))
    img = Image.fromarray(arr).resize((w, h), Image.BILINEAR, box=(x0, y0, x0 + cw, y0 + ch))
    if rng.random() < 0.5:
        img = img.transpose(Image.FLIP_LEFT_RIGHT)
    return img


@dataclass(frozen=True)
class PhotoFrame:
    """One detector frame cut from a held-out photo: where it came from and its pixels."""

    photo: str
    scale: float
    box: tuple[int, int, int, int]
    image: Image.Image


def held_out_frames(w: int, h: int, scales: tuple[float, ...] = (1.0, 0.6, 0.35)) -> list[PhotoFrame]:
    """Every held-out photo tiled into ``w`` × ``h`` frames at each crop scale (half-window stride).

    A scale is the crop's width as a share of the largest crop of the frame's aspect that fits
    the photo, so smaller scales magnify texture to the size of a near beetle.
    """
    frames: list[PhotoFrame] = []
    for pkg, rel in HELD_OUT_PHOTOS:
        arr = load_photo(pkg, rel)
        ph, pw = arr.shape[:2]
        full_w = _largest_crop_width(pw, ph, w, h)
        img = Image.fromarray(arr)
        for s in scales:
            cw = int(round(full_w * s))
            ch = int(round(cw * h / w))
            xs = _starts(pw, cw)
            ys = _starts(ph, ch)
            for y in ys:
                for x in xs:
                    crop = img.resize((w, h), Image.BILINEAR, box=(x, y, x + cw, y + ch))
                    frames.append(PhotoFrame(Path(rel).name, s, (x, y, x + cw, y + ch), crop))
    return frames


def _largest_crop_width(pw: int, ph: int, w: int, h: int) -> float:
    """Width of the largest crop of a ``w`` × ``h`` frame's aspect that fits a ``pw`` × ``ph`` photo."""
    return min(pw, ph * (w / h))


def _starts(total: int, window: int) -> list[int]:
    """Window starts at half-window steps covering ``total``, the last one flush with the edge."""
    if window >= total:
        return [0]
    step = max(1, window // 2)
    starts = list(range(0, total - window + 1, step))
    if starts[-1] != total - window:
        starts.append(total - window)
    return starts
