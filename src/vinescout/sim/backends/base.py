"""The drone-backend interface: what the episode loop needs of a simulated (or real) drone.

A backend owns the true world (for collisions and sensing) and the dynamics. The loop
only sends velocity commands and reads state, frames and contacts, so a point-mass model,
a physics engine and a radio link to a real Crazyflie fit the same loop.
"""

from __future__ import annotations

from typing import Callable, Protocol, runtime_checkable

import numpy as np

from vinescout.geometry import Pose
from vinescout.sensing.tof import ToFFrame, ToFSpec
from vinescout.sim.types import DroneState, EpisodeConfig, VelocityCommand
from vinescout.world.model import World


@runtime_checkable
class DroneBackend(Protocol):
    name: str

    def reset(self, world: World, pose: Pose, config: EpisodeConfig, tof: ToFSpec,
              rng: np.random.Generator) -> DroneState:
        """Place the drone at ``pose`` (at rest) in ``world``; returns the initial state."""
        ...

    def step(self, cmd: VelocityCommand, dt: float) -> DroneState:
        """Advance the true state by ``dt`` seconds under ``cmd``."""
        ...

    def scan(self) -> ToFFrame:
        """One ToF frame at the current true pose (ranges with sensor noise)."""
        ...

    def collision(self) -> str | None:
        """What the drone's footprint touches now ('row 3', 'barrel 12', ...), or None."""
        ...


BackendFactory = Callable[[], DroneBackend]
BACKENDS: dict[str, BackendFactory] = {}


def register_backend(name: str) -> Callable[[BackendFactory], BackendFactory]:
    def deco(cls: BackendFactory) -> BackendFactory:
        old = BACKENDS.get(name)
        if old is not None and old is not cls and (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__):
            raise ValueError(f"backend name {name!r} is already registered")
        BACKENDS[name] = cls
        return cls

    return deco


def make_backend(name: str) -> DroneBackend:
    import importlib

    for mod in ("kinematic", "mujoco"):
        try:
            importlib.import_module(f"vinescout.sim.backends.{mod}")
        except ModuleNotFoundError as exc:
            if exc.name != f"vinescout.sim.backends.{mod}":
                raise
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; known: {', '.join(BACKENDS)}")
    return BACKENDS[name]()
