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
the packages), so nothing is downloaded.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image

from vinescout.detection.errors import OptionError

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


@lru_cache(maxsize=None)
def load_photo(package: str, rel: str) -> np.ndarray:
    """One sample photo as an RGB uint8 array (grey photos are repeated over the channels)."""
    with Image.open(photo_path(package, rel)) as im:
        return np.asarray(im.convert("RGB"), dtype=np.uint8)


def photo_background(rng: np.random.Generator, w: int, h: int,
                     photos: tuple[tuple[str, str], ...] = TRAIN_PHOTOS) -> Image.Image:
    """A random crop of a random photo (random scale, mirrored half the time) resized to ``w`` × ``h``."""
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
