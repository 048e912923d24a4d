"""The pose estimate's error: what the planner is told against where the drone is.

Two models, one parameter apart (``EpisodeConfig.pose_noise_tau_s``):

* white (``tau = 0``, the default): every estimate draws a fresh error. The harshest
  case for a planner: at 50 Hz, 3 cm of error reads as ~2 m/s of velocity jitter, and a
  planner that anchors each new route at the estimate walks a hovering drone about at
  random.
* first-order Gauss-Markov (``tau > 0``): the error relaxes toward zero with time
  constant ``tau`` and keeps the same standard deviation,
  ``e(t + dt) = a e(t) + sigma sqrt(1 - a^2) n`` with ``a = exp(-dt / tau)``. This is
  how the error of a filtered estimate is usually modelled (the paper's drone is placed
  by tags or ultra-wideband, fused with the flow deck and IMU): slow, smooth, a bias
  that the map painted a moment ago shares with the drone.

Both draw three normals per estimate from the generator given, so a white run is the
same draw for draw as before the correlated model existed.
"""

from __future__ import annotations

import math

import numpy as np

from vinescout.geometry import Pose


class PoseError:
    """Stateful error source for one episode (x, y in metres, yaw in radians)."""

    def __init__(self, sigma_xy: float, sigma_yaw: float, tau_s: float, rng: np.random.Generator) -> None:
        self.sigma = np.array([sigma_xy, sigma_xy, sigma_yaw], dtype=float)
        self.tau = float(tau_s)
        self.rng = rng
        self._e: np.ndarray | None = None
        self._t = 0.0

    @property
    def exact(self) -> bool:
        return not self.sigma.any()

    def sample(self, t: float) -> np.ndarray:
        """The error (dx, dy, dyaw) of the estimate at time ``t`` (non-decreasing)."""
        n = self.rng.standard_normal(3)
        if self.tau == 0.0 or self._e is None:  # white, or the stationary start
            e = self.sigma * n
        else:
            a = math.exp(-max(t - self._t, 0.0) / self.tau)
            e = a * self._e + self.sigma * math.sqrt(1.0 - a * a) * n
        self._e, self._t = e, t
        return e

    def estimate(self, t: float, pose: Pose) -> Pose:
        """``pose`` as the estimator reports it at ``t`` (``pose`` itself when exact)."""
        if self.exact:
            return pose
        dx, dy, dyaw = self.sample(t)
        return Pose(pose.x + dx, pose.y + dy, pose.z, pose.yaw + dyaw)
