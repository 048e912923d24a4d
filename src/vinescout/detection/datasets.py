"""Annotation readers (COCO JSON, YOLO txt, Pascal VOC XML) into one internal record,
validation that names the file and line of every bad annotation, and a deterministic split.

Internal format: one :class:`Sample` per image, boxes ``(x1, y1, x2, y2)`` in pixels,
labels 0-based into the class list (``CLASSES`` by default). No torch here.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Sequence

import numpy as np

from vinescout.detection.classes import CLASSES

OnError = Literal["skip", "fail"]
IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")


@dataclass(frozen=True)
class Sample:
    """One image and its boxes (pixels, xyxy) with 0-based labels."""

    image: Path
    width: int
    height: int
    boxes: np.ndarray  # (N, 4) float32
    labels: np.ndarray  # (N,) int64

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sample):
            return NotImplemented
        return (self.image == other.image and self.width == other.width and self.height == other.height
                and np.allclose(self.boxes, other.boxes, atol=1e-3) and np.array_equal(self.labels, other.labels))


@dataclass(frozen=True)
class Issue:
    """A bad annotation or image, with where it was found (line is 1-based; 0 = whole file)."""

    file: Path
    line: int
    kind: str  # out_of_image | zero_area | unknown_class | missing_image | unreadable_image | bad_format
    message: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.kind}: {self.message}"


class DatasetError(ValueError):
    """Raised when a dataset is empty or, with ``on_error='fail'``, has any issue."""

    def __init__(self, message: str, issues: Sequence[Issue] = ()) -> None:
        self.issues = list(issues)
        lines = [message] + [f"  {i}" for i in self.issues]
        super().__init__("\n".join(lines))


@dataclass
class _RawAnn:
    box: tuple[float, float, float, float]  # xyxy pixels
    cls: str | int  # a name, or a 0-based index
    file: Path
    line: int


@dataclass
class _RawImage:
    path: Path
    file: Path  # where the image was declared
    line: int
    width: int | None = None
    height: int | None = None
    anns: list[_RawAnn] = field(default_factory=list)


@dataclass(frozen=True)
class Dataset:
    """Samples plus the issues found while reading them and the class names."""

    samples: list[Sample]
    issues: list[Issue]
    classes: tuple[str, ...]


def _line_of(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def _json_array_items(text: str, key: str) -> list[tuple[int, object]]:
    """Items of the top-level array ``key`` with the line each starts on."""
    m = re.search(r'"%s"\s*:\s*\[' % re.escape(key), text)
    if m is None:
        return []
    dec = json.JSONDecoder()
    pos = m.end()
    out = []
    while True:
        while pos < len(text) and text[pos] in " \t\r\n,":
            pos += 1
        if pos >= len(text) or text[pos] == "]":
            return out
        obj, end = dec.raw_decode(text, pos)
        out.append((_line_of(text, pos), obj))
        pos = end


def read_coco(ann_file: str | Path, image_root: str | Path | None = None, classes: Sequence[str] = CLASSES,
              on_error: OnError = "skip", check_images: bool = True) -> Dataset:
    """COCO JSON (``bbox`` = x, y, w, h). Images are looked up under ``image_root``
    (default: the JSON's folder)."""
    ann_file = Path(ann_file)
    if not ann_file.is_file():
        raise DatasetError(f"annotation file not found: {ann_file}")
    root = Path(image_root) if image_root is not None else ann_file.parent
    text = ann_file.read_text(encoding="utf-8")
    try:
        json.loads(text)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{ann_file}:{exc.lineno}: not valid JSON ({exc.msg})") from exc
    cats = {int(c["id"]): str(c["name"]) for _, c in _json_array_items(text, "categories")}
    issues: list[Issue] = []
    images: dict[int, _RawImage] = {}
    for line, im in _json_array_items(text, "images"):
        try:
            images[int(im["id"])] = _RawImage(root / im["file_name"], ann_file, line, im.get("width"), im.get("height"))
        except (KeyError, TypeError) as exc:
            issues.append(Issue(ann_file, line, "bad_format", f"image entry lacks {exc}"))
    for line, a in _json_array_items(text, "annotations"):
        try:
            x, y, w, h = (float(v) for v in a["bbox"])
            img = images[int(a["image_id"])]
        except (KeyError, TypeError, ValueError) as exc:
            issues.append(Issue(ann_file, line, "bad_format", f"annotation unusable ({exc!r})"))
            continue
        cid = a.get("category_id")
        cls: str | int = cats.get(cid, f"category_id={cid}") if isinstance(cid, int) else str(cid)
        img.anns.append(_RawAnn((x, y, x + w, y + h), cls, ann_file, line))
    return _finalize(list(images.values()), tuple(classes), on_error, check_images, issues, ann_file)


def _find_image(folder: Path, stem: str) -> Path | None:
    for ext in IMAGE_EXTS:
        for e in (ext, ext.upper()):
            p = folder / f"{stem}{e}"
            if p.exists():
                return p
    return None


def read_yolo(root: str | Path, classes: Sequence[str] | None = None, on_error: OnError = "skip",
              check_images: bool = True) -> Dataset:
    """YOLO layout: ``root/images/*.jpg``, ``root/labels/*.txt`` (``cls cx cy w h``, normalised),
    class names from ``root/classes.txt`` if present, else ``classes`` (default ``CLASSES``)."""
    root = Path(root)
    img_dir, lbl_dir = root / "images", root / "labels"
    if not img_dir.is_dir():
        raise DatasetError(f"YOLO dataset lacks an images/ folder: {img_dir}")
    names_file = root / "classes.txt"
    if classes is None:
        classes = tuple(l.strip() for l in names_file.read_text().splitlines() if l.strip()) if names_file.exists() else CLASSES
    issues: list[Issue] = []
    raws: list[_RawImage] = []
    stems = sorted({p.stem for p in img_dir.iterdir() if p.suffix.lower() in IMAGE_EXTS}
                   | ({p.stem for p in lbl_dir.glob("*.txt")} if lbl_dir.is_dir() else set()))
    for stem in stems:
        img_path = _find_image(img_dir, stem)
        lbl = lbl_dir / f"{stem}.txt"
        raw = _RawImage(img_path if img_path is not None else img_dir / f"{stem}.jpg", lbl if lbl.exists() else img_dir, 0)
        raws.append(raw)
        if not lbl.exists():
            continue
        size = _image_size(raw.path) if raw.path.exists() else None
        for ln, line in enumerate(lbl.read_text(encoding="utf-8").splitlines(), start=1):
            parts = line.split()
            if not parts:
                continue
            try:
                c = int(parts[0])
                cx, cy, w, h = (float(v) for v in parts[1:5])
                if len(parts) < 5:
                    raise ValueError("fewer than 5 fields")
            except ValueError as exc:
                issues.append(Issue(lbl, ln, "bad_format", f"expected 'class cx cy w h' ({exc})"))
                continue
            if size is None:  # reported as missing/unreadable image in _finalize
                continue
            W, H = size
            box = ((cx - w / 2) * W, (cy - h / 2) * H, (cx + w / 2) * W, (cy + h / 2) * H)
            raw.anns.append(_RawAnn(box, classes[c] if 0 <= c < len(classes) else f"class index {c}", lbl, ln))
    return _finalize(raws, tuple(classes), on_error, check_images, issues, root)


def read_voc(root: str | Path, classes: Sequence[str] = CLASSES, on_error: OnError = "skip",
             check_images: bool = True) -> Dataset:
    """Pascal VOC: ``root/Annotations/*.xml``, images in ``root/JPEGImages`` (or beside the
    XML). Box corners are taken as given, in pixels."""
    import xml.etree.ElementTree as ET

    root = Path(root)
    ann_dir = root / "Annotations" if (root / "Annotations").is_dir() else root
    img_dir = root / "JPEGImages" if (root / "JPEGImages").is_dir() else ann_dir
    issues: list[Issue] = []
    raws: list[_RawImage] = []
    for xml in sorted(ann_dir.glob("*.xml")):
        text = xml.read_text(encoding="utf-8")
        try:
            tree = ET.fromstring(text)
        except ET.ParseError as exc:
            issues.append(Issue(xml, exc.position[0], "bad_format", f"unreadable XML ({exc})"))
            continue
        fname = tree.findtext("filename") or f"{xml.stem}.jpg"
        size = tree.find("size")
        w = int(float(size.findtext("width", "0"))) if size is not None else None
        h = int(float(size.findtext("height", "0"))) if size is not None else None
        raw = _RawImage(img_dir / fname, xml, 1, w or None, h or None)
        raws.append(raw)
        obj_lines = [_line_of(text, m.start()) for m in re.finditer(r"<object[\s>]", text)]
        for k, obj in enumerate(tree.findall("object")):
            ln = obj_lines[k] if k < len(obj_lines) else 0
            bb = obj.find("bndbox")
            try:
                box = tuple(float(bb.findtext(t)) for t in ("xmin", "ymin", "xmax", "ymax"))  # type: ignore[union-attr]
            except (AttributeError, TypeError, ValueError):
                issues.append(Issue(xml, ln, "bad_format", "object without a numeric bndbox"))
                continue
            raw.anns.append(_RawAnn(box, (obj.findtext("name") or "").strip(), xml, ln))  # type: ignore[arg-type]
    return _finalize(raws, tuple(classes), on_error, check_images, issues, root)


def read_dataset(path: str | Path, fmt: str = "auto", classes: Sequence[str] = CLASSES, on_error: OnError = "skip",
                 check_images: bool = True) -> Dataset:
    """Read any of the three formats; ``auto`` picks by what the path holds."""
    p = Path(path)
    if fmt == "auto":
        if p.is_file() and p.suffix == ".json":
            fmt = "coco"
        elif (p / "annotations.json").is_file():
            fmt, p = "coco", p / "annotations.json"
        elif (p / "labels").is_dir():
            fmt = "yolo"
        elif (p / "Annotations").is_dir() or any(p.glob("*.xml")):
            fmt = "voc"
        else:
            raise DatasetError(f"{path}: no annotations.json, labels/ (YOLO) or Annotations/ (VOC) found")
    if fmt == "coco":
        return read_coco(p, classes=classes, on_error=on_error, check_images=check_images)
    if fmt == "yolo":
        return read_yolo(p, classes=classes, on_error=on_error, check_images=check_images)
    if fmt == "voc":
        return read_voc(p, classes=classes, on_error=on_error, check_images=check_images)
    raise ValueError(f"unknown format {fmt!r} (coco, yolo, voc)")


def _image_size(path: Path) -> tuple[int, int] | None:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            return im.size
    except (OSError, UnidentifiedImageError):
        return None


def _class_of(cls: str | int, classes: tuple[str, ...]) -> int | None:
    if isinstance(cls, int):
        return cls if 0 <= cls < len(classes) else None
    key = cls.strip().lower().replace(" ", "_")
    norm = [c.lower().replace(" ", "_") for c in classes]
    return norm.index(key) if key in norm else None


def _finalize(raws: list[_RawImage], classes: tuple[str, ...], on_error: OnError, check_images: bool,
              issues: list[Issue], source: Path | None = None) -> Dataset:
    samples: list[Sample] = []
    for raw in raws:
        w, h = raw.width, raw.height
        if check_images or w is None or h is None:
            if not raw.path.exists():
                issues.append(Issue(raw.file, raw.line, "missing_image", f"image not found: {raw.path}"))
                continue
            size = _image_size(raw.path)
            if size is None:
                issues.append(Issue(raw.file, raw.line, "unreadable_image", f"not a readable image: {raw.path}"))
                continue
            if w is not None and h is not None and (w, h) != size:
                issues.append(Issue(raw.file, raw.line, "bad_format",
                                    f"declared size {w}x{h} but {raw.path.name} is {size[0]}x{size[1]}"))
            w, h = size
        boxes, labels = [], []
        for a in raw.anns:
            x1, y1, x2, y2 = a.box
            label = _class_of(a.cls, classes)
            if label is None:
                issues.append(Issue(a.file, a.line, "unknown_class", f"{a.cls!r} not in {list(classes)}"))
                continue
            if not (x2 > x1 and y2 > y1):
                issues.append(Issue(a.file, a.line, "zero_area", f"box {list(a.box)} has no area"))
                continue
            tol = 1.0
            if x1 < -tol or y1 < -tol or x2 > w + tol or y2 > h + tol:
                issues.append(Issue(a.file, a.line, "out_of_image", f"box {list(a.box)} outside the {w}x{h} image {raw.path.name}"))
                continue
            boxes.append([max(0.0, x1), max(0.0, y1), min(float(w), x2), min(float(h), y2)])
            labels.append(label)
        samples.append(Sample(raw.path, int(w), int(h), np.asarray(boxes, np.float32).reshape(-1, 4),
                              np.asarray(labels, np.int64)))
    if issues and on_error == "fail":
        raise DatasetError(f"{source}: {len(issues)} bad annotation(s)/image(s)", issues)
    if not samples:
        raise DatasetError(f"{source}: empty dataset: no usable images", issues)
    return Dataset(samples, issues, classes)


def split(samples: Sequence[Sample], train_frac: float = 0.8, seed: int = 0) -> tuple[list[Sample], list[Sample]]:
    """Deterministic train/test split by a hash of each image's file name (order-free and
    stable when images are added)."""
    train, test = [], []
    for s in samples:
        h = hashlib.sha1(f"{seed}:{s.image.name}".encode()).digest()
        (train if int.from_bytes(h[:8], "big") / 2**64 < train_frac else test).append(s)
    return train, test


def write_coco(samples: Sequence[Sample], out_file: str | Path, classes: Sequence[str] = CLASSES) -> Path:
    """Write samples as COCO JSON (file names relative to the JSON's folder when possible)."""
    from vinescout.io import atomic_write_json

    out_file = Path(out_file)
    images, anns = [], []
    for i, s in enumerate(samples, start=1):
        try:
            name = str(s.image.resolve().relative_to(out_file.parent.resolve()))
        except ValueError:
            name = str(s.image.resolve())
        images.append({"id": i, "file_name": name, "width": s.width, "height": s.height})
        for b, l in zip(s.boxes.tolist(), s.labels.tolist()):
            anns.append({"id": len(anns) + 1, "image_id": i, "category_id": int(l) + 1,
                         "bbox": [b[0], b[1], b[2] - b[0], b[3] - b[1]], "area": (b[2] - b[0]) * (b[3] - b[1]), "iscrowd": 0})
    cats = [{"id": k + 1, "name": c} for k, c in enumerate(classes)]
    return atomic_write_json(out_file, {"images": images, "annotations": anns, "categories": cats})
