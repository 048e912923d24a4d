"""Vineyard geometry: the world model, its generator, GeoJSON IO and rasterization."""

from vinescout.world.model import (
    BARREL_AREA, BARREL_HEIGHT, BARREL_RADIUS, MAX_COORDINATE, Circle, Field, Hotspot, VineRow, World, WorldError,
)
from vinescout.world.vineyard import (
    BLOCK_PRESETS, PRESETS, BlockLayout, VineyardSpec, block_rect, block_world, find_blocks, generate_blocks,
    generate_vineyard, preset, vineyard_in_field,
)

__all__ = [
    "BARREL_AREA", "BARREL_HEIGHT", "BARREL_RADIUS", "MAX_COORDINATE", "Circle", "Field", "Hotspot", "VineRow", "World",
    "WorldError", "PRESETS", "VineyardSpec", "generate_vineyard", "preset", "vineyard_in_field",
    "BLOCK_PRESETS", "BlockLayout", "block_rect", "block_world", "find_blocks", "generate_blocks",
]
