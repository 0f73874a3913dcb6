"""The EKF with a gyro-bias state (``filters/gyro_bias_ekf.py``) against known truth."""
from __future__ import annotations

import numpy as np
import pytest

from idol_lightning import geometry as G
from idol_lightning.filters.gyro_bias_ekf import GyroBiasEKF

DT = 0.01


def _truth(n: int, seed: int, bias=(0.02, -0.01, 0.015)):
    """A device turning at smoothly varying rates; the gyro reads them plus a constant bias (rad/s)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    rate = np.stack([0.6 * np.sin(0.7 * t + p) for p in rng.uniform(0, 6, 3)], axis=1)
    q = G.integrate_gyro(G.from_rotvec(rng.normal(size=3)), rate[1:], np.full(n - 1, DT))
    return rate + np.asarray(bias), q, np.asarray(bias)


def _measurements(q, sigma, rng):
    noise = rng.normal(scale=sigma, size=(len(q), 3))
    return G.boxplus(q, noise), np.broadcast_to(sigma**2 * np.eye(3), (len(q), 3, 3))


def test_the_bias_is_learned_and_the_orientation_tracked():
    gyr, q_true, bias = _truth(3000, seed=0)
    rng = np.random.default_rng(1)
    meas, R = _measurements(q_true, 0.05, rng)
    q, P, b = GyroBiasEKF(q_scale=1e-7, bias_sigma=0.05)(gyr[None], np.full((1, 3000), DT), meas[None], R[None])
    assert np.abs(b[0, -1] - bias).max() < 3e-3  # rad/s
    err = G.angle_error(q_true, q[0])
    assert np.sqrt(np.mean(err[1000:] ** 2)) < 0.01  # far below the 0.05 rad per-axis measurement noise
    assert (np.linalg.eigvalsh(P[0, -1]) > 0).all()


def test_it_beats_the_paper_filter_on_a_biased_gyro_with_the_same_noise_settings():
    from idol_lightning.filters import OrientationEKF
    import torch

    gyr, q_true, _ = _truth(3000, seed=2)
    meas, R = _measurements(q_true, 0.1, np.random.default_rng(3))
    q_bias, _, _ = GyroBiasEKF(q_scale=1e-6)(gyr[None], np.full((1, 3000), DT), meas[None], R[None])
    q_plain, _ = OrientationEKF(q_scale=1e-6)(torch.from_numpy(gyr)[None], torch.full((1, 3000), DT, dtype=torch.float64),
                                              torch.from_numpy(meas)[None], torch.from_numpy(np.ascontiguousarray(R))[None])
    rms = lambda q: np.sqrt(np.mean(G.angle_error(q_true[500:], q[500:]) ** 2))  # noqa: E731
    assert rms(q_bias[0]) < 0.5 * rms(q_plain[0].numpy()), (rms(q_bias[0]), rms(q_plain[0].numpy()))


def test_batch_equals_separate_runs_and_masked_steps_only_propagate():
    runs = [_truth(400, seed=s) for s in (4, 5)]
    rng = np.random.default_rng(6)
    gyr = np.stack([r[0] for r in runs])
    meas_R = [_measurements(r[1], 0.05, rng) for r in runs]
    meas, R = np.stack([m for m, _ in meas_R]), np.stack([r for _, r in meas_R])
    mask = rng.random((2, 400)) > 0.3
    mask[:, 0] = True
    ekf = GyroBiasEKF(q_scale=1e-6)
    q, P, b = ekf(gyr, np.full((2, 400), DT), meas, R, update_mask=mask)
    for i in range(2):
        q_i, P_i, b_i = ekf(gyr[i:i + 1], np.full((1, 400), DT), meas[i:i + 1], R[i:i + 1], update_mask=mask[i:i + 1])
        np.testing.assert_allclose(q[i], q_i[0], atol=1e-12)
        np.testing.assert_allclose(P[i], P_i[0], atol=1e-15)
    # NaN measurements at masked steps never reach the state.
    meas_nan = meas.copy()
    meas_nan[~mask] = np.nan
    q_nan, _, _ = ekf(gyr, np.full((2, 400), DT), meas_nan, R, update_mask=mask)
    np.testing.assert_allclose(q_nan, q, atol=1e-12)


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="q_scale must be finite and >= 0"):
        GyroBiasEKF(q_scale=-1.0)
    with pytest.raises(ValueError, match="meas_q must be"):
        GyroBiasEKF()(np.zeros((1, 5, 3)), np.zeros((1, 5)), np.zeros((1, 4, 4)), np.zeros((1, 5, 3, 3)))


def test_the_gate_rides_out_a_heading_excursion_that_the_plain_update_follows():
    """OrientNet-like outliers: 1.5 s of measurements 1.2 rad off in heading, with the usual σ."""
    gyr, q_true, _ = _truth(3000, seed=7)
    meas, R = _measurements(q_true, 0.05, np.random.default_rng(8))
    burst = slice(2000, 2150)
    meas[burst] = G.quat_mul(G.from_rotvec(np.array([0.0, 0.0, 1.2])), meas[burst])
    run = lambda gate: GyroBiasEKF(q_scale=1e-7, gate=gate)(  # noqa: E731
        gyr[None], np.full((1, 3000), DT), meas[None], R[None])[0][0]
    worst = lambda q: G.angle_error(q_true[burst], q[burst]).max()  # noqa: E731
    assert worst(run(None)) > 0.3
    assert worst(run(16.27)) < 0.1
    # Away from the burst the gate changes little: inliers are rarely beyond it.
    calm = slice(500, 1900)
    np.testing.assert_allclose(G.angle_error(q_true[calm], run(16.27)[calm]),
                               G.angle_error(q_true[calm], run(None)[calm]), atol=0.02)


def test_the_gate_still_follows_a_persistent_disagreement():
    """A prior 1 rad off with an over-confident σ: a hard gate would reject every measurement."""
    gyr, q_true, _ = _truth(3000, seed=9, bias=(0.0, 0.0, 0.0))
    meas, R = _measurements(q_true, 0.05, np.random.default_rng(10))
    meas0 = meas.copy()
    meas0[0] = G.quat_mul(G.from_rotvec(np.array([0.0, 0.0, 1.0])), q_true[0])
    q, _, _ = GyroBiasEKF(q_scale=1e-7, init_sigma=0.05, gate=16.27)(gyr[None], np.full((1, 3000), DT),
                                                                     meas0[None], R[None])
    err = G.angle_error(q_true, q[0])
    assert err[1] > 0.5
    assert err[-500:].max() < 0.05
