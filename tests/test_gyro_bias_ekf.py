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


# ---------------------------------------------------------------- the differentiable (torch) filter


def _excursion_case(n: int = 600):
    """A biased gyro and measurements with a 1.5 s, 1.2 rad heading excursion (beyond any gate)."""
    gyr, q_true, _ = _truth(n, seed=11)
    meas, R = _measurements(q_true, 0.05, np.random.default_rng(12))
    burst = slice(200, 350)
    meas[burst] = G.quat_mul(G.from_rotvec(np.array([0.0, 0.0, 1.2])), meas[burst])
    return gyr, np.full(n, DT), meas, np.ascontiguousarray(R)


@pytest.mark.usefixtures("one_torch_thread")
@pytest.mark.parametrize("gate, softness", [(None, 0.0), (16.27, 0.0), (16.27, 0.1)])
def test_the_torch_filter_matches_the_numpy_one(gate, softness):
    """The torch reference path (with a gradient) against GyroBiasEKF at the same settings, gate off and
    on: equal to float64 rounding (1e-12 rad, 1e-15 rad², 1e-12 rad/s), masked steps included."""
    import torch

    from idol_lightning.filters.gyro_bias_ekf import DifferentiableGyroBiasEKF

    arrays = _excursion_case()
    mask = np.random.default_rng(13).random(len(arrays[1])) > 0.2
    mask[0] = True
    tensors = [torch.from_numpy(a)[None] for a in arrays]
    tensors[2].requires_grad_(True)  # the reference path
    ekf = DifferentiableGyroBiasEKF(q_scale=1e-6, gate=gate, gate_softness=softness)
    q, P, b = ekf.states(*tensors, update_mask=torch.from_numpy(mask)[None])
    q_np, P_np, b_np = GyroBiasEKF(q_scale=1e-6, gate=gate, gate_softness=softness)(
        *(a[None] for a in arrays), update_mask=mask[None])
    assert G.angle_error(q[0].detach().numpy(), q_np[0]).max() < 1e-12
    np.testing.assert_allclose(P.detach().numpy(), P_np, atol=1e-15)
    np.testing.assert_allclose(b.detach().numpy(), b_np, atol=1e-12)
    # Without a gradient it runs the numpy filter itself.
    q_fast, _ = ekf(*(t.detach() for t in tensors), update_mask=torch.from_numpy(mask)[None])
    np.testing.assert_array_equal(q_fast.numpy(), q_np)


def test_the_smooth_gate_tends_to_the_soft_gate():
    """The smooth gate's output approaches the kinked soft gate's as τ → 0 (measured on the excursion
    case: 1.4e-3 rad at τ = 0.1, 3e-5 at 0.01); at τ = 0.1 it stays within 5e-3 rad, and both differ
    from the ungated filter by far more."""
    arrays = [a[None] for a in _excursion_case()]
    run = lambda **gate: GyroBiasEKF(q_scale=1e-6, **gate)(*arrays)[0][0]  # noqa: E731
    kinked = run(gate=16.27)
    gaps = [G.angle_error(run(gate=16.27, gate_softness=tau), kinked).max() for tau in (0.3, 0.1, 0.01)]
    assert gaps[0] > gaps[1] > gaps[2] and gaps[1] < 5e-3 and gaps[2] < 1e-4, gaps
    assert G.angle_error(run(gate=None), kinked).max() > 0.2


@pytest.mark.usefixtures("one_torch_thread")
def test_gradients_of_the_torch_filter_are_finite_and_correct():
    """torch.autograd.gradcheck (float64, finite differences) of q, P and b with respect to OrientNet's
    q and Σ (through a Cholesky factor, so Σ stays positive definite), smooth gate on, on a tiny case
    whose measurements lie mostly beyond the gate."""
    import torch

    from idol_lightning.filters.gyro_bias_ekf import DifferentiableGyroBiasEKF

    g = torch.Generator().manual_seed(0)
    B, N = 2, 6
    gyr = 0.5 * torch.randn(B, N, 3, generator=g, dtype=torch.float64)
    dt = torch.full((B, N), DT, dtype=torch.float64)
    meas_q = torch.nn.functional.normalize(torch.randn(B, N, 4, generator=g, dtype=torch.float64), dim=-1)
    chol = 0.05 * torch.randn(B, N, 3, 3, generator=g, dtype=torch.float64)
    ekf = DifferentiableGyroBiasEKF(q_scale=1e-4, bias_sigma=0.05, gate=11.34, gate_softness=0.1)
    ungated = DifferentiableGyroBiasEKF(q_scale=1e-4, bias_sigma=0.05)

    def states(meas_q, chol, ekf=ekf):
        R = chol @ chol.transpose(-1, -2) + 1e-3 * torch.eye(3, dtype=torch.float64)
        return ekf.states(gyr, dt, meas_q, R)

    inputs = (meas_q.requires_grad_(True), chol.requires_grad_(True))
    assert torch.autograd.gradcheck(states, inputs, eps=1e-6, atol=1e-5, rtol=1e-4)
    assert (states(*inputs)[0] - states(*inputs, ekf=ungated)[0]).abs().max() > 1e-2  # the gate was active
    loss = sum(out.square().sum() for out in states(*inputs))
    grads = torch.autograd.grad(loss, inputs)
    assert all(torch.isfinite(gr).all() and gr.abs().sum() > 0 for gr in grads)


def _tilt_and_heading(q, q_true):
    """Per step: the angle between predicted and true vertical (rad), and the rotation about the world
    vertical of the error ``R·R_trueᵀ`` (rad; the whole error where the tilt is right)."""
    R, R_true = G.to_rotmat(q), G.to_rotmat(q_true)
    tilt = np.arccos(np.clip(np.einsum("ni,ni->n", R[:, 2, :], R_true[:, 2, :]), -1.0, 1.0))
    E = R @ R_true.transpose(0, 2, 1)
    return tilt, np.arctan2(E[:, 1, 0], E[:, 0, 0])


def test_the_accelerometer_update_removes_a_tilt_error_and_leaves_the_heading():
    """A still device, OrientNet 10° off in tilt and 0.3 rad off in heading at every step (its Σ:
    0.3 rad): the accelerometer (σ 0.2 m/s², about 0.02 rad of tilt) pulls the tilt to within
    10°·0.02²/(0.02² + 0.3²) ≈ 0.05° of the truth, the heading stays OrientNet's."""
    n = 1500
    q_true = np.broadcast_to(G.from_rotvec(np.array([0.3, -0.2, 1.0])), (n, 4)).copy()
    error = G.from_rotvec(np.array([0.0, 0.0, 0.3])), G.from_rotvec(np.array([np.radians(10.0), 0.0, 0.0]))
    meas = G.quat_mul(G.quat_mul(*error)[None], q_true)  # world frame: 0.3 rad of yaw after 10° about x
    meas_R = np.broadcast_to((0.3**2) * np.eye(3), (n, 3, 3))
    acc = G.to_rotmat(q_true)[:, 2, :] * 9.80665  # gravity's specific force in the device frame
    args = (np.zeros((1, n, 3)), np.full((1, n), DT), meas[None], meas_R[None])
    plain = GyroBiasEKF(q_scale=1e-6, bias_walk=0.0, bias_sigma=0.0)(*args)[0][0]
    tilted = GyroBiasEKF(q_scale=1e-6, bias_walk=0.0, bias_sigma=0.0, accel_sigma=0.2)(*args, acc=acc[None])[0][0]
    tilt_plain, _ = _tilt_and_heading(plain, q_true)
    tilt, heading = _tilt_and_heading(tilted, q_true)
    assert np.degrees(tilt_plain[-100:]).min() > 9.0
    assert np.degrees(tilt[-100:]).max() < 0.2
    np.testing.assert_allclose(heading[-100:], 0.3, atol=0.01)


def test_the_accelerometer_gate_skips_accelerating_and_clipped_steps():
    """Steps whose ‖a‖ is far from g (a shake, or an axis clipped at 2 g) change nothing; an
    infinite σ switches the update off for that sequence of the batch."""
    n = 400
    rng = np.random.default_rng(3)
    q_true = np.broadcast_to(G.from_rotvec(np.array([0.5, 0.1, -0.4])), (n, 4)).copy()
    meas, meas_R = _measurements(q_true, 0.1, rng)
    acc = G.to_rotmat(q_true)[:, 2, :] * 9.80665 * 2.5  # every step 2.5 g: rejected
    args = (np.zeros((2, n, 3)), np.full((2, n), DT), np.stack([meas] * 2), np.stack([meas_R] * 2))
    plain = GyroBiasEKF()(*args)[0]
    gated = GyroBiasEKF(accel_sigma=[0.5, np.inf], accel_gate=1.0)(*args, acc=np.stack([acc] * 2))[0]
    np.testing.assert_allclose(gated, plain, atol=1e-12)
    ungated = GyroBiasEKF(accel_sigma=[0.5, np.inf], accel_gate=np.inf)(*args, acc=np.stack([acc] * 2))[0]
    assert np.abs(ungated[0] - plain[0]).max() > 1e-3  # the first sequence now uses the (wrong) reading
    np.testing.assert_allclose(ungated[1], plain[1], atol=1e-12)  # σ = inf: no update


def test_the_accelerometer_update_needs_acc():
    ekf = GyroBiasEKF(accel_sigma=1.0)
    with pytest.raises(ValueError, match="accel_sigma is set, so acc must be"):
        ekf(np.zeros((1, 5, 3)), np.full((1, 5), DT), np.tile([1.0, 0, 0, 0], (1, 5, 1)),
            np.broadcast_to(np.eye(3), (1, 5, 3, 3)))
    with pytest.raises(ValueError, match="accel_sigma"):
        GyroBiasEKF(accel_sigma=-1.0)
