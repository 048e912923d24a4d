"""The drone-backend interface: what the episode loop needs of a simulated (or real) drone.

A backend owns the true world (for collisions and sensing) and the dynamics. The loop
only sends velocity commands and reads state, frames and contacts, so a point-mass model,
a physics engine and a radio link to a real Crazyflie fit the same loop.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from vinescout.geometry import Pose
from vinescout.sensing.tof import ToFFrame, ToFSpec
from vinescout.sim.registry import Registry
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


BACKENDS = Registry("backend", ("vinescout.sim.backends.kinematic", "vinescout.sim.backends.mujoco"))


def register_backend(name: str):
    return BACKENDS.register(name)


def make_backend(name: str) -> DroneBackend:
    return BACKENDS.make(name)
