"""``idol-data check``: the report on a download's frames and units, and its exit status (docs/data.md)."""
from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest
from idol_fixture import TUMBLE, tilt_quaternion, write_frame, write_idol_root
from rich.console import Console

from idol_lightning.cli import data as data_cli
from idol_lightning.cli.data import main
from idol_lightning.data import idol_layout as L
from idol_lightning.data.download_check import check_root, print_report
from idol_lightning.data.idol_reader import IdolReaderConfig

LAYOUT = {(1, "train"): {"0": 1, "1": 2}, (1, "known"): {"2": 1}, (1, "unknown"): {"3": 7}}
N = 2000  # 20 s of tumbling: enough turning for every rotation check


@pytest.fixture(autouse=True)
def wide_console(monkeypatch):
    monkeypatch.setattr(data_cli, "console", Console(width=400))


def run(argv) -> int:
    with pytest.raises(SystemExit) as info:
        main(argv)
    return info.value.code


def root_with(tmp_path, **frame):
    return write_idol_root(tmp_path / "root", layout=LAYOUT, n=N, rate=TUMBLE, **frame)


def test_a_good_root_is_usable(tmp_path, capsys):
    root = root_with(tmp_path)
    report = check_root(root)
    assert report.ok and report.recommendations == []
    assert [g.name for g in report.groups] == ["building1/train", "building1/known", "building1/unknown"]
    train = report.groups[0]
    assert train.files == 2 and train.subjects == {1, 2} and train.hours == pytest.approx(2 * 19.99 / 3600)
    assert all(c.mag.verdict == "body" for g in report.groups for c in g.checks)
    assert report.extrinsic.angle_to(report.candidates["configured"]) < 0.1
    assert report.extrinsic.angle_to(report.candidates["R^T"]) > 0.6
    assert train.median("gravity_up") == pytest.approx(9.81, abs=0.05)
    assert train.median("heading_deg") == pytest.approx(-np.degrees(0.7), abs=0.5)
    assert train.maximum("tilt_deg") < 0.05
    assert run(["check", str(root)]) == 0
    out = capsys.readouterr().out
    assert "usable" in out and "building1/unknown" in out and "R^T" in out


def test_tilt_is_reported_and_levelling_offered(tmp_path):
    report = check_root(root_with(tmp_path, tilt=tilt_quaternion(3.0)))
    assert report.ok
    assert report.groups[0].median("tilt_deg") == pytest.approx(3.0, abs=0.05)
    assert [r for r in report.recommendations if r.startswith("data.reader.level_world=true")]
    assert check_root(tmp_path / "root", cfg=IdolReaderConfig(level_world=True)).recommendations == []


def test_world_frame_magnetometer_is_blocking_until_read_as_such(tmp_path, capsys):
    root = root_with(tmp_path, mag_frame="world")
    report = check_root(root)
    assert not report.ok and "data.reader.mag_frame=world" in report.recommendations
    assert all("does not turn with the phone" in p for p in report.problems) and len(report.problems) == 3
    assert run(["check", str(root)]) == 2
    out = capsys.readouterr().out
    assert "3 blocking problems" in out and "recommended: data.reader.mag_frame=world" in out
    assert run(["check", str(root), "--reader", "mag_frame=world"]) == 0


def test_identity_extrinsic_is_recognised(tmp_path):
    root = root_with(tmp_path, extrinsic=np.eye(3))
    report = check_root(root)
    assert len(report.problems) == 1 and "identity fits" in report.problems[0]
    assert "data.reader.extrinsic=identity" in report.recommendations
    assert check_root(root, cfg=IdolReaderConfig(extrinsic="identity")).ok


def test_transposed_extrinsic_is_recommended_but_not_blocking(tmp_path):
    R = L.R_STENCIL_PHONE
    u, _, vt = np.linalg.svd(R)
    report = check_root(root_with(tmp_path, extrinsic=(u @ vt).T))
    assert report.ok
    assert any(r.startswith("data.reader.extrinsic='[[") and "R^T fits" in r for r in report.recommendations)


def test_flipped_accelerometer_sign_is_blocking(tmp_path):
    root = root_with(tmp_path)
    for path in root.glob("building1/*/*.feather"):
        frame = pd.read_feather(path)
        frame[L.PHONE_ACC] *= -1.0
        write_frame(path, frame)
    report = check_root(root)
    assert any("sign is flipped" in p for p in report.problems)
    assert "data.reader.acc_sign=+1" in report.recommendations
    assert check_root(root, cfg=IdolReaderConfig(acc_sign=1.0)).ok


def test_accelerometer_in_m_s2_is_blocking(tmp_path):
    root = root_with(tmp_path)
    for path in root.glob("building1/*/*.feather"):
        frame = pd.read_feather(path)
        frame[L.PHONE_ACC] *= L.STANDARD_GRAVITY
        write_frame(path, frame)
    report = check_root(root)
    assert any("its unit is wrong" in p for p in report.problems)
    assert "data.reader.acc_unit_g=false" in report.recommendations


def test_bad_files_are_one_line_each(tmp_path, capsys):
    root = root_with(tmp_path)
    bad = root / "building1" / "known" / "2.feather"
    bad.write_bytes(b"not arrow")
    report = check_root(root)
    assert len(report.problems) == 1 and report.problems[0].startswith(str(bad))
    out = io.StringIO()
    print_report(report, Console(file=out, width=400))
    assert "1 blocking problems" in out.getvalue()


def test_missing_root_and_bad_option(tmp_path, capsys):
    assert run(["check", str(tmp_path / "nothing")]) == 2
    assert "idol-data simulate" in capsys.readouterr().out
    assert run(["check", str(tmp_path), "--reader", "mag_frame"]) == 2
    assert run(["check", str(tmp_path), "--reader", "mag_frame=sideways"]) == 2
    assert "bad --reader option" in capsys.readouterr().out
