"""Synthetic beetle images on vine-leaf backgrounds (a test and demo tool, not field data).

Each beetle is drawn top-down with the field marks that tell the species apart:

* Popillia japonica: metallic green head and pronotum, coppery elytra, five white hair
  tufts along each side of the abdomen and two at the rear.
* Phyllopertha horticola: similar colours and size, darker bronze-green fore-body and
  duller brown elytra, and no white tufts.
* Cetonia aurata: larger, all metallic green, with small white flecks on the elytra.

Box sizes follow the paper's dataset: from about 1 % to about 45 % of the image area.
Blur, light changes and partial occlusion by leaves are added. Output is COCO JSON.
With ``photo_prob`` > 0 a share of the images is laid on a crop of a real photograph
(:mod:`vinescout.detection.photos`) instead of drawn leaves, and a share of those holds no
beetle: negatives that teach the detector what real texture is not a beetle.

:func:`render_scene` draws a frame to order instead: each beetle at a given pixel centre,
apparent body length (any size, down to a pixel or two) and heading, so the detector can
be measured on the sizes a camera model predicts (``benchmarks/detectability.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageEnhance, ImageFilter

from vinescout.detection.classes import CLASSES, INPUT_WH
from vinescout.detection.errors import OptionError

_CANVAS = 240  # beetles are drawn on a square canvas this size, then scaled (anti-aliasing)
AREA_BUDGET = 0.6
"""Most of an image the boxes of its beetles may cover together (a box that would pass it
is drawn again, up to ten times, then left out)."""
_BODY = {"cetonia_aurata": (0.30, 0.62), "popillia_japonica": (0.27, 0.52), "phyllopertha_horticola": (0.25, 0.50)}
"""Body width and length (head front to abdomen tip) as fractions of the canvas side."""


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
    photo_prob: float = 0.0
    """Share of images on a real-photo background instead of drawn leaves."""
    photo_empty_prob: float = 0.5
    """Share of the real-photo images that hold no beetle (negatives)."""
    photo_dir: str | None = None
    """A folder of beetle-free photographs to use instead of scikit-image's sample photos
    (:func:`vinescout.detection.photos.folder_photos`)."""

    MIN_SIDE = 32
    MAX_SIDE = 4096

    def __post_init__(self) -> None:
        """Refuse sizes and fractions the generator cannot honour (a 2 px image cannot hold a 4 px beetle)."""
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not self.MIN_SIDE <= v <= self.MAX_SIDE:
                raise OptionError(f"synthetic image {name} must be a whole number of pixels from {self.MIN_SIDE} "
                                  f"to {self.MAX_SIDE}, got {v!r}")
        fracs = ("min_area_frac", "max_area_frac", "blur_prob", "occlusion_prob", "empty_prob", "photo_prob",
                 "photo_empty_prob")
        for name in fracs:
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or not 0 <= v <= 1:
                raise OptionError(f"{name} must be a number from 0 to 1, got {v!r}")
        if not 0 < self.min_area_frac <= self.max_area_frac:
            raise OptionError(f"need 0 < min_area_frac <= max_area_frac, got {self.min_area_frac} and {self.max_area_frac}")
        if self.min_area_frac > AREA_BUDGET:  # every box drawn would be skipped: images without a beetle
            raise OptionError(f"min_area_frac must be at most {AREA_BUDGET} (the share of an image the beetles of "
                              f"one image may cover), got {self.min_area_frac}")
        if isinstance(self.max_objects, bool) or not isinstance(self.max_objects, int) or self.max_objects < 1:
            raise OptionError(f"max_objects must be a whole number >= 1, got {self.max_objects!r}")
        if self.photo_dir is not None:
            if not isinstance(self.photo_dir, str) or not self.photo_dir.strip():
                raise OptionError(f"photo_dir must be a folder path, got {self.photo_dir!r}")
            if self.photo_prob == 0:
                raise OptionError(f"photo_dir {self.photo_dir!r} is given but photo_prob is 0, so none of its "
                                  "photos would be used; set photo_prob (--photo-backgrounds) above 0")

    def photos(self) -> tuple[tuple[str, str], ...]:
        """The photo set backgrounds are drawn from: the folder's, else scikit-image's samples."""
        from vinescout.detection.photos import TRAIN_PHOTOS, folder_photos

        return folder_photos(self.photo_dir) if self.photo_dir is not None else TRAIN_PHOTOS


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
    fw, fl = _BODY.get(cls, _BODY["phyllopertha_horticola"])
    body_w, body_l = fw * s, fl * s
    if cls == "cetonia_aurata":
        fore = _jitter(rng, (40, 150, 70), 20)
        elytra = _jitter(rng, (50, 165, 80), 20)
    elif cls == "popillia_japonica":
        fore = _jitter(rng, (35, 140, 80), 20)
        elytra = _jitter(rng, (190, 110, 45), 20)
    else:  # phyllopertha_horticola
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
    # the photo draw only happens when photos are asked for, so photo_prob=0 keeps every
    # earlier image byte-identical
    on_photo = cfg.photo_prob > 0 and rng.random() < cfg.photo_prob
    if on_photo:
        from vinescout.detection.photos import photo_background

        img = photo_background(rng, cfg.width, cfg.height, cfg.photos())
    else:
        img = draw_background(rng, cfg.width, cfg.height)
    objects: list[tuple[list[float], int]] = []
    counts = np.arange(1, cfg.max_objects + 1)
    weights = 0.5 ** (counts - 1.0)
    empty = cfg.photo_empty_prob if on_photo else cfg.empty_prob
    n = 0 if rng.random() < empty else int(rng.choice(counts, p=weights / weights.sum()))
    budget = AREA_BUDGET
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


MAX_SCENE_LENGTH_PX = 100_000.0
"""Largest apparent body length :class:`SceneObject` accepts (beyond it no part is a beetle)."""
MAX_SCENE_COORD_PX = 1e6
"""Largest centre coordinate magnitude :class:`SceneObject` accepts."""
_SUPERSAMPLE = 4  # sub-samples per pixel side when a beetle is drawn smaller than its canvas


def _finite(name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(float(v)):
        raise OptionError(f"{name} must be a finite number, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class SceneObject:
    """One beetle of a :func:`render_scene` frame, in image pixels (origin top-left, u right, v down).

    ``length_px`` is the apparent body length, head front to abdomen tip (what a camera
    model computes from the 8-11 mm body length); legs and antennae reach a little past
    it, so the returned box's long side is ``outline_scale(cls) * length_px`` (~1.1x).
    ``(u, v)`` is the centre of that box when ``angle_deg`` is 0 (head up, towards -v);
    the beetle is turned about it counter-clockwise as seen in the image.
    """

    cls: str
    u: float
    v: float
    length_px: float
    angle_deg: float = 0.0

    def __post_init__(self) -> None:
        if self.cls not in CLASSES:
            raise OptionError(f"SceneObject.cls must be one of {', '.join(CLASSES)}, got {self.cls!r}")
        for name in ("u", "v"):
            if abs(_finite(f"SceneObject.{name}", getattr(self, name))) > MAX_SCENE_COORD_PX:
                raise OptionError(f"SceneObject.{name} must be within +-{MAX_SCENE_COORD_PX:g} px, got {getattr(self, name)!r}")
        length = _finite("SceneObject.length_px", self.length_px)
        if not 0 < length <= MAX_SCENE_LENGTH_PX:
            raise OptionError(f"SceneObject.length_px must be > 0 and <= {MAX_SCENE_LENGTH_PX:g} px, got {self.length_px!r}")
        _finite("SceneObject.angle_deg", self.angle_deg)


@lru_cache(maxsize=None)
def _outline(cls: str) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Corners of the opaque canvas pixels of a beetle (the shape is the same for every rng:
    only colours vary) and their box, in canvas pixels."""
    alpha = np.asarray(draw_beetle(np.random.default_rng(0), cls).getchannel("A")) > 127
    rows, cols = np.nonzero(alpha)
    corners = np.concatenate([np.stack([cols + dx, rows + dy], axis=1) for dx in (0, 1) for dy in (0, 1)]).astype(np.float64)
    box = (float(cols.min()), float(rows.min()), float(cols.max() + 1), float(rows.max() + 1))
    return corners, box


def outline_scale(cls: str) -> float:
    """Long side of a beetle's drawn box (legs and antennae included) over its body length."""
    if cls not in CLASSES:
        raise OptionError(f"cls must be one of {', '.join(CLASSES)}, got {cls!r}")
    _, (x0, y0, x1, y1) = _outline(cls)
    return max(x1 - x0, y1 - y0) / (_BODY[cls][1] * _CANVAS)


def _sample_bilinear(src: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``src`` (h, w, c) at continuous pixel coordinates (pixel i spans [i, i + 1]); zero outside."""
    h, w = src.shape[:2]
    fx, fy = x - 0.5, y - 0.5
    x0, y0 = np.floor(fx).astype(np.int64), np.floor(fy).astype(np.int64)
    ax, ay = (fx - x0)[..., None], (fy - y0)[..., None]
    out = np.zeros(x.shape + src.shape[2:], np.float32)
    for dx, wx in ((0, 1 - ax), (1, ax)):
        for dy, wy in ((0, 1 - ay), (1, ay)):
            xi, yi = x0 + dx, y0 + dy
            ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
            out += np.where(ok[..., None], src[np.clip(yi, 0, h - 1), np.clip(xi, 0, w - 1)], 0.0) * wx * wy
    return out


def _paint(frame: np.ndarray, sprite: Image.Image, obj: SceneObject, index: int) -> list[float]:
    """Composite one beetle (and its faint shadow) onto ``frame`` (h, w, 3 float); its clipped box."""
    h, w = frame.shape[:2]
    corners, (cx0, cy0, cx1, cy1) = _outline(obj.cls)
    k = obj.length_px / (_BODY[obj.cls][1] * _CANVAS)  # output px per canvas px
    a = math.radians(obj.angle_deg)
    ca, sa = math.cos(a), math.sin(a)
    c_in = np.array([(cx0 + cx1) / 2, (cy0 + cy1) / 2])
    d = corners - c_in
    pts = np.stack([obj.u + k * (d[:, 0] * ca + d[:, 1] * sa), obj.v + k * (-d[:, 0] * sa + d[:, 1] * ca)], axis=1)
    bx0, by0 = pts.min(axis=0)
    bx1, by1 = pts.max(axis=0)
    box = [max(0.0, float(bx0)), max(0.0, float(by0)), min(float(w), float(bx1)), min(float(h), float(by1))]
    if not (box[2] > box[0] and box[3] > box[1]):
        raise OptionError(f"scene object {index} ({obj.cls} at u={obj.u:g}, v={obj.v:g}, length_px={obj.length_px:g}) "
                          f"lies wholly outside the {w}x{h} frame")
    ss = 1 if k >= 1 else _SUPERSAMPLE
    src_img = sprite.convert("RGBa")  # premultiplied: no dark fringe where transparent pixels are blended
    scale = 1.0
    if k * ss < 1:  # shrink with an area filter first; bilinear sampling alone would alias
        n = max(1, int(round(_CANVAS * k * ss)))
        src_img = src_img.resize((n, n), Image.LANCZOS)
        scale = n / _CANVAS
    src = np.asarray(src_img, dtype=np.float32) / 255.0
    shadow_off = max(bx1 - bx0, by1 - by0) / 30.0  # as make_image: a shadow 1/30 of the sprite down-right
    ix0, iy0 = max(0, int(math.floor(bx0)) - 1), max(0, int(math.floor(by0)) - 1)
    ix1, iy1 = min(w, int(math.ceil(bx1 + shadow_off)) + 1), min(h, int(math.ceil(by1 + shadow_off)) + 1)
    sub = (np.arange(ss) + 0.5) / ss
    px = (np.arange(ix0, ix1)[:, None] + sub[None, :]).ravel()
    py = (np.arange(iy0, iy1)[:, None] + sub[None, :]).ravel()
    gx, gy = np.meshgrid(px, py)

    def layer(off: float) -> np.ndarray:
        """The sprite (premultiplied RGBA) resampled onto the patch, centred ``off`` px down-right."""
        dx, dy = gx - obj.u - off, gy - obj.v - off
        qx = c_in[0] + (dx * ca - dy * sa) / k
        qy = c_in[1] + (dx * sa + dy * ca) / k
        s = _sample_bilinear(src, qx * scale, qy * scale)
        return s.reshape(iy1 - iy0, ss, ix1 - ix0, ss, 4).mean(axis=(1, 3))

    patch = frame[iy0:iy1, ix0:ix1]
    shadow_alpha = layer(shadow_off)[..., 3:] / 3.0
    patch *= 1.0 - shadow_alpha
    beetle = layer(0.0)
    patch *= 1.0 - beetle[..., 3:]
    patch += beetle[..., :3] * 255.0
    return box


def render_scene(rng: np.random.Generator, objects: Sequence[SceneObject], width: int = INPUT_WH[0],
                 height: int = INPUT_WH[1], *, blur: float | None = None,
                 light: tuple[float, float, float] | None = None) -> tuple[Image.Image, list[tuple[list[float], int]]]:
    """A leaf-background frame with each beetle drawn exactly where and as large as asked.

    Unlike :func:`make_image` nothing is clamped: a 3 px beetle is a 3 px smudge, which is
    the point (the detector's recall at that size is what is being measured). Objects are
    drawn in order, later ones over earlier ones; one partly outside the frame is drawn
    clipped and its box clipped to the frame; one wholly outside is refused. ``blur`` is a
    Gaussian radius in pixels over the whole frame (defocus, motion); ``light`` is
    (brightness, contrast, colour) factors applied as in :func:`make_image` (1 = unchanged).
    Returns the image and ``[(box_xyxy, class_index), ...]`` in the order of ``objects``.
    The same ``rng`` state gives the same image.
    """
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not SynthConfig.MIN_SIDE <= v <= SynthConfig.MAX_SIDE:
            raise OptionError(f"scene {name} must be a whole number of pixels from {SynthConfig.MIN_SIDE} to "
                              f"{SynthConfig.MAX_SIDE}, got {v!r}")
    if blur is not None and not 0 <= _finite("blur", blur) <= 100:
        raise OptionError(f"blur must be a Gaussian radius from 0 to 100 px (or None), got {blur!r}")
    if light is not None:
        try:
            factors = [_finite("light", f) for f in light]
        except TypeError:
            raise OptionError(f"light must be (brightness, contrast, colour) factors, got {light!r}") from None
        if len(factors) != 3 or not all(0 < f <= 10 for f in factors):
            raise OptionError(f"light must be three factors (brightness, contrast, colour), each > 0 and <= 10, got {light!r}")
    objects = list(objects)
    for i, obj in enumerate(objects):
        if not isinstance(obj, SceneObject):
            raise OptionError(f"scene object {i} must be a SceneObject, got {type(obj).__name__}")
    w, h = int(width), int(height)
    frame = np.asarray(draw_background(rng, w, h), dtype=np.float32).copy()
    truth = [(_paint(frame, draw_beetle(rng, obj.cls), obj, i), CLASSES.index(obj.cls)) for i, obj in enumerate(objects)]
    img = Image.fromarray(np.clip(np.rint(frame), 0, 255).astype(np.uint8))
    if light is not None:
        img = ImageEnhance.Brightness(img).enhance(float(light[0]))
        img = ImageEnhance.Contrast(img).enhance(float(light[1]))
        img = ImageEnhance.Color(img).enhance(float(light[2]))
    if blur:
        img = img.filter(ImageFilter.GaussianBlur(float(blur)))
    return img, truth


def generate(n: int, seed: int, out_dir: str | Path, cfg: SynthConfig = SynthConfig(), *, progress: bool = False) -> Path:
    """Write ``n`` JPEG images into ``out_dir/images`` and ``out_dir/annotations.json`` (COCO);
    returns the JSON path.

    Image ``i`` depends only on ``(seed, i)``, so sets of different sizes share a prefix.
    The two are one output set (:func:`vinescout.detection.outputs.write_folder_set`): the
    images are written to a staging folder beside ``images/`` and swapped in with the new
    annotations once all are done, so ``images/`` is replaced whole (an earlier run's
    images do not stay beside the new ones) and a failure or an interrupt leaves the
    previous set as it was. Other files in ``out_dir`` are left alone.
    """
    from vinescout.detection.outputs import check_targets, write_folder_set
    from vinescout.io import json_writer

    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise OptionError(f"the number of images must be a whole number >= 0, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise OptionError(f"seed must be a whole number >= 0, got {seed!r}")
    out = Path(out_dir)
    check_targets(out, files=["annotations.json"], folders=["images"])  # before the work, not after it
    info = {"description": "vinescout synthetic beetles (test/demo data, not field images)", "seed": seed,
            "config": cfg.__dict__}
    if cfg.photo_prob > 0:  # which photographs the backgrounds were cut from (checked before any image)
        from vinescout.detection.photos import photo_manifest

        info["photos"] = photo_manifest(cfg.photos())

    def fill(stage: Path) -> dict:
        images, anns = [], []
        it = range(n)
        if progress:
            from tqdm import tqdm

            it = tqdm(it, desc="synth", unit="img")
        for i in it:
            rng = np.random.default_rng([seed, i])
            img, objects = make_image(rng, cfg)
            name = f"synth_{seed}_{i:06d}.jpg"
            img.save(stage / name, format="JPEG", quality=92)
            images.append({"id": i + 1, "file_name": f"images/{name}", "width": cfg.width, "height": cfg.height})
            for box, cls in objects:
                w, h = box[2] - box[0], box[3] - box[1]
                anns.append({"id": len(anns) + 1, "image_id": i + 1, "category_id": cls + 1,
                             "bbox": [box[0], box[1], w, h], "area": w * h, "iscrowd": 0})
        coco = {
            "info": info,
            "images": images,
            "annotations": anns,
            "categories": [{"id": k + 1, "name": c} for k, c in enumerate(CLASSES)],
        }
        return {"annotations.json": json_writer(coco)}

    write_folder_set(out, "images", fill)
    return out / "annotations.json"
