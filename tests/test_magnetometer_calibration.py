"""Ellipsoid-fit magnetometer calibration on synthetic hard/soft iron."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from idol_lightning.calibration import MagCalibration, calibration_samples, fit_ellipsoid, fit_trajectories
from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.geometry import from_rotvec, quat_conj, quat_rotate, to_rotmat

RNG = np.random.default_rng(11)
B_WORLD = np.array([20.0, 0.0, -45.0])  # µT, Earth-like with a strong vertical component
OFFSET = np.array([180.0, -240.0, 95.0])  # µT, iPhone-like hard iron
V = to_rotmat(from_rotvec(np.array([0.3, -0.5, 0.8])))
SOFT = V @ np.diag([1.15, 0.9, 1.05]) @ V.T  # symmetric soft iron


def random_quats(n: int) -> np.ndarray:
    q = RNG.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def raw_readings(q: np.ndarray, noise: float = 0.4) -> tuple[np.ndarray, np.ndarray]:
    """Raw readings of the world field for device orientations ``q``, and the true device-frame field."""
    b_dev = quat_rotate(quat_conj(q), B_WORLD)
    raw = b_dev @ SOFT.T + OFFSET + noise * RNG.normal(size=b_dev.shape)
    return raw, b_dev


def test_recovers_hard_and_soft_iron():
    raw, _ = raw_readings(random_quats(3000))
    cal = fit_ellipsoid(raw)
    field = np.linalg.norm(B_WORLD)
    assert np.allclose(cal.offset, OFFSET, atol=0.1)
    assert np.allclose(cal.matrix, cal.matrix.T)
    assert cal.field_strength_uT == pytest.approx(field * np.linalg.det(SOFT) ** (1 / 3), rel=2e-3)
    assert np.allclose(cal.matrix, np.linalg.inv(SOFT) / field, rtol=0, atol=5e-5)
    # New noise-free readings map onto the true field direction (soft iron symmetric → no rotation).
    clean, b_dev = raw_readings(random_quats(200), noise=0.0)
    m_cal = cal.apply(clean)
    assert np.allclose(np.linalg.norm(m_cal, axis=-1), 1.0, atol=3e-3)
    assert np.allclose(m_cal, b_dev / field, atol=3e-3)
    # Raw readings are far from a sphere; the offset alone would not fix it.
    assert np.ptp(np.linalg.norm(clean - OFFSET, axis=-1)) > 5.0


def test_partial_coverage_half_sphere_still_fits():
    q = random_quats(4000)
    raw, _ = raw_readings(q, noise=0.2)
    keep = (raw - OFFSET)[:, 2] > -10.0  # only part of the ellipsoid is seen
    cal = fit_ellipsoid(raw[keep])
    assert np.allclose(cal.offset, OFFSET, atol=0.2)


def test_chunked_scatter_matches_one_chunk(monkeypatch):
    import idol_lightning.calibration.magnetometer as magnetometer

    raw, _ = raw_readings(random_quats(1000))
    whole = fit_ellipsoid(raw)
    monkeypatch.setattr(magnetometer, "_CHUNK", 37)
    chunked = fit_ellipsoid(raw)
    assert np.allclose(chunked.offset, whole.offset, atol=1e-9) and np.allclose(chunked.matrix, whole.matrix)


def test_apply_numpy_and_torch_agree_batched():
    raw, _ = raw_readings(random_quats(500))
    cal = fit_ellipsoid(raw)
    batch = raw[:60].reshape(2, 30, 3)
    out_np = cal.apply(batch)
    out_t = cal.apply(torch.tensor(batch, dtype=torch.float32))
    assert isinstance(out_t, torch.Tensor) and out_t.dtype == torch.float32 and out_t.shape == (2, 30, 3)
    assert np.allclose(out_t.numpy(), out_np, atol=1e-5)


def test_planar_rotation_is_rejected():
    yaw = RNG.uniform(-np.pi, np.pi, 1000)
    q = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], -1)  # rotation about z only
    raw, _ = raw_readings(q)
    with pytest.raises(ValueError, match="span too few directions"):
        fit_ellipsoid(raw)


def test_non_ellipsoid_data_is_rejected():
    # A hyperboloid of one sheet, x² + y² − z² = 1: spans 3-D but is no ellipsoid.
    z = RNG.uniform(-1.5, 1.5, 2000)
    phi = RNG.uniform(-np.pi, np.pi, 2000)
    r = np.sqrt(1 + z**2)
    samples = 40.0 * np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)
    with pytest.raises(ValueError, match="do not fit an ellipsoid"):
        fit_ellipsoid(samples)


def test_bad_input_errors():
    raw, _ = raw_readings(random_quats(100))
    with pytest.raises(ValueError, match="at least 200"):
        fit_ellipsoid(raw, min_samples=200)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        fit_ellipsoid(raw[:, :2])
    raw[5, 1] = np.nan
    with pytest.raises(ValueError, match="1 rows with NaN"):
        fit_ellipsoid(raw)


def test_dict_round_trip_through_json():
    raw, _ = raw_readings(random_quats(500))
    cal = fit_ellipsoid(raw)
    back = MagCalibration.from_dict(json.loads(json.dumps(cal.to_dict())))
    assert np.array_equal(back.offset, cal.offset) and np.array_equal(back.matrix, cal.matrix)
    assert back.field_strength_uT == cal.field_strength_uT
    assert np.allclose(back.apply(raw), cal.apply(raw))
    with pytest.raises(ValueError, match="missing \\['matrix'\\]"):
        MagCalibration.from_dict({"offset": [0, 0, 0], "field_strength_uT": 1.0})
    with pytest.raises(ValueError, match="offset \\(3,\\)"):
        MagCalibration.from_dict({"offset": [0, 0], "matrix": np.eye(3).tolist(), "field_strength_uT": 1.0})


def make_trajectory(n: int, calibration) -> Trajectory:
    t = np.arange(n) / 100.0
    raw, _ = raw_readings(random_quats(n))
    zeros = np.zeros((n, 3))
    meta = TrajectoryMeta(name="b/known/1", dataset="sim", source=Path("b/known/1.feather"),
                          calibration=calibration, has_calibration=calibration is not None)
    return Trajectory(t=t, acc=zeros, gyr=zeros, mag=raw, meta=meta)


def test_calibration_samples_select_segment_and_drop_nan():
    with_cal = make_trajectory(400, (1.0, 2.0))
    without = make_trajectory(300, None)
    seg = calibration_samples([with_cal, without])
    assert np.array_equal(seg, with_cal.mag[100:201])
    assert len(calibration_samples([with_cal, without], "all")) == 700
    with_cal.mag[0] = np.nan
    assert len(calibration_samples([with_cal, without], "all")) == 699  # non-finite rows dropped
    with pytest.raises(ValueError, match="no trajectory has a calibration segment"):
        calibration_samples([without])
    cal = fit_trajectories([with_cal, without], segment="all")
    assert np.allclose(cal.offset, OFFSET, atol=1.0)
