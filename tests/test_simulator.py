"""Tests of the physically grounded simulator (idol_lightning.data.simulator) on the ``tiny`` preset."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from idol_lightning.data.idol_layout import (
    ACC_SIGN_COREMOTION, ALL_COLUMNS, GT_ORIENT, GT_POS, METADATA_FILE, PHONE_ACC, PHONE_GYR, PHONE_MAG,
    R_STENCIL_PHONE, STANDARD_GRAVITY, TIMESTAMP,
)
from idol_lightning.data.simulator import SIMULATION_FILE, get_preset, realism_report, simulate_dataset
from idol_lightning.data.simulator.buildings import heading_error, make_building
from idol_lightning.data.simulator.dataset import stencil_phone_quaternion
from idol_lightning.data.simulator.figures import to_building_frame
from idol_lightning.data.simulator.motion import DT, device_kinematics, simulate_motion
from idol_lightning.data.simulator.subjects import KNOWN_SUBJECTS, UNKNOWN_SUBJECTS, make_subjects
from idol_lightning.geometry.quaternion import (
    boxminus, from_rotvec, integrate_gyro, normalize, quat_conj, quat_mul, quat_rotate,
)
from simulation_summary import mismatches, summarize

EXPECTED_FOLDERS = {"building1": {"train", "known", "unknown"}, "building2": {"known", "unknown"},
                    "building3": {"known", "unknown"}}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("sim") / "tiny"
    simulate_dataset(root, preset="tiny", seed=0)
    return root


def _files(root: Path) -> list[Path]:
    return sorted(root.glob("building*/*/*.feather"))


def _description(root: Path) -> dict:
    return json.loads((root / SIMULATION_FILE).read_text())


def _phone_gt(frame: pd.DataFrame) -> np.ndarray:
    return quat_mul(frame[GT_ORIENT].to_numpy(copy=True), stencil_phone_quaternion())


def _angles(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    return np.linalg.norm(boxminus(q1, q2), axis=-1)


def _vector_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def test_layout_metadata_and_columns(tiny):
    folders = {p.name: {s.name for s in p.iterdir() if s.is_dir()} for p in tiny.iterdir() if p.is_dir()}
    assert folders == EXPECTED_FOLDERS
    preset = get_preset("tiny")
    for (b, split), n in preset.files.items():
        folder = tiny / f"building{b}" / split
        stems = sorted(int(p.stem) for p in folder.glob("*.feather"))
        assert stems == list(range(n))
        metadata = json.loads((folder / METADATA_FILE).read_text())
        assert sorted(metadata, key=int) == [str(s) for s in stems]
        for entry in metadata.values():
            assert set(entry) == {"subjectID", "calibration"}
            pool = UNKNOWN_SUBJECTS if split == "unknown" else KNOWN_SUBJECTS
            assert entry["subjectID"] in pool
    for path in _files(tiny):
        frame = pd.read_feather(path)
        assert list(frame.columns) == ALL_COLUMNS
        assert all(dtype == np.float64 for dtype in frame.dtypes)
        assert np.isfinite(frame.to_numpy(copy=True)).all()


def test_calibration_spans_in_metadata(tiny):
    spans, plain = 0, 0
    for meta_path in tiny.glob("building*/*/" + METADATA_FILE):
        for stem, entry in json.loads(meta_path.read_text()).items():
            if entry["calibration"] is False:
                plain += 1
                continue
            spans += 1
            t = pd.read_feather(meta_path.parent / f"{stem}.feather")[TIMESTAMP].to_numpy(copy=True)
            t0, t1 = entry["calibration"]
            assert t[0] < t0 < t1 < t[-1]
            gyr = pd.read_feather(meta_path.parent / f"{stem}.feather")[PHONE_GYR].to_numpy(copy=True)
            inside = (t > t0 + 2) & (t < t1 - 2)
            # The calibration turns the device about all axes: every axis sees large rates.
            assert np.all(np.abs(gyr[inside]).max(axis=0) > 0.5)
    assert spans >= 2 and plain >= spans


def test_timestamps_strictly_increasing_at_100hz(tiny):
    for path in _files(tiny):
        t = pd.read_feather(path)[TIMESTAMP].to_numpy(copy=True)
        dt = np.diff(t)
        assert np.all(dt > 0)
        assert abs(np.median(dt) - 0.01) < 1e-4
        assert t[0] > 1.5e9  # Unix epoch seconds
        assert 30.0 < t[-1] - t[0] < 70.0


def test_same_seed_identical_bytes_other_seed_differs(tiny, tmp_path):
    again = tmp_path / "again"
    other = tmp_path / "other"
    simulate_dataset(again, preset="tiny", seed=0)
    simulate_dataset(other, preset="tiny", seed=1)
    for path in [*_files(tiny), *tiny.glob("building*/*/" + METADATA_FILE), tiny / SIMULATION_FILE]:
        assert (again / path.relative_to(tiny)).read_bytes() == path.read_bytes(), path
    first = pd.read_feather(tiny / "building1/train/0.feather")
    changed = pd.read_feather(other / "building1/train/0.feather")
    n = min(len(first), len(changed))
    assert not np.allclose(first[PHONE_ACC].to_numpy(copy=True)[:n], changed[PHONE_ACC].to_numpy(copy=True)[:n])


def test_positions_start_at_origin_and_move(tiny):
    for path in _files(tiny):
        p = pd.read_feather(path)[GT_POS].to_numpy(copy=True)
        np.testing.assert_allclose(p[0, :2], 0.0, atol=1e-12)
        assert np.linalg.norm(p[:, :2], axis=1).max() > 3.0  # they walked somewhere
        assert 0.7 < np.median(p[:, 2]) < 1.6  # hand height above the floor


def test_still_start_reads_gravity_on_up_axis(tiny):
    """The first second is standing still: |specific force| ≈ g, along the device's up axis."""
    for path in _files(tiny):
        frame = pd.read_feather(path).iloc[:100]
        f = ACC_SIGN_COREMOTION * STANDARD_GRAVITY * frame[PHONE_ACC].to_numpy(copy=True)
        mean_f = f.mean(axis=0)
        assert abs(np.linalg.norm(mean_f) - STANDARD_GRAVITY) < 0.25
        up_in_device = quat_rotate(quat_conj(_phone_gt(frame)), np.array([0.0, 0.0, 1.0])).mean(axis=0)
        assert _vector_angle(mean_f, up_in_device) < 5.0


def test_device_kinematics_exact_cases():
    n = 500
    t = np.arange(n) * DT
    q0 = normalize(np.array([0.9, 0.2, -0.3, 0.1]))
    # Still and tilted: reads +g on the world-up axis expressed in the device frame, no rotation.
    _, f, w = device_kinematics(np.zeros((n, 3)), np.tile(q0, (n, 1)))
    np.testing.assert_allclose(f, np.tile(quat_rotate(quat_conj(q0), np.array([0, 0, STANDARD_GRAVITY])), (n, 1)), atol=1e-9)
    np.testing.assert_allclose(w, 0.0, atol=1e-12)
    # Constant body rate: q(t) = q0 ⊗ exp(ω t / 2) gives ω back.
    omega = np.array([0.3, -1.2, 0.7])
    _, _, w = device_kinematics(np.zeros((n, 3)), quat_mul(q0, from_rotvec(t[:, None] * omega)))
    np.testing.assert_allclose(w, np.tile(omega, (n, 1)), atol=1e-6)
    # Uniform circular motion: centripetal acceleration v²/r towards the centre.
    r, speed = 2.0, 1.5
    angle = speed / r * t
    p = np.column_stack([r * np.cos(angle), r * np.sin(angle), np.zeros(n)])
    acc, _, _ = device_kinematics(p, np.tile(q0, (n, 1)))
    np.testing.assert_allclose(np.linalg.norm(acc[1:-1], axis=1), speed**2 / r, rtol=1e-4)


def test_true_gyro_integrates_to_true_orientation():
    rng = np.random.default_rng(3)
    motion = simulate_motion(make_building(1, 0), make_subjects(0)[2], 60.0, rng, calibration_s=15.0)
    for start_s in (motion.calibration[0] + 3.0, motion.walking[0] + 10.0):
        k = int(start_s / DT)
        q = integrate_gyro(motion.q[k], motion.omega[k:k + 1000], DT)[:-1]
        assert _angles(q, motion.q[k:k + 1000]).max() < 0.06
        assert _angles(motion.q[k:k + 1000], motion.q[k]).max() > 0.3  # the test window does rotate


def test_noisy_gyro_in_file_follows_ground_truth(tiny):
    """Over 3 s of calibration rotations the file's gyro, integrated, tracks the ground truth."""
    checked = 0
    for meta_path in tiny.glob("building*/*/" + METADATA_FILE):
        for stem, entry in json.loads(meta_path.read_text()).items():
            if entry["calibration"] is False:
                continue
            frame = pd.read_feather(meta_path.parent / f"{stem}.feather")
            t = frame[TIMESTAMP].to_numpy(copy=True)
            k = int(np.searchsorted(t, entry["calibration"][0] + 2.0))
            q_gt = _phone_gt(frame.iloc[k:k + 300])
            gyr = frame[PHONE_GYR].to_numpy(copy=True)[k:k + 300]
            q = integrate_gyro(q_gt[0], gyr, np.diff(t[k:k + 301]))[:-1]
            assert _angles(q, q_gt).max() < 0.12
            assert _angles(q_gt, q_gt[0]).max() > 0.8
            checked += 1
    assert checked >= 2


def test_magnetometer_minus_hard_iron_points_along_local_field(tiny):
    description = _description(tiny)
    for name, record in description["recordings"].items():
        frame = pd.read_feather(tiny / f"{name}.feather")
        building = make_building(int(name.split("/")[0].removeprefix("building")), description["seed"],
                                 description.get("field_model", "dipoles"))
        p = to_building_frame(building, frame[GT_POS].to_numpy(copy=True), np.array(record["origin_xy"]))
        local_world = building.to_world(building.field(p))
        raw = frame[PHONE_MAG].to_numpy(copy=True)
        q_gt = _phone_gt(frame)
        measured = quat_rotate(q_gt, raw - np.array(record["hard_iron"]))
        assert np.median(_vector_angle(measured, local_world)) < 6.0
        assert np.median(_vector_angle(quat_rotate(q_gt, raw), local_world)) > 30.0  # hard iron dominates raw
        assert np.linalg.norm(record["hard_iron"]) > 100.0


def test_walking_has_a_step_rhythm(tiny):
    """Vertical specific force while walking peaks at a human cadence (the subjects' 1.6–2.2 Hz,
    modulated by their speed changes); standing still it has no such rhythm."""
    description = _description(tiny)
    for name, record in description["recordings"].items():
        frame = pd.read_feather(tiny / f"{name}.feather")
        t = frame[TIMESTAMP].to_numpy(copy=True)
        f = ACC_SIGN_COREMOTION * STANDARD_GRAVITY * frame[PHONE_ACC].to_numpy(copy=True)
        vertical = quat_rotate(_phone_gt(frame), f)[:, 2]
        walk = vertical[(t > record["walking"][0] + 3.0) & (t < record["walking"][1] - 3.0)]
        spectrum = np.abs(np.fft.rfft(walk - walk.mean()))
        freqs = np.fft.rfftfreq(len(walk), DT)
        band = freqs > 0.5
        assert 1.3 < freqs[band][np.argmax(spectrum[band])] < 2.7, name
        assert spectrum[band].max() > 10.0 * np.median(spectrum[band])
        assert walk.std() > 5.0 * vertical[:100].std()  # the first second is standing still


def test_buildings_differ_in_size_turns_and_field():
    buildings = [make_building(b, 0) for b in (1, 2, 3)]
    extents = [max(b.extent) for b in buildings]
    assert max(extents) / min(extents) > 3.0 and max(extents) > 100.0 and min(extents) < 50.0
    assert len({b.turn_sigma for b in buildings}) == 3
    norths = [np.arctan2(b.earth_field[1], b.earth_field[0]) for b in buildings]
    assert len({round(n, 3) for n in norths}) == 3
    for b in buildings:
        earth = np.linalg.norm(b.earth_field)
        assert 45.0 < earth < 55.0
        inclination = np.degrees(np.arcsin(-b.earth_field[2] / earth))
        assert 55.0 < inclination < 65.0
        along = np.concatenate([b.nodes[b.edges[:, 0]] + s * (b.nodes[b.edges[:, 1]] - b.nodes[b.edges[:, 0]])
                                for s in np.linspace(0.0, 1.0, 60)])
        field = b.field(np.column_stack([along, np.full(len(along), 1.1)]))
        distortion = np.linalg.norm(field - b.earth_field, axis=1)
        heading = np.abs(np.degrees(heading_error(field, b.earth_field)))
        assert np.percentile(distortion, 95) > 10.0 and np.percentile(heading, 95) > 15.0
        assert np.median(heading) < 20.0
    fields = [np.percentile(np.linalg.norm(b.field_grid - b.earth_field, axis=-1), 90) for b in buildings]
    assert len({round(float(f), 1) for f in fields}) == 3


def test_realism_report_measures_and_plots(tiny, tmp_path):
    report = realism_report(tiny, tmp_path / "figures", building=1)
    assert set(report["api_rmse_rad"]) == {"building1", "building2", "building3"}
    for value in report["api_rmse_rad"].values():
        assert 0.005 < value < 1.5
    for stats in report["mag_heading_error_deg"].values():
        assert stats["median_abs"] < stats["p95_abs"] <= stats["max_abs"]
    assert sum(report["hours"].values()) == pytest.approx(
        sum(r["duration_s"] for r in _description(tiny)["recordings"].values()) / 3600.0, rel=0.01)
    for figure in report["figures"]:
        assert Path(figure).stat().st_size > 10_000


def test_bad_requests_fail_clearly(tmp_path):
    with pytest.raises(ValueError, match="preset"):
        simulate_dataset(tmp_path / "x", preset="huge")
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not empty"):
        simulate_dataset(tmp_path / "busy", preset="tiny")
    with pytest.raises(ValueError, match="building"):
        make_building(4)
    with pytest.raises(FileNotFoundError, match=SIMULATION_FILE):
        realism_report(tmp_path / "busy", tmp_path / "figs")


def test_stencil_phone_rotation_matches_published_matrix():
    q = stencil_phone_quaternion()
    basis = np.eye(3)
    np.testing.assert_allclose(quat_rotate(np.tile(q, (3, 1)), basis).T, R_STENCIL_PHONE, atol=1e-3)


def test_trainings_that_start_together_simulate_the_root_once_and_never_read_it_half_written(tiny, tmp_path):
    """Two processes (two `make -j2` cells on a fresh checkout) call ``simulate_if_absent`` on one root at
    once: the root appears only complete, equal to a simulation made alone, with no private copy left;
    a later call finds it and simulates nothing."""
    import subprocess
    import sys

    from idol_lightning.data.simulator import simulate_if_absent

    root = tmp_path / "data" / "sim-tiny-seed0"
    script = ("import sys; from pathlib import Path; from idol_lightning.data.simulator import simulate_if_absent; "
              "simulate_if_absent(Path(sys.argv[1]), preset='tiny', seed=0); "
              f"assert (Path(sys.argv[1]) / '{SIMULATION_FILE}').is_file(), 'a half-written root was taken as done'")
    procs = [subprocess.Popen([sys.executable, "-c", script, str(root)], stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    for proc in procs:
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err[-3000:]
    # the same dataset as this process's, to the last bits other processes may round differently
    assert mismatches(summarize(root), summarize(tiny)) == []
    assert [p.relative_to(root) for p in _files(root)] == [p.relative_to(tiny) for p in _files(tiny)]
    assert sorted(p.name for p in root.parent.iterdir()) == ["sim-tiny-seed0"]
    assert simulate_if_absent(root, preset="tiny", seed=0) is None
