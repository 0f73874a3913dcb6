"""Prediction files and the scorer, on trajectories built directly (no reader)."""
from __future__ import annotations

import json
import math
import sys
import types
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.feather as feather
import pytest

from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.evaluation import (
    prediction_path,
    read_prediction,
    resample_prediction,
    score,
    score_command,
    write_prediction,
    write_report,
)
from idol_lightning.evaluation import scorer as scorer_module
from idol_lightning.geometry import boxplus, from_rotvec, from_yaw, quat_mul, quat_rotate

RATE = 100.0


def ground_truth(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Timestamps, a smooth walk (m) and orientations turning at a constant rate."""
    rng = np.random.default_rng(seed)
    t = 1.6e9 + np.arange(n) / RATE
    heading = np.cumsum(rng.normal(0, 0.01, n))
    p = np.zeros((n, 3))
    p[:, 0] = np.cumsum(np.cos(heading)) / RATE
    p[:, 1] = np.cumsum(np.sin(heading)) / RATE
    rotvec = np.outer(np.arange(n) / RATE, [0.1, -0.05, 0.4]) + [0.2, 0.1, 0.0]
    return t, p, from_rotvec(rotvec)


def trajectory(name: str, n: int = 500, seed: int = 0, building=None, split=None, mask=None) -> Trajectory:
    t, p, q = ground_truth(n, seed)
    zeros = np.zeros((n, 3))
    meta = TrajectoryMeta(name=name, dataset="sim", source=Path(f"{name}.feather"), building=building, split=split)
    return Trajectory(t=t, acc=zeros, gyr=zeros, mag=zeros, meta=meta, q_gt=q, p_gt=p, mask=mask)


def rotate_small(q: np.ndarray, angle: float) -> np.ndarray:
    """``q ⊞ δ`` with a constant ``|δ| = angle``."""
    return boxplus(q, np.tile([0.0, angle, 0.0], (len(q), 1)))


def ate_np(gt, est):
    return math.sqrt(np.mean(np.sum((gt[:, :2] - est[:, :2]) ** 2, axis=1)))


def trte_np(gt, est, w):
    d = (gt[w:, :2] - gt[:-w, :2]) - (est[w:, :2] - est[:-w, :2])
    return math.sqrt(np.mean(np.sum(d**2, axis=1)))


# ---------------------------------------------------------------- prediction files


def test_write_read_round_trip_all_columns(tmp_path):
    traj = trajectory("building1/known/3")
    cov = np.tile(np.diag([1e-3, 2e-3, 3e-3]), (len(traj), 1, 1))
    cov[:, 0, 1] = cov[:, 1, 0] = 5e-4
    path = write_prediction(prediction_path(tmp_path, traj.meta.name), traj.t, pos=traj.p_gt[:, :2],
                            q=traj.q_gt, cov=cov)
    assert path == tmp_path / "building1" / "known" / "3.feather"
    columns = feather.read_table(str(path)).column_names
    assert columns == ["timestamp", "posX", "posY", "orientW", "orientX", "orientY", "orientZ",
                       "cov00", "cov01", "cov02", "cov11", "cov12", "cov22", "sigma"]
    pred = read_prediction(path)
    assert np.array_equal(pred.t, traj.t) and np.array_equal(pred.pos, traj.p_gt[:, :2])
    assert np.allclose(pred.q, traj.q_gt) and np.array_equal(pred.cov, cov)
    assert np.allclose(pred.sigma, math.sqrt(6e-3))


def test_position_only_orientation_only_and_pos_z(tmp_path):
    traj = trajectory("x")
    pos_only = read_prediction(write_prediction(tmp_path / "p.feather", traj.t, pos=traj.p_gt))
    assert pos_only.q is None and pos_only.cov is None and pos_only.pos.shape == (len(traj), 3)
    q_only = read_prediction(write_prediction(tmp_path / "q.feather", traj.t, q=2.0 * traj.q_gt))
    assert q_only.pos is None and np.allclose(np.linalg.norm(q_only.q, axis=1), 1.0)  # normalised on read


def test_write_errors(tmp_path):
    t = np.arange(5) / RATE
    with pytest.raises(ValueError, match="needs a position, an orientation"):
        write_prediction(tmp_path / "a.feather", t)
    with pytest.raises(ValueError, match=r"a.feather: 'q' must have shape \(5, 4\)"):
        write_prediction(tmp_path / "a.feather", t, q=np.zeros((4, 4)))
    with pytest.raises(ValueError, match="strictly increasing"):
        write_prediction(tmp_path / "a.feather", t[::-1], pos=np.zeros((5, 2)))


def _raw(path: Path, **columns) -> Path:
    feather.write_feather(pa.table({k: np.asarray(v, dtype=float) for k, v in columns.items()}), str(path))
    return path


def test_read_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.feather: prediction file not found"):
        read_prediction(tmp_path / "missing.feather")
    bad = _raw(tmp_path / "nots.feather", posX=[0.0], posY=[0.0])
    with pytest.raises(ValueError, match="nots.feather: no 'timestamp' column"):
        read_prediction(bad)
    bad = _raw(tmp_path / "nothing.feather", timestamp=[0.0, 1.0], sigma=[0.1, 0.1])
    with pytest.raises(ValueError, match="nothing.feather: neither position"):
        read_prediction(bad)
    bad = _raw(tmp_path / "partial.feather", timestamp=[0.0], orientW=[1.0], orientX=[0.0])
    with pytest.raises(ValueError, match=r"orientation columns incomplete, missing \['orientY', 'orientZ'\]"):
        read_prediction(bad)
    bad = _raw(tmp_path / "order.feather", timestamp=[1.0, 0.0], posX=[0, 0], posY=[0, 0])
    with pytest.raises(ValueError, match="order.feather: timestamps"):
        read_prediction(bad)
    bad = _raw(tmp_path / "zero.feather", timestamp=[0.0, 1.0], orientW=[1, 0], orientX=[0, 0],
               orientY=[0, 0], orientZ=[0, 0])
    with pytest.raises(ValueError, match="zero.feather: 1 zero-length orientation quaternions \\(first at row 1\\)"):
        read_prediction(bad)
    bad = _raw(tmp_path / "empty.feather", timestamp=[], posX=[], posY=[])
    with pytest.raises(ValueError, match="empty.feather: empty"):
        read_prediction(bad)
    (tmp_path / "junk.feather").write_text("not arrow")
    with pytest.raises(ValueError, match="junk.feather: not a readable feather file"):
        read_prediction(tmp_path / "junk.feather")


def test_resample_interpolates_positions_and_slerps_orientations(tmp_path):
    t = np.arange(11) * 0.1
    pos = np.stack([2.0 * t, -t], 1)
    q = from_rotvec(np.outer(t, [0.0, 0.0, 1.0]))  # 1 rad/s about z
    pred = read_prediction(write_prediction(tmp_path / "a.feather", t, pos=pos, q=q))
    same, inside = resample_prediction(pred, t + 1e-9)
    assert same is pred and inside.all()
    t_new = np.array([-0.05, 0.05, 0.42, 0.99, 1.2])
    out, inside = resample_prediction(pred, t_new)
    assert inside.tolist() == [False, True, True, True, False]
    assert np.allclose(out.pos[inside], np.stack([2.0 * t_new, -t_new], 1)[inside])
    assert np.allclose(out.q[inside], from_rotvec(np.outer(t_new, [0.0, 0.0, 1.0]))[inside], atol=1e-12)
    assert np.isnan(out.pos[~inside]).all() and np.isnan(out.q[~inside]).all()
    with pytest.raises(ValueError, match="a.feather: prediction spans .* does not overlap"):
        resample_prediction(pred, t + 100.0)


# ---------------------------------------------------------------- scoring


@pytest.fixture
def dataset():
    return [trajectory("building1/known/1", seed=1, building=1, split="known"),
            trajectory("building1/known/2", seed=2, building=1, split="known"),
            trajectory("building2/unknown/7", seed=3, building=2, split="unknown")]


def test_score_hand_computed_per_trajectory_and_pooled(tmp_path, dataset):
    a, b, c = dataset
    offset = np.array([3.0, 4.0, 0.0])
    sigma = np.full(len(a), 0.1)
    # a: orientation off by 0.08 rad with σ = 0.1 (every step within 1σ), position off by (3, 4).
    write_prediction(prediction_path(tmp_path, a.meta.name), a.t, pos=a.p_gt + offset, q=rotate_small(a.q_gt, 0.08),
                     sigma=sigma)
    # b: orientation off by 0.25 rad (within 3σ only), position scaled by 0.9.
    write_prediction(prediction_path(tmp_path, b.meta.name), b.t, pos=0.9 * b.p_gt, q=rotate_small(b.q_gt, 0.25),
                     sigma=sigma)
    # c: orientation only, exact.
    write_prediction(prediction_path(tmp_path, c.meta.name), c.t, q=c.q_gt)
    result = score(dataset, tmp_path, window_s=2.0)

    ra, rb, rc = (result["trajectories"][t.meta.name] for t in dataset)
    assert ra["orient_rmse"] == pytest.approx(0.08, abs=1e-9) and ra["orient_median"] == pytest.approx(0.08, abs=1e-9)
    assert ra["ate"] == pytest.approx(5.0, abs=1e-9) and ra["t_rte"] == pytest.approx(0.0, abs=1e-9)
    assert ra["d_rte"] == pytest.approx(0.0, abs=1e-9)
    assert (ra["within_1sigma"], ra["within_2sigma"]) == (1.0, 1.0)
    assert (rb["within_1sigma"], rb["within_2sigma"], rb["within_3sigma"]) == (0.0, 0.0, 1.0)
    assert rb["ate"] == pytest.approx(ate_np(b.p_gt, 0.9 * b.p_gt), rel=1e-9)
    assert rb["t_rte"] == pytest.approx(trte_np(b.p_gt, 0.9 * b.p_gt, 200), rel=1e-9)
    assert rc["orient_rmse"] == pytest.approx(0.0, abs=1e-7) and "ate" not in rc and "within_1sigma" not in rc

    g = result["groups"]["building1/known"]
    assert g["trajectories"] == 2
    assert g["orient_rmse"] == pytest.approx(math.sqrt((0.08**2 + 0.25**2) / 2), abs=1e-9)
    assert g["orient_median"] == pytest.approx((0.08 + 0.25) / 2, abs=1e-9)
    assert g["within_1sigma"] == pytest.approx(0.5)
    assert g["ate"] == pytest.approx(math.sqrt((25.0 + rb["ate"] ** 2) / 2), rel=1e-9)  # pooled over steps
    assert g["ate_traj_mean"] == pytest.approx((5.0 + rb["ate"]) / 2, rel=1e-9)
    everything = result["groups"]["all"]
    assert everything is result["summary"] and everything["trajectories"] == 3
    assert everything["orient_rmse"] == pytest.approx(math.sqrt((0.08**2 + 0.25**2) / 3), abs=1e-9)
    assert everything["ate"] == pytest.approx(g["ate"], rel=1e-12)  # c has no position
    assert result["groups"]["building2/unknown"]["trajectories"] == 1
    assert np.allclose(np.sort(result["orientation_errors"]["building1/known"])[[0, -1]], [0.08, 0.25])


def test_nan_ground_truth_and_mask_are_skipped(tmp_path):
    n = 400
    mask = np.ones(n, bool)
    mask[300:] = False  # e.g. BROAD's movement flag
    traj = trajectory("02_trial", n=n, mask=mask)
    traj.q_gt[50:60] = np.nan
    traj.p_gt[70:80] = np.nan
    est_q = rotate_small(np.nan_to_num(traj.q_gt, nan=1.0), 0.05)
    est_q[300:] = rotate_small(est_q[300:], 2.0)  # huge errors, but masked
    est_p = np.nan_to_num(traj.p_gt) + [0.3, 0.4, 0.0]
    est_p[300:] += 100.0
    write_prediction(prediction_path(tmp_path, "02_trial"), traj.t, pos=est_p, q=est_q)
    result = score([traj], tmp_path, window_s=1.0)
    r = result["trajectories"]["02_trial"]
    assert r["group"] is None and set(result["groups"]) == {"all"}
    assert r["orient_rmse"] == pytest.approx(0.05, abs=1e-9) and r["orient_steps"] == 290
    assert r["ate"] == pytest.approx(0.5, abs=1e-9) and r["pos_steps"] == 290
    assert r["t_rte"] == pytest.approx(0.0, abs=1e-9) and r["d_rte"] == pytest.approx(0.0, abs=1e-9)


def test_read_only_trajectory_arrays(tmp_path):
    traj = trajectory("a", n=300)
    for array in (traj.t, traj.q_gt, traj.p_gt):
        array.setflags(write=False)  # as arrays backed by Arrow buffers are
    write_prediction(prediction_path(tmp_path, "a"), traj.t, pos=traj.p_gt, q=traj.q_gt)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = score([traj], tmp_path, window_s=1.0)["trajectories"]["a"]
    assert r["ate"] == 0.0 and r["orient_rmse"] < 1e-7


def test_interpolated_predictions_and_partial_coverage(tmp_path):
    traj = trajectory("a", n=600)
    keep = slice(50, 550, 2)  # half rate, starting late and ending early
    write_prediction(prediction_path(tmp_path, "a"), traj.t[keep], pos=traj.p_gt[keep], q=traj.q_gt[keep])
    r = score([traj], tmp_path, window_s=1.0)["trajectories"]["a"]
    assert r["coverage"] == pytest.approx(499 / 600)
    assert r["orient_steps"] == 499
    assert r["orient_rmse"] < 1e-6 and r["ate"] < 1e-4  # interpolation of smooth motion is near exact


def test_alignment_by_the_start_only(tmp_path):
    traj = trajectory("a", n=500)
    world = from_yaw(np.array(1.2))  # the estimate's own world frame, rotated about z
    q_est = quat_mul(world, traj.q_gt)
    p_est = quat_rotate(world, traj.p_gt) + [10.0, -3.0, 0.0]
    write_prediction(prediction_path(tmp_path, "a"), traj.t, pos=p_est, q=q_est)
    raw = score([traj], tmp_path, align="none", window_s=1.0)["trajectories"]["a"]
    assert raw["orient_rmse"] == pytest.approx(1.2, abs=1e-6) and raw["ate"] > 5.0
    shifted = score([traj], tmp_path, align="start", window_s=1.0)["trajectories"]["a"]
    assert shifted["orient_rmse"] < 1e-7 and 0.1 < shifted["ate"] < raw["ate"]
    aligned = score([traj], tmp_path, align="start_yaw", window_s=1.0)["trajectories"]["a"]
    assert aligned["orient_rmse"] < 1e-7 and aligned["ate"] < 1e-9 and aligned["t_rte"] < 1e-9
    write_prediction(prediction_path(tmp_path, "a"), traj.t, pos=p_est)
    with pytest.raises(ValueError, match="'start_yaw' needs orientations"):
        score([traj], tmp_path, align="start_yaw")
    with pytest.raises(ValueError, match="align must be one of"):
        score([traj], tmp_path, align="fit")


def test_heading_alignment_removes_a_frame_heading_but_no_error(tmp_path):
    traj = trajectory("a", n=500)
    world = from_yaw(np.array(-2.5))
    # The estimate starts with a 0.8 rad heading transient that decays within 50 steps, then is exact
    # in its own frame (a filter whose first magnetometer sample was distorted).
    transient = from_yaw(0.8 * np.exp(-np.arange(500) / 10.0))
    q_est = quat_mul(world, quat_mul(transient, traj.q_gt))
    p_est = quat_rotate(world, traj.p_gt) + [4.0, 1.0, 0.0]
    write_prediction(prediction_path(tmp_path, "a"), traj.t, pos=p_est, q=q_est)
    start = score([traj], tmp_path, align="start", window_s=1.0)["trajectories"]["a"]
    heading = score([traj], tmp_path, align="heading", window_s=1.0)["trajectories"]["a"]
    assert start["orient_rmse"] > 0.7  # the transient became a constant error
    assert heading["orient_rmse"] < 0.2 and heading["ate"] < 1.0
    # A tilt error is not a frame heading: it stays.
    tilt = quat_mul(np.array([np.cos(0.15), np.sin(0.15), 0.0, 0.0]), traj.q_gt)
    write_prediction(prediction_path(tmp_path, "a"), traj.t, pos=traj.p_gt, q=quat_mul(world, tilt))
    tilted = score([traj], tmp_path, align="heading", window_s=1.0)["trajectories"]["a"]
    assert tilted["orient_rmse"] == pytest.approx(0.3, abs=0.02)
    write_prediction(prediction_path(tmp_path, "a"), traj.t, pos=p_est)
    with pytest.raises(ValueError, match="'heading' needs orientations"):
        score([traj], tmp_path, align="heading")


def test_missing_and_unmatched_predictions(tmp_path, dataset):
    a, b, _ = dataset
    for traj in (a, b):
        write_prediction(prediction_path(tmp_path, traj.meta.name), traj.t, q=traj.q_gt)
    write_prediction(prediction_path(tmp_path, "building9/known/1"), a.t, q=a.q_gt)
    with pytest.raises(FileNotFoundError, match=r"for 1 of 3 trajectories \(e.g. building2/unknown/7.feather"):
        score(dataset, tmp_path)
    result = score(dataset, tmp_path, allow_missing=True)
    assert result["missing"] == ["building2/unknown/7"] and result["unmatched"] == ["building9/known/1"]
    assert result["summary"]["trajectories"] == 2
    with pytest.raises(FileNotFoundError, match="prediction folder not found"):
        score(dataset, tmp_path / "nope")
    with pytest.raises(FileNotFoundError, match="no prediction file for 3 of 3"):
        score(dataset, tmp_path / "building1", allow_missing=True)


def test_write_report(tmp_path, dataset):
    a, b, c = dataset
    write_prediction(prediction_path(tmp_path / "pred", a.meta.name), a.t, pos=a.p_gt, q=a.q_gt)
    write_prediction(prediction_path(tmp_path / "pred", b.meta.name), b.t, pos=b.p_gt, q=rotate_small(b.q_gt, 0.2))
    write_prediction(prediction_path(tmp_path / "pred", c.meta.name), c.t, pos=c.p_gt)
    result = score(dataset, tmp_path / "pred")  # 5 s trajectories: no 60 s window, one end-to-end term each
    paths = write_report(result, tmp_path / "out")
    data = json.loads(paths["json"].read_text())
    assert data["summary"]["t_rte"] == pytest.approx(0.0, abs=1e-9) and data["summary"]["trajectories"] == 3
    assert data["groups"]["building1/known"]["orient_rmse"] == pytest.approx(math.sqrt(0.04 / 2), abs=1e-9)
    text = paths["markdown"].read_text()
    assert "| group | trajectories |" in text and "| building1/known | 2 |" in text
    assert "| building2/unknown/7 |" in text and "–" in text
    errors = np.load(paths["errors"])
    assert set(errors.files) == {"all", "building1__known"} and len(errors["all"]) == 2 * len(a)


def test_score_command_uses_the_dataset_reader(tmp_path, dataset, monkeypatch):
    fake = types.ModuleType("fake_reader")
    fake.read_root = lambda root: dataset if root == tmp_path / "data" else []
    monkeypatch.setitem(sys.modules, "fake_reader", fake)
    monkeypatch.setitem(scorer_module.READERS, "fake", ("fake_reader", "read_root"))
    for traj in dataset:
        write_prediction(prediction_path(tmp_path / "pred", traj.meta.name), traj.t, q=traj.q_gt)
    result = score_command(tmp_path / "data", tmp_path / "pred", tmp_path / "out", dataset="fake")
    assert result["summary"]["trajectories"] == 3 and (tmp_path / "out" / "metrics.md").is_file()
    with pytest.raises(ValueError, match="unknown dataset 'nope'"):
        score_command(tmp_path, tmp_path, tmp_path, dataset="nope")
