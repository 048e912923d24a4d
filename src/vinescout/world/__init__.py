"""Vineyard geometry: the world model, its generator, GeoJSON IO and rasterization."""

from vinescout.world.model import BARREL_AREA, BARREL_HEIGHT, BARREL_RADIUS, Circle, Hotspot, VineRow, World
from vinescout.world.vineyard import PRESETS, VineyardSpec, generate_vineyard, preset

__all__ = [
    "BARREL_AREA", "BARREL_HEIGHT", "BARREL_RADIUS", "Circle", "Hotspot", "VineRow", "World",
    "PRESETS", "VineyardSpec", "generate_vineyard", "preset",
]
