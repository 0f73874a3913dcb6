"""PDR baseline: step counting on a synthetic gait, stride models, path reconstruction, heading offset."""
import numpy as np
import pytest

from idol_lightning import geometry as G
from idol_lightning.methods.position.pdr import (
    PAPER_STRIDE_M, WEINBERG_K, detect_steps, fit_heading_offset, pdr, pdr_positions, stride_lengths,
    walking_heading,
)

RATE = 100.0  # Hz
GRAVITY = 9.80665  # m/s²


def _gait(plan, heading=None, seed=0):
    """A synthetic recording from ``plan``: ``("stand", seconds)`` or ``("walk", steps, freq_hz, bounce_m_s2, rotvec)``.

    While walking the device bounces vertically by ``bounce · sin(2π f τ)`` (m/s², one cycle per
    step, peaks at ``τ = (k + ¼)/f``), sways sideways at ``f/2`` and surges at ``f``, all in the
    world frame; ``rotvec`` (rad) is the phone's constant attitude during the walk, so the readings
    are ``R(q)ᵀ (a + g ẑ)`` in the device frame plus white noise (0.05 m/s²). ``heading`` (callable
    of the step number, rad) turns the sway/surge with the walk; the body moves at
    ``PAPER_STRIDE_M · f`` m/s along it. Returns ``t``, ``acc (N, 3)``, the true step samples, the
    true x-y positions ``(N, 2)`` and the heading per sample.
    """
    heading = heading or (lambda k: 0.0)
    rng = np.random.default_rng(seed)
    acc, steps, xy, yaw, pos, k_total, now = [], [], [], [], np.zeros(2), 0, 0
    for part in plan:
        if part[0] == "stand":
            n = int(part[1] * RATE)
            acc.append(np.tile([0.0, 0.0, GRAVITY], (n, 1)))
            xy.append(np.tile(pos, (n, 1)))
            yaw.append(np.full(n, heading(max(k_total - 1, 0))))
        else:
            _, n_steps, freq, bounce, rotvec = part
            n = int(round(n_steps / freq * RATE))
            tau = np.arange(n) / RATE
            k = k_total + np.minimum((tau * freq).astype(int), n_steps - 1)  # step number per sample
            h = np.array([heading(j) for j in range(k_total + n_steps)])[k]
            forward, left = np.column_stack([np.cos(h), np.sin(h)]), np.column_stack([-np.sin(h), np.cos(h)])
            horizontal = 0.3 * np.cos(2 * np.pi * freq * tau)[:, None] * forward \
                + 0.4 * np.sin(np.pi * freq * tau)[:, None] * left
            world = np.column_stack([horizontal, GRAVITY + bounce * np.sin(2 * np.pi * freq * tau)])
            acc.append(G.quat_rotate(G.quat_conj(G.from_rotvec(np.asarray(rotvec, float))), world))
            steps.append(now + np.round((np.arange(n_steps) + 0.25) / freq * RATE).astype(int))
            xy.append(pos + np.cumsum(PAPER_STRIDE_M * freq / RATE * forward, axis=0))
            yaw.append(h)
            pos = xy[-1][-1]
            k_total += n_steps
        now += n
    acc = np.concatenate(acc) + 0.05 * rng.standard_normal((now, 3))
    return np.arange(now) / RATE, acc, np.concatenate(steps), np.concatenate(xy), np.concatenate(yaw)


FLAT = (0.0, 0.0, 0.4)
TILTED = (1.2, -0.5, 2.0)  # phone pitched/rolled well away from flat


def test_counts_steps_exactly_and_none_while_standing():
    plan = [("stand", 4.0), ("walk", 100, 1.8, 1.5, FLAT), ("stand", 6.0), ("walk", 100, 2.0, 1.0, TILTED),
            ("stand", 4.0)]
    t, acc, true_steps, _, _ = _gait(plan)
    steps = detect_steps(acc, t)
    walk1 = (t >= 4.0) & (t < 4.0 + 100 / 1.8)
    assert abs(np.sum(walk1[steps]) - 100) <= 1
    assert abs(np.sum(~walk1[steps]) - 100) <= 1  # the second walk, in the other attitude
    standing = np.zeros(len(t), bool)
    for lo, hi in [(0.0, 4.0), (4.0 + 100 / 1.8 + 0.3, 4.0 + 100 / 1.8 + 5.7), (t[-1] - 3.7, t[-1] + 1)]:
        standing |= (t >= lo) & (t < hi)
    assert not standing[steps].any()
    # Each detection sits on a true bounce peak (the zero-phase filter keeps them in place).
    nearest = np.min(np.abs(steps[:, None] - true_steps[None, :]), axis=1)
    assert nearest.max() <= 3


def test_magnitude_makes_detection_attitude_independent():
    t, acc, _, _, _ = _gait([("stand", 2.0), ("walk", 40, 1.8, 1.2, FLAT), ("stand", 2.0)], seed=1)
    rotated = G.quat_rotate(G.quat_conj(G.from_rotvec(np.array(TILTED))), acc)
    np.testing.assert_array_equal(detect_steps(acc, t), detect_steps(rotated, t))


def test_straight_walk_with_a_pause_reproduces_the_path():
    heading = 0.3
    plan = [("stand", 3.0), ("walk", 30, 1.8, 1.5, FLAT), ("stand", 4.0), ("walk", 30, 1.8, 1.5, TILTED),
            ("stand", 3.0)]
    t, acc, _, xy, yaw = _gait(plan, heading=lambda k: heading)
    est = pdr(acc, t, yaw, start_xy=(0.0, 0.0))
    assert est.shape == (len(t), 2)
    np.testing.assert_allclose(est[-1], 60 * PAPER_STRIDE_M * np.array([np.cos(heading), np.sin(heading)]), atol=1e-9)
    assert np.linalg.norm(est - xy, axis=1).max() < PAPER_STRIDE_M
    pause = (t > 3.0 + 30 / 1.8 + 0.5) & (t < 3.0 + 30 / 1.8 + 2.9)
    assert np.ptp(est[pause], axis=0).max() == 0.0  # no step is smeared over the pause


def test_l_shaped_walk_reproduces_the_path():
    turn = lambda k: 0.5 if k < 40 else 0.5 + np.pi / 2  # noqa: E731 - a left turn after 40 steps
    t, acc, _, xy, yaw = _gait([("stand", 2.0), ("walk", 80, 1.9, 1.5, FLAT), ("stand", 2.0)], heading=turn)
    start = np.array([3.0, -2.0])
    est = pdr(acc, t, yaw, start_xy=start)
    np.testing.assert_allclose(est[0], start)
    assert np.linalg.norm(est - (xy + start), axis=1).max() < PAPER_STRIDE_M
    corner = start + 40 * PAPER_STRIDE_M * np.array([np.cos(0.5), np.sin(0.5)])
    assert np.min(np.linalg.norm(est - corner, axis=1)) < 0.05


def test_piecewise_constant_positions_jump_at_steps():
    t = np.arange(500) / RATE
    steps = np.array([100, 200, 300])
    est = pdr_positions(t, steps, np.array([1.0, 2.0, 0.5]), np.full(len(t), np.pi / 2), start_xy=(1.0, 1.0),
                        interpolation="previous")
    np.testing.assert_allclose(est[[0, 99, 100, 199, 200, 300, 499], 1], [1.0, 1.0, 2.0, 2.0, 4.0, 4.5, 4.5])
    np.testing.assert_allclose(est[:, 0], 1.0, atol=1e-12)
    linear = pdr_positions(t, steps, np.array([1.0, 2.0, 0.5]), np.full(len(t), np.pi / 2), start_xy=(1.0, 1.0))
    np.testing.assert_allclose(linear[[0, 100, 150, 200, 499], 1], [1.0, 2.0, 3.0, 4.0, 4.5])


def test_weinberg_gives_longer_strides_for_a_larger_bounce():
    plan = [("stand", 2.0), ("walk", 30, 1.8, 1.0, FLAT), ("stand", 2.0), ("walk", 30, 1.8, 2.0, FLAT)]
    t, acc, _, _, _ = _gait(plan)
    steps = detect_steps(acc, t)
    strides = stride_lengths(acc, t, steps, model="weinberg")
    soft, hard = strides[t[steps] < 2.0 + 30 / 1.8 + 1.0], strides[t[steps] > 2.0 + 30 / 1.8 + 1.0]
    assert len(soft) == len(hard) == 30
    assert np.median(hard) > np.median(soft)
    np.testing.assert_allclose(np.median(hard) / np.median(soft), 2 ** 0.25, rtol=0.05)
    # A ±2 m/s² bounce is Weinberg's reference swing: the default K gives the paper's stride.
    np.testing.assert_allclose(np.median(hard), PAPER_STRIDE_M, rtol=0.05)
    np.testing.assert_allclose(stride_lengths(acc, t, steps, model="weinberg", weinberg_k=2 * WEINBERG_K), 2 * strides)
    np.testing.assert_array_equal(stride_lengths(acc, t, steps), np.full(len(steps), PAPER_STRIDE_M))
    with pytest.raises(ValueError, match="unknown stride model"):
        stride_lengths(acc, t, steps, model="kim")


def test_walking_heading_is_the_device_x_yaw_plus_the_grip_offset():
    yaw = np.linspace(-3.0, 3.0, 7)
    q = G.quat_mul(G.from_yaw(yaw), G.from_rotvec(np.tile([0.0, 0.4, 0.0], (7, 1))))  # nose pitched 0.4 rad
    np.testing.assert_allclose(walking_heading(q), yaw, atol=1e-9)
    offset = walking_heading(q, heading_offset=np.pi / 2)
    np.testing.assert_allclose(np.cos(offset - yaw - np.pi / 2), 1.0, atol=1e-9)
    assert np.all((offset >= -np.pi) & (offset < np.pi))


def test_fit_heading_offset_recovers_a_known_offset_from_the_initial_motion():
    offset = 2.5  # rad, device x axis to walking direction
    # The walk turns 13.9 s in, after the fitted 10 s.
    turn = lambda k: -2.8 if k < 25 else -2.8 + np.pi / 2  # noqa: E731
    t, _, _, xy, direction = _gait([("stand", 3.0), ("walk", 60, 1.8, 1.5, FLAT)], heading=turn)
    rng = np.random.default_rng(3)
    p_gt = xy + 0.01 * rng.standard_normal(xy.shape)  # ground-truth jitter
    device_yaw = direction - offset + np.radians(3.0) * np.sin(np.pi * 1.8 * t)  # gait wobble
    # A later re-grip (after the fitted span) must not matter.
    device_yaw[t > 25.0] += 1.0
    fitted = fit_heading_offset(device_yaw, p_gt, t, seconds=10.0)
    assert abs(np.angle(np.exp(1j * (fitted - offset)))) < np.radians(2.0)
    with pytest.raises(ValueError, match="never moves"):
        fit_heading_offset(device_yaw, np.zeros_like(p_gt), t)
