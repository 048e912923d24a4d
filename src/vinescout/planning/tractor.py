"""Where the tractor can drive: the vineyard's row graph, its exact distances, and tours on it.

The ground vehicle drives along the aisle midlines (between two vine rows, and beyond
the first and last row where the field leaves room) and changes aisle only across the
headlands at the row ends. It is treated as moving on those lines: its own width only
decides whether an aisle exists. So the graph has two nodes per aisle (its ends, on the
headland lines) and two kinds of straight edges: the aisles, and the headland segments
joining the ends of neighbouring aisles. A field of several blocks (service alleys
between them, ``world.vineyard.find_blocks``) is each block's graph side by side, joined
by links: straight drives across the alleys between aisle ends of different blocks.
Distances between any two points on it are exact: all-pairs shortest paths between the
few nodes (Dijkstra), plus the way out of each point's edge through either end. This is what makes the paper's numbers: with
straight-line distances 50 hotspots in 200 x 200 m take about 1.5 h, not about 17 h.

A hotspot is a place next to a vine (often inside the canopy, where the drone saw the
beetles); it is treated from the nearest point of the graph, within a tolerance. All
functions are pure, over numpy arrays and frozen dataclasses; lengths in metres, times
in seconds, speeds in m/s.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from shapely.geometry import Polygon

from vinescout.errors import VinescoutError
from vinescout.planning.tour import MAX_NODES
from vinescout.world.model import World
from vinescout.world.vineyard import room_in_box

SPEED = 0.2
"""Tractor speed in m/s (paper, after its reference [9177181])."""
CORNERS = ("sw", "se", "nw", "ne")
"""Names of the field's bounding-box corners: (xmin, ymin), (xmax, ymin), (xmin, ymax), (xmax, ymax)."""
ENTRANCE = "sw"
"""Default field entrance: the graph point nearest the south-west corner (for the
generated presets, the west end of the southern outer aisle, on the west headland)."""
MIN_HEADLAND = 1.0
"""Narrowest free strip (m) beyond the row ends in which the tractor can change aisle."""
MAX_TRACTORS = 100
"""Most tractors one plan takes: OR-Tools allocates per vehicle, so a mistyped fleet
(10 000) would take gigabytes before failing; the paper has one."""
MAX_HOTSPOTS = MAX_NODES - 1
"""Most hotspots one plan takes: with the entrance, ``vinescout.planning.tour.MAX_NODES``
nodes (the distance matrix is n^2 and OR-Tools slows down quadratically)."""


class UnreachableHotspotError(VinescoutError):
    """Hotspots too far from every aisle and headland line; ``indices`` says which."""

    def __init__(self, message: str, indices: tuple[int, ...]) -> None:
        super().__init__(message)
        self.indices = indices


class UnreachableHotspotWarning(UserWarning):
    """Some hotspots were left out because the tractor cannot reach them."""


# --- the graph -------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RowGraph:
    """Aisles, headland segments and alley links of one or several blocks of parallel rows.

    Aisle ``i`` is edge ``i`` from node ``2i`` (its end at the rows' start side) to node
    ``2i + 1``: blocks in ``find_blocks`` order, aisles in order across within a block.
    Edges from ``n_aisles`` on are the headland segments (block by block), and the last
    ``n_links`` are the links across the service alleys between blocks.
    ``node_distances``/``predecessors`` are the all-pairs shortest paths between nodes
    (scipy's convention: ``predecessors[s, t]`` precedes t on the path from s, -9999
    where none). ``headlands`` says whether every block has a headland at the rows' start
    and end sides. ``block_of_aisle`` (None for a single block) is each aisle's block,
    ``block_sweep`` the order in which the full pass treats the blocks, and
    ``link_reach`` the longest link allowed.
    """

    nodes: np.ndarray
    edges: np.ndarray
    lengths: np.ndarray
    n_aisles: int
    node_distances: np.ndarray
    predecessors: np.ndarray
    bounds: tuple[float, float, float, float]
    direction: tuple[float, float]
    row_spacing: float
    headlands: tuple[bool, bool]
    name: str = "vineyard"
    block_of_aisle: np.ndarray | None = None
    block_sweep: tuple[int, ...] | None = None
    n_links: int = 0
    link_reach: float = 0.0

    @property
    def aisle_lengths(self) -> np.ndarray:
        return self.lengths[: self.n_aisles]

    @property
    def n_blocks(self) -> int:
        return 1 if self.block_of_aisle is None else int(self.block_of_aisle.max()) + 1

    def segments(self) -> np.ndarray:
        """(E, 2, 2) start and end point of every edge."""
        return self.nodes[self.edges]


def row_graph(world: World, *, headland_offset: float | None = None, min_headland: float = MIN_HEADLAND,
              outer_aisles: bool = True) -> RowGraph:
    """The row graph of ``world``'s vine rows: one block of parallel straight rows, or
    several such blocks (``vinescout.world.vineyard.find_blocks``) all parallel.

    Aisle midlines lie halfway between consecutive rows; an outer aisle lies half a
    spacing beyond the first/last row when that line is inside the block's rectangle
    (``outer_aisles``). The headland lines run ``headland_offset`` beyond the rows' ends on
    each side (default: the middle of the free strip between the row ends and the edge
    of the block's rectangle); a side whose strip is narrower than ``min_headland`` has no
    headland and its aisles end at the rows (dead ends). A single block's rectangle is
    the field's bounding box; with several blocks it is ``block_rect`` (for
    ``generate_blocks`` the block's own rectangle, without the alleys).

    Blocks are joined by links: straight segments between nodes of different blocks that
    stay inside ``World.boundary``, cross no canopy and pass through no other node, up to
    a reach of one row spacing beyond the shortest reach that connects all blocks (so each
    alley gets its straight crossings along the aisles and the diagonals to the next
    aisles; with the 2.5 m alleys of ``generate_blocks`` some 7 m). Raises ValueError
    naming what is wrong for a field with no rows, skewed or overlapping rows, or aisles
    the tractor cannot connect.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path

    from vinescout.world.vineyard import block_rect, find_blocks

    if headland_offset is not None and not (math.isfinite(headland_offset) and headland_offset >= 0):
        raise VinescoutError(f"headland_offset must be a finite number >= 0, got {headland_offset!r}")
    if not (math.isfinite(min_headland) and min_headland >= 0):
        raise VinescoutError(f"min_headland must be a finite number >= 0, got {min_headland!r}")
    u = _row_direction(world)
    groups = find_blocks(world)
    if len(groups) == 1:
        parts = [_block_part(world, _row_block(world, None, u), _Box(world.bounds), outer_aisles, headland_offset,
                             min_headland, "")]
    else:
        parts = [_block_part(world, _row_block(world, g, u), _FrameBox(block_rect(world, g), u), outer_aisles,
                             headland_offset, min_headland, f" (block {k}, rows {g[0]}..{g[-1]})")
                 for k, g in enumerate(groups)]
    n_a = sum(len(p.offsets) for p in parts)
    nodes = np.vstack([p.nodes for p in parts])
    first = np.cumsum([0] + [len(p.offsets) for p in parts])
    edges = [(2 * i, 2 * i + 1) for i in range(n_a)]
    for p, a0 in zip(parts, first):
        edges += [(a + 2 * a0, b + 2 * a0) for a, b in p.headland_edges]
    block_of_aisle = np.repeat(np.arange(len(parts)), [len(p.offsets) for p in parts])
    reach, n_links = 0.0, 0
    if len(parts) > 1:
        intra = np.array(edges, dtype=np.int64)
        links, reach = _alley_links(world, nodes, np.repeat(block_of_aisle, 2), intra)
        edges += [tuple(int(v) for v in e) for e in links]
        n_links = len(links)
    edges_arr = np.array(edges, dtype=np.int64)
    seg_len = np.linalg.norm(nodes[edges_arr[:, 1]] - nodes[edges_arr[:, 0]], axis=1)
    weight = np.maximum(seg_len, 1e-12)  # a zero-length link still joins its nodes
    adj = coo_matrix((weight, (edges_arr[:, 0], edges_arr[:, 1])), shape=(2 * n_a, 2 * n_a)).tocsr()
    dist, pred = shortest_path(adj, method="D", directed=False, return_predecessors=True)
    if not np.all(np.isfinite(dist)):
        if len(parts) == 1:
            room = parts[0].room
            raise VinescoutError(f"field {world.name!r}: the {n_a} aisles are not connected: the free strips beyond the "
                             f"row ends are {room[0]:.2f} and {room[1]:.2f} m wide, under min_headland="
                             f"{min_headland:g} m, so the tractor has no headland to change aisle")
        cut = sorted({int(block_of_aisle[i // 2]) for i in np.flatnonzero(~np.isfinite(dist[0]))})
        raise VinescoutError(f"field {world.name!r}: the {n_a} aisles of its {len(parts)} blocks are not connected: "
                         f"blocks {cut[:8]}{' ...' if len(cut) > 8 else ''} cannot be reached from block 0: no "
                         f"straight drive inside the field and off the canopies, up to {reach:.2f} m long, links "
                         "them to the rest, and headlands (min_headland="
                         f"{min_headland:g} m) join aisles only within a block")
    return RowGraph(nodes=nodes, edges=edges_arr, lengths=seg_len, n_aisles=n_a, node_distances=dist,
                    predecessors=pred, bounds=tuple(float(b) for b in world.bounds),
                    direction=(float(u[0]), float(u[1])), row_spacing=float(world.row_spacing),
                    headlands=(all(p.headlands[0] for p in parts), all(p.headlands[1] for p in parts)),
                    name=world.name, block_of_aisle=None if len(parts) == 1 else block_of_aisle,
                    block_sweep=None if len(parts) == 1 else _serpentine(world, groups, u),
                    n_links=n_links, link_reach=float(reach))


@dataclass(frozen=True, eq=False)
class _RowBlock:
    """Rows in order across the block: offsets along ``normal``, extents along ``u``."""

    u: np.ndarray
    normal: np.ndarray
    offsets: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    widths: np.ndarray


@dataclass(frozen=True, eq=False)
class _Box:
    """An axis-aligned box of the world frame: where a single block's aisles may lie."""

    bounds: tuple[float, float, float, float]

    def inside(self, p: np.ndarray) -> bool:
        return _inside(p, np.array(self.bounds[:2]), np.array(self.bounds[2:]))

    def room(self, p: np.ndarray, d: np.ndarray) -> float:
        return room_in_box(p, d, np.array(self.bounds[:2]), np.array(self.bounds[2:]))


class _FrameBox:
    """A block's rectangle, as a box in the rows' frame (along ``u``, across its normal)."""

    def __init__(self, rect: Polygon, u: np.ndarray) -> None:
        self.u, self.n = u, np.array([-u[1], u[0]])
        xy = np.asarray(rect.exterior.coords, dtype=float)
        s, o = xy @ self.u, xy @ self.n
        self.lo, self.hi = np.array([s.min(), o.min()]), np.array([s.max(), o.max()])

    def _f(self, p: np.ndarray) -> np.ndarray:
        return np.array([p @ self.u, p @ self.n])

    def inside(self, p: np.ndarray) -> bool:
        return _inside(self._f(p), self.lo, self.hi)

    def room(self, p: np.ndarray, d: np.ndarray) -> float:
        return room_in_box(self._f(p), self._f(d), self.lo, self.hi)


@dataclass(frozen=True, eq=False)
class _Part:
    """One block's share of the graph: its nodes (2 per aisle, aisles across) and its
    headland segments between them (local node numbers)."""

    offsets: np.ndarray
    nodes: np.ndarray
    headland_edges: list[tuple[int, int]]
    room: list[float]
    headlands: tuple[bool, bool]


def _block_part(world: World, block: _RowBlock, region: _Box | _FrameBox, outer_aisles: bool,
                headland_offset: float | None, min_headland: float, where: str) -> _Part:
    """Aisles and headland segments of one block, its headland room measured in ``region``."""
    a_off, a_lo, a_hi = _aisle_lines(world, block, outer_aisles, region)
    u, nrm = block.u, block.normal
    room = [min(region.room(s * u + o * nrm, sign * u) for s, o in zip(s_end, a_off))
            for s_end, sign in ((a_lo, -1.0), (a_hi, 1.0))]
    has_headland = (bool(room[0] >= min_headland - 1e-9), bool(room[1] >= min_headland - 1e-9))
    shift = []
    for side, r in enumerate(room):
        if not has_headland[side]:
            shift.append(0.0)
        elif headland_offset is None:
            shift.append(r / 2.0)
        elif headland_offset > r + 1e-9:
            raise VinescoutError(f"headland_offset {headland_offset:g} m is wider than the free strip of {r:.3f} m "
                             f"beyond the rows' {('start', 'end')[side]} ends in field {world.name!r}{where}")
        else:
            shift.append(float(headland_offset))
    n_a = len(a_off)
    nodes = np.empty((2 * n_a, 2))
    nodes[0::2] = (a_lo - shift[0])[:, None] * u + a_off[:, None] * nrm
    nodes[1::2] = (a_hi + shift[1])[:, None] * u + a_off[:, None] * nrm
    edges = []
    for side in (0, 1):
        if has_headland[side]:
            edges += [(2 * i + side, 2 * (i + 1) + side) for i in range(n_a - 1)]
    return _Part(a_off, nodes, edges, room, has_headland)


def _row_direction(world: World) -> np.ndarray:
    """The unit direction of rows[0], after checking every row is parallel to it."""
    if not world.rows:
        raise VinescoutError(f"field {world.name!r} has no vine rows: the tractor's row graph needs at least one row")
    starts = np.array([r.start for r in world.rows], dtype=float)
    ends = np.array([r.end for r in world.rows], dtype=float)
    d = ends - starts
    lengths = np.linalg.norm(d, axis=1)
    if lengths[0] <= 0:
        raise VinescoutError(f"field {world.name!r}: rows[0] has zero length")
    u = d[0] / lengths[0]
    sin_off = np.abs(d[:, 0] * u[1] - d[:, 1] * u[0]) / np.maximum(lengths, 1e-12)
    skew = np.flatnonzero((sin_off > math.sin(math.radians(2.0))) | (lengths <= 0))
    if len(skew):
        raise VinescoutError(f"field {world.name!r}: rows[{int(skew[0])}] is not parallel to rows[0] (or has zero "
                         "length); the tractor's row graph needs blocks of rows all parallel to each other")
    return u


def _row_block(world: World, rows: tuple[int, ...] | None, u: np.ndarray) -> _RowBlock:
    """Order the rows ``rows`` (all: None) across the block and check none overlap."""
    idx = np.arange(len(world.rows)) if rows is None else np.asarray(rows, dtype=np.int64)
    sel = [world.rows[int(i)] for i in idx]
    starts = np.array([r.start for r in sel], dtype=float)
    ends = np.array([r.end for r in sel], dtype=float)
    widths = np.array([r.canopy_width for r in sel], dtype=float)
    nrm = np.array([-u[1], u[0]])
    along_a, along_b = starts @ u, ends @ u
    offsets = (starts @ nrm + ends @ nrm) / 2.0
    order = np.argsort(offsets, kind="stable")
    block = _RowBlock(u, nrm, offsets[order], np.minimum(along_a, along_b)[order],
                      np.maximum(along_a, along_b)[order], widths[order])
    gaps = np.diff(block.offsets) - (block.widths[:-1] + block.widths[1:]) / 2.0
    if len(gaps) and gaps.min() <= 0:
        k = int(np.argmin(gaps))
        raise VinescoutError(f"field {world.name!r}: rows[{int(idx[order[k]])}] and rows[{int(idx[order[k + 1]])}] "
                         f"overlap across the row direction (centrelines "
                         f"{block.offsets[k + 1] - block.offsets[k]:.3f} m apart, canopies {block.widths[k]:g} and "
                         f"{block.widths[k + 1]:g} m): no aisle between them; split the field into blocks")
    return block


def _aisle_lines(world: World, b: _RowBlock, outer: bool,
                 region: _Box | _FrameBox) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offsets and extents (lo, hi along u) of the aisles: between rows k and k + 1, plus
    the outer ones half a spacing beyond the first/last row where they fit in ``region``."""
    off, lo, hi, w = b.offsets, b.lo, b.hi, b.widths
    aisles = [((off[k] + off[k + 1]) / 2, min(lo[k], lo[k + 1]), max(hi[k], hi[k + 1])) for k in range(len(off) - 1)]
    if outer:
        first_gap = off[1] - off[0] if len(off) > 1 else world.row_spacing
        last_gap = off[-1] - off[-2] if len(off) > 1 else world.row_spacing
        for o, k in ((off[0] - first_gap / 2, 0), (off[-1] + last_gap / 2, -1)):
            clear = abs(o - off[k]) > w[k] / 2
            fits = all(region.inside(s * b.u + o * b.normal) for s in (lo[k], hi[k]))
            if clear and fits:
                aisles = [(o, lo[k], hi[k])] + aisles if k == 0 else aisles + [(o, lo[k], hi[k])]
    if not aisles:
        raise VinescoutError(f"field {world.name!r}: its single row leaves no room for an aisle inside the field "
                         f"(row spacing {world.row_spacing:g} m)")
    a = np.array(aisles, dtype=float)
    return a[:, 0], a[:, 1], a[:, 2]


def _inside(p: np.ndarray, lo: np.ndarray, hi: np.ndarray, eps: float = 1e-9) -> bool:
    return bool(np.all(p >= lo - eps) and np.all(p <= hi + eps))


def _alley_links(world: World, nodes: np.ndarray, node_block: np.ndarray,
                 intra: np.ndarray) -> tuple[np.ndarray, float]:
    """Links (L, 2) between nodes of different blocks, and the reach they were taken up to.

    A link is a straight drive inside the field, off every canopy, through no other node
    (so it never runs along an aisle or duplicates a shorter link). The reach is the
    shortest one that connects every node (Kruskal's bottleneck over the blocks' own
    edges plus the drivable links) plus one row spacing; a field the links cannot
    connect gets every drivable link up to its diagonal (the caller reports it).
    """
    import shapely
    from scipy.spatial import cKDTree

    tree = cKDTree(nodes)
    canopy = shapely.STRtree([r.footprint for r in world.rows])
    eps = 1e-9 * max(1.0, *(abs(v) for v in world.bounds))

    def drivable(reach: float) -> tuple[np.ndarray, np.ndarray]:
        pairs = tree.query_pairs(reach, output_type="ndarray").astype(np.int64).reshape(-1, 2)
        pairs = pairs[node_block[pairs[:, 0]] != node_block[pairs[:, 1]]]
        if len(pairs):
            segs = shapely.linestrings(np.stack([nodes[pairs[:, 0]], nodes[pairs[:, 1]]], axis=1))
            ok = shapely.covers(world.boundary, segs)
            ok[canopy.query(segs, predicate="intersects")[0]] = False
            pairs = pairs[ok]
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if len(pairs) else pairs
        return pairs, np.linalg.norm(nodes[pairs[:, 1]] - nodes[pairs[:, 0]], axis=1)

    diag = math.hypot(world.width, world.height)
    queried = min(2.0 * world.row_spacing, diag)
    while True:
        pairs, lengths = drivable(queried)
        need = _bottleneck(len(nodes), intra, pairs, lengths)
        if need is not None or queried >= diag:
            break
        queried = min(2.0 * queried, diag)
    if need is None:
        return pairs, queried  # not connected: the caller says so
    reach = need + world.row_spacing
    if reach > queried:
        pairs, lengths = drivable(reach)
    pairs = pairs[lengths <= reach + eps]
    # dropped only now: the pieces of a link through a third node are shorter links or block edges
    return pairs[~_through_a_node(nodes, tree, pairs, eps)], reach


def _through_a_node(nodes: np.ndarray, tree, pairs: np.ndarray, eps: float) -> np.ndarray:
    """Whether each segment between two nodes passes through a third node."""
    a, b = nodes[pairs[:, 0]], nodes[pairs[:, 1]]
    half = np.linalg.norm(b - a, axis=1) / 2.0
    out = np.zeros(len(pairs), bool)
    for k, near in enumerate(tree.query_ball_point((a + b) / 2.0, half + eps)):
        ab = b[k] - a[k]
        for c in near:
            if min(np.linalg.norm(nodes[c] - a[k]), np.linalg.norm(nodes[c] - b[k])) <= eps:
                continue  # an end of the segment (or a node on it)
            t = min(max(float((nodes[c] - a[k]) @ ab) / max(float(ab @ ab), 1e-300), 0.0), 1.0)
            if np.linalg.norm(nodes[c] - (a[k] + t * ab)) <= eps:
                out[k] = True
                break
    return out


def _bottleneck(n: int, intra: np.ndarray, pairs: np.ndarray, lengths: np.ndarray) -> float | None:
    """The longest link the shortest-links spanning forest needs to join all ``n`` nodes
    (None if they cannot all be joined); ``intra`` edges are free."""
    parent = list(range(n))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    comps = n
    for a, b in intra:
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            parent[ra] = rb
            comps -= 1
    if comps == 1:
        return 0.0
    for k in np.argsort(lengths, kind="stable"):
        ra, rb = find(int(pairs[k, 0])), find(int(pairs[k, 1]))
        if ra != rb:
            parent[ra] = rb
            comps -= 1
            if comps == 1:
                return float(lengths[k])
    return None


def _serpentine(world: World, groups: list[tuple[int, ...]], u: np.ndarray) -> tuple[int, ...]:
    """The order of the full pass over the blocks: bands of blocks sharing a stretch along
    the rows (west to east for east-west rows), each crossed back and forth in turn.

    Moving from a block to the next across the rows costs a short drive over the alley
    from the last aisle of one to the first of the next; moving along the rows would
    mean driving back a whole block's length. So the pass goes up the first band, down
    the second, and so on, never zig-zagging across the field.
    """
    cu = u if (u[0] > 1e-9 or (abs(u[0]) <= 1e-9 and u[1] > 0)) else -u
    cn = np.array([-cu[1], cu[0]])
    info = []
    for g in groups:
        pts = np.array([p for i in g for p in (world.rows[i].start, world.rows[i].end)], dtype=float)
        s, o = pts @ cu, pts @ cn
        info.append((float(s.mean()), float(s.max()), float(o.mean())))
    bands: list[list[int]] = []
    for k in sorted(range(len(groups)), key=lambda k: (info[k][0], info[k][2])):
        if bands and info[k][0] <= info[bands[-1][0]][1] + 1e-9:
            bands[-1].append(k)
        else:
            bands.append([k])
    order: list[int] = []
    for b, band in enumerate(bands):
        band.sort(key=lambda k: info[k][2], reverse=bool(b % 2))
        order += band
    return tuple(order)


# --- points on the graph and distances -------------------------------------------------


@dataclass(frozen=True, eq=False)
class GraphPoints:
    """Field points and where the tractor meets them: ``snapped[i]`` lies on edge
    ``edge[i]`` at ``along[i]`` metres from that edge's first node, ``offset[i]`` metres
    from ``xy[i]``."""

    xy: np.ndarray
    snapped: np.ndarray
    edge: np.ndarray
    along: np.ndarray
    offset: np.ndarray

    def __len__(self) -> int:
        return len(self.xy)

    def take(self, idx) -> "GraphPoints":
        idx = np.asarray(idx, dtype=np.int64)
        return GraphPoints(self.xy[idx], self.snapped[idx], self.edge[idx], self.along[idx], self.offset[idx])

    @staticmethod
    def concat(parts: list["GraphPoints"]) -> "GraphPoints":
        return GraphPoints(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                             ("xy", "snapped", "edge", "along", "offset")))


def as_points(xy) -> np.ndarray:
    """An (N, 2) float array of finite points (N may be 0)."""
    pts = np.asarray(xy, dtype=float)
    if pts.size == 0:
        return np.zeros((0, 2))
    if pts.ndim == 1 and pts.shape == (2,):
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise VinescoutError(f"points must be an (N, 2) array of x, y in metres, got shape {pts.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
    if len(bad):
        raise VinescoutError(f"point {int(bad[0])} is not finite: {pts[bad[0]].tolist()}")
    return pts


def nearest_on_graph(graph: RowGraph, xy, what: str = "hotspot") -> GraphPoints:
    """Each point's nearest point on the graph (no tolerance); points outside the field's
    bounds are an error naming the first of them."""
    pts = as_points(xy)
    xmin, ymin, xmax, ymax = graph.bounds
    eps = 1e-9
    out = np.flatnonzero((pts[:, 0] < xmin - eps) | (pts[:, 0] > xmax + eps) | (pts[:, 1] < ymin - eps)
                         | (pts[:, 1] > ymax + eps))
    if len(out):
        i = int(out[0])
        raise VinescoutError(f"{what} {i} at ({pts[i, 0]:g}, {pts[i, 1]:g}) lies outside the field {graph.name!r} "
                         f"(bounds {graph.bounds}); {len(out)} of {len(pts)} outside in all")
    if len(pts) == 0:
        z = np.zeros(0)
        return GraphPoints(pts, pts.copy(), z.astype(np.int64), z, z)
    seg = graph.segments()
    a, ab = seg[:, 0], seg[:, 1] - seg[:, 0]
    t = np.einsum("pek,ek->pe", pts[:, None, :] - a[None], ab) / np.maximum(graph.lengths ** 2, 1e-300)
    t = np.clip(t, 0.0, 1.0)
    proj = a[None] + t[..., None] * ab[None]
    dist = np.linalg.norm(pts[:, None, :] - proj, axis=2)
    e = np.argmin(dist, axis=1)
    rows = np.arange(len(pts))
    return GraphPoints(pts, proj[rows, e], e.astype(np.int64), t[rows, e] * graph.lengths[e], dist[rows, e])


def default_tolerance(graph: RowGraph) -> float:
    """How far from the drivable lines a hotspot may be: one row spacing. Every point
    between two rows, in a canopy, or in a headland corner of a regular block is closer."""
    return graph.row_spacing


def project_points(graph: RowGraph, xy, tolerance: float | None = None, what: str = "hotspot") -> GraphPoints:
    """``nearest_on_graph``, refusing points more than ``tolerance`` (default
    ``default_tolerance``) from the graph with an ``UnreachableHotspotError``."""
    pts = nearest_on_graph(graph, xy, what)
    tol = default_tolerance(graph) if tolerance is None else tolerance
    far = np.flatnonzero(pts.offset > tol + 1e-9)
    if len(far):
        i = int(far[0])
        raise UnreachableHotspotError(
            f"{len(far)} {what}(s) farther than {tol:g} m from every aisle and headland of field {graph.name!r}, "
            f"so the tractor cannot reach them: {what} {i} at ({pts.xy[i, 0]:g}, {pts.xy[i, 1]:g}) is "
            f"{pts.offset[i]:.2f} m away" + (f" (also {', '.join(map(str, far[1:6].tolist()))}"
                                              f"{' ...' if len(far) > 6 else ''})" if len(far) > 1 else ""),
            tuple(int(k) for k in far))
    return pts


def entrance_point(graph: RowGraph, entrance: str | tuple[float, float] = ENTRANCE,
                   tolerance: float | None = None) -> GraphPoints:
    """The field entrance as a graph point: a corner name (``CORNERS``; the graph point
    nearest that corner of the field's box) or an (x, y) point snapped like a hotspot."""
    if isinstance(entrance, str):
        key = entrance.lower()
        if key not in CORNERS:
            raise VinescoutError(f"entrance must be one of {', '.join(CORNERS)} or an (x, y) point, got {entrance!r}")
        xmin, ymin, xmax, ymax = graph.bounds
        corner = {"sw": (xmin, ymin), "se": (xmax, ymin), "nw": (xmin, ymax), "ne": (xmax, ymax)}[key]
        return nearest_on_graph(graph, [corner], "entrance")
    return project_points(graph, [tuple(entrance)], tolerance, "entrance")


def _exit_costs(graph: RowGraph, pts: GraphPoints) -> tuple[np.ndarray, np.ndarray]:
    """(P, 2) end nodes of each point's edge and the distances to them along the edge."""
    ends = graph.edges[pts.edge]
    cost = np.stack([pts.along, graph.lengths[pts.edge] - pts.along], axis=1)
    return ends, cost


def point_distances(graph: RowGraph, a: GraphPoints, b: GraphPoints | None = None) -> np.ndarray:
    """Exact shortest driving distances (Pa, Pb) between graph points: along a shared
    edge, or out of each point's edge through either end and on by the shortest node path."""
    b = a if b is None else b
    ea, ca = _exit_costs(graph, a)
    eb, cb = _exit_costs(graph, b)
    best = np.full((len(a), len(b)), np.inf)
    for i in (0, 1):
        for j in (0, 1):
            via = ca[:, i][:, None] + graph.node_distances[np.ix_(ea[:, i], eb[:, j])] + cb[:, j][None, :]
            best = np.minimum(best, via)
    same = a.edge[:, None] == b.edge[None, :]
    direct = np.abs(a.along[:, None] - b.along[None, :])
    best = np.where(same, np.minimum(best, direct), best)
    if b is a:
        best = np.minimum(best, best.T)  # exact already; removes round-off asymmetry
        np.fill_diagonal(best, 0.0)
    return best


def distance_matrix(graph: RowGraph, hotspots_xy, entrance: str | tuple[float, float] = ENTRANCE,
                    tolerance: float | None = None) -> tuple[np.ndarray, GraphPoints]:
    """Driving distances between the entrance (node 0) and the hotspots (nodes 1..N), and
    the graph points they are treated from (refusing unreachable ones)."""
    pts = GraphPoints.concat([entrance_point(graph, entrance, tolerance),
                              project_points(graph, hotspots_xy, tolerance)])
    return point_distances(graph, pts), pts


# --- paths -----------------------------------------------------------------------------


def _node_path(graph: RowGraph, s: int, t: int) -> list[int]:
    path = [t]
    while path[-1] != s:
        p = int(graph.predecessors[s, path[-1]])
        if p < 0:
            raise VinescoutError(f"no path from node {s} to node {t}")
        path.append(p)
    return path[::-1]


def leg_polyline(graph: RowGraph, pts: GraphPoints, i: int, j: int) -> np.ndarray:
    """The shortest drive from point i to point j of ``pts`` as a polyline (K, 2)."""
    ea, ca = _exit_costs(graph, pts.take([i]))
    eb, cb = _exit_costs(graph, pts.take([j]))
    best, choice = math.inf, None
    if pts.edge[i] == pts.edge[j]:
        best = abs(float(pts.along[i] - pts.along[j]))
    for a in (0, 1):
        for b in (0, 1):
            c = ca[0, a] + graph.node_distances[ea[0, a], eb[0, b]] + cb[0, b]
            if c < best - 1e-9:
                best, choice = c, (int(ea[0, a]), int(eb[0, b]))
    if choice is None:
        return np.stack([pts.snapped[i], pts.snapped[j]])
    nodes = _node_path(graph, *choice)
    return np.vstack([pts.snapped[i], graph.nodes[nodes], pts.snapped[j]])


def route_polyline(graph: RowGraph, pts: GraphPoints, route: list[int] | tuple[int, ...]) -> np.ndarray:
    """The closed route through ``pts`` in the order ``route`` (back to its first point),
    with repeated vertices removed; one point for a route of one stop."""
    if len(route) < 2:
        return pts.snapped[list(route)] if route else np.zeros((0, 2))
    legs = [leg_polyline(graph, pts, a, b) for a, b in zip(route, list(route[1:]) + [route[0]])]
    return _dedupe(np.vstack(legs))


def _dedupe(xy: np.ndarray) -> np.ndarray:
    keep = np.ones(len(xy), bool)
    keep[1:] = np.any(np.abs(np.diff(xy, axis=0)) > 1e-9, axis=1)
    return xy[keep]


def ordered_length(graph: RowGraph, pts: GraphPoints, order: list[int] | tuple[int, ...], *,
                   turn_in_aisles: bool = True) -> float:
    """Length of the closed drive through ``pts`` in the given ``order`` (back to the first).

    ``turn_in_aisles=False`` is a tractor that cannot turn around inside an aisle: it
    leaves an aisle by the end it is heading to and turns only on the headlands (and at
    dead ends). Its heading at each stop (two states) is chosen by dynamic programming,
    so the length is the shortest such drive for that order.
    """
    order = [int(i) for i in order]
    if len(order) < 2:
        return 0.0
    if turn_in_aisles:
        d = point_distances(graph, pts)
        idx = np.asarray(order)
        return float(d[idx, np.roll(idx, -1)].sum())
    nd, ln, edges = graph.node_distances, graph.lengths, graph.edges
    is_aisle = pts.edge < graph.n_aisles
    # heading 0: towards the edge's second node (along grows); 1: towards its first node
    cost = np.zeros(2)
    for p, q in zip(order, order[1:] + order[:1]):
        ep, eq, xp, xq = int(pts.edge[p]), int(pts.edge[q]), float(pts.along[p]), float(pts.along[q])
        new = np.full(2, np.inf)
        for hq in (0, 1):
            entries = [(int(edges[eq, 0]), xq) if hq == 0 else (int(edges[eq, 1]), ln[eq] - xq)]
            if not is_aisle[q]:
                entries = [(int(edges[eq, 0]), xq), (int(edges[eq, 1]), ln[eq] - xq)]
            for hp in (0, 1):
                exits = [(int(edges[ep, 1]), ln[ep] - xp) if hp == 0 else (int(edges[ep, 0]), xp)]
                if not is_aisle[p]:
                    exits = [(int(edges[ep, 0]), xp), (int(edges[ep, 1]), ln[ep] - xp)]
                best = min(cx + nd[nx, ny] + cy for nx, cx in exits for ny, cy in entries)
                if ep == eq and (not is_aisle[p] or (hp == hq and (xq - xp) * (1 - 2 * hp) >= 0)):
                    best = min(best, abs(xq - xp))
                new[hq] = min(new[hq], cost[hp] + best)
        if not is_aisle[q]:
            new[:] = new.min()  # on a headland the tractor may face either way
        cost = new
    return float(cost.min())


# --- the full pass ---------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class FullPass:
    """The tractor driving every aisle once (boustrophedon) from the entrance and back."""

    length: float
    path: np.ndarray
    aisle_order: tuple[int, ...]

    def time_s(self, speed: float = SPEED) -> float:
        return self.length / check_speed(speed)


def full_pass(graph: RowGraph, entrance: str | tuple[float, float] = ENTRANCE,
              aisles: list[int] | tuple[int, ...] | None = None) -> FullPass:
    """The field treated with no prior exploration: every aisle driven end to end, in
    order across the field (starting from the first or the last, whichever is shorter),
    each entered at the end that is cheaper (a DP over the two ends per aisle), moving
    between aisles and back to the entrance by shortest paths. With headlands on both
    sides this is the boustrophedon: aisles plus one headland segment per change.

    With several blocks the pass treats them one after the other in ``graph.block_sweep``
    (the serpentine over the blocks, or its reverse, whichever is shorter), each block's
    aisles in order across, up or down the block as the DP finds cheaper.

    ``aisles`` restricts the pass to those aisle indices (e.g. the ones holding a
    hotspot: the tour of a tractor that cannot turn inside an aisle); none: stay home.
    """
    ent = entrance_point(graph, entrance)
    if aisles is None:
        chosen = list(range(graph.n_aisles))
    else:
        chosen = sorted({int(a) for a in aisles})
        if chosen and not (0 <= chosen[0] and chosen[-1] < graph.n_aisles):
            raise VinescoutError(f"aisles must be indices in [0, {graph.n_aisles - 1}], got {list(aisles)}")
    if not chosen:
        return FullPass(length=0.0, path=ent.snapped.copy(), aisle_order=())
    e_nodes, e_cost = _exit_costs(graph, ent)
    # distance from the entrance to each node, and back
    to_node = np.min(e_cost[0][:, None] + graph.node_distances[e_nodes[0]], axis=0)
    if graph.block_of_aisle is None or graph.block_sweep is None:
        sweeps, free = [[chosen], [chosen[::-1]]], False
    else:
        of = graph.block_of_aisle
        groups = [[a for a in chosen if of[a] == k] for k in graph.block_sweep]
        groups = [g for g in groups if g]
        sweeps, free = [groups, [g[::-1] for g in groups[::-1]]], True
    best: tuple[float, list[int], tuple[int, ...]] | None = None
    for groups in sweeps:
        length, seq, order = _sweep(graph, groups, to_node, free)
        if best is None or length < best[0] - 1e-9:
            best = (length, seq, order)
    length, seq, order = best
    node_pts = _node_points(graph, seq)
    pts = GraphPoints.concat([ent, node_pts])
    route = list(range(len(pts)))
    path = route_polyline(graph, pts, route)
    return FullPass(length=length, path=path, aisle_order=order)


def _sweep(graph: RowGraph, groups: list[list[int]], to_node: np.ndarray,
           free: bool) -> tuple[float, list[int], tuple[int, ...]]:
    """The shortest drive from the entrance through the aisles of ``groups`` in that
    order and back: per aisle, the end it is left by (entering by the other); with
    ``free``, also each group driven in its order or reversed. Returns the length, the
    node sequence (enter, exit per aisle) and the aisle order."""
    nd, ln = graph.node_distances, graph.lengths
    at: np.ndarray | None = None  # the nodes the tractor may stand at after the groups so far
    at_cost = np.zeros(0)
    history: list[list[tuple[int, list[int], list[int]]]] = []
    for group in groups:
        out_nodes, out_cost, out_rec = [], [], []
        for seq in ([group, group[::-1]] if free and len(group) > 1 else [group]):
            entry = [2 * seq[0] + 1, 2 * seq[0]]  # entering by the end it does not leave by
            if at is None:
                cost = to_node[entry] + ln[seq[0]]
                src = np.array([-1, -1])
            else:
                tot = at_cost[:, None] + nd[np.ix_(at, entry)]
                src = np.argmin(tot, axis=0)
                cost = tot.min(axis=0) + ln[seq[0]]
            # state: the end (0 or 1) the tractor leaves aisle k by; entering by the other
            back: list[np.ndarray] = []
            for prev, cur in zip(seq, seq[1:]):
                trans = nd[np.ix_([2 * prev, 2 * prev + 1], [2 * cur + 1, 2 * cur])]  # [exit, new exit]
                tot = cost[:, None] + trans
                back.append(np.argmin(tot, axis=0))
                cost = tot.min(axis=0) + ln[cur]
            for x in (0, 1):
                exits = [x]
                for bk in reversed(back):
                    exits.append(int(bk[exits[-1]]))
                exits.reverse()
                out_nodes.append(2 * seq[-1] + x)
                out_cost.append(cost[x])
                out_rec.append((int(src[exits[0]]), list(seq), exits))
        history.append(out_rec)
        at, at_cost = np.array(out_nodes, dtype=np.int64), np.array(out_cost)
    final = at_cost + to_node[at]
    k = int(np.argmin(final))
    length = float(final[k])
    chosen: list[tuple[list[int], list[int]]] = []
    for recs in reversed(history):
        k, seq, exits = recs[k]
        chosen.append((seq, exits))
    nodes: list[int] = []
    order: list[int] = []
    for seq, exits in reversed(chosen):
        for a, x in zip(seq, exits):
            nodes += [2 * a + 1 - x, 2 * a + x]
        order += seq
    return length, nodes, tuple(order)


def _node_points(graph: RowGraph, nodes: list[int]) -> GraphPoints:
    """Nodes as graph points on their aisle edges (node 2i at 0, 2i+1 at the aisle's end)."""
    idx = np.asarray(nodes, dtype=np.int64)
    edge = idx // 2
    along = np.where(idx % 2 == 1, graph.lengths[edge], 0.0)
    xy = graph.nodes[idx]
    return GraphPoints(xy, xy.copy(), edge, along, np.zeros(len(idx)))


# --- tractor plans ---------------------------------------------------------------------


SPEED_RANGE = (0.01, 30.0)
"""Tractor speeds taken (m/s): a crawl of 36 m/h to a road speed of 108 km/h; outside it a
number is a slip of units (km/h, mm/s) and the hours it gives mean nothing."""
MAX_TREATMENT_S = 86_400.0
"""Longest treatment per hotspot taken (a day)."""


def check_speed(speed: float) -> float:
    """``speed`` as a float if it is a tractor speed in ``SPEED_RANGE`` m/s, else a VinescoutError."""
    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0):
        raise VinescoutError(f"speed must be a positive number of m/s, got {speed!r}")
    lo, hi = SPEED_RANGE
    if not lo <= speed <= hi:
        raise VinescoutError(f"speed must be a positive number of m/s from {lo:g} to {hi:g} "
                             f"(vinescout.planning.tractor.SPEED_RANGE), got {speed!r}")
    return float(speed)


def check_treatment_s(treatment_s: float) -> float:
    """``treatment_s`` if it is a treatment time from 0 to ``MAX_TREATMENT_S``, else a VinescoutError."""
    if isinstance(treatment_s, bool) or not (isinstance(treatment_s, (int, float)) and math.isfinite(treatment_s)
                                             and 0 <= treatment_s <= MAX_TREATMENT_S):
        raise VinescoutError(f"treatment_s must be a number of seconds from 0 to {MAX_TREATMENT_S:g} "
                             f"(a day), got {treatment_s!r}")
    return float(treatment_s)


def check_capacity(capacity: int | None) -> int | None:
    """``capacity`` if it is None (no refills) or a whole number of hotspots >= 1, else a VinescoutError."""
    if capacity is not None and not (isinstance(capacity, int) and not isinstance(capacity, bool) and capacity >= 1):
        raise VinescoutError(f"capacity must be a whole number of hotspots >= 1 per tank, got {capacity!r}")
    return capacity


def drive_time_s(length_m: float, visits: int = 0, speed: float = SPEED, treatment_s: float = 0.0) -> float:
    """Seconds to drive ``length_m`` at ``speed`` and treat ``visits`` hotspots."""
    return length_m / check_speed(speed) + visits * check_treatment_s(treatment_s)


@dataclass(frozen=True, eq=False)
class TractorPlan:
    """Routes of the tractor(s) from the entrance through the reachable hotspots.

    Node 0 of ``points``/``routes`` is the entrance, node i + 1 hotspot ``kept[i]`` of the
    input. ``routes[v]`` starts at 0; a 0 inside it is a refill stop. ``paths[v]`` is the
    closed polyline tractor v drives. ``skipped`` lists input hotspots left out as
    unreachable (only with ``unreachable="skip"``).
    """

    points: GraphPoints
    kept: tuple[int, ...]
    skipped: tuple[int, ...]
    routes: tuple[tuple[int, ...], ...]
    lengths_m: tuple[float, ...]
    times_s: tuple[float, ...]
    paths: tuple[np.ndarray, ...]
    full_pass: FullPass
    speed: float
    treatment_s: float
    n_aisles: int
    capacity: int | None = None
    notes: tuple[str, ...] = field(default=())

    @property
    def makespan_s(self) -> float:
        """Time until every tractor is back at the entrance."""
        return max(self.times_s, default=0.0)

    @property
    def full_pass_s(self) -> float:
        return self.full_pass.time_s(self.speed)

    @property
    def saved_s(self) -> float:
        return self.full_pass_s - self.makespan_s

    def visits(self) -> list[dict]:
        """One entry per kept hotspot in visiting order: tractor, order, trip, positions."""
        out = []
        for v, route in enumerate(self.routes):
            trip, order = 0, 0
            for node in route[1:]:
                if node == 0:
                    trip += 1
                    continue
                order += 1
                i = node - 1
                out.append({"tractor": v, "order": order, "trip": trip, "hotspot": self.kept[i],
                            "xy": self.points.xy[node].tolist(), "aisle_point": self.points.snapped[node].tolist(),
                            "offset_m": float(self.points.offset[node]),
                            "aisle": int(self.points.edge[node]) if self.points.edge[node] < self.n_aisles else None})
        return out

    def summary(self) -> dict:
        return {
            "hotspots": len(self.kept) + len(self.skipped),
            "visited": len(self.kept),
            "skipped": list(self.skipped),
            "tractors": len(self.routes),
            "capacity": self.capacity,
            "refills": sum(r[1:].count(0) for r in self.routes),
            "speed_m_s": self.speed,
            "treatment_s": self.treatment_s,
            "entrance": self.points.snapped[0].tolist(),
            "route_length_m": [round(x, 3) for x in self.lengths_m],
            "route_time_h": [round(t / 3600, 4) for t in self.times_s],
            "tractor_hours": round(self.makespan_s / 3600, 4),
            "full_coverage_m": round(self.full_pass.length, 3),
            "full_coverage_hours": round(self.full_pass_s / 3600, 4),
            "saved_hours": round(self.saved_s / 3600, 4),
            "max_snap_m": round(float(self.points.offset[1:].max(initial=0.0)), 3),
            "notes": list(self.notes),
        }


def check_tractors(tractors: int) -> int:
    """``tractors`` if it is a whole number from 1 to ``MAX_TRACTORS``, else a VinescoutError naming it."""
    if not (isinstance(tractors, int) and not isinstance(tractors, bool) and 1 <= tractors <= MAX_TRACTORS):
        raise VinescoutError(f"tractors must be a whole number from 1 to {MAX_TRACTORS} "
                             f"(vinescout.planning.tractor.MAX_TRACTORS), got {tractors!r}")
    return tractors


def check_hotspot_count(n: int) -> None:
    """Refuse more hotspots than one plan takes (``MAX_HOTSPOTS``), before any allocation."""
    if n > MAX_HOTSPOTS:
        raise VinescoutError(f"{n} hotspots is more than one tractor plan takes ({MAX_HOTSPOTS}, plus the start: "
                             f"vinescout.planning.tour.MAX_NODES = {MAX_NODES} nodes); split the field or treat the "
                             "hotspots in batches")


def plan_tractor(
    graph: RowGraph,
    hotspots_xy,
    *,
    entrance: str | tuple[float, float] = ENTRANCE,
    speed: float = SPEED,
    treatment_s: float = 0.0,
    tractors: int = 1,
    capacity: int | None = None,
    time_limit_s: float = 2.0,
    tolerance: float | None = None,
    unreachable: Literal["error", "skip"] = "error",
) -> TractorPlan:
    """Plan the ground vehicle(s): the shortest closed route(s) from the entrance through
    every hotspot on the row graph, with times at ``speed`` plus ``treatment_s`` per
    hotspot, and the full pass it replaces.

    ``capacity`` is the number of hotspots one tank treats (refills at the entrance);
    ``tractors`` > 1 (at most ``MAX_TRACTORS``) splits the work, minimising the time until
    all are home; beyond one per hotspot the rest stay home (said in ``notes``). Hotspots
    outside the field are an error; ones farther than ``tolerance`` from the graph are an
    ``UnreachableHotspotError``, or with ``unreachable="skip"`` left out with an
    ``UnreachableHotspotWarning`` that counts them. No hotspots: the tractor stays home.
    """
    from vinescout.planning.tour import solve_fleet

    check_speed(speed)
    check_treatment_s(treatment_s)
    if unreachable not in ("error", "skip"):
        raise VinescoutError(f"unreachable must be 'error' or 'skip', got {unreachable!r}")
    check_tractors(tractors)
    check_capacity(capacity)
    xy = as_points(hotspots_xy)
    check_hotspot_count(len(xy))  # before the n^2 distance matrix
    ent = entrance_point(graph, entrance, tolerance)
    notes: list[str] = []
    if unreachable == "skip":
        near = nearest_on_graph(graph, xy)
        tol = default_tolerance(graph) if tolerance is None else tolerance
        far = np.flatnonzero(near.offset > tol + 1e-9)
        keep = np.flatnonzero(near.offset <= tol + 1e-9)
        hs = near.take(keep)
        if len(far):
            msg = (f"{len(far)} of {len(xy)} hotspots are farther than {tol:g} m from every aisle and headland "
                   f"and were left out: indices {far.tolist()}")
            warnings.warn(msg, UnreachableHotspotWarning, stacklevel=2)
            notes.append(msg)
    else:
        hs = project_points(graph, xy, tolerance)
        keep, far = np.arange(len(xy)), np.zeros(0, dtype=np.int64)
    pts = GraphPoints.concat([ent, hs])
    fp = full_pass(graph, entrance)
    # a tractor that drives treats at least one hotspot, so beyond one per hotspot the rest
    # stay home: OR-Tools gets only the ones that can work (the same optimum, less memory)
    working = min(tractors, len(hs))
    if 0 < working < tractors:
        notes.append(f"{tractors - working} of {tractors} tractors stay home: only {len(hs)} "
                     f"hotspot{'' if len(hs) == 1 else 's'} to treat")
    if working == 0:
        routes: tuple[tuple[int, ...], ...] = ()
        lengths: tuple[float, ...] = ()
    else:
        sol = solve_fleet(point_distances(graph, pts), 0, vehicles=working,
                          capacity=None if capacity is None else float(capacity), time_limit_s=time_limit_s)
        routes, lengths = sol.routes, sol.lengths
    routes = tuple(routes) + tuple((0,) for _ in range(tractors - working))
    lengths = tuple(lengths) + tuple(0.0 for _ in range(tractors - working))
    times = tuple(drive_time_s(L, sum(1 for n in r[1:] if n != 0), speed, treatment_s)
                  for L, r in zip(lengths, routes))
    paths = tuple(route_polyline(graph, pts, list(r)) if len(r) > 1 else pts.snapped[[0]] for r in routes)
    return TractorPlan(points=pts, kept=tuple(int(k) for k in keep), skipped=tuple(int(k) for k in far),
                       routes=routes, lengths_m=tuple(float(x) for x in lengths), times_s=times, paths=paths,
                       full_pass=fp, speed=float(speed), treatment_s=float(treatment_s),
                       n_aisles=graph.n_aisles, capacity=None if capacity is None else capacity, notes=tuple(notes))
