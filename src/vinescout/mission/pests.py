"""The truth of a mission: which vine plants host beetles, and where each beetle sits.

*Popillia japonica* aggregates on host plants, so an infested plant carries a cluster of
beetles spread over its canopy; two look-alike species (*Cetonia aurata*, *Phyllopertha
horticola*) sit on other plants and must not make a hotspot. Every beetle is a point on
one of the two canopy faces of its row (the faces the drone's side cameras look at from
the aisles), at a height within the canopy, with its body length and heading, so a
camera model can decide whether it is in view and how large it appears.

A true hotspot is an infested plant: the point of the row's trunk line at the plant,
which is also where the tractor treats it. Pure functions over numpy; all randomness
from the generator passed in.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from vinescout.detection.classes import CLASSES, PEST_CLASSES
from vinescout.errors import VinescoutError
from vinescout.world.model import World

MAX_PLANTS = 100_000
"""Most infested plus look-alike plants one mission draws (a 200 x 200 m field has ~14 000
vines at 1 m spacing)."""
MAX_BEETLES = 2_000_000
"""Most beetles in all (checked before drawing them)."""

LOOKALIKES = tuple(c for c in CLASSES if c not in PEST_CLASSES)
POPILLIA = next(c for c in CLASSES if c in PEST_CLASSES)
BODY_LENGTH_M = {"popillia_japonica": (0.008, 0.011), "phyllopertha_horticola": (0.0085, 0.011),
                 "cetonia_aurata": (0.014, 0.020)}
"""Adult body length ranges (m) the beetles are drawn from (EPPO and field guides)."""


class PestSpecError(VinescoutError):
    """A pest setting that cannot describe an infestation."""


@dataclass(frozen=True)
class PestSpec:
    """How many plants carry beetles and how the beetles sit on them.

    ``spread_m`` is the standard deviation of a beetle's position along the row around
    its plant (a vine's canopy spans about a metre); heights are uniform in the canopy
    band ``[min_height_m, max_height_m]``; each beetle is on either face with equal odds.
    """

    hotspots: int = 20
    lookalike_plants: int = 20
    beetles_min: int = 8
    beetles_max: int = 30
    spread_m: float = 0.25
    min_height_m: float = 0.6
    max_height_m: float = 1.8
    end_clearance_m: float = 0.5

    def __post_init__(self) -> None:
        problems = []
        for name in ("hotspots", "lookalike_plants", "beetles_min", "beetles_max"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                problems.append(f"{name} must be a whole number >= 0, got {v!r}")
        for name in ("spread_m", "min_height_m", "max_height_m", "end_clearance_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                problems.append(f"{name} must be a finite number >= 0, got {v!r}")
        if not problems:
            if self.beetles_min < 1:
                problems.append(f"beetles_min must be >= 1 (an infested plant has beetles), got {self.beetles_min}")
            if self.beetles_max < self.beetles_min:
                problems.append(f"beetles_max ({self.beetles_max}) must be >= beetles_min ({self.beetles_min})")
            if self.max_height_m < self.min_height_m:
                problems.append(f"max_height_m ({self.max_height_m}) must be >= min_height_m ({self.min_height_m})")
            plants = self.hotspots + self.lookalike_plants
            if plants > MAX_PLANTS:
                problems.append(f"hotspots {self.hotspots} + lookalike_plants {self.lookalike_plants} = {plants} "
                                f"plants is more than MAX_PLANTS ({MAX_PLANTS}; vinescout.mission.pests.MAX_PLANTS): "
                                f"at most {max(MAX_PLANTS - self.lookalike_plants, 0)} hotspots with "
                                f"{self.lookalike_plants} look-alike plants")
            elif plants * self.beetles_max > MAX_BEETLES:
                problems.append(f"up to {plants * self.beetles_max} beetles ((hotspots {self.hotspots} + "
                                f"lookalike_plants {self.lookalike_plants}) x beetles_max {self.beetles_max}) is more "
                                f"than MAX_BEETLES ({MAX_BEETLES}; vinescout.mission.pests.MAX_BEETLES)")
        if problems:
            raise PestSpecError("pests: " + "; ".join(problems))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True, eq=False)
class Infestation:
    """Plants and beetles. Plant ``k`` is at ``plant_xy[k]`` on row ``plant_row[k]`` and
    hosts species ``plant_species[k]``; beetle ``i`` belongs to plant ``beetle_plant[i]``,
    sits at ``beetle_xyz[i]`` on the face whose outward normal is ``beetle_normal[i]``,
    with body length ``beetle_length_m[i]`` and heading ``beetle_angle_deg[i]`` (in the
    image plane)."""

    plant_xy: np.ndarray
    plant_row: np.ndarray
    plant_species: tuple[str, ...]
    beetle_plant: np.ndarray
    beetle_xyz: np.ndarray
    beetle_normal: np.ndarray
    beetle_length_m: np.ndarray
    beetle_angle_deg: np.ndarray

    @property
    def is_hotspot(self) -> np.ndarray:
        """Per plant: whether it hosts the pest (only these are true hotspots)."""
        return np.array([s in PEST_CLASSES for s in self.plant_species], dtype=bool)

    @property
    def hotspots_xy(self) -> np.ndarray:
        return self.plant_xy[self.is_hotspot]

    @property
    def beetle_species(self) -> tuple[str, ...]:
        return tuple(self.plant_species[k] for k in self.beetle_plant)

    def __len__(self) -> int:
        return int(len(self.beetle_xyz))

    def subset(self, plants: np.ndarray) -> "Infestation":
        """The plants with the given indices (and their beetles), renumbered from 0."""
        plants = np.asarray(plants, dtype=np.int64)
        remap = np.full(len(self.plant_xy), -1, dtype=np.int64)
        remap[plants] = np.arange(len(plants))
        keep = remap[self.beetle_plant] >= 0
        return Infestation(self.plant_xy[plants], self.plant_row[plants],
                           tuple(self.plant_species[k] for k in plants), remap[self.beetle_plant[keep]],
                           self.beetle_xyz[keep], self.beetle_normal[keep], self.beetle_length_m[keep],
                           self.beetle_angle_deg[keep])

    def plant_records(self) -> list[dict]:
        counts = np.bincount(self.beetle_plant, minlength=len(self.plant_xy))
        return [{"plant": k, "x": round(float(self.plant_xy[k, 0]), 3), "y": round(float(self.plant_xy[k, 1]), 3),
                 "row": int(self.plant_row[k]), "species": self.plant_species[k], "beetles": int(counts[k]),
                 "hotspot": self.plant_species[k] in PEST_CLASSES} for k in range(len(self.plant_xy))]


def empty_infestation() -> Infestation:
    z2, z3 = np.zeros((0, 2)), np.zeros((0, 3))
    zi = np.zeros(0, dtype=np.int64)
    return Infestation(z2, zi, (), zi, z3, z3, np.zeros(0), np.zeros(0))


def generate_pests(world: World, spec: PestSpec, rng: np.random.Generator) -> Infestation:
    """Draw ``spec.hotspots`` Popillia plants and ``spec.lookalike_plants`` look-alike
    plants on distinct spots of ``world``'s rows (uniform over the planted length), and
    their beetles.

    Plants keep ``end_clearance_m`` from the row ends and at least 2 m from each other
    (so that the 2 m hotspot rule never merges two truths). Raises ``PestSpecError`` when
    the rows cannot hold that many plants.
    """
    n_plants = spec.hotspots + spec.lookalike_plants
    if n_plants == 0:
        return empty_infestation()
    if not world.rows:
        raise PestSpecError(f"field {world.name!r} has no vine rows to put pests on")
    canopy = min(r.height for r in world.rows)
    if spec.max_height_m > canopy:  # a beetle above the canopy sits on nothing the camera model knows
        raise PestSpecError(f"pests: max_height_m ({spec.max_height_m:g} m) is above the canopy of field "
                            f"{world.name!r} ({canopy:g} m, its lowest row); beetles sit on the canopy, so "
                            f"keep the band [min_height_m, max_height_m] within 0-{canopy:g} m")
    starts = np.array([r.start for r in world.rows], dtype=float)
    ends = np.array([r.end for r in world.rows], dtype=float)
    lengths = np.linalg.norm(ends - starts, axis=1)
    usable = np.maximum(lengths - 2 * spec.end_clearance_m, 0.0)
    if usable.sum() <= 0:
        raise PestSpecError(f"field {world.name!r}: no row is longer than twice end_clearance_m "
                            f"({spec.end_clearance_m:g} m)")
    capacity = int(np.floor(usable / 2.0).sum()) + int((usable > 0).sum())
    if n_plants > capacity:
        raise PestSpecError(f"field {world.name!r} holds at most about {capacity} plants 2 m apart on its rows; "
                            f"{n_plants} asked (hotspots + lookalike_plants)")
    cum = np.concatenate([[0.0], np.cumsum(usable)])
    xy: list[np.ndarray] = []
    rows: list[int] = []
    along: list[float] = []
    for _attempt in range(50 * n_plants):
        if len(xy) == n_plants:
            break
        s = rng.uniform(0.0, cum[-1])
        r = int(np.searchsorted(cum, s, side="right") - 1)
        r = min(max(r, 0), len(world.rows) - 1)
        t = spec.end_clearance_m + (s - cum[r])
        p = starts[r] + (ends[r] - starts[r]) * (t / lengths[r])
        if xy and np.min(np.linalg.norm(np.asarray(xy) - p, axis=1)) < 2.0:
            continue
        xy.append(p)
        rows.append(r)
        along.append(t)
    if len(xy) < n_plants:
        raise PestSpecError(f"field {world.name!r}: could place only {len(xy)} of {n_plants} plants 2 m apart")
    species = [POPILLIA] * spec.hotspots + [LOOKALIKES[int(rng.integers(0, len(LOOKALIKES)))]
                                            for _ in range(spec.lookalike_plants)]
    plant_species = tuple(species[int(i)] for i in rng.permutation(n_plants))  # independent of where spots fell
    counts = rng.integers(spec.beetles_min, spec.beetles_max + 1, size=n_plants)
    b_plant = np.repeat(np.arange(n_plants), counts)
    n = len(b_plant)
    r_of = np.asarray(rows)[b_plant]
    u = (ends - starts) / lengths[:, None]
    nrm = np.column_stack([-u[:, 1], u[:, 0]])
    half = np.array([world.rows[r].canopy_width / 2.0 for r in range(len(world.rows))])
    off = np.clip(rng.normal(0.0, spec.spread_m, n), -2 * spec.spread_m - 1e-9, 2 * spec.spread_m + 1e-9)
    t_b = np.clip(np.asarray(along)[b_plant] + off, 0.0, lengths[r_of])
    side = np.where(rng.random(n) < 0.5, 1.0, -1.0)
    base = starts[r_of] + u[r_of] * t_b[:, None]
    normal = nrm[r_of] * side[:, None]
    face = base + normal * half[r_of][:, None]
    z = rng.uniform(spec.min_height_m, spec.max_height_m, n)
    lo = np.array([BODY_LENGTH_M[plant_species[k]][0] for k in b_plant])
    hi = np.array([BODY_LENGTH_M[plant_species[k]][1] for k in b_plant])
    length = lo + (hi - lo) * rng.random(n)
    angle = rng.uniform(0.0, 360.0, n)
    return Infestation(np.asarray(xy), np.asarray(rows, dtype=np.int64), plant_species, b_plant.astype(np.int64),
                       np.column_stack([face, z]), np.column_stack([normal, np.zeros(n)]), length, angle)


def infestation_from_world(world: World, spec: PestSpec, rng: np.random.Generator) -> Infestation:
    """The world's own hotspots (e.g. read from a field GeoJSON) as infested plants, each
    with a drawn cluster of beetles on the nearest row; look-alikes drawn as in
    ``generate_pests``."""
    if not world.hotspots:
        return generate_pests(world, spec, rng)
    if not world.rows:
        raise PestSpecError(f"field {world.name!r} has no vine rows to put pests on")
    pts = np.array([(h.x, h.y) for h in world.hotspots], dtype=float)
    starts = np.array([r.start for r in world.rows], dtype=float)
    ends = np.array([r.end for r in world.rows], dtype=float)
    d = ends - starts
    t = np.clip(np.einsum("pek,ek->pe", pts[:, None] - starts[None], d) / np.einsum("ek,ek->e", d, d), 0, 1)
    proj = starts[None] + t[..., None] * d[None]
    dist = np.linalg.norm(pts[:, None] - proj, axis=2)
    r = np.argmin(dist, axis=1)
    far = np.flatnonzero(dist[np.arange(len(pts)), r] > world.row_spacing)
    if len(far):
        i = int(far[0])
        raise PestSpecError(f"hotspot {i} at ({pts[i, 0]:g}, {pts[i, 1]:g}) is {dist[i, r[i]]:.2f} m from the "
                            f"nearest vine row, more than a row spacing ({world.row_spacing:g} m): beetles sit on vines")
    base = generate_pests(world, PestSpec(**{**spec.to_dict(), "hotspots": len(pts)}), rng)
    # move each drawn Popillia plant (with its beetles) onto a given hotspot
    pest = np.flatnonzero(base.is_hotspot)
    xyz = base.beetle_xyz.copy()
    plant_xy = base.plant_xy.copy()
    plant_row = base.plant_row.copy()
    normal = base.beetle_normal.copy()
    for j, k in enumerate(pest):
        target = proj[j, r[j]]
        members = np.flatnonzero(base.beetle_plant == k)
        u = d[r[j]] / np.linalg.norm(d[r[j]])
        nrm = np.array([-u[1], u[0]])
        half = world.rows[int(r[j])].canopy_width / 2.0
        rel_along = (xyz[members, :2] - plant_xy[k]) @ (d[base.plant_row[k]] / np.linalg.norm(d[base.plant_row[k]]))
        side = np.sign((normal[members, :2] @ nrm) + 1e-12)
        xyz[members, :2] = target + np.outer(rel_along, u) + np.outer(side * half, nrm)
        normal[members, :2] = np.outer(side, nrm)
        plant_xy[k], plant_row[k] = target, r[j]
    return Infestation(plant_xy, plant_row, base.plant_species, base.beetle_plant, xyz, normal,
                       base.beetle_length_m, base.beetle_angle_deg)
