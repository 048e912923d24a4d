"""Parametric vineyard generator and the paper's environment presets.

``generate_vineyard`` lays a rectangular block out (the presets); ``vineyard_in_field``
fills any field polygon (concave, with holes) with rows, as real blocks are.
``generate_blocks`` lays a large field out as blocks separated by service alleys (a
drone under the canopy changes aisle only where rows are interrupted); ``find_blocks``
recovers the blocks of any world from its rows, and ``block_world`` cuts one block out.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any, Sequence

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, MultiPolygon, Polygon, box

from vinescout.world.model import MAX_COORDINATE, Circle, Field, VineRow, World, WorldError, check_field

MAX_OBJECTS = 200_000
"""Most rows plus posts one generated vineyard may hold (the 200 x 200 m preset has some
3000); refused before generating. Raise ``vinescout.world.vineyard.MAX_OBJECTS`` for more."""

MIN_ROW_LENGTH = 1.0
"""Metres: a row piece shorter than this (a corner of a field cut by its outline) is not planted."""


@dataclass(frozen=True)
class VineyardSpec:
    """Geometry of a block of straight, parallel vine rows.

    Rows run along ``orientation`` (radians, CCW from +x) and are centred across the
    block; ``headland`` is the free strip at both row ends where vehicles turn.
    """

    width: float = 40.0
    height: float = 40.0
    row_spacing: float = 2.8
    canopy_width: float = 0.6
    canopy_height: float = 1.8
    headland: float = 2.0
    post_spacing: float = 5.0
    post_radius: float = 0.05
    orientation: float = 0.0
    name: str = "vineyard"

    def __post_init__(self) -> None:
        problems = [f"invalid {k}: must be a finite number, got {getattr(self, k)!r}"
                    for k in _NUMBERS if not _finite(getattr(self, k))]
        if not problems:
            w, cw = self.width, self.canopy_width
            checks = {
                "width": (0 < w <= MAX_COORDINATE, f"must be in (0, {MAX_COORDINATE:g}] m"),
                "height": (0 < self.height <= MAX_COORDINATE, f"must be in (0, {MAX_COORDINATE:g}] m"),
                "row_spacing": (self.row_spacing > cw or not cw > 0,
                                f"must exceed canopy_width = {cw:g} m (an aisle between the rows)"),
                "canopy_width": (cw > 0, "must be > 0 m"),
                "canopy_height": (self.canopy_height > 0, "must be > 0 m"),
                "headland": (0 <= self.headland < w / 2,
                             f"must be >= 0 and less than width/2 = {w / 2:g} m (a headland at each row end; "
                             "the rows between them need a length)"),
                "post_spacing": (self.post_spacing > 0, "must be > 0 m"),
                "post_radius": (self.post_radius >= 0, "must be >= 0 m"),
            }
            problems = [f"invalid {k} = {getattr(self, k):g}: {rule}" for k, (ok, rule) in checks.items() if not ok]
        if problems:
            raise WorldError(f"VineyardSpec {self.name!r}: {'; '.join(problems)}")


_NUMBERS = ("width", "height", "row_spacing", "canopy_width", "canopy_height", "headland", "post_spacing",
            "post_radius", "orientation")


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and math.isfinite(v)


PRESETS: dict[str, VineyardSpec] = {
    "env1": VineyardSpec(width=10.0, height=10.0, headland=1.5, name="env1"),
    "env2": VineyardSpec(width=20.0, height=20.0, headland=2.0, name="env2"),
    "env3": VineyardSpec(width=40.0, height=40.0, headland=2.0, name="env3"),
    "field": VineyardSpec(width=200.0, height=200.0, headland=4.0, name="field"),
}
"""The paper's Env 1/2/3 (10, 20, 40 m squares) and its 200x200 m vineyard."""


def preset(name: str) -> VineyardSpec:
    try:
        return PRESETS[name.lower()]
    except (KeyError, AttributeError):
        if isinstance(name, str) and name.lower() in BLOCK_PRESETS:  # listed beside them by `vinescout presets`
            raise WorldError(f"preset {name!r} is a layout of several vineyard blocks (the mission's field, "
                             f"flown area by area by `vinescout mission`), not one vineyard; choose one of "
                             f"{sorted(PRESETS)}") from None
        raise WorldError(f"unknown preset {name!r}; choose one of {sorted(PRESETS)}") from None


def row_offsets(spec: VineyardSpec) -> np.ndarray:
    """Across-row coordinates of the row centrelines, centred in the block."""
    return _offsets(spec.height, spec.row_spacing, f"block height {spec.height} m")


def _offsets(extent: float, spacing: float, what: str) -> np.ndarray:
    n = int(math.floor(extent / spacing + 1e-9))
    if n < 1:
        raise WorldError(f"{what} holds no row at spacing {spacing} m")
    if n > MAX_OBJECTS:
        raise WorldError(f"{what} at spacing {spacing} m makes {n:,} rows, more than MAX_OBJECTS ({MAX_OBJECTS:,}); "
                         "split the field into blocks, or raise vinescout.world.vineyard.MAX_OBJECTS")
    first = (extent - (n - 1) * spacing) / 2.0
    return first + spacing * np.arange(n)


def _check_object_count(n_rows: int, row_length: float, spec: VineyardSpec) -> None:
    """Refuse a layout of more than ``MAX_OBJECTS`` rows and posts before building it."""
    n = n_rows * (2 + row_length / spec.post_spacing)
    if n > MAX_OBJECTS:
        raise WorldError(
            f"VineyardSpec {spec.name!r}: {n_rows} rows with posts every {spec.post_spacing:g} m make about "
            f"{n:.3g} objects, more than MAX_OBJECTS ({MAX_OBJECTS:,}); split the field into blocks, widen "
            "post_spacing, or raise vinescout.world.vineyard.MAX_OBJECTS"
        )


def _posts_along(start: tuple[float, float], end: tuple[float, float], spec: VineyardSpec) -> list[Circle]:
    """Posts at both ends of a row and at most ``post_spacing`` apart between them."""
    n_posts = max(1, int(math.ceil(math.dist(start, end) / spec.post_spacing - 1e-9)))
    t = np.linspace(0.0, 1.0, n_posts + 1)
    xs = start[0] + t * (end[0] - start[0])
    ys = start[1] + t * (end[1] - start[1])
    return [Circle(float(x), float(y), spec.post_radius, spec.canopy_height) for x, y in zip(xs, ys)]


def generate_vineyard(spec: VineyardSpec | str = "env3") -> World:
    """Build the ``World`` of a vineyard block (rows and posts, no barrels or hotspots).

    The block is laid out with rows along +x in [0, width] x [0, height] and then
    rotated by ``orientation`` about its centre; bounds are the rotated block's box.
    """
    if isinstance(spec, str):
        spec = preset(spec)
    if not isinstance(spec, VineyardSpec):
        raise WorldError(f"generate_vineyard takes a VineyardSpec or a preset name, got {type(spec).__name__}")
    offsets = row_offsets(spec)
    _check_object_count(len(offsets), spec.width, spec)
    cx, cy = spec.width / 2.0, spec.height / 2.0
    c, s = math.cos(spec.orientation), math.sin(spec.orientation)

    def rot(x: float, y: float) -> tuple[float, float]:
        dx, dy = x - cx, y - cy
        return (float(cx + c * dx - s * dy), float(cy + s * dx + c * dy))

    x0, x1 = spec.headland, spec.width - spec.headland
    rows: list[VineRow] = []
    posts: list[Circle] = []
    n_posts = max(1, int(math.ceil((x1 - x0) / spec.post_spacing - 1e-9)))
    post_x = np.linspace(x0, x1, n_posts + 1)
    for y in offsets:
        rows.append(VineRow(rot(x0, y), rot(x1, y), spec.canopy_width, spec.canopy_height))
        for px in post_x:
            posts.append(Circle(*rot(float(px), float(y)), spec.post_radius, spec.canopy_height))
    if spec.orientation == 0.0:
        bounds = (0.0, 0.0, spec.width, spec.height)
    else:
        corners = np.array([rot(0, 0), rot(spec.width, 0), rot(spec.width, spec.height), rot(0, spec.height)])
        bounds = (*corners.min(axis=0).tolist(), *corners.max(axis=0).tolist())
    return World(
        bounds=tuple(float(b) for b in bounds),
        rows=tuple(rows),
        posts=tuple(posts),
        row_spacing=spec.row_spacing,
        name=spec.name,
        meta={"spec": asdict(spec)},
    )


def vineyard_in_field(field: Field, spec: VineyardSpec | str = VineyardSpec(), *, name: str | None = None) -> World:
    """Fill a field polygon (concave, with holes, in parts) with straight parallel rows.

    Uses ``spec``'s row spacing, canopy, posts and orientation (its width and height are
    the block's, ignored here). Rows keep ``headland`` metres of free ground between
    their canopy and the outline (or a hole) on every side, are centred across the
    field, and a row that the outline or a hole cuts becomes several rows; pieces
    shorter than ``MIN_ROW_LENGTH`` are not planted. Raises ``WorldError`` when the field
    holds no row.
    """
    if isinstance(spec, str):
        spec = preset(spec)
    field = check_field(field)
    label = name or spec.name
    theta = spec.orientation
    flat = affinity.rotate(field, -theta, origin=(0.0, 0.0), use_radians=True)  # rows along +x
    inner = flat.buffer(-(spec.headland + spec.canopy_width / 2.0))
    if inner.is_empty:
        raise WorldError(f"field {label!r} holds no row: nothing of it lies {spec.headland + spec.canopy_width / 2:g} m "
                         "(headland plus half a canopy) inside its outline")
    xmin, ymin, xmax, ymax = inner.bounds
    offsets = ymin + _offsets(ymax - ymin, spec.row_spacing, f"field {label!r}")
    _check_object_count(len(offsets), xmax - xmin, spec)
    c, s = math.cos(theta), math.sin(theta)

    def back(x: float, y: float) -> tuple[float, float]:
        return (float(c * x - s * y), float(s * x + c * y)) if theta else (float(x), float(y))

    rows: list[VineRow] = []
    posts: list[Circle] = []
    for y in offsets:
        for a, b in _pieces(inner, xmin - 1.0, xmax + 1.0, float(y)):
            start, end = back(a, y), back(b, y)
            rows.append(VineRow(start, end, spec.canopy_width, spec.canopy_height))
            posts += _posts_along(start, end, spec)
    if not rows:
        raise WorldError(f"field {label!r} holds no row of at least {MIN_ROW_LENGTH:g} m")
    return World(
        bounds=tuple(float(v) for v in field.bounds),  # type: ignore[arg-type]
        rows=tuple(rows),
        posts=tuple(posts),
        row_spacing=spec.row_spacing,
        name=label,
        meta={"spec": asdict(replace(spec, name=label))},
        boundary=field,
    )


def _pieces(region: shapely.Geometry, x0: float, x1: float, y: float) -> list[tuple[float, float]]:
    """The x-intervals of the line at ``y`` inside ``region``, left to right, long enough to plant."""
    cut = region.intersection(LineString([(x0, y), (x1, y)]))
    spans = []
    for g in shapely.get_parts(cut):
        if isinstance(g, LineString) and g.length >= MIN_ROW_LENGTH:
            xs = np.asarray(g.coords)[:, 0]
            spans.append((float(xs.min()), float(xs.max())))
    return sorted(spans)


# --- fields of several blocks ----------------------------------------------------------


@dataclass(frozen=True)
class BlockLayout:
    """A field of ``blocks_x`` x ``blocks_y`` identical blocks of rows separated by service alleys.

    A drone flying under the canopy changes aisle only where rows are interrupted, so a
    large vineyard is laid out as real ones are: blocks with their own headlands
    (``block.headland``) and ``alley`` metres of free ground between neighbouring blocks,
    in both directions. Block (i, j) (i east, j north) occupies
    [i (w + alley), i (w + alley) + w] x [j (h + alley), j (h + alley) + h], with w, h the
    block's width and height; its rows are the ones ``generate_vineyard(block)`` lays,
    translated. Only unrotated blocks (``block.orientation == 0``) are supported.
    """

    blocks_x: int = 5
    blocks_y: int = 5
    block: VineyardSpec = VineyardSpec(width=38.0, height=38.0, headland=2.0, name="block")
    alley: float = 2.5
    name: str = "blocks"

    def __post_init__(self) -> None:
        problems = []
        for k in ("blocks_x", "blocks_y"):
            v = getattr(self, k)
            if isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1:
                object.__setattr__(self, k, int(v))
            else:
                problems.append(f"{k} must be an integer >= 1, got {v!r}")
        if not (_finite(self.alley) and self.alley >= 0):
            problems.append(f"alley must be a finite number of metres >= 0, got {self.alley!r}")
        if not isinstance(self.block, VineyardSpec):
            problems.append(f"block must be a VineyardSpec, got {type(self.block).__name__}")
        elif self.block.orientation != 0:
            problems.append(f"block.orientation must be 0 (rows along +x; rotated blocks are not supported), "
                            f"got {self.block.orientation!r}")
        if not (isinstance(self.name, str) and self.name.strip()):
            problems.append(f"name must be a non-empty string, got {self.name!r}")
        if problems:
            raise WorldError("BlockLayout: " + "; ".join(problems))
        width, height = self.size
        if max(width, height) > MAX_COORDINATE:
            raise WorldError(f"BlockLayout {self.name!r}: the field is {width:g} x {height:g} m, beyond "
                             f"MAX_COORDINATE ({MAX_COORDINATE:g} m)")
        _check_layout_objects(self)

    def origin(self, i: int, j: int) -> tuple[float, float]:
        """South-west corner of block (i, j)."""
        return (i * (self.block.width + self.alley), j * (self.block.height + self.alley))

    @property
    def size(self) -> tuple[float, float]:
        """Width and height of the whole field (the last block's far edge)."""
        x, y = self.origin(self.blocks_x - 1, self.blocks_y - 1)
        return (x + self.block.width, y + self.block.height)

    def block_rects(self) -> list[list[float]]:
        """[xmin, ymin, xmax, ymax] of every block, south row of blocks first, west to east."""
        out = []
        for j in range(self.blocks_y):
            for i in range(self.blocks_x):
                x, y = self.origin(i, j)
                out.append([float(x), float(y), float(x + self.block.width), float(y + self.block.height)])
        return out


def _check_layout_objects(layout: BlockLayout) -> None:
    """Refuse a layout of more than ``MAX_OBJECTS`` rows and posts before building it."""
    spec = layout.block
    n_rows = len(row_offsets(spec))
    per_block = n_rows * (2 + (spec.width - 2 * spec.headland) / spec.post_spacing)
    n = layout.blocks_x * layout.blocks_y * per_block
    if n > MAX_OBJECTS:
        raise WorldError(
            f"BlockLayout {layout.name!r}: {layout.blocks_x} x {layout.blocks_y} blocks of {n_rows} rows with posts "
            f"every {spec.post_spacing:g} m make about {n:.3g} objects, more than MAX_OBJECTS ({MAX_OBJECTS:,}); "
            "use fewer blocks, widen post_spacing, or raise vinescout.world.vineyard.MAX_OBJECTS"
        )


BLOCK_PRESETS: dict[str, BlockLayout] = {"blocks": BlockLayout()}
"""The paper's 200 x 200 m vineyard as 5 x 5 blocks of 38 m with 2.5 m alleys (one UAV per block)."""


def block_preset(name: str) -> BlockLayout:
    try:
        return BLOCK_PRESETS[name.lower()]
    except (KeyError, AttributeError):
        raise WorldError(f"unknown block layout {name!r}; choose one of {sorted(BLOCK_PRESETS)}") from None


def generate_blocks(layout: BlockLayout | str = "blocks") -> World:
    """Build the ``World`` of a field of blocks (rows and posts, no barrels or hotspots).

    Rows and posts come block by block (south row of blocks first, west to east), each
    block's as ``generate_vineyard(layout.block)`` orders them. The field is the whole
    box, alleys included; ``meta["blocks"]`` holds each block's rectangle in that order.
    """
    if isinstance(layout, str):
        layout = block_preset(layout)
    elif not isinstance(layout, BlockLayout):
        raise WorldError(f"layout must be a BlockLayout or a preset name, got {type(layout).__name__}")
    _check_layout_objects(layout)
    base = generate_vineyard(layout.block)
    rows: list[VineRow] = []
    posts: list[Circle] = []
    for j in range(layout.blocks_y):
        for i in range(layout.blocks_x):
            ox, oy = layout.origin(i, j)
            rows += [VineRow((float(r.start[0] + ox), float(r.start[1] + oy)), (float(r.end[0] + ox),
                             float(r.end[1] + oy)), r.canopy_width, r.height) for r in base.rows]
            posts += [Circle(float(p.x + ox), float(p.y + oy), p.radius, p.height) for p in base.posts]
    width, height = layout.size
    return World(
        bounds=(0.0, 0.0, float(width), float(height)),
        rows=tuple(rows),
        posts=tuple(posts),
        row_spacing=layout.block.row_spacing,
        name=layout.name,
        meta={"layout": asdict(layout), "blocks": layout.block_rects()},
    )


def field_names() -> list[str]:
    """Every built-in field: the single-block presets and the block layouts."""
    return [*PRESETS, *BLOCK_PRESETS]


def named_field(name: str) -> World:
    """The built-in field ``name``: a preset block (``PRESETS``) or a layout of blocks
    (``BLOCK_PRESETS``)."""
    key = name.lower() if isinstance(name, str) else name
    if key in BLOCK_PRESETS:
        return generate_blocks(key)
    if key in PRESETS:
        return generate_vineyard(key)
    raise WorldError(f"unknown preset {name!r}; choose one of {', '.join(field_names())}")


BLOCK_GAP_SPACINGS = 1.5
"""Rows more than this many ``World.row_spacing`` apart across belong to different blocks."""
PARALLEL_DEG = 2.0
"""Rows whose directions differ by more than this (degrees) belong to different blocks."""


@dataclass(frozen=True, eq=False)
class _Rows:
    """The rows' centrelines as arrays: start, end, canopy width."""

    start: np.ndarray
    end: np.ndarray
    width: np.ndarray

    @staticmethod
    def of(world: World) -> "_Rows":
        return _Rows(np.array([r.start for r in world.rows], dtype=float).reshape(-1, 2),
                     np.array([r.end for r in world.rows], dtype=float).reshape(-1, 2),
                     np.array([r.canopy_width for r in world.rows], dtype=float))

    def frame_boxes(self, u: np.ndarray, n: np.ndarray) -> np.ndarray:
        """(R, 4) extent of each canopy footprint in the frame (u, n): s_lo, s_hi, o_lo, o_hi."""
        d = self.end - self.start
        length = np.linalg.norm(d, axis=1)
        nr = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(length, 1e-300)[:, None] * (self.width / 2)[:, None]
        corners = np.stack([self.start + nr, self.start - nr, self.end + nr, self.end - nr], axis=1)  # (R, 4, 2)
        s, o = corners @ u, corners @ n
        return np.column_stack([s.min(axis=1), s.max(axis=1), o.min(axis=1), o.max(axis=1)])


def _canonical(d: np.ndarray) -> np.ndarray:
    """Unit direction pointing east (north for rows running exactly north-south)."""
    d = d / np.linalg.norm(d)
    if d[0] < -1e-9 or (abs(d[0]) <= 1e-9 and d[1] < 0):
        d = -d
    return d


def _frame(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u = _canonical(d)
    return u, np.array([-u[1], u[0]])


def find_blocks(world: World, *, gap: float | None = None) -> list[tuple[int, ...]]:
    """Group ``world.rows`` (indices) into blocks from their geometry alone.

    Rows are in one block when they are parallel (within ``PARALLEL_DEG``) and chained
    by neighbours across that overlap along the row direction and whose centrelines are
    at most ``gap`` apart (default ``BLOCK_GAP_SPACINGS`` row spacings); collinear rows
    separated along the row (by an alley) are in different blocks. Blocks come south to
    north, then west to east (a block joins a band of blocks when its centroid lies in
    the y-extent of the band's first one), each as its row indices ordered across (by
    offset along the rows' direction turned 90 degrees counter-clockwise, the direction
    pointing east). A field with no rows has no blocks.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if gap is None:
        gap = BLOCK_GAP_SPACINGS * world.row_spacing
    elif not (_finite(gap) and gap > 0):
        raise WorldError(f"gap must be a finite number of metres > 0, got {gap!r}")
    if not world.rows:
        return []
    rows = _Rows.of(world)
    d = rows.end - rows.start
    length = np.linalg.norm(d, axis=1)
    zero = np.flatnonzero(length <= 0)
    if len(zero):
        raise WorldError(f"field {world.name!r}: rows[{int(zero[0])}] has zero length, so it has no direction")
    angle = np.arctan2(d[:, 1], d[:, 0]) % math.pi
    free = np.ones(len(d), bool)
    blocks: list[tuple[int, ...]] = []
    for seed in range(len(d)):
        if not free[seed]:
            continue
        diff = np.abs((angle - angle[seed] + math.pi / 2) % math.pi - math.pi / 2)
        members = np.flatnonzero(free & (diff <= math.radians(PARALLEL_DEG) + 1e-12))
        free[members] = False
        u, n = _frame(d[seed])
        off = (rows.start[members] @ n + rows.end[members] @ n) / 2.0
        a, b = rows.start[members] @ u, rows.end[members] @ u
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        order = np.argsort(off, kind="stable")
        o, lo, hi = off[order], lo[order], hi[order]
        pi, pj = [], []
        for k in range(1, len(o)):  # o is sorted: once no pair k apart is close, none farther is
            close = o[k:] - o[:-k] <= gap + 1e-9
            if not close.any():
                break
            overlap = np.minimum(hi[k:], hi[:-k]) - np.maximum(lo[k:], lo[:-k]) > 1e-9
            sel = np.flatnonzero(close & overlap)
            pi.append(sel)
            pj.append(sel + k)
        i = np.concatenate(pi) if pi else np.zeros(0, np.int64)
        j = np.concatenate(pj) if pj else np.zeros(0, np.int64)
        adj = coo_matrix((np.ones(len(i)), (i, j)), shape=(len(o), len(o)))
        n_blocks, label = connected_components(adj, directed=False)
        by_label = np.argsort(label, kind="stable")  # within a label ascending: ordered across
        for pos in np.split(by_label, np.cumsum(np.bincount(label, minlength=n_blocks))[:-1]):
            blocks.append(tuple(int(v) for v in members[order[pos]]))
    return _order_blocks(rows, blocks)


def _order_blocks(rows: _Rows, blocks: list[tuple[int, ...]]) -> list[tuple[int, ...]]:
    """Sort blocks into bands south to north, each west to east, by centroid."""
    mid = (rows.start + rows.end) / 2.0
    cen = np.array([mid[list(b)].mean(axis=0) for b in blocks])
    box = rows.frame_boxes(np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    ytop = np.array([box[list(b), 3].max() for b in blocks])
    bands: list[list[int]] = []
    for k in np.lexsort((cen[:, 0], cen[:, 1])):
        if bands and cen[k, 1] <= ytop[bands[-1][0]] + 1e-9:
            bands[-1].append(int(k))
        else:
            bands.append([int(k)])
    flat: list[int] = []
    for band in bands:
        band.sort(key=lambda k: (cen[k, 0], cen[k, 1]))
        flat += band
    return [blocks[k] for k in flat]


def _check_row_indices(world: World, rows: Sequence[int]) -> list[int]:
    try:
        idx = [int(r) for r in rows]
    except (TypeError, ValueError):
        raise WorldError(f"rows must be a sequence of row indices, got {rows!r}") from None
    if not idx:
        raise WorldError("rows must name at least one row of the block")
    bad = [r for r in idx if not 0 <= r < len(world.rows)]
    if bad:
        raise WorldError(f"rows: index {bad[0]} is not a row of field {world.name!r} ({len(world.rows)} rows)")
    if len(set(idx)) != len(idx):
        raise WorldError(f"rows: index {next(r for r in idx if idx.count(r) > 1)} is named twice")
    return sorted(idx)


def block_rect(world: World, rows: Sequence[int], *, margin: float | None = None) -> Polygon:
    """The rectangle of the block made of ``rows``: what one drone flies, and where the
    block's headlands are measured.

    ``margin`` given: the rows' canopy extent (in the frame of the first row's direction)
    grown by ``margin`` on every side. Default: the extent grown on each side by half the
    free gap to the nearest other row beyond that side (half an alley), or up to the
    field's box where no row lies beyond; all the rows of the world: its bounding box.
    In a world from ``generate_blocks`` the rectangle is the block's in ``meta["blocks"]``
    (the one holding the rows) when the rows are all of that block, and that rectangle
    cut as above for part of a block (bands of rows split it halfway between them).
    """
    idx = _check_row_indices(world, rows)
    if margin is not None and not (_finite(margin) and margin >= 0):
        raise WorldError(f"margin must be a finite number of metres >= 0, got {margin!r}")
    all_rows = _Rows.of(world)
    d = all_rows.end[idx[0]] - all_rows.start[idx[0]]
    if not np.linalg.norm(d) > 0:
        raise WorldError(f"field {world.name!r}: rows[{idx[0]}] has zero length, so it has no direction")
    u, n = _frame(d)
    meta = _meta_rect(world, all_rows, idx) if margin is None else None
    if meta is not None and (meta[1] or not (u[0] == 1.0 and u[1] == 0.0)):
        return box(*meta[0])
    if margin is None and meta is None and len(idx) == len(world.rows):
        return box(*world.bounds)
    fb = all_rows.frame_boxes(u, n)
    mine = np.zeros(len(world.rows), bool)
    mine[idx] = True
    s_lo, s_hi = fb[mine, 0].min(), fb[mine, 1].max()
    o_lo, o_hi = fb[mine, 2].min(), fb[mine, 3].max()
    if margin is not None:
        m = [float(margin)] * 4
    else:
        other = fb[~mine]
        lo_b, hi_b = np.array(world.bounds[:2]), np.array(world.bounds[2:])
        across = np.minimum(other[:, 3], o_hi) - np.maximum(other[:, 2], o_lo) > 1e-9
        along = np.minimum(other[:, 1], s_hi) - np.maximum(other[:, 0], s_lo) > 1e-9
        sides = [  # (neighbours' gap beyond this side, the side's two corners, outward direction)
            (s_lo - other[across & (other[:, 1] <= s_lo + 1e-9), 1], [(s_lo, o_lo), (s_lo, o_hi)], -u),
            (other[across & (other[:, 0] >= s_hi - 1e-9), 0] - s_hi, [(s_hi, o_lo), (s_hi, o_hi)], u),
            (o_lo - other[along & (other[:, 3] <= o_lo + 1e-9), 3], [(s_lo, o_lo), (s_hi, o_lo)], -n),
            (other[along & (other[:, 2] >= o_hi - 1e-9), 2] - o_hi, [(s_lo, o_hi), (s_hi, o_hi)], n),
        ]
        m = []
        for gaps, corners, out in sides:
            room = min(room_in_box(s * u + o * n, out, lo_b, hi_b) for s, o in corners)
            m.append(min(room, float(gaps.min()) / 2.0) if len(gaps) else room)
    s0, s1, o0, o1 = s_lo - m[0], s_hi + m[1], o_lo - m[2], o_hi + m[3]
    if meta is not None:  # part of a generated block, rows along +x: stay in the block
        r = meta[0]
        s0, o0, s1, o1 = max(s0, r[0]), max(o0, r[1]), min(s1, r[2]), min(o1, r[3])
    corners = [s0 * u + o0 * n, s1 * u + o0 * n, s1 * u + o1 * n, s0 * u + o1 * n]
    return Polygon([tuple(float(v) for v in c) for c in corners])


def room_in_box(p: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """How far ``p`` can move along unit ``d`` and stay in the box [lo, hi]."""
    t = math.inf
    for k in range(2):
        if d[k] > 1e-12:
            t = min(t, (hi[k] - p[k]) / d[k])
        elif d[k] < -1e-12:
            t = min(t, (lo[k] - p[k]) / d[k])
    return max(t, 0.0)


def _meta_rect(world: World, rows: _Rows, idx: list[int]) -> tuple[list[float], bool] | None:
    """The one rectangle of ``meta["blocks"]`` (``generate_blocks``) holding all of ``idx``'s
    canopies, and whether ``idx`` are all the rows it holds."""
    rects = world.meta.get("blocks") if isinstance(world.meta, dict) else None
    if not isinstance(rects, (list, tuple)):
        return None
    fb = rows.frame_boxes(np.array([1.0, 0.0]), np.array([0.0, 1.0]))
    eps = 1e-9 * max(1.0, *(abs(v) for v in world.bounds))

    def within(r: list[float], k: np.ndarray) -> np.ndarray:
        return (r[0] - eps <= fb[k, 0]) & (fb[k, 1] <= r[2] + eps) & (r[1] - eps <= fb[k, 2]) & (fb[k, 3] <= r[3] + eps)

    hits = []
    for r in rects:
        if not (isinstance(r, (list, tuple)) and len(r) == 4 and all(_finite(v) for v in r)):
            return None
        if within(r, np.asarray(idx)).all():
            hits.append([float(v) for v in r])
    if len(hits) != 1:
        return None
    return hits[0], int(within(hits[0], np.arange(len(fb))).sum()) == len(idx)


def block_world(world: World, rows: Sequence[int], *, margin: float | None = None, name: str | None = None) -> World:
    """The sub-world of one block: what one drone flies.

    It holds ``rows`` (in the world's order) and the posts, barrels and hotspots whose
    centres lie in the block's rectangle (``block_rect``; on its edge counts as in); its
    field is ``world.boundary`` cut to that rectangle. Barrels in a service alley lie
    outside every block's rectangle and so in no block world. ``name`` defaults to the
    world's name and the block's number in ``find_blocks`` order.
    """
    idx = _check_row_indices(world, rows)
    rect = block_rect(world, idx, margin=margin)
    if world.is_box and rect.equals(rect.envelope):
        xmin, ymin, xmax, ymax = rect.bounds
        b = world.bounds
        bounds = (max(xmin, b[0]), max(ymin, b[1]), min(xmax, b[2]), min(ymax, b[3]))
        boundary = None
        if not (bounds[2] > bounds[0] and bounds[3] > bounds[1]):
            raise WorldError(f"block of rows {idx[:3]}... lies outside field {world.name!r}")
    else:
        cut = world.boundary.intersection(rect)
        polys = [g for g in shapely.get_parts(cut) if isinstance(g, Polygon) and g.area > 0]
        if not polys:
            raise WorldError(f"block of rows {idx[:3]}... has no area inside field {world.name!r}")
        boundary = polys[0] if len(polys) == 1 else MultiPolygon(polys)
        bounds = tuple(float(v) for v in boundary.bounds)

    def inside(items: tuple) -> tuple:
        if not items:
            return ()
        xs = np.array([c.x for c in items], dtype=float)
        ys = np.array([c.y for c in items], dtype=float)
        return tuple(c for c, ok in zip(items, shapely.intersects_xy(rect, xs, ys)) if ok)

    if name is None:
        found = [set(b) for b in find_blocks(world)]
        k = found.index(set(idx)) if set(idx) in found else None
        name = f"{world.name}-block{k}" if k is not None else f"{world.name}-block"
    meta: dict[str, Any] = {"parent": world.name, "rows": idx, "rect": [float(v) for v in rect.bounds]}
    if isinstance(world.meta, dict):
        if "layout" in world.meta and isinstance(world.meta["layout"], dict):
            meta["spec"] = world.meta["layout"].get("block")
        if "geo" in world.meta:
            meta["geo"] = world.meta["geo"]
    return World(
        bounds=tuple(float(v) for v in bounds),  # type: ignore[arg-type]
        rows=tuple(world.rows[i] for i in idx),
        posts=inside(world.posts),
        barrels=inside(world.barrels),
        hotspots=inside(world.hotspots),
        row_spacing=world.row_spacing,
        name=name,
        meta=meta,
        boundary=boundary,
    )
