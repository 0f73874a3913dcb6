"""``idol-eval score`` scores an external method's prediction files against a dataset root."""
from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from idol_lightning.cli.evaluate import main
from idol_lightning.data.idol_reader import read_idol_root
from idol_lightning.evaluation.predictions import prediction_path, write_prediction


def _score(monkeypatch, argv) -> int:
    monkeypatch.setattr(sys, "argv", ["idol-eval", "score", *argv])
    with pytest.raises(SystemExit) as exit_info:
        main()
    return exit_info.value.code


def test_score_api_orientation_and_ground_truth_positions(tiny_root, tmp_path, monkeypatch):
    pred = tmp_path / "pred"
    trajectories = read_idol_root(tiny_root, splits=["known", "unknown"])
    for traj in trajectories:
        shifted = traj.p_gt[:, :2] + np.array([3.0, 4.0])  # a constant 5 m error
        write_prediction(prediction_path(pred, traj.meta.name), traj.t, pos=shifted, q=traj.q_api)
    assert _score(monkeypatch, ["--data", str(tiny_root), "--pred", str(pred), "--allow-missing",
                                "--align", "start"]) == 0
    metrics = json.loads((pred / "metrics.json").read_text())
    # "start" alignment translates the positions back onto the ground truth: ATE 0, not 5 m.
    assert metrics["summary"]["ate"] == pytest.approx(0.0, abs=1e-9)
    assert 0.01 < metrics["summary"]["orient_rmse"] < 1.5
    assert "building3/unknown" in metrics["groups"]


def test_score_without_alignment_sees_the_offset(tiny_root, tmp_path, monkeypatch):
    pred = tmp_path / "pred"
    traj = read_idol_root(tiny_root, buildings=[2], splits=["unknown"])[0]
    write_prediction(prediction_path(pred, traj.meta.name), traj.t, pos=traj.p_gt[:, :2] + np.array([3.0, 4.0]))
    assert _score(monkeypatch, ["--data", str(tiny_root), "--pred", str(pred), "--allow-missing"]) == 0
    assert json.loads((pred / "metrics.json").read_text())["summary"]["ate"] == pytest.approx(5.0)
