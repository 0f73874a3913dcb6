"""IDOL's orientation EKF: exactness, fusion gain, consistency, gradients, batching, streaming, and
the fast (no-gradient, CPU) path against the differentiable reference."""
import math

import pytest
import torch

from idol_lightning import geometry as G
from idol_lightning.filters import OrientationEKF
from idol_lightning.filters import orientation_ekf as ekf_module

DT = 0.01
PATHS = ("fast", "reference")


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def run(ekf: OrientationEKF, path: str, gyr, dt, meas_q, meas_R, q0=None, P0=None, update_mask=None):
    """``ekf.forward`` through the chosen implementation."""
    dt = torch.as_tensor(dt, dtype=gyr.dtype)
    mask = None if update_mask is None else update_mask.to(torch.bool)
    impl = ekf._forward_fast if path == "fast" else ekf._forward_reference
    return impl(gyr, dt, meas_q, meas_R, q0, P0, mask)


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


@pytest.mark.parametrize("path", PATHS)
def test_constant_rate_with_perfect_measurements_stays_exact(path):
    B, N = 2, 500
    omega = torch.tensor([[0.7, -0.4, 1.1], [0.0, 0.0, -2.0]], dtype=torch.float64)
    gyr = omega[:, None].expand(B, N, 3)
    q0 = G.from_rotvec(torch.tensor([[0.2, 0.1, -0.3], [1.0, 0.0, 0.5]], dtype=torch.float64))
    k = torch.arange(N, dtype=torch.float64)[None, :, None]
    truth = G.quat_mul(q0[:, None], G.from_rotvec(omega[:, None] * DT * k))
    R = 1e-4 * torch.eye(3, dtype=torch.float64).expand(B, N, 3, 3)
    for transport in (False, True):
        q, P = run(OrientationEKF(transport_covariance=transport), path, gyr, DT, truth, R)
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


@pytest.mark.parametrize("path", PATHS)
def test_masked_steps_are_pure_gyro_propagation_and_ignore_nan_measurements(path):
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
    q, P = run(ekf, path, gyr, DT, meas, R, q0=truth[:, 0], P0=P0, update_mask=mask)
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


def _random_problem(B: int, N: int, seed: int, dtype=torch.float64):
    """Noisy, biased gyro; measurements with a different random covariance at every step; jittered dt."""
    gyr, truth, gen = _truth(B, N, seed)
    gyr_meas = gyr + 0.02 + 0.05 * torch.randn(gyr.shape, generator=gen, dtype=torch.float64)
    A = 0.2 * torch.randn(B, N, 3, 3, generator=gen, dtype=torch.float64)
    R = A @ A.transpose(-1, -2) + 1e-3 * torch.eye(3, dtype=torch.float64)
    noise = torch.linalg.cholesky(R) @ torch.randn(B, N, 3, 1, generator=gen, dtype=torch.float64)
    meas = G.boxplus(truth, noise[..., 0])
    dt = DT * (1 + 0.2 * torch.rand(B, N, generator=gen, dtype=torch.float64))
    mask = torch.rand(B, N, generator=gen) > 0.1
    return [t.to(dtype) for t in (gyr_meas, dt, meas, R)] + [mask]


@pytest.mark.parametrize("B", [1, 16])  # streaming / batched (formerly two implementations)
@pytest.mark.parametrize("transport", [False, True])
def test_fast_path_equals_reference_in_float64(B, transport, monkeypatch):
    monkeypatch.setattr(ekf_module, "_BLOCK", 97)  # several blocks: the state is carried across them
    gyr, dt, meas, R, mask = _random_problem(B, 300, seed=10 + B)
    gen = torch.Generator().manual_seed(B)
    q0 = G.from_rotvec(torch.randn(B, 3, generator=gen, dtype=torch.float64))
    P0 = _random_spd(B, [0.3, 0.5, 0.9], gen)
    ekf = OrientationEKF(q_scale=2e-3, transport_covariance=transport)
    for kwargs in ({}, {"q0": q0, "P0": P0, "update_mask": mask}):
        q_ref, P_ref = run(ekf, "reference", gyr, dt, meas, R, **kwargs)
        q, P = run(ekf, "fast", gyr, dt, meas, R, **kwargs)
        assert q.dtype == P.dtype == torch.float64
        assert G.angle_error(q, q_ref).max() < 1e-12
        torch.testing.assert_close(P, P_ref, rtol=1e-10, atol=1e-14)
        assert torch.equal(P, P.transpose(-1, -2))


def test_fast_path_is_within_1e6_rad_of_the_float32_reference_over_a_long_sequence():
    """Float32 batched and batch-1 streaming (chunks through forward, and single
    steps) against the float32 reference; the difference is the reference's own float32 rounding."""
    B, N = 12, 3000
    gyr, dt, meas, R, mask = _random_problem(B, N, seed=20, dtype=torch.float32)
    ekf = OrientationEKF()
    q_ref, P_ref = run(ekf, "reference", gyr, dt, meas, R, update_mask=mask)
    q, P = run(ekf, "fast", gyr, dt, meas, R, update_mask=mask)
    assert q.dtype == P.dtype == torch.float32
    assert G.angle_error(q.double(), q_ref.double()).max() < 1e-6
    scale = P_ref.double().abs().amax(dim=(-1, -2), keepdim=True)
    assert ((P.double() - P_ref.double()).abs() / scale).max() < 1e-5

    # Streaming trajectory 0 in 1 s chunks: each chunk starts from the previous state, propagated by
    # its first gyro sample (a masked leading sample makes forward do exactly that).
    one = [t[:1] for t in (gyr, dt, meas, R, mask)]
    x, Px = ekf.initial_state(meas[:1, 0])
    chunks_q, chunks_P = [], []
    with torch.no_grad():
        for start in range(0, N, 100):
            g, d, m, r, u = (t[:, max(start - 1, 0):start + 100] for t in one)
            if start == 0:
                qc, Pc = ekf(g, d, m, r, q0=x, P0=Px, update_mask=u)
            else:
                u = u.clone()
                u[:, 0] = False
                qc, Pc = ekf(g, d, m, r, q0=x, P0=Px, update_mask=u)
                qc, Pc = qc[:, 1:], Pc[:, 1:]
            x, Px = qc[:, -1], Pc[:, -1]
            chunks_q.append(qc)
            chunks_P.append(Pc)
    assert G.angle_error(torch.cat(chunks_q, 1).double(), q_ref[:1].double()).max() < 1e-6
    assert ((torch.cat(chunks_P, 1).double() - P_ref[:1].double()).abs() / scale[:1]).max() < 1e-5

    # Single streaming steps.
    x, Px = ekf.initial_state(meas[:1, 0])
    x, Px = ekf.update(x, Px, meas[:1, 0], R[:1, 0])
    err = []
    with torch.no_grad():
        for k in range(1, N):
            x, Px = ekf.step(x, Px, gyr[:1, k], dt[:1, k], *((meas[:1, k], R[:1, k]) if mask[0, k] else ()))
            err.append(G.angle_error(x.double(), q_ref[:1, k].double()))
    assert x.dtype == Px.dtype == torch.float32
    assert torch.cat(err).max() < 1e-6


@pytest.mark.parametrize("B", [1, 5])
@pytest.mark.parametrize("transport", [False, True])
def test_fast_step_equals_reference_step(B, transport):
    """``step`` without gradients (the compiled recursion, one step) against ``predict`` + ``update``,
    with and without a measurement, ``dt`` per row or scalar, float64 and float32."""
    gyr, dt, meas, R, _ = _random_problem(B, 40, seed=40 + B)
    gen = torch.Generator().manual_seed(41)
    ekf = OrientationEKF(q_scale=2e-3, transport_covariance=transport, r_scale=1.7)
    x = x_ref = G.from_rotvec(torch.randn(B, 3, generator=gen, dtype=torch.float64))
    P = P_ref = _random_spd(B, [0.3, 0.5, 0.9], gen)
    for k in range(1, 40):
        step_dt = dt[:, k] if k % 2 else DT
        measurement = (meas[:, k], R[:, k]) if k % 5 else ()
        with torch.no_grad():
            fast = ekf._step_fast(x, P, gyr[:, k], torch.as_tensor(step_dt, dtype=torch.float64),
                                  *(measurement or (None, None)))
            x, P = ekf.step(x, P, gyr[:, k], step_dt, *measurement)
        assert torch.equal(x, fast[0]) and torch.equal(P, fast[1])  # step() took the fast path
        x_ref, P_ref = ekf.predict(x_ref, P_ref, gyr[:, k], step_dt)
        if measurement:
            x_ref, P_ref = ekf.update(x_ref, P_ref, *measurement)
        assert x.shape == (B, 4) and P.shape == (B, 3, 3) and x.dtype == P.dtype == torch.float64
        assert G.angle_error(x, x_ref).max() < 1e-12
        torch.testing.assert_close(P, P_ref, rtol=1e-10, atol=1e-14)
    x32, P32 = ekf.step(x_ref.float(), P_ref.float(), gyr[:, 1].float(), dt[:, 1].float(), meas[:, 1].float(),
                        R[:, 1].float())
    x64, P64 = ekf.step(x_ref, P_ref, gyr[:, 1], dt[:, 1], meas[:, 1], R[:, 1])
    assert x32.dtype == P32.dtype == torch.float32
    assert G.angle_error(x32.double(), x64).max() < 1e-6


def test_the_kernel_is_compiled_once_for_every_kind_of_call(monkeypatch):
    """float32 and float64, scalar and per-step dt, masks or none, transport or not, expanded (stride-0)
    covariances, several blocks, single steps: all reach the compiled recursion with the same argument
    types, so it is compiled (or loaded from numba's cache) exactly once."""
    monkeypatch.setattr(ekf_module, "_BLOCK", 23)
    gyr, dt, meas, R, mask = _random_problem(3, 50, seed=50)
    with torch.no_grad():
        for transport in (False, True):
            ekf = OrientationEKF(transport_covariance=transport)
            for dtype in (torch.float64, torch.float32):
                g, d, m, r = (t.to(dtype) for t in (gyr, dt, meas, R))
                ekf(g, d, m, r)
                ekf(g[:1, :20], DT, m[:1, :20], r[:1, :1].expand(1, 20, 3, 3), update_mask=mask[:1, :20])
                ekf(g, d, m, r, q0=m[:, 3], P0=r[:, 3], update_mask=mask)
                ekf.step(m[:, 0], r[:, 0], g[:, 1], d[:, 1], m[:, 1], r[:, 1])
                ekf.step(m[:1, 0], r[:1, 0], g[:1, 1], DT)
    assert len(ekf_module._kernel().signatures) == 1


def test_forward_takes_the_fast_path_only_without_gradients():
    gyr, dt, meas, R, mask = _random_problem(3, 50, seed=30)
    ekf = OrientationEKF(transport_covariance=True)
    fast = run(ekf, "fast", gyr, dt, meas, R, update_mask=mask)
    reference = run(ekf, "reference", gyr, dt, meas, R, update_mask=mask)
    assert not torch.equal(fast[0], reference[0])  # the two differ in rounding, so the test can tell
    with torch.no_grad():
        for got, want in zip(ekf(gyr, dt, meas, R, update_mask=mask), fast):
            assert torch.equal(got, want)
    R_grad = R.clone().requires_grad_(True)
    q, P = ekf(gyr, dt, meas, R_grad, update_mask=mask)
    assert q.requires_grad and P.requires_grad
    for got, want in zip((q, P), reference):
        assert torch.equal(got.detach(), want)


@pytest.mark.parametrize("path", ["reference", "fast", "step"])
def test_r_scale_is_the_same_as_scaling_every_measurement_covariance(path):
    gyr, dt, meas, R, mask = _random_problem(3, 60, seed=7)
    mask = None if path == "step" else mask
    scaled, plain = OrientationEKF(q_scale=1e-3, r_scale=20.0), OrientationEKF(q_scale=1e-3)
    q_ref, P_ref = run(plain, "reference", gyr, dt, meas, 20.0 * R, update_mask=mask)
    if path == "step":  # streaming: step() takes the fast path (one-step blocks of the compiled recursion)
        x, P = scaled.update(*scaled.initial_state(meas[:, 0]), meas[:, 0], R[:, 0])
        for k in range(1, 60):
            x, P = scaled.step(x, P, gyr[:, k], dt[:, k], meas[:, k], R[:, k])
        q, P = x[:, None], P[:, None]
        q_ref, P_ref = q_ref[:, -1:], P_ref[:, -1:]
    else:
        q, P = run(scaled, path, gyr, dt, meas, R, update_mask=mask)
    assert G.angle_error(q, q_ref).max() < 1e-9
    torch.testing.assert_close(P, P_ref, rtol=1e-8, atol=1e-12)
    # A larger R trusts the measurements less: a larger state covariance than with R itself.
    _, P_plain = run(plain, "reference", gyr, dt, meas, R, update_mask=mask)
    assert torch.all(torch.diagonal(P_ref[:, -1], dim1=-2, dim2=-1).sum(-1)
                     > torch.diagonal(P_plain[:, -1], dim1=-2, dim2=-1).sum(-1))


def test_r_scale_must_be_positive():
    with pytest.raises(ValueError, match="r_scale must be finite and > 0"):
        OrientationEKF(r_scale=0.0)
