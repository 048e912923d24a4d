"""The pose estimate's error: white as before the correlated model existed (draw for
draw), and, with a correlation time, a drift of the same spread that relaxes as
exp(-dt / tau); the loop hands the planner that estimate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.sim.conftest import estimate_errors
from vinescout.errors import VinescoutError
from vinescout.geometry import Pose
from vinescout.sim import EpisodeConfig
from vinescout.sim.pose_error import PoseError


def _series(tau: float, sigma: float = 0.03, dt: float = 0.02, n: int = 50_000) -> np.ndarray:
    pe = PoseError(sigma, sigma / 2, tau, np.random.default_rng(1))
    return np.array([pe.sample(k * dt) for k in range(n)])


def test_white_error_is_sigma_times_the_generators_normals():
    pe = PoseError(0.03, 0.01, 0.0, np.random.default_rng(5))
    ref = np.random.default_rng(5)
    for t in (0.0, 0.02, 0.04):
        assert np.array_equal(pe.sample(t), np.array([0.03, 0.03, 0.01]) * ref.standard_normal(3))


def test_correlated_error_keeps_its_spread_and_relaxes_with_its_time_constant():
    e = _series(tau=0.5)
    x = e[:, 0]
    assert x.std() == pytest.approx(0.03, rel=0.1) and e[:, 2].std() == pytest.approx(0.015, rel=0.1)
    lag = int(0.5 / 0.02)  # one time constant
    assert np.corrcoef(x[:-1], x[1:])[0, 1] == pytest.approx(math.exp(-0.02 / 0.5), abs=0.01)
    assert np.corrcoef(x[:-lag], x[lag:])[0, 1] == pytest.approx(math.exp(-1.0), abs=0.05)
    white = _series(tau=0.0)[:, 0]
    assert abs(np.corrcoef(white[:-1], white[1:])[0, 1]) < 0.02


def test_an_exact_estimate_is_the_pose_and_draws_nothing():
    rng = np.random.default_rng(3)
    pe = PoseError(0.0, 0.0, 1.0, rng)
    pose = Pose(1.0, 2.0, 1.0, 0.5)
    assert pe.estimate(0.0, pose) is pose
    assert rng.standard_normal() == np.random.default_rng(3).standard_normal()


def test_the_loop_hands_the_planner_a_drifting_estimate_when_asked():
    drift = estimate_errors(EpisodeConfig(pose_noise_xy=0.05, pose_noise_tau_s=2.0))[0]
    white = estimate_errors(EpisodeConfig(pose_noise_xy=0.05))[0]
    assert len(drift) > 100 and np.corrcoef(drift[:-1], drift[1:])[0, 1] > 0.9
    assert abs(np.corrcoef(white[:-1], white[1:])[0, 1]) < 0.3


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_a_bad_correlation_time_is_refused(bad):
    with pytest.raises(VinescoutError, match="pose_noise_tau_s must be a finite number >= 0"):
        EpisodeConfig(pose_noise_xy=0.03, pose_noise_tau_s=bad)


def test_a_correlation_time_without_an_error_is_refused():
    with pytest.raises(VinescoutError, match=r"pose_noise_tau_s \(2 s\) is the correlation time of a pose error, "
                                             "but there is none"):
        EpisodeConfig(pose_noise_tau_s=2.0)
    EpisodeConfig(pose_noise_yaw=0.01, pose_noise_tau_s=2.0)
