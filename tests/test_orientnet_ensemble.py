"""A deep ensemble of OrientNets as the EKF's measurement (``EnsembleMeasurements`` in
``methods/orientation/``): the moments of the members' mixture, and the EKF fed them,
on synthetic 'networks' whose errors are known: each is wrong in heading on a stretch where the
other is right, and neither one's own Σ says so."""
from __future__ import annotations

import numpy as np
import pytest

from idol_lightning import geometry as G
from idol_lightning.methods import orientation as om
from idol_lightning.metrics.alignment import aligned_errors
from test_orientation_methods import synthetic_trajectory

TUNE = {"q_scale": [1e-4, 1e-6], "r_scale": [1.0, 10.0]}
VARIANTS = {"no_bias": {"bias_walk": 0.0, "bias_sigma": 0.0, "gate": None},
            "bias": {"bias_walk": 1e-10, "bias_sigma": 0.02, "gate": None}}
SIGMA = 0.05  # rad, every synthetic network's own (constant) σ per axis


def _rms(traj, q) -> float:
    return float(np.sqrt(np.nanmean(aligned_errors(traj, q) ** 2)))


def test_identical_members_give_the_member_back():
    traj = synthetic_trajectory(seconds=5.0)
    rng = np.random.default_rng(0)
    cov = np.einsum("nij,nkj->nik", *(2 * [0.1 * rng.standard_normal((len(traj), 3, 3))])) + 1e-4 * np.eye(3)
    q, sigma = om.ensemble_moments(np.stack([traj.q_gt] * 3), np.stack([cov] * 3))
    np.testing.assert_allclose(G.angle_error(q, traj.q_gt), 0.0, atol=1e-7)
    np.testing.assert_allclose(sigma, cov, atol=1e-9)


def test_two_members_turned_apart_add_their_disagreement_about_that_axis():
    """Members ±θ about the world's vertical from the truth: the mean is the truth, and Σ̄ is each
    member's Σ (rotated into the mean's frame) plus θ² about the vertical, in the device frame."""
    traj = synthetic_trajectory(seconds=5.0)
    theta, up = 0.3, np.array([0.0, 0.0, 1.0])
    members = np.stack([G.quat_mul(G.from_rotvec(s * theta * up), traj.q_gt) for s in (1.0, -1.0)])
    cov = np.broadcast_to(np.diag([SIGMA**2, SIGMA**2, 4 * SIGMA**2]), (2, len(traj), 3, 3))
    q, sigma = om.ensemble_moments(members, cov)
    np.testing.assert_allclose(G.angle_error(q, traj.q_gt), 0.0, atol=1e-6)
    up_device = G.quat_rotate(G.quat_conj(traj.q_gt), up)  # the turn's axis in the device (tangent) frame
    spread = np.einsum("ni,nij,nj->n", up_device, sigma - np.mean([
        G.to_rotmat(G.quat_mul(G.quat_conj(q), m)) @ cov[0] @ np.swapaxes(G.to_rotmat(G.quat_mul(G.quat_conj(q), m)),
                                                                          -1, -2) for m in members], axis=0),
                       up_device)
    np.testing.assert_allclose(spread, theta**2, rtol=1e-6)
    assert np.trace(sigma, axis1=1, axis2=2).min() > theta**2


def test_moments_refuse_mismatched_shapes():
    with pytest.raises(ValueError, match=r"expected q \(K, N, 4\)"):
        om.ensemble_moments(np.zeros((2, 10, 4)), np.zeros((2, 9, 3, 3)))


class _Predictor:
    def __init__(self, outputs):
        self.outputs = outputs  # {trajectory name: (q, Σ)}

    def orientnet(self, traj):
        return self.outputs[traj.meta.name]


class _OnTable:
    """Mixin: the networks are :class:`_Predictor` s over given outputs, not checkpoints."""

    @property
    def predictor(self):
        return self._predictors[0]

    @property
    def predictors(self):
        return self._predictors


class _EnsembleEkf(_OnTable, om.OrientNetEkfEnsembleMethod):
    pass


class _Chosen(_OnTable, om.OrientNetEkfChoiceMethod):
    pass


def _networks(names_seeds):
    """Two synthetic networks over each trajectory: the truth with 0.02 rad of noise, network 0 turned
    0.6 rad in heading on the trajectory's first stretch and network 1 on its second, Σ = σ² I."""
    trajectories, outputs = [], ({}, {})
    for name, seed in names_seeds:
        traj = synthetic_trajectory(name=name, seconds=30.0, seed=seed)
        rng = np.random.default_rng(seed + 10)
        for member, (start, stop) in enumerate([(600, 1300), (1700, 2400)]):
            turn = np.zeros(len(traj))
            turn[start:stop] = 0.6
            q = G.boxplus(traj.q_gt, 0.02 * rng.standard_normal((len(traj), 3)))
            q = G.quat_mul(G.from_rotvec(turn[:, None] * np.array([0.0, 0.0, 1.0])), q)
            outputs[member][name] = (q, np.broadcast_to(SIGMA**2 * np.eye(3), (len(traj), 3, 3)).copy())
        trajectories.append(traj)
    return trajectories, [_Predictor(o) for o in outputs]


def _method(cls, predictors, **kwargs):
    method = cls("network 0", variants=VARIANTS, tune=TUNE, **kwargs)
    method._predictors = predictors
    return method


def test_the_ensemble_ekf_leans_on_the_gyro_where_its_networks_disagree():
    """Chosen on one trajectory, scored on another: fed the ensemble, the same EKF choice beats the one
    fed network 0 alone by more than half, and the ensemble's mean alone is already better than network 0."""
    (fit, test), predictors = _networks([("building1/known/1", 1), ("building1/known/2", 2)])
    ensemble = _method(_EnsembleEkf, predictors, members=["network 1"])
    single = _method(_Chosen, predictors[:1])
    record = ensemble.tune_on([fit])
    single.tune_on([fit])
    assert set(record["variants"]) == set(VARIANTS)
    q_mean, cov_mean = ensemble.measurements(test)
    assert _rms(test, q_mean) < 0.8 * _rms(test, predictors[0].orientnet(test)[0])
    variance = np.trace(cov_mean, axis1=1, axis2=2)
    assert variance[700:1200].mean() > 10 * variance[2600:].mean()  # the disagreement shows in Σ̄
    rmse = {m.name: _rms(test, m(test).q) for m in (ensemble, single)}
    assert rmse["orientnet_ekf_chosen_ensemble"] < 0.5 * rmse["orientnet_ekf_chosen"], rmse


def test_an_ensemble_needs_members():
    with pytest.raises(ValueError, match="members is empty"):
        om.OrientNetEnsembleMethod("a.ckpt")


def test_an_ensemble_row_takes_its_members_from_its_ensemble_runs():
    """``ensemble_runs: [NAME]`` fills ``members`` from ``checkpoints['orientnet@NAME']``; without that
    checkpoint the row is skipped (as a learned row without its network)."""
    cfg = {"orientnet_ensemble": {"_target_": "idol_lightning.methods.orientation.OrientNetEnsembleMethod",
                                  "checkpoint": None, "ensemble_runs": ["orientnet_seed1"], "opt_in": True}}
    assert om.instantiate_methods(cfg, {"orientnet": "a.ckpt"}) == []
    (method,) = om.instantiate_methods(cfg, {"orientnet": "a.ckpt", "orientnet@orientnet_seed1": "b.ckpt"})
    assert (method.name, method.checkpoint, method.members) == ("orientnet_ensemble", "a.ckpt", ["b.ckpt"])
