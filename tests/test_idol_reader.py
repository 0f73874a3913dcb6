"""The IDOL reader: unit and frame conversions, metadata, discovery and root reading (docs/data.md)."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from idol_fixture import (
    EARTH_FIELD,
    T0,
    TUMBLE,
    YAW_RATE,
    idol_frame,
    phone_orientation,
    tilt_quaternion,
    write_frame,
    write_idol_root,
    write_metadata,
)

from idol_lightning.data import frame_checks
from idol_lightning.data import idol_layout as L
from idol_lightning.data.idol_reader import (
    IdolReaderConfig,
    discover,
    read_idol_file,
    read_idol_root,
    read_metadata,
    summarize_repairs,
)
from idol_lightning.data.trajectory import TrajectoryMeta
from idol_lightning.data.validation import DataError
from idol_lightning.geometry import boxminus, from_rotmat, normalize, quat_conj, quat_mul, quat_rotate, to_rotmat

N = 300


def angle(q1, q2):
    return np.linalg.norm(boxminus(q1, q2), axis=-1)


@pytest.fixture
def one_file(tmp_path):
    frame = idol_frame(N)
    return frame, write_frame(tmp_path / "building1" / "known" / "12.feather", frame)


def test_flat_still_phone_reads_plus_g_up(one_file):
    frame, path = one_file
    assert frame["iphoneAccZ"].mean() == pytest.approx(-1.0, abs=0.01)  # CoreMotion sign, in g
    tr, = read_idol_file(path)
    np.testing.assert_allclose(tr.acc.mean(axis=0), [0.0, 0.0, 9.80665], atol=0.01)
    # Rotated to the world frame by the ground truth, specific force points up.
    np.testing.assert_allclose(quat_rotate(tr.q_gt, tr.acc).mean(axis=0), [0.0, 0.0, 9.80665], atol=0.01)


def test_q_gt_is_rig_composed_with_the_extrinsic(one_file):
    frame, path = one_file
    rig = normalize(frame[L.GT_ORIENT].to_numpy(copy=True))
    tr, = read_idol_file(path)
    u, _, vt = np.linalg.svd(L.R_STENCIL_PHONE)
    np.testing.assert_allclose(tr.q_gt, quat_mul(rig, from_rotmat(u @ vt)), atol=1e-12)
    assert angle(tr.q_gt, phone_orientation(tr.t - T0)).max() < 1e-6  # the fixture's phone orientation
    same, = read_idol_file(path, cfg=IdolReaderConfig(extrinsic="identity"))
    np.testing.assert_allclose(same.q_gt, rig, atol=1e-12)
    assert angle(same.q_gt, tr.q_gt).min() > np.radians(179)  # the phone sits turned ~180° on the rig


def test_extrinsic_is_orthonormalised():
    q = IdolReaderConfig().extrinsic_quaternion()
    R = to_rotmat(q)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R, L.R_STENCIL_PHONE, atol=1e-4)


def test_extrinsic_as_a_matrix(one_file):
    frame, path = one_file
    yaw90 = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    tr, = read_idol_file(path, cfg=IdolReaderConfig(extrinsic=yaw90))
    q_yaw90 = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    expected = quat_mul(normalize(frame[L.GT_ORIENT].to_numpy(copy=True)), q_yaw90)
    assert angle(tr.q_gt, expected).max() < 1e-9


@pytest.mark.parametrize("bad", ["stencil", [[1.0, 0.0], [0.0, 1.0]], [[2.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]],
                                 [[1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]]])
def test_bad_extrinsic_fails_at_construction(bad):
    with pytest.raises(ValueError, match="extrinsic"):
        IdolReaderConfig(extrinsic=bad)


def test_other_channels_and_meta(one_file):
    frame, path = one_file
    tr, = read_idol_file(path)
    np.testing.assert_array_equal(tr.t, frame[L.TIMESTAMP].to_numpy())
    np.testing.assert_array_equal(tr.gyr, frame[L.PHONE_GYR].to_numpy())
    np.testing.assert_array_equal(tr.mag, frame[L.PHONE_MAG].to_numpy())
    np.testing.assert_array_equal(tr.p_gt, frame[L.GT_POS].to_numpy())
    np.testing.assert_allclose(tr.q_api, frame[L.API_ORIENT].to_numpy(), atol=1e-12)
    assert tr.gyr[:, 2].mean() == pytest.approx(YAW_RATE, abs=1e-3)
    assert tr.meta.name == "building1/known/12" and tr.meta.building == 1 and tr.meta.split == "known"
    assert tr.meta.dataset == "idol" and tr.meta.source == path and tr.repairs == []


def test_accelerometer_unit_and_sign_by_config(one_file):
    frame, path = one_file
    tr, = read_idol_file(path, cfg=IdolReaderConfig(acc_unit_g=False, acc_sign=1.0))
    np.testing.assert_array_equal(tr.acc, frame[L.PHONE_ACC].to_numpy())


def test_stencil_and_index_columns_are_optional(one_file, tmp_path):
    frame, _ = one_file
    path = write_frame(tmp_path / "bare.feather", frame[L.REQUIRED_COLUMNS])
    tr, = read_idol_file(path)
    assert len(tr) == N and tr.meta.name == "bare" and tr.meta.building is None


def test_trim_jostle(one_file):
    _, path = one_file
    tr, = read_idol_file(path, cfg=IdolReaderConfig(trim_jostle_s=0.5))
    assert tr.t[0] - T0 == pytest.approx(0.5, abs=1e-5)
    assert (T0 + 2.99) - tr.t[-1] == pytest.approx(0.5, abs=1e-5)


def meta_with(path, calibration):
    return TrajectoryMeta(name="building1/known/12", dataset="idol", source=path, building=1, split="known",
                          subject=4, calibration=calibration, has_calibration=True)


def test_trim_calibration_absolute_span_in_the_middle_splits(one_file):
    _, path = one_file
    cfg = IdolReaderConfig(trim_calibration=True)
    parts = read_idol_file(path, meta_with(path, (T0 + 1.0, T0 + 1.5)), cfg)
    assert [tr.meta.name for tr in parts] == ["building1/known/12#0", "building1/known/12#1"]
    assert parts[0].t[-1] < T0 + 1.0 and parts[1].t[0] > T0 + 1.5
    assert all(tr.meta.subject == 4 for tr in parts)
    untrimmed, = read_idol_file(path, meta_with(path, (T0 + 1.0, T0 + 1.5)))
    assert len(untrimmed) == N and untrimmed.meta.calibration == (T0 + 1.0, T0 + 1.5)


def test_trim_calibration_span_relative_to_the_start(one_file):
    _, path = one_file
    tr, = read_idol_file(path, meta_with(path, (0.0, 1.0)), IdolReaderConfig(trim_calibration=True))
    assert tr.t[0] > T0 + 1.0 and tr.meta.calibration == (T0, T0 + 1.0)


def test_calibration_span_outside_the_recording(one_file):
    _, path = one_file
    with pytest.raises(DataError, match="calibration span .* outside the recording") as info:
        read_idol_file(path, meta_with(path, (T0 + 10.0, T0 + 20.0)))
    assert str(info.value).startswith(str(path))


def test_calibration_without_span_is_noted(one_file):
    _, path = one_file
    tr, = read_idol_file(path, meta_with(path, None), IdolReaderConfig(trim_calibration=True))
    assert len(tr) == N and any("span is not in metadata" in r for r in tr.repairs)


# --- metadata ---------------------------------------------------------------------------------------

@pytest.fixture
def folder(tmp_path):
    folder = tmp_path / "building1" / "known"
    for stem in ("3", "4"):
        write_frame(folder / f"{stem}.feather", idol_frame(150))
    return folder


def metadata_error(folder, entries, *fragments, **kwargs):
    path = write_metadata(folder, entries) if entries is not None else folder / L.METADATA_FILE
    with pytest.raises(DataError) as info:
        read_metadata(folder, **kwargs)
    message = str(info.value)
    assert message.startswith(str(path)), message
    for fragment in fragments:
        assert fragment in message, message


def good(subject=1, calibration=False):
    return {"subjectID": subject, "calibration": calibration}


def test_metadata_is_parsed(folder):
    write_metadata(folder, {"3": good(1), "4": good(2, [10.0, 25])})
    assert read_metadata(folder) == {"3": {"subjectID": 1, "calibration": False},
                                     "4": {"subjectID": 2, "calibration": (10.0, 25.0)}}


def test_metadata_missing(folder):
    metadata_error(folder, None, "metadata file not found")


def test_metadata_not_json(folder):
    (folder / L.METADATA_FILE).write_text("{3: ")
    metadata_error(folder, None, "not valid JSON")


def test_metadata_lists_a_missing_file(folder):
    metadata_error(folder, {"3": good(), "4": good(), "9": good()}, "lists files that do not exist: 9.feather")


def test_metadata_misses_a_file(folder):
    metadata_error(folder, {"3": good()}, "does not list these files: 4.feather")


@pytest.mark.parametrize(("entries", "fragment"), [
    ([{"subjectID": 1}], "top level is a list"),
    ({"3": 1, "4": good()}, "entry '3' is a int"),
    ({"3": {"subjectId": 1, "calibration": False}, "4": good()},
     "entry '3': missing keys: subjectID; misnamed keys: 'subjectId' (did you mean 'subjectID'?)"),
    ({"3": {**good(), "source": 7}, "4": good()}, "entry '3': source must be a string"),
    ({"3": good(calibration=[5.0]), "4": good()}, "calibration must be \"start\", \"end\", \"none\", false, true, null or [t_start, t_end]"),
    ({"3": good(calibration=[5.0, 1.0]), "4": good()}, "t_start < t_end"),
])
def test_metadata_bad_shape(folder, entries, fragment):
    metadata_error(folder, entries, fragment)


@pytest.mark.parametrize("subject", ["1", 1.5, True, None])
def test_metadata_non_integer_subject(folder, subject):
    metadata_error(folder, {"3": good(subject), "4": good()}, "entry '3': subjectID must be an integer")


def test_metadata_unknown_subject(folder):
    metadata_error(folder, {"3": good(1), "4": good(99)}, "entry '4': unknown subject 99", allowed_subjects={1, 2})


# --- discovery and roots -----------------------------------------------------------------------------

def test_missing_or_empty_root_tells_how_to_get_data(tmp_path):
    for root in (tmp_path / "absent", tmp_path):
        with pytest.raises(DataError) as info:
            discover(root)
        message = str(info.value)
        assert message.startswith(str(root))
        assert "idol-data simulate --preset mini --out DIR" in message and "4484093" in message


def test_discover_layout(tmp_path):
    root = write_idol_root(tmp_path / "root")
    (root / "building1" / "Known").mkdir()  # not part of the layout
    (root / "building7" / "known").mkdir(parents=True)
    found = discover(root)
    assert [(b, s) for b, s, _ in found] == [(1, "train"), (1, "known"), (1, "unknown"), (2, "known"), (2, "unknown")]
    assert found[0][2] == root / "building1" / "train"


def test_read_root_sorted_with_metadata(tmp_path):
    root = write_idol_root(tmp_path / "root", calibration={"2": [T0 + 0.5, T0 + 1.0]})
    trs = read_idol_root(root)
    names = [tr.meta.name for tr in trs]
    assert names == sorted(names) and len(names) == 6
    by_name = {tr.meta.name: tr for tr in trs}
    assert by_name["building1/unknown/3"].meta.subject == 7
    assert by_name["building1/known/2"].meta.calibration == (T0 + 0.5, T0 + 1.0)
    assert by_name["building1/known/2"].meta.has_calibration
    assert not by_name["building1/train/0"].meta.has_calibration
    assert [tr.meta.name for tr in read_idol_root(root)] == names  # deterministic


def test_read_root_selection(tmp_path):
    root = write_idol_root(tmp_path / "root")
    trs = read_idol_root(root, buildings=[2], splits=["unknown"])
    assert [tr.meta.name for tr in trs] == ["building2/unknown/5"]
    with pytest.raises(DataError, match="no folder for buildings=.2. splits=.'train'."):
        read_idol_root(root, buildings=[2], splits=["train"])
    with pytest.raises(ValueError, match="unknown split"):
        read_idol_root(root, splits=["test"])


def test_unknown_subjects_must_be_disjoint_from_known(tmp_path):
    layout = {(1, "train"): {"0": 1}, (1, "known"): {"1": 2}, (1, "unknown"): {"2": 2}}
    root = write_idol_root(tmp_path / "root", layout=layout)
    with pytest.raises(DataError) as info:
        read_idol_root(root)
    message = str(info.value)
    assert message.startswith(str(root / "building1" / "unknown"))
    assert str(root / "building1" / "known") in message and "subjects [2]" in message


def test_root_reading_stops_at_a_bad_file(tmp_path):
    root = write_idol_root(tmp_path / "root")
    bad = root / "building2" / "known" / "4.feather"
    write_frame(bad, pd.read_feather(bad).drop(columns=["iphoneAccX"]))
    with pytest.raises(DataError, match="missing columns: iphoneAccX") as info:
        read_idol_root(root)
    assert str(info.value).startswith(str(bad))


# --- the published files (Zenodo record 4484093; docs/data.md "Assumptions about the real files") ----

@pytest.mark.parametrize(("value", "parsed"), [("start", "start"), ("end", "end"), ("none", False), ("End", "end")])
def test_published_calibration_strings(folder, value, parsed):
    write_metadata(folder, {"3": good(1, value), "4": good(2)})
    assert read_metadata(folder)["3"]["calibration"] == parsed


def test_unknown_calibration_string_names_the_forms(folder):
    metadata_error(folder, {"3": good(calibration="middle"), "4": good()}, "entry '3'", '"start", "end", "none"')


@pytest.mark.parametrize(("side", "span"), [("start", (0.0, 1.0)), ("end", (1.99, 2.99))])
def test_calibration_at_start_or_end_spans_the_configured_seconds(tmp_path, side, span):
    root = write_idol_root(tmp_path / "root", calibration={"2": side})
    cfg = IdolReaderConfig(calibration_span_s=1.0)
    tr, = [t for t in read_idol_root(root, splits=["known"], buildings=[1], cfg=cfg)]
    assert tr.meta.has_calibration and tr.meta.calibration_at == side
    np.testing.assert_allclose(np.array(tr.meta.calibration) - T0, span, atol=1e-6)
    trimmed, = read_idol_root(root, splits=["known"], buildings=[1],
                              cfg=IdolReaderConfig(calibration_span_s=1.0, trim_calibration=True))
    assert len(trimmed) == pytest.approx(N - 100, abs=1)
    default, = read_idol_root(root, splits=["known"], buildings=[1])  # 60 s: longer than the file, all of it
    np.testing.assert_allclose(np.array(default.meta.calibration) - T0, (0.0, 2.99), atol=1e-6)


def test_shuffled_columns_and_level_0_are_read_by_name(tmp_path, caplog):
    frame = idol_frame(N)
    columns = list(frame.columns)
    np.random.default_rng(1).shuffle(columns)
    shuffled = frame[columns].assign(level_0=np.arange(N))
    path = write_frame(tmp_path / "building1" / "known" / "2.feather", shuffled)
    tr, = read_idol_file(path)
    reference, = read_idol_file(write_frame(tmp_path / "plain.feather", frame))
    for name in ("t", "acc", "gyr", "mag", "q_gt", "p_gt", "q_api"):
        np.testing.assert_array_equal(getattr(tr, name), getattr(reference, name))
    assert tr.repairs == ["ignored columns not in the IDOL layout: level_0"]
    assert summarize_repairs([tr]) == ["ignored columns outside the IDOL layout in 1 files (level_0)"]


def fifteen_second_gap(frame):
    frame = frame.copy()
    frame.loc[150:, L.TIMESTAMP] += 15.0
    return frame


def test_a_15_s_gap_splits_the_file_by_default(tmp_path, caplog):
    root = write_idol_root(tmp_path / "root")
    path = root / "building1" / "known" / "2.feather"
    write_frame(path, fifteen_second_gap(idol_frame(N)))
    with caplog.at_level("INFO", logger="idol_lightning.data.idol_reader"):
        parts = read_idol_root(root, buildings=[1], splits=["known"])
    assert [tr.meta.name for tr in parts] == ["building1/known/2#0", "building1/known/2#1"]
    assert [len(tr) for tr in parts] == [150, 150]
    assert any(r.startswith("split at a 15.010 s gap") for r in parts[0].repairs)
    summary = [r.getMessage() for r in caplog.records if "split at long gaps" in r.getMessage()]
    assert summary == [f"{root}: split at long gaps in 1 files (1 gaps, longest 15.0 s)"]
    with pytest.raises(DataError, match="gap of 15.010 s") as info:
        read_idol_file(path, cfg=IdolReaderConfig(validation={"long_gap": "error"}))
    assert str(info.value).startswith(str(path))


def test_repeated_timestamps_are_dropped_out_of_order_ones_fail(tmp_path):
    frame = idol_frame(N)
    repeated = pd.concat([frame, frame.iloc[[40, 41, 200]]]).sort_index(kind="stable").reset_index(drop=True)
    path = write_frame(tmp_path / "dup.feather", repeated)
    tr, = read_idol_file(path)
    assert len(tr) == N and np.all(np.diff(tr.t) > 0)
    assert tr.repairs == [f"dropped 3 rows whose timestamp repeats the previous row's (first at file row 41, "
                          f"t={T0 + 0.40:.6f} s)"]
    assert summarize_repairs([tr]) == ["dropped repeated timestamps in 1 files (3 rows)"]
    with pytest.raises(DataError, match="duplicated timestamps"):
        read_idol_file(path, cfg=IdolReaderConfig(validation={"repeated_timestamps": "error"}))
    backward = frame.copy()
    backward.loc[100, L.TIMESTAMP] = backward.loc[98, L.TIMESTAMP]
    bad = write_frame(tmp_path / "backward.feather", backward)
    with pytest.raises(DataError, match="not monotonic") as info:
        read_idol_file(bad)
    assert str(info.value).startswith(str(bad))


@pytest.mark.parametrize("stencil", [True, False])
def test_tilted_world_is_measured_and_levelled_on_request(tmp_path, stencil):
    frame = idol_frame(2000, rate=TUMBLE, tilt=tilt_quaternion(3.0))
    if not stencil:
        frame = frame.drop(columns=L.RIG_ACC + L.RIG_GYR)
    path = write_frame(tmp_path / "tilted.feather", frame)
    tr, = read_idol_file(path)
    assert tr.meta.world_tilt_deg == pytest.approx(3.0, abs=0.05)
    assert tr.meta.world_tilt_source == ("stencilAcc" if stencil else "iphoneAcc")
    assert tr.meta.world_frame == "published"
    up = quat_rotate(tr.q_gt, tr.acc).mean(axis=0)
    assert np.degrees(np.arctan2(np.hypot(up[0], up[1]), up[2])) == pytest.approx(3.0, abs=0.05)
    level, = read_idol_file(path, cfg=IdolReaderConfig(level_world=True))
    assert level.meta.world_frame == "levelled" and level.meta.world_tilt_deg == tr.meta.world_tilt_deg
    up = quat_rotate(level.q_gt, level.acc).mean(axis=0)
    assert np.degrees(np.arctan2(np.hypot(up[0], up[1]), up[2])) < 0.05
    assert np.abs(level.p_gt[:, 2]).max() < 0.01  # the fixture walks on the level floor
    assert np.abs(tr.p_gt[:, 2]).max() > 0.02


def test_magnetometer_frame_is_decided_from_the_data(tmp_path):
    body = write_frame(tmp_path / "body.feather", idol_frame(3000, rate=TUMBLE))
    world = write_frame(tmp_path / "world.feather", idol_frame(3000, rate=TUMBLE, mag_frame="world"))
    tr_body, = read_idol_file(body)
    tr_world, = read_idol_file(world)
    test = frame_checks.magnetometer_frame(tr_body.t, tr_body.gyr, tr_body.mag)
    assert test.verdict == "body" and test.explained > 0.9
    assert test.turning_field_uT == pytest.approx(np.linalg.norm(EARTH_FIELD), rel=0.5)
    assert frame_checks.magnetometer_frame(tr_world.t, tr_world.gyr, tr_world.mag).verdict == "world"
    # Read as world-frame, the readings are rotated into the phone frame by iphoneOrient: body again.
    rotated, = read_idol_file(world, cfg=IdolReaderConfig(mag_frame="world"))
    assert rotated.meta.mag_frame == "world"
    assert frame_checks.magnetometer_frame(rotated.t, rotated.gyr, rotated.mag).verdict == "body"
    field_body = quat_rotate(quat_conj(rotated.q_gt), np.tile(EARTH_FIELD, (len(rotated), 1)))
    assert np.abs(rotated.mag - field_body).max() < 3.0  # µT: the fixture's noise


@pytest.mark.parametrize("transpose", [False, True])
def test_extrinsic_direction_is_decided_from_the_data(tmp_path, transpose):
    R = L.R_STENCIL_PHONE
    u, _, vt = np.linalg.svd(R)
    R = u @ vt
    written = R.T if transpose else R
    path = write_frame(tmp_path / "tumble.feather", idol_frame(3000, rate=TUMBLE, extrinsic=written))
    tr, = read_idol_file(path)  # read with the configured (idol) extrinsic
    q_ext = IdolReaderConfig().extrinsic_quaternion()
    rig = quat_mul(tr.q_gt, np.broadcast_to(quat_conj(q_ext), tr.q_gt.shape).copy())
    fit = frame_checks.body_rotation_fit(*frame_checks.rate_pairs(tr.t, rig, tr.gyr))
    assert fit.residual_deg < 1.0
    right, wrong = (R.T, R) if transpose else (R, R.T)
    assert fit.angle_to(right) < 0.1 and fit.angle_to(wrong) > 0.6


def test_nothing_assumes_iphone_orients_heading(tmp_path):
    try:
        from idol_lightning.methods.orientation.sources import ApiOrientation
    except ImportError:  # before the move to methods/
        from idol_lightning.methods.orientation.sources import ApiOrientation
    outputs = []
    for api_yaw in (np.radians(-105.0), 0.7):
        path = write_frame(tmp_path / f"{api_yaw:.2f}.feather", idol_frame(1000, rate=TUMBLE, api_yaw=api_yaw))
        tr, = read_idol_file(path)
        psi, spread = frame_checks.heading_offset_deg(tr.q_api, tr.q_gt)
        assert psi == pytest.approx(-np.degrees(api_yaw), abs=0.5) and spread < 1.0
        outputs.append(ApiOrientation(align_s=5.0)(tr))
        assert angle(outputs[-1], tr.q_gt).max() < np.radians(1.0)
    assert angle(outputs[0], outputs[1]).max() < 1e-6


def test_the_world_frame_used_reaches_the_datamodule(tmp_path):
    from idol_lightning.data.datamodule import OrientationDataModule

    root = write_idol_root(tmp_path / "root", layout={(1, "train"): {"0": 1, "1": 2, "2": 1}, (1, "known"): {"3": 1}},
                           tilt=tilt_quaternion(2.0))
    dm = OrientationDataModule(root=str(root), reader={"level_world": True}, window=50, stride=50, batch_size=2)
    dm.setup("fit")
    assert dm.hparams.reader["level_world"] is True
    assert {t.meta.world_frame for t in dm.fit_trajectories + dm.test_trajectories} == {"levelled"}
    assert all(t.meta.world_tilt_deg == pytest.approx(2.0, abs=0.1) for t in dm.fit_trajectories)
