"""``idol-data simulate`` then ``idol-data validate``: success on good data, non-zero exit on bad."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from rich.console import Console

from idol_lightning.cli import data as data_cli
from idol_lightning.cli.data import main


@pytest.fixture(autouse=True)
def wide_console(monkeypatch):
    """No line wrapping, so long paths and messages can be matched."""
    monkeypatch.setattr(data_cli, "console", Console(width=1000))


def _run(argv) -> int:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    return exit_info.value.code


def test_simulate_then_validate(tmp_path, capsys):
    root = tmp_path / "tiny"
    assert _run(["simulate", "--preset", "tiny", "--out", str(root), "--seed", "3"]) == 0
    assert sorted(p.name for p in root.iterdir() if p.is_dir()) == ["building1", "building2", "building3"]
    assert _run(["validate", str(root)]) == 0
    out = capsys.readouterr().out
    assert "building1/train" in out and "building3/unknown" in out


def test_validate_names_the_bad_file(tmp_path, capsys):
    root = tmp_path / "tiny"
    assert _run(["simulate", "--preset", "tiny", "--out", str(root)]) == 0
    bad = root / "building2" / "known" / "0.feather"
    frame = pd.read_feather(bad)
    frame.loc[100:400, "iphoneGyroX"] = np.nan  # 3 s of missing gyro: data=idol's policy cuts it out
    frame.to_feather(bad)
    capsys.readouterr()
    assert _run(["validate", str(root)]) == 0
    out = capsys.readouterr().out.replace("\n", "")
    assert "building2/known/0#0: cut out 301 samples" in out
    frame.loc[500, "timestamp"] = frame.loc[498, "timestamp"]  # a sample out of time order: never repaired
    frame.to_feather(bad)
    assert _run(["validate", str(root)]) != 0
    out = capsys.readouterr().out.replace("\n", "")
    assert "building2/known/0.feather" in out and "not monotonic" in out and "row 500" in out


def test_validate_missing_root_says_how_to_create_one(tmp_path, capsys):
    assert _run(["validate", str(tmp_path / "nothing")]) != 0
    assert "idol-data simulate" in capsys.readouterr().out.replace("\n", " ")


def test_simulator_metadata_is_idol_shaped(tmp_path):
    root = tmp_path / "tiny"
    _run(["simulate", "--preset", "tiny", "--out", str(root)])
    meta = json.loads((root / "building1" / "unknown" / "metadata.json").read_text())
    assert all(set(v) == {"subjectID", "calibration"} for v in meta.values())
