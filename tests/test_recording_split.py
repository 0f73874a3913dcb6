"""Grouping files into recordings for the fit/validation split (issue 22, item 6)."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from idol_lightning.data.datamodule import _recordings
from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta


def _traj(name: str, t0: float, seconds: float, subject: int | None = 0, recording: str | None = None) -> Trajectory:
    t = t0 + np.arange(int(seconds * 100)) / 100.0
    n = len(t)
    meta = TrajectoryMeta(name=name, dataset="idol", source=Path(f"/x/{name}.feather"), building=1,
                          subject=subject, recording=recording)
    return Trajectory(t=t, acc=np.zeros((n, 3)), gyr=np.zeros((n, 3)), mag=np.zeros((n, 3)), meta=meta)


def _names(groups):
    return [[t.meta.name for t in g] for g in groups]


def test_files_that_all_start_at_zero_are_separate_recordings():
    files = [_traj(f"f{i}", 0.0, 30.0) for i in range(4)]
    assert _names(_recordings(files)) == [["f0"], ["f1"], ["f2"], ["f3"]]


def test_contiguous_files_of_one_subject_join():
    a, b = _traj("a", 1000.0, 30.0), _traj("b", 1030.0, 20.0)  # b starts one sample after a's end
    other = _traj("c", 1030.0, 20.0, subject=1)  # another subject: never joined by time
    late = _traj("d", 1052.0, 20.0)  # 2 s after b's end
    assert _names(_recordings([a, b, other, late])) == [["a", "b"], ["c"], ["d"]]


def test_source_alone_groups_when_the_metadata_gives_it():
    a = _traj("a", 1000.0, 30.0, recording="walk1")
    b = _traj("b", 1030.0, 20.0, recording="walk2")  # contiguous, but its source says another trial
    c = _traj("c", 0.0, 20.0, subject=1, recording="walk1")  # same source: same recording
    assert _names(_recordings([a, b, c])) == [["a", "c"], ["b"]]


def test_validation_size_is_logged_and_a_small_one_warned(caplog):
    from idol_lightning.data.datamodule import OrientationDataModule

    dm = OrientationDataModule("/nonexistent")
    dm.val_trajectories = [_traj("v0", 0.0, 60.0), _traj("v1", 0.0, 30.0)]
    with caplog.at_level(logging.INFO, logger="idol_lightning.data.datamodule"):
        dm._log_validation_size()
    record = next(r for r in caplog.records if "validation set" in r.getMessage())
    assert record.levelno == logging.WARNING and "2 files" in record.getMessage()
    assert "1.5 min" in record.getMessage()
    caplog.clear()
    dm.val_trajectories = [_traj(f"v{i}", 0.0, 120.0) for i in range(3)]
    with caplog.at_level(logging.INFO, logger="idol_lightning.data.datamodule"):
        dm._log_validation_size()
    record = next(r for r in caplog.records if "validation set" in r.getMessage())
    assert record.levelno == logging.INFO and "6.0 min" in record.getMessage()
