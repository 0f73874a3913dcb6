"""Real data get no simulator site field; the site field estimated from undisturbed recordings (issue 22, item 5)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import compose
from scipy.spatial.transform import Rotation

from idol_lightning.calibration.site_field import estimate_site_field
from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta


@pytest.mark.parametrize("data", ["idol", "broad"])
def test_real_data_configs_give_no_site_field(data, tmp_path):
    cfg = compose("train", [f"data={data}"], tmp_path).data.recording_calibration
    assert cfg.site_field_uT is None and cfg.site_inclination_deg is None
    assert cfg.first_s == 20.0  # the other options still come from sim.yaml


def test_the_simulator_keeps_its_site_field(tmp_path):
    cfg = compose("train", [], tmp_path).data.recording_calibration
    assert cfg.site_field_uT == 50.0 and cfg.site_inclination_deg == 61.0


def _recording(seed: int, field_uT: float, dip_deg: float, declination_deg: float) -> Trajectory:
    rng = np.random.default_rng(seed)
    n = 2000
    q = Rotation.random(n, random_state=seed)
    dip, dec = np.radians(dip_deg), np.radians(declination_deg)
    b_world = field_uT * np.array([np.cos(dip) * np.sin(dec), np.cos(dip) * np.cos(dec), -np.sin(dip)])
    hard_iron = np.array([60.0, -55.0, 410.0])
    mag = q.inv().apply(b_world) + hard_iron + rng.normal(0.0, 0.5, (n, 3))
    meta = TrajectoryMeta(name=f"r{seed}", dataset="idol", source=Path(f"/x/r{seed}.feather"))
    return Trajectory(t=np.arange(n) / 100.0, acc=np.zeros((n, 3)), gyr=np.zeros((n, 3)), mag=mag, meta=meta,
                      q_gt=q.as_quat(scalar_first=True))


def test_site_field_is_recovered_from_ground_truth_and_raw_readings():
    est = estimate_site_field([_recording(s, f, d, 2.4) for s, f, d in [(0, 41.0, 58.0), (1, 42.0, 59.0),
                                                                        (2, 43.0, 60.0)]])
    assert est.field_uT == pytest.approx(42.0, abs=0.1)
    assert est.inclination_deg == pytest.approx(59.0, abs=0.1)
    assert len(est.per_file_field_uT) == 3 and "3 files" in est.describe()


def test_site_field_needs_ground_truth():
    traj = _recording(0, 42.0, 59.0, 0.0)
    traj.q_gt = None
    with pytest.raises(ValueError, match="r0.feather: no ground-truth orientation"):
        estimate_site_field([traj])
