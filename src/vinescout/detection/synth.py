"""Synthetic beetle images on vine-leaf backgrounds (a test and demo tool, not field data).

Each beetle is drawn top-down with the field marks that tell the species apart:

* Popillia japonica: metallic green head and pronotum, coppery elytra, five white hair
  tufts along each side of the abdomen and two at the rear.
* Phyllopertha horticola: similar colours and size, darker bronze-green fore-body and
  duller brown elytra, and no white tufts.
* Cetonia aurata: larger, all metallic green, with small white flecks on the elytra.

Box sizes follow the paper's dataset: from about 1 % to about 45 % of the image area.
Blur, light changes and partial occlusion by leaves are added. Output is COCO JSON.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageEnhance, ImageFilter

from vinescout.detection.classes import CLASSES, INPUT_WH
from vinescout.detection.errors import OptionError

_CANVAS = 240  # beetles are drawn on a square canvas this size, then scaled (anti-aliasing)


@dataclass(frozen=True)
class SynthConfig:
    """Knobs of the generator; the defaults give the demo/test distribution."""

    width: int = INPUT_WH[0]
    height: int = INPUT_WH[1]
    min_area_frac: float = 0.01
    max_area_frac: float = 0.45
    max_objects: int = 3
    blur_prob: float = 0.3
    occlusion_prob: float = 0.25
    empty_prob: float = 0.03

    MIN_SIDE = 32
    MAX_SIDE = 4096

    def __post_init__(self) -> None:
        """Refuse sizes and fractions the generator cannot honour (a 2 px image cannot hold a 4 px beetle)."""
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not self.MIN_SIDE <= v <= self.MAX_SIDE:
                raise OptionError(f"synthetic image {name} must be a whole number of pixels from {self.MIN_SIDE} "
                                  f"to {self.MAX_SIDE}, got {v!r}")
        fracs = ("min_area_frac", "max_area_frac", "blur_prob", "occlusion_prob", "empty_prob")
        for name in fracs:
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or not 0 <= v <= 1:
                raise OptionError(f"{name} must be a number from 0 to 1, got {v!r}")
        if not 0 < self.min_area_frac <= self.max_area_frac:
            raise OptionError(f"need 0 < min_area_frac <= max_area_frac, got {self.min_area_frac} and {self.max_area_frac}")
        if isinstance(self.max_objects, bool) or not isinstance(self.max_objects, int) or self.max_objects < 1:
            raise OptionError(f"max_objects must be a whole number >= 1, got {self.max_objects!r}")


def _jitter(rng: np.random.Generator, rgb: tuple[int, int, int], amount: int = 18) -> tuple[int, int, int]:
    return tuple(int(np.clip(c + rng.integers(-amount, amount + 1), 0, 255)) for c in rgb)  # type: ignore[return-value]


def _leaf_polygon(rng: np.random.Generator, cx: float, cy: float, r: float) -> list[tuple[float, float]]:
    """A five-lobed vine leaf outline (palmate, serrated)."""
    rot = rng.uniform(0, 2 * math.pi)
    pts = []
    n = 60
    for i in range(n):
        t = 2 * math.pi * i / n
        lobe = 0.72 + 0.28 * abs(math.cos(2.5 * t))
        serr = 1.0 + 0.05 * math.sin(t * 30)
        rr = r * lobe * serr
        pts.append((cx + rr * math.cos(t + rot), cy + rr * math.sin(t + rot)))
    return pts


def draw_background(rng: np.random.Generator, w: int, h: int) -> Image.Image:
    """Overlapping vine leaves with veins, some sky/soil/branch patches and shading."""
    base = _jitter(rng, (70, 110, 45), 25)
    img = Image.new("RGB", (w, h), base)
    d = ImageDraw.Draw(img)
    if rng.random() < 0.3:  # a strip of sky or soil seen between the leaves
        col = _jitter(rng, (170, 190, 210) if rng.random() < 0.5 else (120, 95, 70), 20)
        y0 = rng.uniform(-0.2, 0.8) * h
        d.rectangle([0, y0, w, y0 + rng.uniform(0.1, 0.4) * h], fill=col)
    n_leaves = int(rng.integers(6, 14))
    for _ in range(n_leaves):
        cx, cy = rng.uniform(-0.1, 1.1) * w, rng.uniform(-0.1, 1.1) * h
        r = rng.uniform(0.15, 0.45) * min(w, h)
        g = _jitter(rng, (60 + int(rng.integers(0, 60)), 120 + int(rng.integers(0, 60)), 40 + int(rng.integers(0, 30))), 15)
        d.polygon(_leaf_polygon(rng, cx, cy, r), fill=g)
        vein = tuple(min(255, c + 35) for c in g)
        a0 = rng.uniform(0, 2 * math.pi)
        for k in range(5):  # palmate veins from the petiole
            a = a0 + k * 2 * math.pi / 5
            d.line([cx, cy, cx + 0.8 * r * math.cos(a), cy + 0.8 * r * math.sin(a)], fill=vein, width=max(1, int(r / 40)))
    if rng.random() < 0.4:  # a brown cane
        col = _jitter(rng, (110, 80, 50), 20)
        x0, x1 = rng.uniform(0, w, 2)
        d.line([x0, 0, x1, h], fill=col, width=int(rng.integers(4, 12)))
    # smooth light gradient over the whole scene
    arr = np.asarray(img, dtype=np.float32)
    gx = np.linspace(-1, 1, w)[None, :] * rng.uniform(-0.25, 0.25)
    gy = np.linspace(-1, 1, h)[:, None] * rng.uniform(-0.25, 0.25)
    arr *= (1.0 + gx + gy)[..., None]
    arr += rng.normal(0, 4, arr.shape)
    return Image.fromarray(np.clip(arr, 0, 255).astype(np.uint8)).filter(ImageFilter.GaussianBlur(0.6))


def _ellipse(d: ImageDraw.ImageDraw, cx: float, cy: float, rx: float, ry: float, fill) -> None:
    d.ellipse([cx - rx, cy - ry, cx + rx, cy + ry], fill=fill)


def draw_beetle(rng: np.random.Generator, cls: str) -> Image.Image:
    """One beetle, head up, on a transparent square canvas (RGBA)."""
    s = _CANVAS
    img = Image.new("RGBA", (s, s), (0, 0, 0, 0))
    d = ImageDraw.Draw(img)
    cx = s / 2
    if cls == "cetonia_aurata":
        body_w, body_l = 0.30 * s, 0.62 * s
        fore = _jitter(rng, (40, 150, 70), 20)
        elytra = _jitter(rng, (50, 165, 80), 20)
    elif cls == "popillia_japonica":
        body_w, body_l = 0.27 * s, 0.52 * s
        fore = _jitter(rng, (35, 140, 80), 20)
        elytra = _jitter(rng, (190, 110, 45), 20)
    else:  # phyllopertha_horticola
        body_w, body_l = 0.25 * s, 0.50 * s
        fore = _jitter(rng, (30, 70, 45), 15)
        elytra = _jitter(rng, (150, 100, 55), 20)
    top = (s - body_l) / 2
    leg = (25, 25, 20, 255)
    lw = max(2, int(s / 70))
    # legs and antennae first, so the body covers their roots
    for side in (-1, 1):
        for k, (y, dx, dy) in enumerate(((0.38, 0.22, -0.08), (0.52, 0.25, 0.02), (0.66, 0.22, 0.12))):
            y0 = top + y * body_l
            x0 = cx + side * body_w * 0.35
            x1 = cx + side * (body_w * 0.5 + dx * s * 0.35)
            y1 = y0 + dy * s * 0.6
            d.line([x0, y0, x1, y1], fill=leg, width=lw)
            d.line([x1, y1, x1 + side * 0.04 * s, y1 + (0.06 if k else -0.05) * s], fill=leg, width=lw)
        d.line([cx + side * 0.03 * s, top + 0.05 * body_l, cx + side * 0.10 * s, top - 0.04 * s], fill=leg, width=max(1, lw - 1))
    # elytra (two halves), pronotum, head
    ey0 = top + 0.34 * body_l
    d.ellipse([cx - body_w / 2, ey0, cx + body_w / 2, top + body_l], fill=elytra + (255,))
    _ellipse(d, cx, top + 0.26 * body_l, body_w * 0.42, body_l * 0.13, fore + (255,))
    _ellipse(d, cx, top + 0.09 * body_l, body_w * 0.22, body_l * 0.09, fore + (255,))
    seam = tuple(max(0, c - 50) for c in elytra) + (255,)
    d.line([cx, ey0 + 2, cx, top + body_l - 3], fill=seam, width=max(1, lw // 2))
    # metallic highlights
    hi_f = tuple(min(255, c + 70) for c in fore) + (255,)
    hi_e = tuple(min(255, c + 60) for c in elytra) + (255,)
    _ellipse(d, cx - body_w * 0.12, top + 0.23 * body_l, body_w * 0.10, body_l * 0.04, hi_f)
    _ellipse(d, cx - body_w * 0.2, ey0 + 0.25 * body_l, body_w * 0.06, body_l * 0.12, hi_e)
    _ellipse(d, cx + body_w * 0.2, ey0 + 0.25 * body_l, body_w * 0.06, body_l * 0.12, hi_e)
    if cls == "popillia_japonica":  # five white tufts per side, two at the rear
        r = 0.028 * s
        for side in (-1, 1):
            for k in range(5):
                y = ey0 + (0.22 + 0.10 * k) * body_l
                t = (y - (ey0 + top + body_l) / 2) / ((top + body_l - ey0) / 2)
                x = cx + side * (body_w / 2) * math.sqrt(max(0.0, 1 - t * t)) * 0.98
                _ellipse(d, x, y, r, r, (245, 245, 240, 255))
        for side in (-1, 1):
            _ellipse(d, cx + side * body_w * 0.12, top + body_l - 0.02 * s, r * 1.1, r * 1.1, (245, 245, 240, 255))
    elif cls == "cetonia_aurata":  # small white flecks on the elytra
        for _ in range(int(rng.integers(5, 10))):
            fx = cx + rng.uniform(-0.32, 0.32) * body_w
            fy = ey0 + rng.uniform(0.35, 0.9) * (top + body_l - ey0)
            _ellipse(d, fx, fy, 0.012 * s, 0.006 * s, (240, 240, 235, 255))
    return img


def _place(rng: np.random.Generator, cfg: SynthConfig, beetle: Image.Image, area_frac: float) -> tuple[Image.Image, int, int] | None:
    """Rotate and scale a beetle so its box covers ``area_frac`` of the image; pick a spot."""
    rot = beetle.rotate(float(rng.uniform(0, 360)), resample=Image.BICUBIC, expand=True)
    bbox = rot.getchannel("A").point(lambda a: 255 if a > 127 else 0).getbbox()
    if bbox is None:
        return None
    rot = rot.crop(bbox)
    bw, bh = rot.size
    scale = math.sqrt(area_frac * cfg.width * cfg.height / (bw * bh))
    nw, nh = max(4, int(round(bw * scale))), max(4, int(round(bh * scale)))
    if nw > cfg.width or nh > cfg.height:
        f = min(cfg.width / nw, cfg.height / nh)
        nw, nh = max(4, int(nw * f)), max(4, int(nh * f))
    rot = rot.resize((nw, nh), Image.LANCZOS)
    x = int(rng.integers(0, cfg.width - nw + 1))
    y = int(rng.integers(0, cfg.height - nh + 1))
    return rot, x, y


def _iou(a: list[float], b: list[float]) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def make_image(rng: np.random.Generator, cfg: SynthConfig = SynthConfig()) -> tuple[Image.Image, list[tuple[list[float], int]]]:
    """One RGB image and its objects as ``[(box_xyxy, class_index), ...]``."""
    img = draw_background(rng, cfg.width, cfg.height)
    objects: list[tuple[list[float], int]] = []
    counts = np.arange(1, cfg.max_objects + 1)
    weights = 0.5 ** (counts - 1.0)
    n = 0 if rng.random() < cfg.empty_prob else int(rng.choice(counts, p=weights / weights.sum()))
    budget = 0.6
    lo, hi = math.log(cfg.min_area_frac), math.log(cfg.max_area_frac)
    for _ in range(n):
        for _attempt in range(10):
            frac = math.exp(rng.uniform(lo, hi))
            if frac <= budget:
                break
        else:
            break
        cls = int(rng.integers(0, len(CLASSES)))
        placed = _place(rng, cfg, draw_beetle(rng, CLASSES[cls]), frac)
        if placed is None:
            continue
        sprite, x, y = placed
        box = [float(x), float(y), float(x + sprite.size[0]), float(y + sprite.size[1])]
        if any(_iou(box, b) > 0.15 for b, _ in objects):
            continue
        # a shadow under the beetle, then the beetle
        shadow = Image.new("RGBA", sprite.size, (0, 0, 0, 0))
        shadow.putalpha(sprite.getchannel("A").point(lambda a: a // 3))
        img.paste(shadow, (x + max(1, sprite.size[0] // 30), y + max(1, sprite.size[1] // 30)), shadow)
        img.paste(sprite, (x, y), sprite)
        objects.append((box, cls))
        budget -= frac
    if objects and rng.random() < cfg.occlusion_prob:  # a leaf edge over part of one beetle
        box, _ = objects[int(rng.integers(0, len(objects)))]
        d = ImageDraw.Draw(img)
        bw, bh = box[2] - box[0], box[3] - box[1]
        side = int(rng.integers(0, 4))
        cover = rng.uniform(0.15, 0.35)
        g = _jitter(rng, (80, 140, 55), 20)
        r = max(bw, bh)
        cx = (box[0] + box[2]) / 2 + [-1, 1, 0, 0][side] * (bw / 2 + r - cover * bw)
        cy = (box[1] + box[3]) / 2 + [0, 0, -1, 1][side] * (bh / 2 + r - cover * bh)
        d.polygon(_leaf_polygon(rng, cx, cy, r), fill=g)
    img = ImageEnhance.Brightness(img).enhance(float(rng.uniform(0.6, 1.35)))
    img = ImageEnhance.Contrast(img).enhance(float(rng.uniform(0.7, 1.3)))
    img = ImageEnhance.Color(img).enhance(float(rng.uniform(0.75, 1.25)))
    if rng.random() < cfg.blur_prob:
        img = img.filter(ImageFilter.GaussianBlur(float(rng.uniform(0.5, 1.8))))
    return img, objects


def generate(n: int, seed: int, out_dir: str | Path, cfg: SynthConfig = SynthConfig(), progress: bool = False) -> Path:
    """Write ``n`` JPEG images and ``out_dir/annotations.json`` (COCO); returns the JSON path.

    Image ``i`` depends only on ``(seed, i)``, so sets of different sizes share a prefix.
    """
    from vinescout.io import atomic_write, atomic_write_json

    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise OptionError(f"the number of images must be a whole number >= 0, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise OptionError(f"seed must be a whole number >= 0, got {seed!r}")
    out = Path(out_dir)
    (out / "images").mkdir(parents=True, exist_ok=True)
    images, anns = [], []
    it = range(n)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="synth", unit="img")
    for i in it:
        rng = np.random.default_rng([seed, i])
        img, objects = make_image(rng, cfg)
        name = f"images/synth_{seed}_{i:06d}.jpg"
        atomic_write(out / name, lambda p, im=img: im.save(p, format="JPEG", quality=92))
        images.append({"id": i + 1, "file_name": name, "width": cfg.width, "height": cfg.height})
        for box, cls in objects:
            w, h = box[2] - box[0], box[3] - box[1]
            anns.append({"id": len(anns) + 1, "image_id": i + 1, "category_id": cls + 1,
                         "bbox": [box[0], box[1], w, h], "area": w * h, "iscrowd": 0})
    coco = {
        "info": {"description": "vinescout synthetic beetles (test/demo data, not field images)", "seed": seed,
                 "config": cfg.__dict__},
        "images": images,
        "annotations": anns,
        "categories": [{"id": k + 1, "name": c} for k, c in enumerate(CLASSES)],
    }
    return atomic_write_json(out / "annotations.json", coco)
