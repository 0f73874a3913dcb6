"""Bad inputs are rejected with the file and the problem named, short defects repaired and reported
(docs/data.md); and ``summarize_root`` lists every bad file."""
from __future__ import annotations

import io

import numpy as np
import pandas as pd
from conftest import BROAD_ROOT
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from idol_fixture import T0, idol_frame, phone_orientation, write_frame, write_idol_root, write_metadata
from rich.console import Console

from idol_lightning.data import idol_layout as L
from idol_lightning.data.dataset_summary import print_summary, summarize_root
from idol_lightning.data.idol_reader import IdolReaderConfig, read_idol_file
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.validation import DataError, ValidationConfig
from idol_lightning.geometry import boxminus

N = 300  # 3 s at 100 Hz


def write(tmp_path, frame: pd.DataFrame, stem: str = "0"):
    return write_frame(tmp_path / "building1" / "known" / f"{stem}.feather", frame)


def read(path, **validation):
    return read_idol_file(path, cfg=IdolReaderConfig(validation=ValidationConfig(**validation)))


def raises(path, *fragments, **validation):
    """Reading ``path`` fails with a DataError whose message starts with the path and holds ``fragments``."""
    with pytest.raises(DataError) as info:
        read(path, **validation)
    message = str(info.value)
    assert message.startswith(str(path)), message
    for fragment in fragments:
        assert fragment in message, message
    return message


def assert_valid(tr: Trajectory) -> None:
    assert np.all(np.diff(tr.t) > 0)
    for name in ("acc", "gyr", "mag", "q_gt", "p_gt", "q_api"):
        assert np.isfinite(getattr(tr, name)).all(), name
    np.testing.assert_allclose(np.linalg.norm(tr.q_gt, axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(tr.q_api, axis=1), 1.0, atol=1e-9)


def test_missing_column(tmp_path):
    path = write(tmp_path, idol_frame(N).drop(columns=["iphoneMagZ", "orientW"]))
    raises(path, "missing columns", "orientW", "iphoneMagZ")


def test_misnamed_column_suggests_the_right_name(tmp_path):
    path = write(tmp_path, idol_frame(N).rename(columns={"iphoneGyroX": "iphoneGyrX"}))
    raises(path, "missing columns: iphoneGyroX", "'iphoneGyrX' (did you mean 'iphoneGyroX'?)")


def test_string_column_is_rejected(tmp_path):
    frame = idol_frame(N)
    frame["iphoneAccX"] = frame["iphoneAccX"].map(lambda v: f"{v:.3f}")
    raises(write(tmp_path, frame), "non-numeric columns", "iphoneAccX")


def test_integer_columns_are_accepted(tmp_path):
    frame = idol_frame(N)
    frame["processedPosZ"] = np.zeros(N, dtype=np.int64)
    tr, = read(write(tmp_path, frame))
    assert tr.p_gt.dtype == np.float64 and np.all(tr.p_gt[:, 2] == 0)


def test_short_nan_run_is_interpolated_and_reported(tmp_path):
    frame = idol_frame(N)
    clean, = read(write(tmp_path, frame, "clean"))
    frame.loc[100:102, ["iphoneGyroX", "iphoneGyroY"]] = np.nan
    frame.loc[200:203, L.GT_ORIENT] = np.nan
    tr, = read(write(tmp_path, frame))
    assert_valid(tr)
    assert len(tr) == N
    np.testing.assert_allclose(tr.gyr[100:103], clean.gyr[100:103], atol=0.01)
    err = np.linalg.norm(boxminus(tr.q_gt[200:204], phone_orientation(tr.t[200:204] - T0)), axis=1)
    assert err.max() < 1e-4
    assert any("interpolated 7 rows" in r and "iphoneGyro: 3" in r and "orient: 4" in r for r in tr.repairs), tr.repairs


def test_inf_counts_as_missing(tmp_path):
    frame = idol_frame(N)
    frame.loc[150, "iphoneMagY"] = np.inf
    tr, = read(write(tmp_path, frame))
    assert np.isfinite(tr.mag).all() and any("iphoneMag: 1" in r for r in tr.repairs)


@pytest.mark.parametrize(("length", "repaired"), [(5, True), (6, False)])
def test_repair_limit_is_max_gap_repair_s(tmp_path, length, repaired):
    frame = idol_frame(N)
    frame.loc[100:100 + length - 1, "iphoneMagZ"] = np.nan
    path = write(tmp_path, frame)
    if repaired:
        assert len(read(path, max_gap_repair_s=0.05)[0]) == N
    else:
        raises(path, f"run of {length} samples", max_gap_repair_s=0.05)


def test_long_nan_run_is_rejected_by_default(tmp_path):
    frame = idol_frame(N)
    frame.loc[100:149, "iphoneAccY"] = np.nan
    raises(write(tmp_path, frame), "run of 50 samples", "NaN/inf", "iphoneAcc", "file rows 100..149")


def test_long_nan_run_splits_when_asked(tmp_path):
    frame = idol_frame(N)
    frame.loc[120:169, "iphoneAccY"] = np.nan
    parts = read(write(tmp_path, frame), long_gap="split")
    assert [tr.meta.name for tr in parts] == ["building1/known/0#0", "building1/known/0#1"]
    assert [len(tr) for tr in parts] == [120, 130]
    for tr in parts:
        assert_valid(tr)
        assert any("split into 2 pieces" in r for r in tr.repairs)


def test_short_piece_after_split_is_dropped(tmp_path):
    frame = idol_frame(N)
    frame.loc[50:99, "iphoneAccY"] = np.nan  # leaves 0.5 s before the run
    tr, = read(write(tmp_path, frame), long_gap="split")
    assert len(tr) == N - 100 and any("dropped a 0.50 s piece" in r for r in tr.repairs)


def test_nan_at_the_start_is_cut_off(tmp_path):
    frame = idol_frame(N)
    frame.loc[0:1, "iphoneMagX"] = np.nan
    tr, = read(write(tmp_path, frame))
    assert len(tr) == N - 2 and tr.t[0] == frame[L.TIMESTAMP][2]
    assert any("cut out 2 samples" in r and "boundary" in r for r in tr.repairs)


def test_non_monotonic_timestamps(tmp_path):
    frame = idol_frame(N)
    frame.loc[[40, 41], L.TIMESTAMP] = frame.loc[[41, 40], L.TIMESTAMP].to_numpy()
    raises(write(tmp_path, frame), "not monotonic", "row 41")


def test_duplicated_timestamps(tmp_path):
    frame = idol_frame(N)
    frame.loc[60, L.TIMESTAMP] = frame.loc[59, L.TIMESTAMP]
    raises(write(tmp_path, frame), "duplicated timestamps", "row 60")


def test_non_finite_timestamp(tmp_path):
    frame = idol_frame(N)
    frame.loc[7, L.TIMESTAMP] = np.nan
    raises(write(tmp_path, frame), "non-finite timestamps", "row 7")


def test_short_gap_is_filled_on_the_time_grid(tmp_path):
    frame = idol_frame(N).drop(index=[100, 101, 102])
    tr, = read(write(tmp_path, frame))
    assert_valid(tr)
    assert len(tr) == N
    np.testing.assert_allclose(tr.t - T0, np.arange(N) / 100.0, atol=1e-5)
    assert any("filled 3 missing samples" in r for r in tr.repairs)


def test_errors_name_file_rows_after_gaps_were_filled(tmp_path):
    frame = idol_frame(N).drop(index=[50, 51]).reset_index(drop=True)
    frame.loc[150:199, "iphoneGyroY"] = np.nan
    raises(write(tmp_path, frame), "run of 50 samples", "file rows 150..199")


def test_gap_next_to_nan_run_is_repaired_as_one_run(tmp_path):
    frame = idol_frame(N)
    frame.loc[98:99, "iphoneMagX"] = np.nan
    tr, = read(write(tmp_path, frame.drop(index=[100, 101])))
    assert_valid(tr)
    assert len(tr) == N
    assert any("filled 2 missing samples" in r for r in tr.repairs)
    assert any("interpolated 2 rows" in r and "iphoneMag: 2" in r for r in tr.repairs), tr.repairs


def test_long_gap_is_rejected_or_split(tmp_path):
    path = write(tmp_path, idol_frame(N).drop(index=range(100, 200)))
    raises(path, "gap of 1.010 s", "100 missing samples", "long_gap='split'")
    parts = read(path, long_gap="split")
    assert [len(tr) for tr in parts] == [100, 100]
    assert parts[1].t[0] - parts[0].t[-1] == pytest.approx(1.01, abs=1e-5)


def test_wrong_rate(tmp_path):
    raises(write(tmp_path, idol_frame(N, rate_hz=50.0)), "sample rate 50 Hz", "expected 100 Hz")


def test_other_nominal_rate_by_config(tmp_path):
    tr, = read(write(tmp_path, idol_frame(N, rate_hz=50.0)), rate_hz=50.0)
    assert tr.rate == pytest.approx(50.0, rel=1e-4)


def test_zero_quaternion(tmp_path):
    frame = idol_frame(N)
    frame.loc[33, L.API_ORIENT] = 0.0
    raises(write(tmp_path, frame), "zero quaternion in iphoneOrient", "row 33")


def test_slightly_off_unit_quaternions_are_renormalised(tmp_path):
    frame = idol_frame(N)
    frame[L.GT_ORIENT] *= 1.05
    tr, = read(write(tmp_path, frame))
    assert_valid(tr)
    assert any("orient: renormalised 300 quaternions" in r for r in tr.repairs), tr.repairs


def test_far_from_unit_quaternion_is_rejected(tmp_path):
    frame = idol_frame(N)
    frame.loc[5:9, L.GT_ORIENT] *= 1.5
    raises(write(tmp_path, frame), "orient is not a unit quaternion", "5 rows", "row 5", "|q| = 1.5")


def test_empty_file_without_rows(tmp_path):
    raises(write(tmp_path, idol_frame(N).iloc[:0]), "empty file (no rows)")


def test_empty_file_without_bytes(tmp_path):
    path = tmp_path / "0.feather"
    path.write_bytes(b"")
    raises(path, "empty file (0 bytes)")


@pytest.mark.parametrize("keep", [0.02, 0.5, 0.98])
def test_truncated_feather(tmp_path, keep):
    path = write(tmp_path, idol_frame(N))
    data = path.read_bytes()
    path.write_bytes(data[: int(keep * len(data))])
    raises(path, "not a readable feather file")


def test_missing_file(tmp_path):
    raises(tmp_path / "nope.feather", "file not found")


def test_too_short_recording(tmp_path):
    raises(write(tmp_path, idol_frame(50)), "no usable stretch of at least 1 s")


def test_single_row(tmp_path):
    raises(write(tmp_path, idol_frame(1)), "only one row")


def test_bad_policy_fails_at_construction():
    with pytest.raises(ValueError, match="long_gap"):
        ValidationConfig(long_gap="ignore")


# --- fuzzing: a valid trajectory or a DataError, nothing else ------------------------------------

BASE = idol_frame(200)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    drop=st.lists(st.sampled_from(L.REQUIRED_COLUMNS), max_size=2),
    nan_rows=st.lists(st.tuples(st.integers(0, 199), st.integers(1, 60), st.sampled_from(L.REQUIRED_COLUMNS[1:])),
                      max_size=3),
    shuffle=st.lists(st.integers(0, 199), max_size=4),
    policy=st.sampled_from(["error", "split"]),
)
def test_reader_returns_valid_trajectories_or_raises_data_error(tmp_path, drop, nan_rows, shuffle, policy):
    frame = BASE.copy()
    for start, length, column in nan_rows:
        frame.loc[start:start + length - 1, column] = np.nan
    if len(shuffle) >= 2:
        frame.loc[shuffle, L.TIMESTAMP] = frame.loc[shuffle[::-1], L.TIMESTAMP].to_numpy()
    frame = frame.drop(columns=sorted(set(drop)))
    path = write(tmp_path, frame)
    try:
        parts = read(path, long_gap=policy)
    except DataError as err:
        assert str(err).startswith(str(path))
        return
    assert parts
    for tr in parts:
        assert_valid(tr)
        assert tr.duration >= 0.98


# --- idol-data validate ---------------------------------------------------------------------------

def test_summary_collects_every_error_and_counts_the_rest(tmp_path):
    root = write_idol_root(tmp_path / "root")
    bad_nan = root / "building1" / "train" / "1.feather"
    frame = idol_frame(300)
    frame.loc[10:11, "iphoneGyroZ"] = np.nan
    write_frame(root / "building1" / "train" / "0.feather", frame)  # repaired
    frame.loc[100:199, "iphoneGyroZ"] = np.nan
    write_frame(bad_nan, frame)  # rejected
    truncated = root / "building2" / "known" / "4.feather"
    truncated.write_bytes(truncated.read_bytes()[:100])
    write_metadata(root / "building2" / "unknown", {"5": {"subjectID": 3, "calibration": False}})  # overlaps known

    assert len(summarize_root(root).errors) == 2  # data=idol's default: the 1 s NaN run splits the file
    summary = summarize_root(root, cfg=IdolReaderConfig(validation={"long_gap": "error"}))
    assert not summary.ok
    assert len(summary.errors) == 3
    assert summary.errors[0].startswith(str(bad_nan)) and "NaN/inf" in summary.errors[0]
    assert summary.errors[1].startswith(str(truncated)) and "not a readable feather" in summary.errors[1]
    assert "unknown subjects must be disjoint" in summary.errors[2]
    groups = {g.name: g for g in summary.groups}
    train = groups["building1/train"]
    assert train.files == 2 and train.trajectories == 1 and train.errors == 1
    assert train.hours == pytest.approx(3.0 / 3600)
    assert groups["building1/known"].subjects == {1}
    assert summary.repairs and summary.repairs[0][0] == "building1/train/0"

    out = io.StringIO()
    print_summary(summary, Console(file=out, width=200))
    text = out.getvalue()
    assert "3 errors" in text and str(bad_nan) in text and "building1/train/0: interpolated 2 rows" in text


def test_summary_of_a_good_root_is_ok(tmp_path):
    summary = summarize_root(write_idol_root(tmp_path / "root"))
    assert summary.ok and sum(g.trajectories for g in summary.groups) == 6
    out = io.StringIO()
    print_summary(summary, Console(file=out, width=200))
    assert "OK" in out.getvalue()


def test_summary_of_a_missing_root_is_an_error(tmp_path):
    summary = summarize_root(tmp_path / "nothing")
    assert len(summary.errors) == 1 and "idol-data simulate --preset mini" in summary.errors[0]
    assert not summarize_root(tmp_path / "nothing", dataset="broad").ok


def test_summary_of_broad_trials(tmp_path):
    broad = BROAD_ROOT
    if not broad.is_dir():
        pytest.skip("BROAD data not available")
    folder = tmp_path / "broad"
    folder.mkdir()
    for name in ("02_undisturbed_slow_rotation_B.hdf5", "10_undisturbed_slow_translation_A.hdf5"):
        (folder / name).symlink_to(broad / name)
    (folder / "99_broken.hdf5").write_bytes(b"not hdf5")
    summary = summarize_root(folder, dataset="broad")
    group, = summary.groups
    assert group.files == 3 and group.trajectories == 2 and group.rates == pytest.approx([100.0, 100.0])
    assert len(summary.errors) == 1 and summary.errors[0].startswith(str(folder / "99_broken.hdf5"))
    assert any("optical ground truth lost" in note for _, note in summary.repairs)
