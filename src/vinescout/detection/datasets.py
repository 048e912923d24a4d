"""Annotation readers (COCO JSON, YOLO txt, Pascal VOC XML) into one internal record,
validation that names the file and line of every bad annotation, and a deterministic split.

Internal format: one :class:`Sample` per image, boxes ``(x1, y1, x2, y2)`` in pixels of the
upright image (EXIF orientation applied, as :mod:`vinescout.detection.images` reads it),
labels 0-based into the class list (``CLASSES`` by default). No torch here.

Invalid annotations are refused by default: :class:`DatasetError` names the first one as
``file:line: reason: message`` and counts all of them per reason. ``skip_invalid=True``
(``--skip-invalid`` on the command line) keeps the valid rest and emits a
:class:`DatasetWarning` with the same counts; :attr:`Dataset.issues` lists every one, so
no annotation is dropped without a count.
"""

from __future__ import annotations

import bisect
import hashlib
import json
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Literal, NamedTuple, Sequence

import numpy as np

from vinescout.detection.classes import CLASSES
from vinescout.detection.errors import DatasetError, DatasetWarning, ImageError, OptionError

__all__ = ["Dataset", "DatasetError", "DatasetWarning", "IMAGE_EXTS", "Issue", "KINDS", "SPLITS", "Sample", "read_coco",
           "provenance_input", "read_dataset", "read_voc", "read_yolo", "select_split", "split", "summarize",
           "write_coco"]

IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")
KINDS = {
    "bad_format": "a malformed line, entry or field",
    "unknown_class": "a class id or name that is not in the class list",
    "unknown_image": "an annotation for an image id that the file does not list",
    "non_finite": "a NaN or infinite coordinate",
    "negative_size": "a box with negative width or height",
    "zero_area": "a box with zero width or height",
    "out_of_image": "a box more than 1 px outside its image",
    "size_mismatch": "a declared image size that differs from the file",
    "missing_image": "an image file that does not exist",
    "unreadable_image": "an image file that cannot be decoded",
    "image_too_large": "an image past the pixel limit",
}
"""Every reason an annotation or image is refused (the ``kind`` of an :class:`Issue`)."""
BORDER_TOL_PX = 1.0  # boxes may overshoot the image by this much (rounding in annotation tools); clipped
SKIP_HINT = "fix them, or pass --skip-invalid (library: skip_invalid=True) to skip and count them"
Scope = Literal["annotation", "image", "entry"]


@dataclass(frozen=True, eq=False)
class Sample:
    """One image and its boxes (pixels, xyxy) with 0-based labels. Compared by identity
    (arrays have no single truth value); compare fields with numpy where needed."""

    image: Path
    width: int
    height: int
    boxes: np.ndarray  # (N, 4) float32
    labels: np.ndarray  # (N,) int64


@dataclass(frozen=True)
class Issue:
    """A refused annotation, image or entry, with where it was found (line is 1-based; 0 = whole file).

    ``scope`` says what it costs: one annotation, one image with ``dropped`` annotations,
    or an entry (a category) whose annotations are counted where they are refused.
    """

    file: Path
    line: int
    kind: str
    message: str
    scope: Scope = "annotation"
    dropped: int = 1  # annotations lost with it

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line else f"{self.file}"
        return f"{where}: {self.kind}: {self.message}"


@dataclass(frozen=True)
class Dataset:
    """Samples plus the issues found while reading them (only with ``skip_invalid``) and the class names."""

    samples: list[Sample]
    issues: list[Issue]
    classes: tuple[str, ...]
    sources: tuple[Path, ...] = ()
    """The annotation files read (COCO JSON; YOLO labels and classes.txt; VOC XML)."""


@dataclass
class _RawAnn:
    box: tuple[float, float, float, float]  # xyxy pixels, or (cx, cy, w, h) fractions when ``normalized``
    cls: str | int  # a name, or a 0-based index into the class list
    file: Path
    line: int
    ref: str = ""  # "annotation id 7", "object 2": where a line number is not enough
    normalized: bool = False


@dataclass
class _RawImage:
    path: Path
    file: Path  # where the image was declared
    line: int
    width: int | None = None
    height: int | None = None
    anns: list[_RawAnn] = field(default_factory=list)


# ---------------------------------------------------------------- summaries


def summarize(issues: Sequence[Issue]) -> str:
    """Counts per reason, e.g. ``38 missing_image (38 image(s) with 52 annotation(s)), 2 unknown_class``."""
    by_kind: dict[str, list[Issue]] = {}
    for i in issues:
        by_kind.setdefault(i.kind, []).append(i)
    parts = []
    for kind, items in sorted(by_kind.items(), key=lambda kv: (-len(kv[1]), kv[0])):
        images = [i for i in items if i.scope == "image"]
        entries = sum(i.scope == "entry" for i in items)
        detail = []
        if images:
            detail.append(f"{len(images)} image(s) with {sum(i.dropped for i in images)} annotation(s)")
        if entries:
            detail.append(f"{entries} category entr{'y' if entries == 1 else 'ies'}")
        parts.append(f"{len(items)} {kind}" + (f" ({', '.join(detail)})" if detail else ""))
    return ", ".join(parts)


def _counts(issues: Sequence[Issue]) -> tuple[int, int]:
    """(annotations lost, images lost)."""
    anns = sum(i.dropped for i in issues if i.scope != "entry")
    return anns, sum(i.scope == "image" for i in issues)


def _refusal(source: Path, issues: Sequence[Issue]) -> DatasetError:
    return DatasetError(f"{source}: {len(issues)} invalid annotation(s) or image(s) ({summarize(issues)}); "
                        f"first: {issues[0]}; {SKIP_HINT}", issues)


def _warn_skipped(source: Path, issues: Sequence[Issue]) -> None:
    n_ann, n_img = _counts(issues)
    warnings.warn(f"{source}: skipped {n_ann} annotation(s) and {n_img} image(s) as invalid: {summarize(issues)}; "
                  f"first: {issues[0]}", DatasetWarning, stacklevel=4)


class _Bad(NamedTuple):
    """Why one entry, line or object is refused."""

    kind: str
    message: str


# ---------------------------------------------------------------- small parsing helpers


def _read_text(path: Path, what: str) -> str:
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: {what} is not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read {what} ({exc.strerror or exc})") from None


def _number(v: object) -> float | None:
    """A JSON number as float (bools and strings are not numbers)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        return float(v)
    except OverflowError:
        return math.inf


MAX_DECLARED_SIDE = 1_000_000  # a declared image side beyond this is a typo, not a camera


def _whole(v: object) -> int | None:
    """A positive whole number of pixels (``320`` or ``320.0``) up to :data:`MAX_DECLARED_SIDE`, else None."""
    x = _number(v)
    ok = x is not None and math.isfinite(x) and 1 <= x <= MAX_DECLARED_SIDE and x == int(x)
    return int(x) if ok else None


class _Lines:
    """Line numbers of character offsets, by binary search over the newline positions."""

    def __init__(self, text: str) -> None:
        self._nl = [m.start() for m in re.finditer("\n", text)]

    def __call__(self, pos: int) -> int:
        return bisect.bisect_left(self._nl, pos) + 1


_WS = re.compile(r"[ \t\n\r]*")


def _array_lines(text: str, pos: int, dec: json.JSONDecoder, line_of: _Lines) -> tuple[list[int], int]:
    """Start line of each item of the array at ``text[pos] == '['``, and the position after it."""
    lines = []
    pos = _WS.match(text, pos + 1).end()
    while text[pos] != "]":
        lines.append(line_of(pos))
        _, pos = dec.raw_decode(text, pos)
        pos = _WS.match(text, pos).end()
        if text[pos] == ",":
            pos = _WS.match(text, pos + 1).end()
    return lines, pos + 1


def _top_level_lines(text: str) -> dict[str, list[int]]:
    """For each top-level array of a JSON object, the line its items start on.

    Walks only the top level with the JSON decoder, so nested keys of the same name cannot
    mislead it. Called after ``json.loads`` succeeded; any surprise gives no line numbers.
    """
    dec, line_of, out = json.JSONDecoder(), _Lines(text), {}
    try:
        pos = _WS.match(text, 0).end()
        if text[pos] != "{":
            return {}
        pos = _WS.match(text, pos + 1).end()
        while text[pos] != "}":
            key, pos = dec.raw_decode(text, pos)
            pos = _WS.match(text, _WS.match(text, pos).end() + 1).end()  # past ':'
            if text[pos] == "[":
                out[key], pos = _array_lines(text, pos, dec, line_of)
            else:
                _, pos = dec.raw_decode(text, pos)
            pos = _WS.match(text, pos).end()
            if text[pos] == ",":
                pos = _WS.match(text, pos + 1).end()
    except (ValueError, IndexError, RecursionError):
        return {}
    return out


# ---------------------------------------------------------------- COCO


def _excerpt(text: str, pos: int, width: int = 24) -> str:
    """The text around ``pos`` as one quoted line, the place marked with ``>>>``: a COCO
    file written as one long line has every error on line 1, so the line alone does not
    find it."""
    before = text[max(0, pos - width):pos]
    after = text[pos:pos + width]
    return repr(("..." if pos > width else "") + before + ">>>" + after + ("..." if pos + width < len(text) else ""))


def _load_json(ann_file: Path) -> tuple[dict, str]:
    text = _read_text(ann_file, "the annotation file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{ann_file}:{exc.lineno}:{exc.colno}: not valid JSON ({exc.msg} at line {exc.lineno}, "
                           f"column {exc.colno}, character {exc.pos + 1} of {len(text)}; near "
                           f"{_excerpt(text, exc.pos)})") from None
    except RecursionError:
        raise DatasetError(f"{ann_file}: JSON nested too deeply to be a COCO file") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise DatasetError(f"{ann_file}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise DatasetError(f"{ann_file}: a COCO file is a JSON object with 'images', 'annotations' and "
                           f"'categories', got a JSON {type(data).__name__}")
    for key in ("images", "annotations", "categories"):
        if key not in data:
            hint = ' (write "annotations": [] if no image holds a beetle)' if key == "annotations" else ""
            raise DatasetError(f"{ann_file}: COCO field '{key}' is missing: expected a list{hint}")
        if not isinstance(data[key], list):
            raise DatasetError(f"{ann_file}: COCO field '{key}' must be a list, got {type(data[key]).__name__}")
    return data, text


def _entries(data: dict, lines: dict[str, list[int]], key: str) -> Iterable[tuple[int, int, object]]:
    """(index, line, entry) of a top-level list; line 0 where the scan found none."""
    found = lines.get(key, [])
    ok = len(found) == len(data[key])
    for k, entry in enumerate(data[key]):
        yield k, (found[k] if ok else 0), entry


def _coco_categories(data: dict, lines: dict, ann_file: Path, issues: list[Issue]) -> dict[int, str]:
    cats: dict[int, str] = {}
    for k, line, c in _entries(data, lines, "categories"):
        cid = c.get("id") if isinstance(c, dict) else None
        name = c.get("name") if isinstance(c, dict) else None
        if isinstance(cid, bool) or not isinstance(cid, int) or not isinstance(name, str) or not name.strip():
            issues.append(Issue(ann_file, line, "bad_format", f"categories[{k}]: expected {{'id': <int>, 'name': <text>}}, "
                                f"got {str(c)[:80]}", "entry", 0))
        elif cid in cats and cats[cid] != name:
            issues.append(Issue(ann_file, line, "bad_format", f"categories[{k}]: id {cid} is used twice "
                                f"({cats[cid]!r} and {name!r})", "entry", 0))
        else:
            cats[cid] = name
    return cats


def _coco_image(k: int, im: object, root: Path) -> tuple[int, Path, int | None, int | None] | str:
    """(id, path, width, height), or what is wrong with the entry."""
    if not isinstance(im, dict):
        return f"images[{k}]: expected an object, got {str(im)[:60]}"
    iid, name = im.get("id"), im.get("file_name")
    if isinstance(iid, bool) or not isinstance(iid, int):
        return f"images[{k}]: 'id' must be a whole number, got {iid!r}"
    if not isinstance(name, str) or not name.strip():
        return f"images[{k}] (id {iid}): 'file_name' must be a file name, got {name!r}"
    size = []
    for key in ("width", "height"):
        v = im.get(key)
        if v is not None and _whole(v) is None:
            return (f"images[{k}] (id {iid}): '{key}' must be a positive whole number of pixels "
                    f"(at most {MAX_DECLARED_SIDE:,}), got {v!r}")
        size.append(_whole(v) if v is not None else None)
    return iid, root / name, size[0], size[1]


def _coco_images(data: dict, lines: dict, ann_file: Path, root: Path, issues: list[Issue]) -> dict[int, _RawImage]:
    images: dict[int, _RawImage] = {}
    for k, line, im in _entries(data, lines, "images"):
        got = _coco_image(k, im, root)
        if isinstance(got, str):
            issues.append(Issue(ann_file, line, "bad_format", got, "image", 0))
        elif got[0] in images:
            issues.append(Issue(ann_file, line, "bad_format", f"images[{k}]: image id {got[0]} is listed twice",
                                "image", 0))
        else:
            images[got[0]] = _RawImage(got[1], ann_file, line, got[2], got[3])
    return images


def _coco_annotation(k: int, line: int, a: object, ann_file: Path, images: dict[int, _RawImage],
                     cats: dict[int, str]) -> tuple[_RawImage, _RawAnn] | _Bad:
    if not isinstance(a, dict):
        return _Bad("bad_format", f"annotations[{k}]: expected an object, got {str(a)[:60]}")
    aid = a.get("id")
    ref = f"annotation id {aid}" if isinstance(aid, (int, str)) and not isinstance(aid, bool) else f"annotations[{k}]"
    bbox = a.get("bbox")
    nums = [_number(v) for v in bbox] if isinstance(bbox, list) else []
    if len(nums) != 4 or any(v is None for v in nums):
        return _Bad("bad_format", f"{ref}: 'bbox' must be [x, y, width, height] in pixels, got {str(bbox)[:60]}")
    iid = a.get("image_id")
    if isinstance(iid, bool) or not isinstance(iid, int) or iid not in images:
        return _Bad("unknown_image", f"{ref}: image_id {iid!r} is not the id of a valid entry in 'images'")
    cid = a.get("category_id")
    if isinstance(cid, bool) or not isinstance(cid, int) or cid not in cats:
        return _Bad("unknown_class", f"{ref}: category_id {cid!r} is not an id in 'categories' {sorted(cats)[:10]}")
    x, y, w, h = nums
    return images[iid], _RawAnn((x, y, x + w, y + h), cats[cid], ann_file, line, ref)  # type: ignore[operator]


def read_coco(ann_file: str | Path, image_root: str | Path | None = None, classes: Sequence[str] = CLASSES, *,
              skip_invalid: bool = False, check_images: bool = True) -> Dataset:
    """COCO JSON (``bbox`` = x, y, w, h). Images are looked up under ``image_root``
    (default: the JSON's folder); categories are matched to ``classes`` by name."""
    ann_file = Path(ann_file)
    if not ann_file.is_file():
        raise DatasetError(f"annotation file not found: {ann_file}")
    root = Path(image_root) if image_root is not None else ann_file.parent
    data, text = _load_json(ann_file)
    lines = _top_level_lines(text)
    issues: list[Issue] = []
    cats = _coco_categories(data, lines, ann_file, issues)
    if not data["images"]:
        raise DatasetError(f"{ann_file}: empty dataset: 'images' lists no image")
    images = _coco_images(data, lines, ann_file, root, issues)
    for k, line, a in _entries(data, lines, "annotations"):
        got = _coco_annotation(k, line, a, ann_file, images, cats)
        if isinstance(got, _Bad):
            issues.append(Issue(ann_file, line, got.kind, got.message))
        else:
            got[0].anns.append(got[1])
    return _finalize(list(images.values()), tuple(classes), issues, ann_file, skip_invalid=skip_invalid,
                     check_images=check_images, sources=(ann_file,))


# ---------------------------------------------------------------- YOLO


def _find_image(folder: Path, stem: str) -> Path | None:
    for ext in IMAGE_EXTS:
        for e in (ext, ext.upper()):
            p = folder / f"{stem}{e}"
            if p.is_file():
                return p
    return None


def _yolo_names(root: Path) -> tuple[str, ...] | None:
    """Class names from ``classes.txt`` (line k = class id k), or None when there is none."""
    names_file = root / "classes.txt"
    if not names_file.is_file():
        return None
    names = tuple(n.strip() for n in _read_text(names_file, "the class list").splitlines() if n.strip())
    if not names:
        raise DatasetError(f"{names_file}: lists no class names (expected one name per line, line k = class id k)")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise DatasetError(f"{names_file}: class names repeated: {repeated}")
    return names


def _yolo_line(parts: list[str], names: Sequence[str]) -> tuple[str, tuple[float, float, float, float]] | _Bad:
    """(class name, (cx, cy, w, h)) of one label line, or why it is refused."""
    if len(parts) != 5:
        extra = " (segmentation polygons are not read)" if len(parts) > 5 else ""
        return _Bad("bad_format", f"expected 5 fields 'class cx cy w h', got {len(parts)}{extra}")
    if not re.fullmatch(r"[+-]?\d{1,9}", parts[0]):
        return _Bad("bad_format", f"class id {parts[0][:20]!r} is not a whole number (expected 'class cx cy w h')")
    try:
        vals = [float(v) for v in parts[1:]]
    except ValueError:
        return _Bad("bad_format", f"cx cy w h must be numbers, got {' '.join(parts[1:])[:60]!r}")
    if not all(math.isfinite(v) for v in vals):
        return _Bad("non_finite", f"coordinates {vals} are not all finite")
    if max(abs(v) for v in vals) > 2.0:
        return _Bad("bad_format", f"coordinates {vals} are not fractions of the image size (YOLO uses 0-1; "
                    "pixel values need converting)")
    c = int(parts[0])
    if not 0 <= c < len(names):
        return _Bad("unknown_class", f"class id {c} is outside 0..{len(names) - 1} (the {len(names)} classes {list(names)})")
    return names[c], (vals[0], vals[1], vals[2], vals[3])


def _yolo_labels(raw: _RawImage, lbl: Path, names: Sequence[str], issues: list[Issue]) -> bool:
    """Parse one label file into ``raw``; False (and an issue) when the file is unreadable."""
    try:
        text = lbl.read_text(encoding="utf-8-sig")
    except (UnicodeDecodeError, OSError) as exc:
        issues.append(Issue(lbl, 0, "bad_format", f"label file unreadable ({type(exc).__name__}); its image "
                            f"{raw.path.name} is left out, since an empty label would mean 'no beetle'", "image", 0))
        return False
    for ln, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if not parts:
            continue
        got = _yolo_line(parts, names)
        if isinstance(got, _Bad):
            issues.append(Issue(lbl, ln, got.kind, got.message))
        else:
            raw.anns.append(_RawAnn(got[1], got[0], lbl, ln, normalized=True))
    return True


def read_yolo(root: str | Path, classes: Sequence[str] | None = None, *, skip_invalid: bool = False,
              check_images: bool = True) -> Dataset:
    """YOLO layout: ``root/images/*.jpg``, ``root/labels/*.txt`` (``cls cx cy w h``, normalised).

    Class ids index ``root/classes.txt`` when present (then matched to ``classes`` by
    name), else ``classes`` directly; ``classes`` defaults to the names in classes.txt, or
    ``CLASSES``. An image without a label file holds no beetle (the YOLO convention).
    """
    root = Path(root)
    img_dir, lbl_dir = root / "images", root / "labels"
    if not img_dir.is_dir():
        raise DatasetError(f"{root}: a YOLO dataset needs an images/ folder beside labels/, found none")
    file_names = _yolo_names(root)
    target = tuple(classes) if classes is not None else (file_names or CLASSES)
    names = file_names or target
    labels = sorted(lbl_dir.glob("*.txt")) if lbl_dir.is_dir() else []
    if lbl_dir.is_dir() and not labels:
        raise DatasetError(f"{lbl_dir}: holds no .txt label files (a split's labels/train/ folder is not read: "
                           "point --data at the split's own folder)")
    stems = sorted({p.stem for p in img_dir.iterdir() if p.suffix.lower() in IMAGE_EXTS} | {p.stem for p in labels})
    if not stems:
        raise DatasetError(f"{img_dir}: empty dataset: no image files ({', '.join(IMAGE_EXTS)}) and no labels")
    issues: list[Issue] = []
    raws: list[_RawImage] = []
    for stem in stems:
        img_path = _find_image(img_dir, stem)
        lbl = lbl_dir / f"{stem}.txt"
        raw = _RawImage(img_path or img_dir / f"{stem}.jpg", lbl if lbl.is_file() else img_dir, 0)
        if not lbl.is_file() or _yolo_labels(raw, lbl, names, issues):
            raws.append(raw)
    names_file = [root / "classes.txt"] if file_names is not None else []
    return _finalize(raws, target, issues, root, skip_invalid=skip_invalid, check_images=check_images,
                     sources=(*names_file, *labels))


# ---------------------------------------------------------------- Pascal VOC


def _object_lines(text: str) -> list[int]:
    """Line of each ``<object>`` directly under the root element (exact, from the XML parser)."""
    import xml.parsers.expat

    parser = xml.parsers.expat.ParserCreate()
    depth, lines = [0], []

    def start(name, attrs) -> None:
        depth[0] += 1
        if depth[0] == 2 and name == "object":
            lines.append(parser.CurrentLineNumber)

    def end(name) -> None:
        depth[0] -= 1

    parser.StartElementHandler, parser.EndElementHandler = start, end
    parser.Parse(text, True)
    return lines


def _voc_tree(xml: Path, issues: list[Issue]):
    """(root element, object lines) of a VOC file, or None (and an issue) when unusable."""
    import xml.etree.ElementTree as ET
    from xml.parsers.expat import error as xml_error

    try:
        text = xml.read_text(encoding="utf-8-sig")
    except (UnicodeDecodeError, OSError) as exc:
        issues.append(Issue(xml, 0, "bad_format", f"not readable as UTF-8 XML ({type(exc).__name__})", "image", 0))
        return None
    n_obj = len(re.findall(r"<object[\s>]", text))
    if re.search(r"<!(DOCTYPE|ENTITY)", text):
        issues.append(Issue(xml, 0, "bad_format", "DOCTYPE/ENTITY declarations are not accepted in annotation files",
                            "image", n_obj))
        return None
    try:
        tree = ET.fromstring(text)
        lines = _object_lines(text)
    except (ET.ParseError, ValueError, xml_error) as exc:
        line = exc.position[0] if isinstance(exc, ET.ParseError) else 0
        issues.append(Issue(xml, line, "bad_format", f"unreadable XML ({exc})", "image", n_obj))
        return None
    if tree.tag != "annotation":
        issues.append(Issue(xml, 1, "bad_format", f"root element is <{tree.tag[:30]}>, expected <annotation>",
                            "image", n_obj))
        return None
    return tree, lines


def _voc_size(tree) -> tuple[int | None, int | None] | str:
    size = tree.find("size")
    if size is None:
        return None, None
    out = []
    for tag in ("width", "height"):
        raw = (size.findtext(tag) or "").strip()
        try:
            v = float(raw) if raw else None
        except ValueError:
            v = math.nan
        if v is not None and _whole(v) is None:
            return f"<size><{tag}> must be a positive whole number of pixels, got {raw[:30]!r}"
        out.append(_whole(v) if v is not None else None)
    return out[0], out[1]


def _voc_object(obj) -> tuple[str, tuple[float, float, float, float]] | _Bad:
    """(name, box), or why the object is refused."""
    name = (obj.findtext("name") or "").strip()
    if not name:
        return _Bad("bad_format", "<object> without a <name>")
    bb = obj.find("bndbox")
    if bb is None:
        return _Bad("bad_format", f"<object> {name!r} without a <bndbox>")
    vals = []
    for tag in ("xmin", "ymin", "xmax", "ymax"):
        raw = (bb.findtext(tag) or "").strip()
        try:
            vals.append(float(raw))
        except ValueError:
            return _Bad("bad_format", f"<bndbox><{tag}> must be a number of pixels, got {raw[:30]!r}")
    return name, (vals[0], vals[1], vals[2], vals[3])


def _voc_file(xml: Path, img_dir: Path, issues: list[Issue]) -> _RawImage | None:
    parsed = _voc_tree(xml, issues)
    if parsed is None:
        return None
    tree, lines = parsed
    size = _voc_size(tree)
    if isinstance(size, str):
        issues.append(Issue(xml, 1, "bad_format", size, "image", len(tree.findall("object"))))
        return None
    fname = (tree.findtext("filename") or "").strip()
    path = img_dir / fname if fname else (_find_image(img_dir, xml.stem) or img_dir / f"{xml.stem}.jpg")
    raw = _RawImage(path, xml, 1, size[0], size[1])
    objs = tree.findall("object")
    for k, obj in enumerate(objs):
        ln = lines[k] if len(lines) == len(objs) else 0
        got = _voc_object(obj)
        if isinstance(got, _Bad):
            issues.append(Issue(xml, ln, got.kind, f"object {k + 1}: {got.message}"))
        else:
            raw.anns.append(_RawAnn(got[1], got[0], xml, ln, f"object {k + 1}"))
    return raw


def read_voc(root: str | Path, classes: Sequence[str] = CLASSES, *, skip_invalid: bool = False,
             check_images: bool = True) -> Dataset:
    """Pascal VOC: ``root/Annotations/*.xml``, images in ``root/JPEGImages`` (or beside the
    XML). Box corners are taken as given, in pixels; object names are matched to ``classes``."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"VOC dataset folder not found: {root}")
    ann_dir = root / "Annotations" if (root / "Annotations").is_dir() else root
    img_dir = root / "JPEGImages" if (root / "JPEGImages").is_dir() else ann_dir
    xmls = sorted(ann_dir.glob("*.xml"))
    if not xmls:
        raise DatasetError(f"{ann_dir}: empty dataset: no .xml annotation files")
    issues: list[Issue] = []
    raws = [r for r in (_voc_file(x, img_dir, issues) for x in xmls) if r is not None]
    return _finalize(raws, tuple(classes), issues, root, skip_invalid=skip_invalid, check_images=check_images,
                     sources=tuple(xmls))


# ---------------------------------------------------------------- all formats


def read_dataset(path: str | Path, fmt: str = "auto", classes: Sequence[str] = CLASSES, *, skip_invalid: bool = False,
                 check_images: bool = True) -> Dataset:
    """Read any of the three formats; ``auto`` picks by what the path holds."""
    p = Path(path)
    if not p.exists():
        raise DatasetError(f"dataset not found: {p}")
    if fmt == "auto":
        if p.is_file():
            if p.suffix.lower() != ".json":
                raise DatasetError(f"{p}: a dataset file must be a COCO .json; for YOLO or VOC give the folder")
            fmt = "coco"
        elif (p / "annotations.json").is_file():
            fmt, p = "coco", p / "annotations.json"
        elif (p / "labels").is_dir():
            fmt = "yolo"
        elif (p / "Annotations").is_dir() or any(p.glob("*.xml")):
            fmt = "voc"
        else:
            raise DatasetError(f"{path}: no annotations.json (COCO), labels/ (YOLO) or Annotations/ (VOC) found")
    kw = {"skip_invalid": skip_invalid, "check_images": check_images}
    if fmt == "coco":
        return read_coco(p, classes=classes, **kw)
    if fmt == "yolo":
        return read_yolo(p, classes=classes, **kw)
    if fmt == "voc":
        return read_voc(p, classes=classes, **kw)
    raise OptionError(f"unknown dataset format {fmt!r} (auto, coco, yolo, voc)")


def _class_of(cls: str | int, classes: tuple[str, ...]) -> int | None:
    if isinstance(cls, int):
        return cls if 0 <= cls < len(classes) else None
    key = cls.strip().lower().replace(" ", "_")
    norm = [c.lower().replace(" ", "_") for c in classes]
    return norm.index(key) if key in norm else None


def _actual_size(raw: _RawImage) -> tuple[int, int] | Issue:
    """The upright image size, or the image-level issue that rules it out."""
    from vinescout.detection.images import image_size

    n = len(raw.anns)
    try:
        return image_size(raw.path)
    except FileNotFoundError:
        return Issue(raw.file, raw.line, "missing_image", f"image not found: {raw.path}", "image", n)
    except ImageError as exc:
        kind = "image_too_large" if "limit" in str(exc) else "unreadable_image"
        return Issue(raw.file, raw.line, kind, str(exc), "image", n)


def _size_of(raw: _RawImage, *, check_images: bool) -> tuple[int, int] | Issue:
    w, h = raw.width, raw.height
    if not check_images and w is not None and h is not None:
        return w, h
    got = _actual_size(raw)
    if isinstance(got, Issue) or w is None or h is None or (w, h) == got:
        return got
    turned = " (the file's EXIF orientation turns it upright; annotate the upright image)" if (h, w) == got else ""
    return Issue(raw.file, raw.line, "size_mismatch", f"declared size {w}x{h} but {raw.path.name} is "
                 f"{got[0]}x{got[1]}{turned}", "image", len(raw.anns))


def _pixel_box(a: _RawAnn, w: int, h: int) -> tuple[float, float, float, float]:
    if not a.normalized:
        return a.box
    cx, cy, bw, bh = a.box
    return (cx - bw / 2) * w, (cy - bh / 2) * h, (cx + bw / 2) * w, (cy + bh / 2) * h


def _check_box(box: tuple[float, float, float, float], w: int, h: int, name: str) -> _Bad | None:
    """Why the box is unusable, or None."""
    x1, y1, x2, y2 = box
    shown = [round(v, 2) for v in box]
    if not all(math.isfinite(v) for v in box):
        return _Bad("non_finite", f"box {shown} has a NaN or infinite coordinate")
    if x2 < x1 or y2 < y1:
        return _Bad("negative_size", f"box {shown} has negative width or height (x2 < x1 or y2 < y1)")
    if x2 == x1 or y2 == y1:
        return _Bad("zero_area", f"box {shown} has zero width or height")
    t = BORDER_TOL_PX
    if x1 < -t or y1 < -t or x2 > w + t or y2 > h + t:
        return _Bad("out_of_image", f"box {shown} lies outside the {w}x{h} image {name}")
    return None


def _image_sample(raw: _RawImage, w: int, h: int, classes: tuple[str, ...], issues: list[Issue]) -> Sample:
    boxes, labels = [], []
    for a in raw.anns:
        prefix = f"{a.ref}: " if a.ref else ""
        label = _class_of(a.cls, classes)
        if label is None:
            issues.append(Issue(a.file, a.line, "unknown_class", f"{prefix}{a.cls!r} is not one of {list(classes)}"))
            continue
        box = _pixel_box(a, w, h)
        bad = _check_box(box, w, h, raw.path.name)
        if bad is not None:
            issues.append(Issue(a.file, a.line, bad.kind, prefix + bad.message))
            continue
        x1, y1, x2, y2 = box
        boxes.append([max(0.0, x1), max(0.0, y1), min(float(w), x2), min(float(h), y2)])
        labels.append(label)
    return Sample(raw.path, int(w), int(h), np.asarray(boxes, np.float32).reshape(-1, 4), np.asarray(labels, np.int64))


_SCOPE_RANK = {"entry": 0, "image": 1, "annotation": 2}


def _fix_order(issue: Issue) -> tuple[int, str, int]:
    """Causes before consequences (a bad category or missing image before its annotations), then file order."""
    return _SCOPE_RANK[issue.scope], str(issue.file), issue.line


def _finalize(raws: list[_RawImage], classes: tuple[str, ...], issues: list[Issue], source: Path, *,
              skip_invalid: bool, check_images: bool, sources: tuple[Path, ...]) -> Dataset:
    samples: list[Sample] = []
    for raw in raws:
        size = _size_of(raw, check_images=check_images)
        if isinstance(size, Issue):
            issues.append(size)
        else:
            samples.append(_image_sample(raw, size[0], size[1], classes, issues))
    issues.sort(key=_fix_order)
    if issues and not skip_invalid:
        raise _refusal(source, issues)
    if not samples:
        reason = f"every image was refused: {summarize(issues)}" if issues else "no images"
        raise DatasetError(f"{source}: empty dataset: {reason}", issues)
    if issues:
        _warn_skipped(source, issues)
    return Dataset(samples, issues, classes, tuple(sources))


SPLITS = ("all", "train", "test")
"""Names :func:`select_split` accepts: everything, or one side of the 80/20 :func:`split`."""


def select_split(samples: Sequence[Sample], name: str, seed: int = 0, train_frac: float = 0.8) -> list[Sample]:
    """The samples of one named split; an unknown name is an error, never a silent default."""
    if name not in SPLITS:
        raise OptionError(f"split must be one of {', '.join(SPLITS)}, got {name!r}")
    if name == "all":
        return list(samples)
    train, test = split(samples, train_frac, seed)
    return train if name == "train" else test


def split(samples: Sequence[Sample], train_frac: float = 0.8, seed: int = 0) -> tuple[list[Sample], list[Sample]]:
    """Deterministic train/test split by a hash of each image's file name (order-free and
    stable when images are added)."""
    if isinstance(train_frac, bool) or not isinstance(train_frac, (int, float)) or not 0 <= train_frac <= 1:
        raise OptionError(f"train_frac must be a number from 0 to 1, got {train_frac!r}")
    train, test = [], []
    for s in samples:
        h = hashlib.sha1(f"{seed}:{s.image.name}".encode()).digest()
        (train if int.from_bytes(h[:8], "big") / 2**64 < train_frac else test).append(s)
    return train, test


def provenance_input(path: str | Path, ds: Dataset) -> dict:
    """The provenance record of the data set ``ds`` read from ``path``: what
    :func:`vinescout.provenance.input_file` records for the path (a COCO file's hash, a
    folder's listing of names and sizes) plus the content that was read: ``annotations``
    (the annotation files) and ``images`` (the samples' images), each as a file count,
    bytes and the SHA-256 of one line ``name<TAB>bytes<TAB>sha256`` per file, in name
    order, names relative to the data set's folder (so a moved copy has the same digest)."""
    from vinescout.provenance import input_file

    p = Path(path)
    root = p if p.is_dir() else p.parent
    return {**input_file(p), "annotations": _content_digest(ds.sources, root),
            "images": _content_digest((s.image for s in ds.samples), root)}


def _content_digest(files: Iterable[Path], root: Path) -> dict:
    import os

    from vinescout.provenance import file_sha256

    lines, total = [], 0
    for f in {Path(f) for f in files}:
        size = f.stat().st_size
        total += size
        lines.append(f"{Path(os.path.relpath(f, root)).as_posix()}\t{size}\t{file_sha256(f)}")
    lines.sort()
    return {"files": len(lines), "bytes": total, "sha256": hashlib.sha256("\n".join(lines).encode("utf-8")).hexdigest()}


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
