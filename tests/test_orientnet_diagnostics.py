"""OrientNet error diagnostics (``evaluation/orientnet_diagnostics.py``) on errors of known make-up."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from idol_lightning import geometry as G
from idol_lightning.calibration.magnetometer import fit_ellipsoid
from idol_lightning.methods import orientation as om
from idol_lightning.evaluation import orientnet_diagnostics as D
from idol_lightning.metrics.alignment import aligned_errors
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


class _TablePredictor:
    """A 'network' whose outputs for each trajectory (by name) are given: ``{name: (q, Σ)}``."""

    def __init__(self, outputs):
        self.outputs = outputs

    def orientnet(self, traj):
        return self.outputs[traj.meta.name]


class _TableEkf(om.OrientNetEkfMethod):
    """The EKF method on a :class:`_TablePredictor` instead of a checkpoint."""

    def __init__(self, outputs, **kwargs):
        super().__init__("no checkpoint", **kwargs)
        self._table = _TablePredictor(outputs)

    @property
    def predictor(self):
        return self._table


BIAS_STATE = {"bias_walk": 1e-10, "bias_sigma": 0.02, "gate": None}


def _with_stretch(traj, start, stop, error, seed):
    """The truth with 0.02 rad of noise per axis, and a heading error of ``error`` rad on ``[start, stop)``."""
    rng = np.random.default_rng(seed)
    q = G.boxplus(traj.q_gt, 0.02 * rng.standard_normal((len(traj), 3)))
    turn = np.zeros(len(traj))
    turn[start:stop] = error
    return G.quat_mul(_about(2, turn), q)


def test_oracle_covariance_is_the_squared_true_error_per_axis_above_the_floor(traj):  # noqa: F811
    n = len(traj)
    delta = np.zeros((n, 3))
    delta[:, 0], delta[:, 2] = 0.3, -0.004  # the second below the floor
    q_net = G.boxplus(traj.q_gt, -delta)  # so that q_gt ⊟ q_net = δ
    cov_net = np.broadcast_to(7.0 * np.eye(3), (n, 3, 3))
    q_gt = traj.q_gt.copy()
    q_gt[:10] = np.nan  # no truth there: the network's Σ stays
    cov = D.oracle_covariance(q_net, cov_net, q_gt, floor=0.01)
    np.testing.assert_allclose(cov[10:], np.diag([0.3**2, 0.01**2, 0.01**2])[None].repeat(n - 10, 0), rtol=1e-6)
    np.testing.assert_array_equal(cov[:10], cov_net[:10])
    with pytest.raises(ValueError, match="floor must be > 0"):
        D.oracle_covariance(q_net, cov_net, q_gt, floor=0.0)


def test_oracle_sigma_lets_the_ekf_ride_through_a_stretch_the_network_gets_wrong(traj):  # noqa: F811
    """q̂ is the truth but for a 0.8 rad heading error over 3 s; its Σ is a constant (0.05 rad)²: the
    EKF with that Σ follows the error, with the true error as Σ it keeps to the gyro there."""
    n = len(traj)
    q_net = _with_stretch(traj, 800, 1100, 0.8, seed=1)
    constant = np.broadcast_to(0.05**2 * np.eye(3), (n, 3, 3))
    method = _TableEkf({traj.meta.name: (q_net, constant)}, q_scale=1e-6, r_scale=1.0, gyro_bias=BIAS_STATE)
    r = D.oracle_sigma_ekf(method, [traj])
    assert r["own_sigma_rmse"] > 0.2  # the stretch comes through: 0.8 rad on 15 % of the steps
    assert r["oracle_rmse"] < 0.2 * r["own_sigma_rmse"]
    assert r["oracle_retuned"] is None  # no validation trajectories, no grid
    assert (r["q_scale"], r["r_scale"], r["floor"]) == (1e-6, 1.0, D.ORACLE_FLOOR)
    assert r["filter"] == om.describe_filter(BIAS_STATE) and "variant" not in r


def test_oracle_sigma_ekf_own_sigma_is_the_chosen_row_and_retunes_on_validation(traj, checkpoint):  # noqa: F811
    """With a real (tiny) OrientNet: the own-Σ figure is the RMSE of the chosen EKF row on the same
    steps, the oracle figures are finite, and the re-tuned cell is the grid's best on validation."""
    validation = synthetic_trajectory(name="building1/known/1", seconds=10.0, seed=1)
    method = om.OrientNetEkfChoiceMethod(checkpoint, variants={"paper": None, "bias": BIAS_STATE},
                                         tune={"q_scale": [1e-3, 1e-6], "r_scale": [1.0, 10.0]})
    method.tune_on([validation])
    r = D.oracle_sigma_ekf(method, [traj], [validation])
    errors = aligned_errors(traj, method(traj).q)
    assert r["own_sigma_rmse"] == pytest.approx(np.sqrt(np.nanmean(errors**2)), rel=1e-9)
    assert r["variant"] == method.tuning["variant"] and (r["q_scale"], r["r_scale"]) == (method.q_scale,
                                                                                         method.r_scale)
    retuned = r["oracle_retuned"]
    assert (retuned["q_scale"], retuned["r_scale"]) in method.tuning_cells()
    assert all(np.isfinite(v) and v >= 0 for v in (r["oracle_rmse"], retuned["rmse"], retuned["validation_rmse"]))
    q_val, cov_val = method.predictor.orientnet(validation)
    oracle_val = [(q_val, D.oracle_covariance(q_val, cov_val, validation.q_gt))]
    assert retuned["validation_rmse"] == pytest.approx(min(method.rmse_with([validation], oracle_val,
                                                                            method.tuning_cells()).values()))


def test_write_diagnostics_adds_the_oracle_rows_where_a_building_has_them(tmp_path):
    base = {"rmse": 0.3, "rmse_reset": 0.31, "reset_window": 400, "median": 0.1, "large_share": 0.04,
            "heading_rmse": 0.28, "tilt_rmse": 0.1, "compass_heading_rmse": 0.4, "heading_compass_corr": 0.3,
            "sigma_error_spearman": 0.4, "rmse_by_sigma_quantile": [0.1, 0.2, 0.3, 0.4, 0.5]}
    oracle = {"method": "orientnet_ekf_chosen", "filter": "bias state, no gate", "variant": "bias", "q_scale": 1e-7,
              "r_scale": 1.0, "floor": 0.01, "own_sigma_rmse": 0.125, "oracle_rmse": 0.05,
              "oracle_retuned": {"q_scale": 1e-6, "r_scale": 10.0, "validation_rmse": 0.04, "rmse": 0.045}}
    md = D.write_diagnostics({"building1": {**base, D.ORACLE: oracle}, "building2": base}, tmp_path)["md"].read_text()
    assert "| OrientNet + EKF (chosen), its own Σ: RMSE (rad) | 0.125 (bias, q 1e-07, r 1) | – |" in md
    assert "| OrientNet + EKF (chosen), Σ replaced by the true error (oracle): RMSE (rad) | 0.050 | – |" in md
    assert "re-tuned for it on validation: RMSE (rad) | 0.045 (q 1e-06, r 10) | – |" in md
    assert "floor 0.01 rad" in md and "orientnet_ekf_chosen's as tuned" in md
    assert "oracle" not in D.write_diagnostics({"building2": base}, tmp_path / "none")["md"].read_text()
