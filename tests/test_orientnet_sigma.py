"""OrientNet's covariance re-predicted from the inputs (``calibration/orientnet_sigma.py``) and the EKF
method that uses it, on synthetic errors whose make-up is known: the 'network' is wrong exactly
where the magnetic field is disturbed, and its own Σ does not say so."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from idol_lightning import geometry as G
from idol_lightning.calibration.magnetometer import fit_ellipsoid
from idol_lightning.calibration.orientnet_sigma import (FEATURES, FLOOR, SigmaModel, _trailing_mean, sigma_features,
                                                       tilt_heading, world_covariance)
from idol_lightning.methods import orientation as om
from idol_lightning.metrics.alignment import aligned_errors
from test_orientation_methods import synthetic_trajectory

BIAS_STATE = {"bias_walk": 1e-10, "bias_sigma": 0.02, "gate": None}
TUNE = {"q_scale": [1e-4, 1e-6], "r_scale": [1.0, 10.0]}


def _disturbed(name: str, seed: int, start: int, stop: int):
    """A synthetic trajectory whose field is pushed off by a 40 % anomaly on ``[start, stop)``, and a
    'network' output that is the truth (0.02 rad noise) but 0.6 rad off in heading there, with a
    constant Σ = (0.05 rad)² that does not flag it."""
    traj = synthetic_trajectory(name=name, seconds=30.0, seed=seed)
    cal = fit_ellipsoid(traj.mag[: 8 * 100])
    mag = traj.mag.copy()
    mag[start:stop] += 0.4 * cal.field_strength_uT * np.array([1.0, -0.5, 0.3])
    traj = dataclasses.replace(traj, mag=mag)
    rng = np.random.default_rng(seed + 10)
    q = G.boxplus(traj.q_gt, 0.02 * rng.standard_normal((len(traj), 3)))
    turn = np.zeros(len(traj))
    turn[start:stop] = 0.6
    q_net = G.quat_mul(G.from_rotvec(turn[:, None] * np.array([0.0, 0.0, 1.0])), q)
    return traj, q_net, np.broadcast_to(0.05**2 * np.eye(3), (len(traj), 3, 3)).copy(), cal


class _Predictor:
    def __init__(self, outputs):
        self.outputs = outputs  # {name: (q, Σ, calibration)}

    def orientnet(self, traj):
        return self.outputs[traj.meta.name][:2]

    def calibration_for(self, traj):
        return self.outputs[traj.meta.name][2]


class _OnTable:
    """Mixin: the method's 'network' is a :class:`_Predictor` over given outputs, not a checkpoint."""

    @property
    def predictor(self):
        return self._predictor


class _SigmaModelEkf(_OnTable, om.OrientNetEkfSigmaModelMethod):
    pass


class _Chosen(_OnTable, om.OrientNetEkfChoiceMethod):
    pass


def _method(cls, outputs, **kwargs):
    method = cls("no checkpoint", **kwargs)
    method._predictor = _Predictor(outputs)
    return method


def test_trailing_mean_uses_only_the_past():
    x = np.array([1.0, 3.0, 5.0, 7.0])
    np.testing.assert_allclose(_trailing_mean(x, 2), [1.0, 2.0, 4.0, 6.0])


def test_features_are_causal_and_finite():
    traj, q_net, cov, cal = _disturbed("building1/known/0", 0, 1500, 2200)
    f = sigma_features(traj, q_net, cov, cal, dip_ref=0.0)
    assert f.shape == (len(traj), len(FEATURES)) and np.isfinite(f).all()
    cut = 1000  # the features up to a step do not change when what follows changes
    later = dataclasses.replace(traj, mag=np.concatenate([traj.mag[:cut], traj.mag[cut:] * 2.0]))
    np.testing.assert_array_equal(sigma_features(later, q_net, cov, cal, 0.0)[:cut], f[:cut])
    field = FEATURES.index("field_norm_dev_1s")  # the anomaly shows in the field's magnitude
    assert f[1600:2200, field].mean() > f[200:1400, field].mean() + 2.0


def test_the_fitted_sigma_flags_the_disturbed_stretch_and_the_ekf_rides_through_it():
    """Fitted on one trajectory, tested on another: σ is large on the anomaly and small elsewhere, and the
    same EKF choice fed it beats the one fed OrientNet's constant Σ."""
    fit = _disturbed("building1/known/1", 1, 900, 1600)
    test = _disturbed("building1/known/2", 2, 1500, 2200)
    model = SigmaModel.fit([fit])
    sigma = np.sqrt(tilt_heading(world_covariance(test[1], model.covariance(*test))))
    assert sigma[1600:2200, 1].mean() > 5 * sigma[300:1400, 1].mean()  # the heading's σ on the anomaly
    assert sigma.min() >= FLOOR * (1 - 1e-9)
    assert model.describe()["weights"]["heading"]["field_norm_dev_1s"] > 0
    outputs = {t.meta.name: (q, cov, cal) for t, q, cov, cal in (fit, test)}
    variants = {"no_bias": {"bias_walk": 0.0, "bias_sigma": 0.0, "gate": None}, "bias": BIAS_STATE}
    sigma_model = _method(_SigmaModelEkf, outputs, variants=variants, tune=TUNE)
    chosen = _method(_Chosen, outputs, variants=variants, tune=TUNE)
    record = sigma_model.tune_on([fit[0]])
    chosen.tune_on([fit[0]])
    assert set(record["sigma_model"]["weights"]["tilt"]) == {*FEATURES, "bias"}
    rmse = {m.name: float(np.sqrt(np.nanmean(aligned_errors(test[0], m(test[0]).q) ** 2))) for m in (sigma_model, chosen)}
    assert rmse["orientnet_ekf_sigma_model"] < 0.5 * rmse["orientnet_ekf_chosen"], rmse


def test_the_method_refuses_to_run_before_its_model_is_fitted():
    traj, q, cov, cal = _disturbed("building1/known/0", 0, 100, 200)
    method = _method(_SigmaModelEkf, {traj.meta.name: (q, cov, cal)}, variants={"paper": None}, tune=TUNE)
    with pytest.raises(ValueError, match="tune_on"):
        method(traj)
    with pytest.raises(ValueError, match="ridge must be >= 0"):
        _method(_SigmaModelEkf, {}, variants={"paper": None}, tune=TUNE, ridge=-1.0)


def test_fit_needs_ground_truth():
    traj, q, cov, cal = _disturbed("building1/known/0", 0, 100, 200)
    with pytest.raises(ValueError, match="no trajectory with ground-truth"):
        SigmaModel.fit([(dataclasses.replace(traj, q_gt=None), q, cov, cal)])
