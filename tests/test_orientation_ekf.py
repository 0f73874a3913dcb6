"""IDOL's orientation EKF: exactness, fusion gain, consistency, gradients, batching, streaming."""
import math

import pytest
import torch

from idol_lightning import geometry as G
from idol_lightning.filters import OrientationEKF

DT = 0.01


def _truth(B: int, N: int, seed: int, dtype=torch.float64):
    """Smoothly varying body rates and the orientations they produce (``gyr[:, k]``: ``k−1 → k``)."""
    gen = torch.Generator().manual_seed(seed)
    t = torch.arange(N, dtype=dtype) * DT
    amp = torch.rand(B, 1, 3, generator=gen, dtype=dtype) + 0.3
    freq = torch.rand(B, 1, 3, generator=gen, dtype=dtype) * 0.5 + 0.1
    phase = torch.rand(B, 1, 3, generator=gen, dtype=dtype) * 6.0
    gyr = amp * torch.sin(2 * math.pi * freq * t[None, :, None] + phase)
    q0 = G.from_rotvec(torch.randn(B, 3, generator=gen, dtype=dtype))
    q = G.integrate_gyro(q0, gyr[:, 1:], DT)
    return gyr, q, gen


def _random_spd(B: int, sigmas, gen, dtype=torch.float64):
    """Anisotropic, correlated 3×3 covariances with the given principal standard deviations."""
    Q = G.to_rotmat(G.from_rotvec(torch.randn(B, 3, generator=gen, dtype=dtype)))
    D = torch.diag(torch.tensor(sigmas, dtype=dtype) ** 2)
    return Q @ D @ Q.transpose(-1, -2)


def _noisy_measurements(q, R, gen):
    """``q ⊞ v`` with ``v ~ N(0, R)``; ``R (B, 3, 3)`` fixed over time."""
    L = torch.linalg.cholesky(R)
    z = torch.randn(*q.shape[:2], 3, generator=gen, dtype=q.dtype)
    v = (L[:, None] @ z[..., None])[..., 0]
    return G.boxplus(q, v)


def _rms_angle(a, b):
    return G.boxminus(a, b).norm(dim=-1).pow(2).mean().sqrt().item()


def test_constant_rate_with_perfect_measurements_stays_exact():
    B, N = 2, 500
    omega = torch.tensor([[0.7, -0.4, 1.1], [0.0, 0.0, -2.0]], dtype=torch.float64)
    gyr = omega[:, None].expand(B, N, 3)
    q0 = G.from_rotvec(torch.tensor([[0.2, 0.1, -0.3], [1.0, 0.0, 0.5]], dtype=torch.float64))
    k = torch.arange(N, dtype=torch.float64)[None, :, None]
    truth = G.quat_mul(q0[:, None], G.from_rotvec(omega[:, None] * DT * k))
    R = 1e-4 * torch.eye(3, dtype=torch.float64).expand(B, N, 3, 3)
    for transport in (False, True):
        q, P = OrientationEKF(transport_covariance=transport)(gyr, DT, truth, R)
        assert G.boxminus(q, truth).norm(dim=-1).max() < 1e-5
        assert torch.allclose(q.norm(dim=-1), torch.ones(B, N, dtype=torch.float64), atol=1e-9)
        assert (torch.linalg.eigvalsh(P) > 0).all()


def test_fusion_beats_gyro_integration_and_raw_measurements():
    B, N = 3, 1500
    gyr, truth, gen = _truth(B, N, seed=1)
    bias = torch.tensor([0.03, -0.02, 0.025], dtype=torch.float64)
    gyr_meas = gyr + bias + 0.01 * torch.randn(gyr.shape, generator=gen, dtype=torch.float64)
    R = _random_spd(B, [0.04, 0.07, 0.1], gen)
    meas = _noisy_measurements(truth, R, gen)
    q, _ = OrientationEKF(q_scale=1e-6)(gyr_meas, DT, meas, R[:, None].expand(B, N, 3, 3), q0=truth[:, 0])
    gyro_only = G.integrate_gyro(truth[:, 0], gyr_meas[:, 1:], DT)
    err_ekf, err_gyro, err_meas = _rms_angle(q, truth), _rms_angle(gyro_only, truth), _rms_angle(meas, truth)
    assert err_ekf < 0.5 * err_meas, (err_ekf, err_meas)
    assert err_ekf < 0.5 * err_gyro, (err_ekf, err_gyro)


def test_covariance_is_consistent_when_noise_models_match():
    """Unbiased gyro with Q = (σ_g·dt)² and measurements with the true R: mean NEES ≈ 3."""
    B, N = 8, 800
    gyr, truth, gen = _truth(B, N, seed=2)
    sigma_g = 0.5
    gyr_meas = gyr + sigma_g * torch.randn(gyr.shape, generator=gen, dtype=torch.float64)
    R = _random_spd(B, [0.02, 0.05, 0.08], gen)
    meas = _noisy_measurements(truth, R, gen)
    ekf = OrientationEKF(q_scale=(sigma_g * DT) ** 2, transport_covariance=True)
    q, P = ekf(gyr_meas, DT, meas, R[:, None].expand(B, N, 3, 3))
    err = G.boxminus(truth, q)[:, 100:]  # x_true = x ⊞ δ
    nees = (err[..., None, :] @ torch.linalg.solve(P[:, 100:], err[..., None]))[..., 0, 0]
    assert 2.4 < nees.mean().item() < 3.6, nees.mean().item()


def test_gradients_reach_the_measurement_covariance():
    B, N = 2, 40
    gyr, truth, gen = _truth(B, N, seed=3, dtype=torch.float32)
    R = (_random_spd(B, [0.05, 0.1, 0.2], gen, dtype=torch.float32)[:, None].expand(B, N, 3, 3)).clone()
    R.requires_grad_(True)
    meas = _noisy_measurements(truth, R.detach()[:, 0], gen)
    q, P = OrientationEKF(q_scale=1e-4)(gyr + 0.05, DT, meas, R)
    loss = G.boxminus(q, truth).norm(dim=-1).mean() + P.diagonal(dim1=-2, dim2=-1).sum(-1).mean()
    loss.backward()
    assert torch.isfinite(R.grad).all()
    assert R.grad.abs().sum() > 0
    assert (R.grad[:, 1:].abs().sum(dim=(-1, -2)) > 0).all()  # every step contributes


def test_batch_equals_separate_runs_and_streaming_steps():
    B, N = 2, 120
    gyr, truth, gen = _truth(B, N, seed=4)
    R = _random_spd(B, [0.05, 0.1, 0.2], gen)[:, None].expand(B, N, 3, 3)
    meas = _noisy_measurements(truth, R[:, 0], gen)
    dt = torch.full((B, N), DT, dtype=torch.float64) * (1 + 0.1 * torch.rand(B, N, generator=gen, dtype=torch.float64))
    ekf = OrientationEKF(q_scale=1e-3, transport_covariance=True)
    q, P = ekf(gyr, dt, meas, R)
    for b in range(B):
        qb, Pb = ekf(gyr[b:b + 1], dt[b:b + 1], meas[b:b + 1], R[b:b + 1])
        torch.testing.assert_close(qb[0], q[b], rtol=0, atol=1e-12)
        torch.testing.assert_close(Pb[0], P[b], rtol=0, atol=1e-12)
    # Streaming with batch 1 reproduces the sequence call.
    x, Px = ekf.update(*ekf.initial_state(meas[:1, 0]), meas[:1, 0], R[:1, 0])
    for k in range(1, N):
        x, Px = ekf.step(x, Px, gyr[:1, k], dt[:1, k], meas[:1, k], R[:1, k])
    torch.testing.assert_close(x[0], q[0, -1], rtol=0, atol=1e-12)
    torch.testing.assert_close(Px[0], P[0, -1], rtol=0, atol=1e-12)


def test_masked_steps_are_pure_gyro_propagation_and_ignore_nan_measurements():
    B, N = 1, 60
    gyr, truth, gen = _truth(B, N, seed=5)
    R = 0.01 * torch.eye(3, dtype=torch.float64).expand(B, N, 3, 3).clone()
    meas = truth.clone()
    mask = torch.zeros(B, N, dtype=torch.bool)
    mask[:, 0] = True
    meas[:, 1:] = float("nan")
    R[:, 1:] = float("nan")
    q_scale = 1e-4
    P0 = torch.diag(torch.tensor([0.04, 0.01, 0.09], dtype=torch.float64))[None]
    ekf = OrientationEKF(q_scale=q_scale, transport_covariance=True)
    q, P = ekf(gyr, DT, meas, R, q0=truth[:, 0], P0=P0, update_mask=mask)
    assert torch.isfinite(q).all() and torch.isfinite(P).all()
    assert G.boxminus(q, truth).norm(dim=-1).max() < 1e-9  # exact gyro, exact start
    # Covariance transported through the composed increments: P_N = Cᵀ P_0 C + Σ_k C_kᵀ Q C_k.
    dq_total = G.quat_mul(G.quat_conj(truth[:, 0]), truth[:, -1])
    C = G.to_rotmat(dq_total)
    expected = C.transpose(-1, -2) @ P[:, 0] @ C + (N - 1) * q_scale * torch.eye(3, dtype=torch.float64)
    torch.testing.assert_close(P[:, -1], expected, rtol=1e-9, atol=1e-12)
    assert not torch.allclose(P[:, -1], P[:, 0] + (N - 1) * q_scale * torch.eye(3, dtype=torch.float64))


def test_bad_shapes_raise_clear_errors():
    ekf = OrientationEKF()
    gyr = torch.zeros(2, 5, 3)
    q = G.identity(2, 5)
    R = torch.eye(3).expand(2, 5, 3, 3)
    with pytest.raises(ValueError, match="meas_R"):
        ekf(gyr, 0.01, q, R[:, :4])
    with pytest.raises(ValueError, match="dt"):
        ekf(gyr, torch.full((2, 4), 0.01), q, R)
    with pytest.raises(ValueError, match="q_scale"):
        OrientationEKF(q_scale=-1.0)
