"""Metrics on hand-computed trajectories (docs/metrics.md)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from idol_lightning.geometry import boxplus, from_rotvec, from_yaw, quat_mul, quat_rotate
from idol_lightning.metrics import (
    align_heading,
    heading_offset,
    ATE,
    DRTE,
    TRTE,
    CovarianceCalibration,
    OrientationErrorStats,
    OrientationRMSE,
    align_orientation,
    align_position,
    ate,
    calibration_shares,
    distance_window_ends,
    drte,
    error_cdf,
    ideal_shares,
    orientation_errors,
    orientation_rmse,
    per_coordinate_rmse,
    rte,
    sigma_from_cov,
    time_window_ends,
    trte,
    trte_sums,
)

RNG = np.random.default_rng(3)


def line(n: int, step: float) -> np.ndarray:
    """A straight walk along x, ``step`` m per sample, as (n, 3) positions."""
    p = np.zeros((n, 3))
    p[:, 0] = step * np.arange(n)
    return p


def random_quats(n: int) -> np.ndarray:
    q = RNG.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


# ---------------------------------------------------------------- ATE and the RoNIN variant


def test_ate_constant_error_and_ronin_under_reports_by_sqrt2():
    gt = line(50, 0.1)
    est = gt + [3.0, 4.0, 0.0]
    assert float(ate(gt, est)) == pytest.approx(5.0, abs=1e-12)
    # RoNIN averages over coordinates too: sqrt((9 + 16) / 2) = 5/√2.
    assert float(per_coordinate_rmse(gt, est)) == pytest.approx(5.0 / math.sqrt(2.0), abs=1e-12)


def test_ate_mixed_errors_hand_computed_and_ratio_is_exactly_sqrt2():
    gt = np.zeros((3, 2))
    est = np.array([[3.0, 4.0], [0.0, 0.0], [6.0, 8.0]])  # |E| = 5, 0, 10; anisotropic on purpose
    assert float(ate(gt, est)) == pytest.approx(math.sqrt(125.0 / 3.0), abs=1e-12)
    assert float(ate(gt, est) / per_coordinate_rmse(gt, est)) == pytest.approx(math.sqrt(2.0), abs=1e-12)


def test_ate_ignores_z_and_honours_mask():
    gt = line(4, 1.0)
    est = gt + [[1.0, 0, 100.0], [1.0, 0, 0], [np.nan, np.nan, np.nan], [1.0, 0, 0]]
    gt[2] = np.nan  # a NaN ground-truth row, masked out
    mask = np.isfinite(gt).all(-1)
    assert float(ate(gt, est, mask)) == pytest.approx(1.0, abs=1e-12)
    assert math.isnan(float(ate(gt, est)))  # without the mask the NaN propagates


def test_ate_batched_pools_all_valid_steps():
    gt = RNG.normal(size=(3, 20, 2))
    est = gt + RNG.normal(size=(3, 20, 2))
    mask = RNG.uniform(size=(3, 20)) > 0.3
    flat = float(ate(gt[mask], est[mask]))
    assert float(ate(torch.tensor(gt), torch.tensor(est), torch.tensor(mask))) == pytest.approx(flat, rel=1e-12)


def test_position_shape_errors():
    with pytest.raises(ValueError, match="differ in shape"):
        ate(np.zeros((5, 2)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="mask"):
        ate(np.zeros((5, 2)), np.zeros((5, 2)), np.ones(4, bool))


# ---------------------------------------------------------------- T-RTE


def test_trte_scale_error_hand_computed():
    gt = line(100, 0.1)  # 1 m/s at 10 Hz
    est = line(100, 0.09)  # 0.9 m/s
    # 2 s windows: displacement 2.0 m vs 1.8 m, so every window errs by 0.2 m.
    assert float(trte(gt, est, window_s=2.0, rate_hz=10.0)) == pytest.approx(0.2, abs=1e-12)
    # ATE of the same pair grows along the path instead.
    assert float(ate(gt, est)) == pytest.approx(math.sqrt(np.mean((0.01 * np.arange(100)) ** 2)), abs=1e-12)


def test_trte_counts_every_start_index():
    n, w, jump_at = 100, 20, 50
    gt = line(n, 0.1)
    est = gt.copy()
    est[jump_at:, 0] += 1.0  # a 1 m jump: the w windows that straddle it err by 1 m
    expected = math.sqrt(w / (n - w))
    assert float(trte(gt, est, window_s=2.0, rate_hz=10.0)) == pytest.approx(expected, abs=1e-12)


def test_trte_from_timestamps_matches_rate_even_with_jitter():
    n = 100
    gt, est = line(n, 0.1), line(n, 0.1)
    est[50:, 1] += 1.0
    t = 1.7e9 + np.arange(n) / 10.0 + RNG.uniform(-1e-5, 1e-5, n)  # epoch seconds with jitter
    assert float(trte(gt, est, window_s=2.0, t=t)) == pytest.approx(
        float(trte(gt, est, window_s=2.0, rate_hz=10.0)), abs=1e-12)
    ends, ok = time_window_ends(torch.Size([n]), 2.0, t=t)
    assert torch.equal(ends[ok], torch.arange(n - 20) + 20)


def test_trte_short_trajectory_scaled_or_skipped_and_mask_on_either_end():
    gt, est = line(10, 0.1), line(10, 0.2)  # 0.09 s at 100 Hz: end-to-end error 0.9 m
    assert float(trte(gt, est, window_s=60.0, rate_hz=100.0)) == pytest.approx(0.9 * 60.0 / 0.09, rel=1e-12)
    assert math.isnan(float(trte(gt, est, window_s=60.0, rate_hz=100.0, short="skip")))
    gt, est = line(30, 0.1), line(30, 0.1)
    est[25, 0] += 7.0  # only the window ending at 25 sees it, and its end is masked
    mask = np.ones(30, bool)
    mask[25] = False
    assert float(trte(gt, est, window_s=2.0, rate_hz=10.0, mask=mask)) == pytest.approx(0.0, abs=1e-12)
    assert float(trte(gt, est, window_s=2.0, rate_hz=10.0)) > 0.5


def walk_with_bias(seconds: float, rate_hz: float, bias) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Timestamps, a 1 m/s straight walk along x and an estimate whose velocity is off by ``bias`` (m/s)."""
    t = np.arange(int(round(seconds * rate_hz)) + 1) / rate_hz
    gt = np.zeros((len(t), 3))
    gt[:, 0] = t
    est = gt.copy()
    est[:, :2] += np.outer(t, bias)
    return t, gt, est


def random_walk(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    gt = np.cumsum(rng.normal(0.0, 0.01, (n, 3)), axis=0)
    return gt, gt + np.cumsum(rng.normal(0.0, 0.002, (n, 3)), axis=0)


def trte_windows_np(gt, est, w, valid=None):
    """The windowed T-RTE (every start i with i and i + w valid), written out in numpy."""
    valid = np.ones(len(gt), bool) if valid is None else valid
    ok = valid[:-w] & valid[w:]
    d = (gt[w:, :2] - gt[:-w, :2]) - (est[w:, :2] - est[:-w, :2])
    return math.sqrt(np.sum(d[ok] ** 2) / ok.sum())


def test_trte_short_walk_with_velocity_bias_is_bias_times_window():
    t, gt, est = walk_with_bias(30.0, 100.0, [0.03, 0.04])  # |bias| = 0.05 m/s
    # 30 s < 60 s: one term, the 30 s drift (1.5 m) scaled by 60 / 30.
    assert float(trte(gt, est, window_s=60.0, rate_hz=100.0)) == pytest.approx(0.05 * 60.0, rel=1e-12)
    # Duration from the timestamps (epoch seconds, and a rate that would say otherwise).
    assert float(trte(gt, est, window_s=60.0, rate_hz=7.0, t=1.7e9 + t)) == pytest.approx(3.0, rel=1e-9)
    # A walk longer than the window with the same bias: every window errs by the same 3 m.
    _, gt_long, est_long = walk_with_bias(90.0, 20.0, [0.03, 0.04])
    assert float(trte(gt_long, est_long, window_s=60.0, rate_hz=20.0)) == pytest.approx(3.0, rel=1e-12)


def test_trte_short_threshold_is_the_window_rule():
    # 60 s exactly (6001 samples at 100 Hz) has one window; one sample less is short.
    _, gt, est = walk_with_bias(60.0, 100.0, [0.0, 0.01])
    assert trte_sums(gt, est)[1] == 1 and trte_sums(gt, est, short="skip")[1] == 1
    s, c = trte_sums(gt[:-1], est[:-1])
    assert c == 1 and trte_sums(gt[:-1], est[:-1], short="skip")[1] == 0
    assert float(torch.sqrt(s)) == pytest.approx(0.01 * 60.0, rel=1e-12)  # 59.99 s drift × 60 / 59.99


@pytest.mark.parametrize("with_mask, with_t", [(False, False), (True, False), (False, True), (True, True)])
def test_trte_at_least_one_window_long_is_unchanged(with_mask, with_t):
    gt, est = random_walk(9000, seed=5)  # 90 s at 100 Hz
    mask = RNG.uniform(size=len(gt)) > 0.2 if with_mask else None
    t = 1.7e9 + np.arange(len(gt)) / 100.0 if with_t else None
    scaled = trte_sums(gt, est, t=t, mask=mask)
    skipped = trte_sums(gt, est, t=t, mask=mask, short="skip")
    assert torch.equal(scaled[0], skipped[0]) and torch.equal(scaled[1], skipped[1])  # bit for bit
    assert float(trte(gt, est, t=t, mask=mask)) == pytest.approx(trte_windows_np(gt, est, 6000, mask), rel=1e-12)


def test_trte_pools_one_term_per_short_trajectory():
    t_s, gt_s, est_s = walk_with_bias(30.0, 100.0, [0.05, 0.0])  # short: one term of 3 m
    gt_l, est_l = random_walk(7000, seed=6)  # 70 s: 1000 windows
    long_sq, long_count = trte_sums(gt_l, est_l)
    assert long_count == 1000
    metric = TRTE()
    metric.update(torch.tensor(est_s), torch.tensor(gt_s), t=torch.tensor(t_s))
    metric.update(torch.tensor(est_l), torch.tensor(gt_l))
    assert float(metric.count) == 1001
    assert float(metric.sum_sq) == pytest.approx(9.0 + float(long_sq), rel=1e-12)
    assert float(metric.compute()) == pytest.approx(math.sqrt((9.0 + float(long_sq)) / 1001), rel=1e-12)
    # The same pair as one padded batch: the mask ends the short row.
    n = len(gt_l)
    gt_b, est_b = np.zeros((2, n, 3)), np.zeros((2, n, 3))
    gt_b[0, : len(gt_s)], est_b[0, : len(gt_s)] = gt_s, est_s
    gt_b[0, len(gt_s):] = est_b[0, len(gt_s):] = np.nan
    gt_b[1], est_b[1] = gt_l, est_l
    mask = np.isfinite(gt_b).all(-1)
    assert float(trte(gt_b, est_b, mask=mask)) == pytest.approx(float(metric.compute()), rel=1e-12)
    skip = TRTE(short="skip")
    skip.update(torch.tensor(est_s), torch.tensor(gt_s))
    skip.update(torch.tensor(est_l), torch.tensor(gt_l))
    assert float(skip.count) == 1000 and float(skip.compute()) == float(trte(gt_l, est_l))


def test_trte_short_span_of_a_masked_trajectory():
    # 90 s long, but only 20 s of it valid (10 s .. 30 s), with a gap inside: the valid span is short,
    # its first-to-last error is scaled by 60 / 20; the gap does not split it.
    t, gt, est = walk_with_bias(90.0, 10.0, [0.0, 0.02])
    est[:100] += 50.0  # outside the valid span: not scored
    est[301:] = np.nan
    mask = np.zeros(len(t), bool)
    mask[100:301] = True
    mask[150:200] = False
    assert float(trte(gt, est, rate_hz=10.0, mask=mask)) == pytest.approx(0.02 * 60.0, rel=1e-12)
    assert float(trte(gt, est, window_s=60.0, t=t, mask=mask)) == pytest.approx(1.2, rel=1e-12)
    assert math.isnan(float(trte(gt, est, rate_hz=10.0, mask=mask, short="skip")))
    one = np.zeros(len(t), bool)
    one[120] = True  # a single valid step has no duration: no term
    assert trte_sums(gt, est, rate_hz=10.0, mask=one)[1] == 0
    assert trte_sums(gt, est, rate_hz=10.0, mask=np.zeros(len(t), bool))[1] == 0


def test_trte_short_mode_is_checked():
    gt, est = line(10, 0.1), line(10, 0.1)
    with pytest.raises(ValueError, match="short must be one of"):
        trte(gt, est, short="nan")
    with pytest.raises(ValueError, match="short must be one of"):
        TRTE(short="drop")


# ---------------------------------------------------------------- D-RTE


def test_drte_hand_computed():
    n = 60
    gt = line(n, 0.25)  # 1 m of path every 4 samples
    est = gt.copy()
    est[30:, 0] += 1.0
    # Windows i -> i + 4 for i < n - 4; the 4 starting at 26..29 straddle the jump.
    assert float(drte(gt, est)) == pytest.approx(math.sqrt(4 / (n - 4)), abs=1e-12)


def test_drte_window_ends_with_pauses_and_masked_rows():
    gt = np.array([[0.0, 0], [0.5, 0], [0.5, 0], [0.5, 0], [1.0, 0], [1.5, 0]])
    ends, valid = distance_window_ends(gt, 1.0)
    assert valid.tolist() == [True, True, True, True, False, False]
    assert ends[:4].tolist() == [4, 5, 5, 5]
    gt_nan = gt.copy()
    gt_nan[2] = np.nan
    ends_m, valid_m = distance_window_ends(gt_nan, 1.0, mask=np.isfinite(gt_nan).all(-1))
    assert valid_m.tolist() == [True, True, False, True, False, False]
    assert ends_m[[0, 1, 3]].tolist() == [4, 5, 5]


def test_drte_uses_the_ground_truth_path():
    gt = line(40, 0.25)
    est = line(40, 0.5)  # estimate walks twice as fast; windows still 4 samples long
    assert float(drte(gt, est)) == pytest.approx(1.0, abs=1e-12)  # 2 m vs 1 m per window
    assert float(drte(est, gt)) == pytest.approx(0.5, abs=1e-12)  # 2 samples of est = 1 m, gt 0.5 m


def test_rte_general_form():
    gt, est = line(5, 1.0), line(5, 1.0)
    est[4, 0] += 2.0
    ends = torch.tensor([4, 4, 4, 4, 4])
    valid = torch.tensor([True, False, True, False, False])
    assert float(rte(gt, est, ends, valid)) == pytest.approx(2.0)


# ---------------------------------------------------------------- Metric classes


def test_position_metrics_accumulate_like_pooled_functions():
    gt = torch.tensor(np.cumsum(RNG.normal(size=(4, 300, 2)) * 0.1, axis=1))
    est = gt + torch.tensor(np.cumsum(RNG.normal(size=(4, 300, 2)) * 0.01, axis=1))
    mask = torch.rand(4, 300, generator=torch.Generator().manual_seed(0)) > 0.1
    for metric, fn in ((ATE(), lambda g, e, m: ate(g, e, m)),
                       (TRTE(window_s=1.0, rate_hz=100.0), lambda g, e, m: trte(g, e, 1.0, 100.0, mask=m)),
                       (DRTE(distance_m=0.5), lambda g, e, m: drte(g, e, 0.5, m))):
        metric.update(est[:2], gt[:2], mask[:2])
        metric.update(est[2:], gt[2:], mask[2:])
        assert float(metric.compute()) == pytest.approx(float(fn(gt, est, mask)), rel=1e-12)


def test_metric_states_merge_as_under_ddp():
    # merge_state applies each state's dist_reduce_fx, as a DDP sync does.
    gt = torch.tensor(RNG.normal(size=(2, 50, 2)))
    est = gt + 0.1 * torch.tensor(RNG.normal(size=(2, 50, 2)))
    a, b, whole = ATE(), ATE(), ATE()
    a.update(est[0], gt[0])
    b.update(est[1], gt[1])
    whole.update(est, gt)
    a.merge_state(b)
    assert float(a.compute()) == pytest.approx(float(whole.compute()), rel=1e-12)

    qg, qe = torch.tensor(random_quats(40)), torch.tensor(random_quats(40))
    s1, s2, s_all = OrientationErrorStats(), OrientationErrorStats(), OrientationErrorStats()
    s1.update(qe[:25], qg[:25])
    s2.update(qe[25:], qg[25:])
    s_all.update(qe, qg)
    s1.merge_state(s2)
    assert torch.allclose(s1.compute()["errors"], s_all.compute()["errors"])


# ---------------------------------------------------------------- orientation


def test_orientation_rmse_mean_median_hand_computed():
    angles = np.array([0.1, 0.2, 0.3, 0.6])
    axes = RNG.normal(size=(4, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    q_gt = random_quats(4)
    q_est = boxplus(q_gt, axes * angles[:, None])
    q_est[1] *= -1  # the sign of a quaternion does not matter
    assert np.allclose(orientation_errors(q_gt, q_est), angles, atol=1e-12)
    assert float(orientation_rmse(q_gt, q_est)) == pytest.approx(math.sqrt(np.mean(angles**2)), abs=1e-12)
    stats = OrientationErrorStats()
    stats.update(torch.tensor(q_est), torch.tensor(q_gt))
    out = stats.compute()
    assert float(out["mean"]) == pytest.approx(0.3)
    assert float(out["median"]) == pytest.approx(0.25)  # mean of the two middle values
    assert float(out["rmse"]) == pytest.approx(math.sqrt(np.mean(angles**2)))
    assert np.allclose(out["errors"].numpy(), angles)


def test_orientation_metric_batched_masked_float32():
    q_gt = torch.tensor(random_quats(2 * 30).reshape(2, 30, 4), dtype=torch.float32)
    delta = torch.zeros(2, 30, 3)
    delta[..., 2] = 0.2
    delta[0, :10, 2] = 3.0  # large errors on masked steps only
    q_est = boxplus(q_gt, delta)
    mask = torch.ones(2, 30, dtype=torch.bool)
    mask[0, :10] = False
    metric = OrientationRMSE()
    metric.update(q_est, q_gt, mask)
    assert float(metric.compute()) == pytest.approx(0.2, abs=1e-5)
    with pytest.raises(ValueError, match="mask"):
        metric.update(q_est, q_gt, mask[0])


def test_error_cdf():
    errors, share = error_cdf(np.array([0.3, 0.1, 0.2, 0.4]))
    assert errors.tolist() == [0.1, 0.2, 0.3, 0.4] and share.tolist() == [0.25, 0.5, 0.75, 1.0]


def test_align_orientation_removes_a_constant_world_offset_only():
    q_gt = random_quats(20)
    offset = from_rotvec(np.array([0.1, -0.2, 1.3]))
    q_est = quat_mul(offset, q_gt)  # the same motion seen in another world frame
    assert np.allclose(orientation_errors(q_gt, align_orientation(q_est, q_gt)), 0.0, atol=1e-7)
    drifting = boxplus(q_est, np.linspace(0, 0.5, 20)[:, None] * [0.0, 0.0, 1.0])
    err = orientation_errors(q_gt, align_orientation(drifting, q_gt))
    assert err[0] < 1e-7 and err[-1] == pytest.approx(0.5, abs=1e-9)  # drift is not fitted away
    assert isinstance(align_orientation(torch.tensor(q_est), torch.tensor(q_gt)), torch.Tensor)


def test_heading_offset_recovers_a_frame_heading_and_leaves_errors():
    q_gt = random_quats(200)
    q_est = quat_mul(from_yaw(np.array(2.9)), q_gt)  # another z-up frame: a heading apart
    assert heading_offset(q_est, q_gt) == pytest.approx(-2.9, abs=1e-9)
    assert np.allclose(orientation_errors(q_gt, align_heading(q_est, q_gt)), 0.0, atol=1e-7)
    # Per trajectory over leading dimensions, masked steps ignored (here: garbage in them).
    batch_est = np.stack([q_est, quat_mul(from_yaw(np.array(-0.4)), q_gt)])
    mask = np.ones((2, 200), dtype=bool)
    mask[:, :50] = False
    batch_est[:, :50] = random_quats(50)
    np.testing.assert_allclose(heading_offset(batch_est, np.stack([q_gt, q_gt]), mask), [-2.9, 0.4], atol=1e-9)
    # A heading drift is fitted only by its mean: the ends keep half the drift each.
    drifting = quat_mul(from_yaw(np.linspace(-0.3, 0.3, 200)), q_gt)
    err = orientation_errors(q_gt, align_heading(drifting, q_gt))
    assert err[0] == pytest.approx(0.3, abs=1e-6) and err[-1] == pytest.approx(0.3, abs=1e-6)
    # A tilt of the estimate's frame is no heading: it is not removed.
    tilted = quat_mul(from_rotvec(np.array([0.2, 0.0, 0.0])), q_gt)
    assert np.allclose(orientation_errors(q_gt, align_heading(tilted, q_gt)), 0.2, atol=0.02)
    assert isinstance(align_heading(torch.tensor(q_est), torch.tensor(q_gt)), torch.Tensor)


def test_align_position_translation_and_initial_yaw():
    p_gt = np.cumsum(RNG.normal(size=(30, 2)), axis=0)
    q_gt = random_quats(30)
    yaw = 0.7
    rot = from_yaw(np.array(yaw))
    p_rot = quat_rotate(rot, np.concatenate([p_gt, np.zeros((30, 1))], 1))[:, :2]
    p_est = p_rot + [5.0, -2.0]
    q_est = quat_mul(rot, q_gt)  # the estimate's world is rotated by yaw about z
    aligned = align_position(p_est, p_gt, q_est, q_gt, yaw=True)
    assert isinstance(aligned, np.ndarray) and np.allclose(aligned, p_gt, atol=1e-9)
    shifted = align_position(p_est, p_gt)
    assert np.allclose(shifted[0], p_gt[0]) and not np.allclose(shifted, p_gt, atol=1e-3)
    with pytest.raises(ValueError, match="orientations"):
        align_position(p_est, p_gt, yaw=True)


# ---------------------------------------------------------------- covariance calibration


def test_calibration_shares_hand_computed():
    q_gt = random_quats(4)
    angles = np.array([0.5, 1.5, 2.5, 3.5]) * 0.1
    q_est = boxplus(q_gt, np.stack([angles, 0 * angles, 0 * angles], -1))
    cov = np.tile(np.eye(3) * (0.1**2 / 3.0), (4, 1, 1))  # sqrt(trace) = 0.1
    assert np.allclose(sigma_from_cov(cov), 0.1)
    metric = CovarianceCalibration()
    metric.update(torch.tensor(q_est), torch.tensor(q_gt), torch.tensor(cov))
    assert metric.compute().tolist() == pytest.approx([0.25, 0.5, 0.75])
    assert calibration_shares(angles, np.full(4, 0.1)).tolist() == pytest.approx([0.25, 0.5, 0.75])
    with pytest.raises(ValueError, match="exactly one"):
        metric.update(torch.tensor(q_est), torch.tensor(q_gt))


def test_ideal_shares_values():
    assert ideal_shares() == pytest.approx([0.6084, 0.9926, 0.99999], abs=1e-4)
    assert ideal_shares(dof=1) == pytest.approx([0.6827, 0.9545, 0.9973], abs=1e-4)


@pytest.mark.parametrize("scales, dof", [((1.0, 1.0, 1.0), 3), ((1.0, 1e-3, 1e-3), 1)])
def test_gaussian_errors_match_ideal_shares(scales, dof):
    n = 20000
    std = 0.05 * np.asarray(scales)
    delta = RNG.normal(size=(n, 3)) * std
    q_gt = random_quats(n)
    q_est = boxplus(q_gt, delta)
    cov = np.tile(np.diag(std**2), (n, 1, 1))
    # q_gt = q_est ⊞ (q_gt ⊟ q_est): the error lies in the estimate's tangent frame.
    metric = CovarianceCalibration()
    metric.update(torch.tensor(q_est), torch.tensor(q_gt), sigma=sigma_from_cov(torch.tensor(cov)))
    assert metric.compute().numpy() == pytest.approx(ideal_shares(dof=dof), abs=0.012)
