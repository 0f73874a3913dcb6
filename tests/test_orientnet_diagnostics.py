"""OrientNet error diagnostics (``evaluation/orientnet_diagnostics.py``) on errors of known make-up."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from idol_lightning import geometry as G
from idol_lightning.calibration.magnetometer import fit_ellipsoid
from idol_lightning.evaluation import orientnet_diagnostics as D
from idol_lightning.inference import OrientationPredictor
from test_orientation_methods import checkpoint, synthetic_trajectory, traj  # noqa: F401 (fixtures)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _about(axis: int, angle: np.ndarray) -> np.ndarray:
    v = np.zeros((len(angle), 3))
    v[:, axis] = angle
    return G.from_rotvec(v)


def test_heading_and_tilt_errors_separate_a_turn_about_the_vertical_from_a_tilt(traj):  # noqa: F811
    n = len(traj)
    turn = np.linspace(-0.4, 0.4, n)
    q_turned = G.quat_mul(_about(2, turn), traj.q_gt)  # world-frame turn about the vertical
    np.testing.assert_allclose(D.heading_error(q_turned, traj.q_gt), turn, atol=1e-9)
    np.testing.assert_allclose(D.tilt_error(q_turned, traj.q_gt), 0.0, atol=1e-6)
    q_tilted = G.quat_mul(_about(0, np.full(n, 0.2)), traj.q_gt)  # a world-frame tilt of 0.2 rad
    np.testing.assert_allclose(D.tilt_error(q_tilted, traj.q_gt), 0.2, atol=1e-6)


class _LookupPredictor:
    """A memoryless 'network': its input is the sample index and it returns a fixed table's row."""

    def __init__(self, traj, q, sigma):
        self.q, self.sigma, self.cal = q, sigma, fit_ellipsoid(traj.mag)

    def inputs(self, traj):
        return np.arange(len(traj), dtype=np.float32)[:, None]

    def network(self, inputs):
        return torch.from_numpy(np.stack([self.q[a[:, 0].astype(int)] for a in inputs])), None, None

    def orientnet(self, traj):
        return self.q, (self.sigma**2 / 3)[:, None, None] * np.eye(3)

    def calibration_for(self, traj):
        return self.cal


def test_diagnose_reports_a_heading_only_error_that_sigma_tracks(traj):  # noqa: F811
    n = len(traj)
    error = 0.6 * np.sin(np.arange(n) / 150.0)
    q = G.quat_mul(_about(2, error), traj.q_gt)
    r = D.diagnose(_LookupPredictor(traj, q, np.abs(error) + 1e-3), [traj], reset_window=300)
    rms = np.sqrt(np.mean(error**2))
    assert r["rmse"] == pytest.approx(rms, rel=1e-6) and r["heading_rmse"] == pytest.approx(rms, rel=1e-6)
    assert r["tilt_rmse"] < 1e-6
    assert r["rmse_reset"] == pytest.approx(r["rmse"], rel=1e-9)  # no memory: restarts change nothing
    assert r["sigma_error_spearman"] > 0.99
    assert r["rmse_by_sigma_quantile"] == sorted(r["rmse_by_sigma_quantile"])
    assert r["large_share"] == pytest.approx(np.mean(np.abs(error) > D.LARGE_ERROR), abs=1e-9)
    # The synthetic field is undistorted: a compass with the true tilt is right up to the calibration.
    assert r["compass_heading_rmse"] < 0.05


def test_windowed_run_restarts_the_network_every_half_window(checkpoint):  # noqa: F811
    predictor = OrientationPredictor.from_checkpoint(checkpoint)
    traj = synthetic_trajectory(seconds=9.5)
    x = predictor.inputs(traj)
    window = 300
    q = D.windowed_orientnet(predictor, traj, window)
    fresh = lambda s: predictor.network([x[s:s + window]])[0][0].numpy()  # noqa: E731
    np.testing.assert_allclose(q[:window], fresh(0), atol=1e-6)
    np.testing.assert_allclose(q[300:450], fresh(150)[150:], atol=1e-6)
    np.testing.assert_allclose(q[-50:], fresh(len(x) - window)[-50:], atol=1e-6)  # the last window ends at N
    with pytest.raises(ValueError, match="window must be >= 2"):
        D.windowed_orientnet(predictor, traj, 1)
