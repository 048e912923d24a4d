"""A mission's settings from a TOML file: everything the command line does not name.

Layout (every section and key optional; the defaults are ``MissionConfig``'s)::

    [mission]     seed, layout, barrel_percent, drones, planner, backend, merge_radius_m,
                  match_radius_m, min_detections, species_vote, reflights, swap_s
    [coverage]    CoverageSpec fields (aisles_per_pass, waypoint_spacing, ...)
    [episode]     EpisodeConfig fields (battery_s, cruise_speed, pose_noise_xy, ...)
    [pests]       PestSpec fields (hotspots, lookalike_plants, beetles_min, ...)
    [detection]   DetectionSettings fields (model, score, empty_frames, ...)
    [tractor]     TractorSettings fields (speed, treatment_s, tractors, capacity, ...)
    [[camera]]    one table per camera of the rig (CameraSpec fields); none: the default rig

An unknown section or key, or a value of the wrong type, is an error naming the file,
the section and the key: a typo must not silently fall back to a default.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

from vinescout.errors import VinescoutError
from vinescout.io import read_toml
from vinescout.mission.explore import DetectionSettings
from vinescout.mission.pests import PestSpec
from vinescout.mission.run import MissionConfig, TractorSettings
from vinescout.planning.coverage import CoverageSpec
from vinescout.sensing.camera import CameraSpec
from vinescout.sim.types import EpisodeConfig

MAX_CONFIG_BYTES = 1 << 20
"""Largest TOML file read (a mission's settings fit in a few KiB)."""

_SECTIONS: dict[str, type] = {"coverage": CoverageSpec, "episode": EpisodeConfig, "pests": PestSpec,
                              "detection": DetectionSettings, "tractor": TractorSettings}
_MISSION_KEYS = ("seed", "layout", "barrel_percent", "drones", "planner", "backend", "merge_radius_m",
                 "match_radius_m", "min_detections", "species_vote", "reflights", "swap_s")


class ConfigFileError(VinescoutError):
    """A TOML mission file that cannot be used; the message names file, section and key."""


def _fields(cls: type) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cls)}


def _build(cls: type, table: Any, where: str, base: Any = None) -> Any:
    if not isinstance(table, dict):
        raise ConfigFileError(f"{where} must be a table of keys, got {type(table).__name__}")
    known = _fields(cls)
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise ConfigFileError(f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    values = dict(table)
    for k, v in values.items():
        if isinstance(v, (dict, list)):
            raise ConfigFileError(f"{where}.{k} must be a single value, got a {type(v).__name__}")
    try:
        return dataclasses.replace(base, **values) if base is not None else cls(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigFileError(f"{where}: {exc}") from None


def load_config(path: str | os.PathLike, base: MissionConfig = MissionConfig()) -> MissionConfig:
    """``base`` with the settings of the TOML file at ``path``."""
    p = Path(path)
    data = read_toml(p, error=ConfigFileError, max_bytes=MAX_CONFIG_BYTES,
                     limit_name="vinescout.mission.config.MAX_CONFIG_BYTES")
    allowed = {"mission", "camera", *_SECTIONS}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigFileError(f"{p}: unknown section(s) {', '.join(unknown)}; known: {', '.join(sorted(allowed))}")
    changes: dict[str, Any] = {}
    mission = data.get("mission", {})
    if not isinstance(mission, dict):
        raise ConfigFileError(f"{p}: [mission] must be a table")
    bad = sorted(set(mission) - set(_MISSION_KEYS))
    if bad:
        raise ConfigFileError(f"{p}: [mission]: unknown key(s) {', '.join(bad)}; known: {', '.join(_MISSION_KEYS)}")
    changes.update(mission)
    for name, cls in _SECTIONS.items():
        if name in data:
            changes[name] = _build(cls, data[name], f"{p}: [{name}]", getattr(base, name))
    if "camera" in data:
        cams = data["camera"]
        if not isinstance(cams, list) or not cams:
            raise ConfigFileError(f"{p}: [[camera]] must be one or more tables (write [[camera]] per camera)")
        changes["rig"] = tuple(_build(CameraSpec, c, f"{p}: [[camera]] {i + 1}") for i, c in enumerate(cams))
    try:
        return dataclasses.replace(base, **changes)
    except (TypeError, ValueError) as exc:
        raise ConfigFileError(f"{p}: {exc}") from None
