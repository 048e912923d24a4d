"""Sensing: the VL53L5CX ToF model, back-projection to the local map, detectable speed."""

from vinescout.sensing.localmap import LocalMap, LocalMapSpec, build_local_map, local_map_from_frame
from vinescout.sensing.speed import (
    PAPER_DISTANCES,
    PAPER_RANGE,
    PAPER_SIDES,
    max_detectable_speed,
    speed_grid,
    view_width,
)
from vinescout.sensing.tof import (
    RayScene,
    ToFFrame,
    ToFSensor,
    ToFSpec,
    ZoneStatus,
    cast_fan,
    cast_rays,
    zone_directions,
)

__all__ = [
    "LocalMap", "LocalMapSpec", "build_local_map", "local_map_from_frame",
    "PAPER_DISTANCES", "PAPER_RANGE", "PAPER_SIDES", "max_detectable_speed", "speed_grid", "view_width",
    "RayScene", "ToFFrame", "ToFSensor", "ToFSpec", "ZoneStatus", "cast_fan", "cast_rays", "zone_directions",
]
