"""Importers for phone recordings: axes and signs against a known rotation, resampling, gaps, units."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from rich.console import Console
from scipy.spatial.transform import Rotation

import phone_fixture as P
from idol_lightning import geometry as G
from idol_lightning.cli import data as data_cli
from idol_lightning.data.idol_reader import read_idol_root
from idol_lightning.data.importers import ColumnMapping, SensorLoggerOptions, read_recording
from idol_lightning.data.validation import DataError, ValidationConfig


@pytest.fixture(autouse=True)
def wide_console(monkeypatch):
    monkeypatch.setattr(data_cli, "console", Console(width=1000))


def _check_known_motion(traj, seconds=30.0):
    """The phone's y axis points up and it turns about it (phone_fixture's motion)."""
    assert traj.rate == pytest.approx(100.0, rel=1e-3) and traj.duration == pytest.approx(seconds, abs=0.05)
    np.testing.assert_allclose(traj.acc, np.tile([0.0, P.G, 0.0], (len(traj), 1)), atol=1e-6)
    np.testing.assert_allclose(traj.gyr, np.tile([0.0, P.YAW_RATE, 0.0], (len(traj), 1)), atol=1e-6)
    # the phone's orientation maps the specific force onto +z of the world
    up = Rotation.from_quat(traj.q_api[:, [1, 2, 3, 0]]).apply(traj.acc)
    np.testing.assert_allclose(up, np.tile([0.0, 0.0, P.G], (len(traj), 1)), atol=1e-5)
    assert np.isfinite(traj.mag).all()


@pytest.mark.parametrize("platform, standardised", [("ios", False), ("android", False), ("ios", True)])
def test_sensor_logger_axes_and_signs(tmp_path, platform, standardised):
    """iOS (Accelerometer + Gravity, opposite sign), Android (TotalAcceleration) and iOS with
    'Standardise Units & Frames' all give the specific force; the 200-Hz gyro is box-averaged."""
    export = P.write_sensor_logger(tmp_path / "walk.zip", platform=platform, standardised=standardised)
    (traj,) = read_recording(export)
    assert traj.meta.name == "walk" and traj.q_gt is None
    _check_known_motion(traj)
    # the same export unpacked into a folder reads the same
    (folder_traj,) = read_recording(P.write_sensor_logger(tmp_path / "walk_folder", platform=platform,
                                                          standardised=standardised))
    np.testing.assert_allclose(folder_traj.acc, traj.acc)


def test_the_platform_override_flips_the_sign(tmp_path):
    export = P.write_sensor_logger(tmp_path / "walk.zip", platform="android")
    (traj,) = read_recording(export, options=SensorLoggerOptions(platform="ios"))
    assert np.median(traj.acc[:, 1]) == pytest.approx(-P.G, abs=1e-6)


def test_plain_table_in_g_with_a_mapping_file(tmp_path):
    table = P.write_table(tmp_path / "walk.csv", acc_unit="g")
    mapping = tmp_path / "mapping.json"
    mapping.write_text(json.dumps({"acc_unit": "g"}))
    (traj,) = read_recording(table, mapping=ColumnMapping.from_file(mapping))
    _check_known_motion(traj)


def test_import_writes_the_idol_layout_read_back_by_the_reader(tmp_path, capsys):
    """With ground truth the imported file is a training file: the IDOL reader gives it back."""
    table = P.write_table(tmp_path / "walk.feather", ground_truth=True)
    root = tmp_path / "root"
    with pytest.raises(SystemExit) as exit_info:
        data_cli.main(["import", str(table), "--out", str(root), "--building", "2", "--split", "unknown"])
    assert exit_info.value.code == 0
    (traj,) = read_idol_root(root)
    assert traj.meta.name == "building2/unknown/walk"
    np.testing.assert_allclose(traj.acc, np.tile([0.0, P.G, 0.0], (len(traj), 1)), atol=1e-6)
    assert G.angle_error(traj.q_gt, P.motion(traj.t - traj.t[0])["q"]).max() < 1e-3
    np.testing.assert_allclose(traj.p_gt[:, 0], 0.8 * (traj.t - traj.t[0]), atol=2e-3)
    with pytest.raises(SystemExit):
        data_cli.main(["import", str(P.write_sensor_logger(tmp_path / "s.zip")), "--out", str(root)])
    assert "no ground-truth orientation, ground-truth position (written as NaN)" in capsys.readouterr().out


def test_short_gaps_are_filled_long_gaps_fail_or_split(tmp_path):
    (traj,) = read_recording(P.write_sensor_logger(tmp_path / "short.zip", gap=(10.0, 10.03)))
    _check_known_motion(traj)
    assert any("interpolated" in r or "filled" in r for r in traj.repairs)
    long_gap = P.write_sensor_logger(tmp_path / "long.zip", gap=(10.0, 12.0))
    with pytest.raises(DataError, match=r"long\.zip: run of \d+ samples \(2\.\d+ s\) with NaN/inf or missing values "
                                        r"in gyr.*long_gap='split'"):
        read_recording(long_gap)
    pieces = read_recording(long_gap, cfg=ValidationConfig(long_gap="split"))
    assert [p.meta.name for p in pieces] == ["long#0", "long#1"]
    assert pieces[0].duration == pytest.approx(10.0, abs=0.05)


@pytest.mark.parametrize("case, message", [
    ("slow", r"Gyroscope\.csv: sample rate 49.9 Hz is far from the expected 100 Hz .*slower ones cannot be"),
    ("g_as_ms2", r"accelerometer: median \|a\| = 1\.00 m/s², which looks like g .*declare acc_unit: g"),
    ("deg_as_rad", r"gyroscope: 99th-percentile rate .* looks like deg/s"),
    ("no_gravity", r"Accelerometer\.csv is the acceleration without gravity"),
    ("backwards", r"timestamps are not monotonic: 1 backward steps"),
    ("missing_column", r"missing columns: gyr_z; misnamed columns: 'gyr_zz' \(did you mean 'gyr_z'\?\)"),
])
def test_bad_recordings_are_one_line_errors(tmp_path, case, message):
    if case == "slow":
        path = P.write_sensor_logger(tmp_path / "rec.zip", gyro_rate_hz=50.0)
    elif case == "no_gravity":
        path = P.write_sensor_logger(tmp_path / "rec", platform="ios")
        (path / "Gravity.csv").unlink()
    else:
        path = P.write_table(tmp_path / "rec.csv")
        frame = pd.read_csv(path)
        if case == "g_as_ms2":
            frame[["acc_x", "acc_y", "acc_z"]] /= P.G
        elif case == "deg_as_rad":
            frame["gyr_x"] = 40.0 * np.sin(frame["time"])  # 2300 °/s peaks: deg/s values
        elif case == "backwards":
            frame.loc[500, "time"] = frame.loc[498, "time"]
        elif case == "missing_column":
            frame = frame.rename(columns={"gyr_z": "gyr_zz"})
        frame.to_csv(path, index=False)
    with pytest.raises(DataError, match=message) as info:
        read_recording(path)
    assert "\n" not in str(info.value) and str(info.value).startswith(str(path))


def test_import_cli_bad_input_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        data_cli.main(["import", str(tmp_path / "nothing.csv"), "--out", str(tmp_path / "root")])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "nothing.csv: file not found" in err and "Traceback" not in err
