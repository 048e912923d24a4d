"""The hotspot map: geo-referenced detections merged into hotspots, and the score of a
hotspot map against the true infested plants.

Merging is single-linkage clustering with a distance cut: detections closer than
``radius`` (chained) form one hotspot, placed at the score-weighted centroid and counted
by its detections. It suits beetles that aggregate on host plants: many detections of
one plant from several frames and poses land within a metre of each other. Look-alike
detections then vote (:func:`lookalike_votes`): each joins the hotspot of the nearest pest
detection within ``radius``, so a look-alike plant whose beetles the detector calls
Popillia in one frame of ten is seen to be one. Scoring uses
the rules stated for the mission report: a true hotspot is *found* when a reported
hotspot lies within ``match_radius`` (2 m) of it; a reported hotspot is *false* when no
true hotspot lies within ``match_radius`` of it. Neither side is one-to-one: two reported
hotspots on one plant make no false alarm, one reported hotspot between two plants
finds both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from vinescout.errors import VinescoutError

MAX_DETECTIONS = 5_000_000
"""Detections a merge accepts (a mission's frames give thousands)."""


@dataclass(frozen=True, eq=False)
class HotspotMap:
    """Merged hotspots: centres (K, 2) in metres, detections per hotspot, summed scores,
    and for each input detection the hotspot it joined."""

    xy: np.ndarray
    detections: np.ndarray
    score: np.ndarray
    members: np.ndarray

    def __len__(self) -> int:
        return int(len(self.xy))


def _points(xy: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(xy, dtype=float)
    if a.size == 0:
        return np.zeros((0, 2))
    if a.ndim != 2 or a.shape[1] != 2:
        raise VinescoutError(f"{name} must be an (N, 2) array of x, y in metres, got shape {a.shape}")
    if not np.isfinite(a).all():
        i = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
        raise VinescoutError(f"{name}[{i}] is not finite: {a[i].tolist()}")
    return a


def lookalike_votes(hotspots: HotspotMap, pest_xy: np.ndarray, other_xy: np.ndarray, *,
                    radius: float = 1.0) -> np.ndarray:
    """Per hotspot of ``hotspots`` (merged from ``pest_xy``), the detections of other
    species in ``other_xy`` whose nearest pest detection within ``radius`` belongs to it."""
    p = _points(pest_xy, "pest detections")
    o = _points(other_xy, "other detections")
    if len(p) != len(hotspots.members):
        raise VinescoutError(f"{len(p)} pest detections for a hotspot map merged from {len(hotspots.members)}")
    if not (math.isfinite(radius) and radius > 0):
        raise VinescoutError(f"radius must be a finite distance > 0 m, got {radius}")
    votes = np.zeros(len(hotspots), dtype=int)
    if len(p) == 0 or len(o) == 0:
        return votes
    dist, nearest = cKDTree(p).query(o, distance_upper_bound=radius)
    near = np.isfinite(dist)
    np.add.at(votes, hotspots.members[nearest[near]], 1)
    return votes


def merge_detections(xy: np.ndarray, scores: np.ndarray | None = None, *, radius: float = 1.0) -> HotspotMap:
    """Cluster detections (N, 2) whose chained distance is below ``radius`` metres."""
    p = _points(xy, "detections")
    if not (math.isfinite(radius) and radius > 0):
        raise VinescoutError(f"radius must be a finite distance > 0 m, got {radius}")
    if len(p) > MAX_DETECTIONS:
        raise VinescoutError(f"{len(p)} detections to merge, more than the limit of {MAX_DETECTIONS}")
    w = np.ones(len(p)) if scores is None else np.asarray(scores, dtype=float)
    if w.shape != (len(p),) or not np.isfinite(w).all() or (w < 0).any():
        raise VinescoutError(f"scores must be {len(p)} finite values >= 0, got shape {w.shape}")
    if len(p) == 0:
        return HotspotMap(np.zeros((0, 2)), np.zeros(0, int), np.zeros(0), np.zeros(0, int))
    pairs = cKDTree(p).query_pairs(radius, output_type="ndarray")
    from scipy.sparse import coo_matrix

    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p), len(p)))
    k, labels = connected_components(graph, directed=False)
    count = np.bincount(labels, minlength=k)
    wsum = np.bincount(labels, weights=w, minlength=k)
    safe = np.where(wsum > 0, wsum, 1.0)
    wx = np.where(wsum > 0, np.bincount(labels, weights=w * p[:, 0], minlength=k) / safe,
                  np.bincount(labels, weights=p[:, 0], minlength=k) / count)
    wy = np.where(wsum > 0, np.bincount(labels, weights=w * p[:, 1], minlength=k) / safe,
                  np.bincount(labels, weights=p[:, 1], minlength=k) / count)
    return HotspotMap(np.column_stack([wx, wy]), count, wsum, labels)


@dataclass(frozen=True)
class HotspotScore:
    true: int
    reported: int
    found: int
    false: int

    @property
    def recall(self) -> float:
        """Found / true; 1.0 when there is nothing to find."""
        return self.found / self.true if self.true else 1.0

    @property
    def precision(self) -> float:
        """(Reported - false) / reported; 1.0 when nothing was reported."""
        return (self.reported - self.false) / self.reported if self.reported else 1.0

    def to_dict(self) -> dict:
        return {"hotspots_true": self.true, "hotspots_reported": self.reported, "hotspots_found": self.found,
                "hotspots_false": self.false, "recall": round(self.recall, 4), "precision": round(self.precision, 4)}


def match_hotspots(true_xy: np.ndarray, reported_xy: np.ndarray, *,
                   match_radius: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """(found, false): per true hotspot whether a reported one lies within
    ``match_radius``; per reported hotspot whether no true one does (module docstring)."""
    t = _points(true_xy, "true hotspots")
    r = _points(reported_xy, "reported hotspots")
    if not (math.isfinite(match_radius) and match_radius > 0):
        raise VinescoutError(f"match_radius must be a finite distance > 0 m, got {match_radius}")
    if len(t) == 0 or len(r) == 0:
        return np.zeros(len(t), dtype=bool), np.ones(len(r), dtype=bool)
    bound = float(np.nextafter(match_radius, math.inf))  # the tree's bound is strict; the rule is <=
    d_true, _ = cKDTree(r).query(t, distance_upper_bound=bound)
    d_rep, _ = cKDTree(t).query(r, distance_upper_bound=bound)
    return np.isfinite(d_true), ~np.isfinite(d_rep)


def score_hotspots(true_xy: np.ndarray, reported_xy: np.ndarray, *, match_radius: float = 2.0) -> HotspotScore:
    """Found and false hotspots under the ``match_radius`` rule (see the module docstring)."""
    found, false = match_hotspots(true_xy, reported_xy, match_radius=match_radius)
    return HotspotScore(len(found), len(false), int(found.sum()), int(false.sum()))
