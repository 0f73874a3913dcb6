"""``idol-predict``: recordings without ground truth, scores equal to ``idol-eval score``, bad input."""
from __future__ import annotations

import json
import sys

import numpy as np
import pandas as pd
import pytest
from rich.console import Console

import phone_fixture as P
from deploy_fixture import WINDOW, position_run, sphere_calibration, write_checkpoints, write_run
from idol_lightning.cli import predict as predict_cli
from idol_lightning.cli.evaluate import main as eval_main
from idol_lightning.data.idol_reader import read_idol_root
from idol_lightning.evaluation.predictions import read_prediction

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(autouse=True)
def wide_console(monkeypatch):
    monkeypatch.setattr(predict_cli, "console", Console(width=1000))


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory, tiny_root):
    """An OrientNet checkpoint with a calibration per building of the tiny root, and a position one."""
    calibrations = {f"idol/building{b}": sphere_calibration(read_idol_root(tiny_root, buildings=[b])[0])
                    for b in (1, 2, 3)}
    return write_checkpoints(tmp_path_factory.mktemp("ckpt"), calibrations)


def _predict(argv) -> int:
    with pytest.raises(SystemExit) as exit_info:
        predict_cli.main(argv)
    return exit_info.value.code


def test_predict_on_a_phone_export_without_ground_truth(checkpoints, tmp_path, capsys):
    run = position_run(tmp_path / "run", *checkpoints)
    export = P.write_sensor_logger(tmp_path / "walk.zip", seconds=12.0)
    out = tmp_path / "out"
    assert _predict(["--run", str(run), "--input", str(export), "--out", str(out),
                     "--calibration", "idol/building1"]) == 0
    pred = read_prediction(out / "predictions" / "walk.feather")
    assert pred.pos.shape == (len(pred.t), 2) and pred.q.shape == (len(pred.t), 4) and pred.cov is not None
    np.testing.assert_allclose(pred.pos[0], 0.0)  # no ground truth: starts at the origin
    assert (out / "figures" / "walk.png").stat().st_size > 10_000
    assert not (out / "metrics.json").exists()
    line = capsys.readouterr().out
    assert "walk: 12.0 s, " in line and " m walked, final position (" in line
    summary = json.loads((out / "summary.json").read_text())["recordings"][0]
    assert summary["distance_m"] > 0 and summary["samples"] == len(pred.t)


def test_predict_scores_equal_idol_eval_score(checkpoints, tiny_root, tmp_path, monkeypatch):
    out = tmp_path / "out"
    assert _predict(["--ckpt", *map(str, checkpoints), "--input", str(tiny_root), "--out", str(out),
                     "--no-figures"]) == 0
    mine = json.loads((out / "metrics.json").read_text())
    scored = tmp_path / "scored"
    monkeypatch.setattr(sys, "argv", ["idol-eval", "score", "--data", str(tiny_root), "--pred",
                                      str(out / "predictions"), "--out", str(scored)])
    with pytest.raises(SystemExit) as exit_info:
        eval_main()
    assert exit_info.value.code == 0
    theirs = json.loads((scored / "metrics.json").read_text())
    assert mine["summary"]["trajectories"] == 12 and mine["groups"].keys() == theirs["groups"].keys()
    for group, values in theirs["groups"].items():
        assert mine["groups"][group] == pytest.approx(values, rel=1e-12)
    assert {"orient_rmse", "ate", "t_rte", "within_1sigma"} <= set(mine["summary"])


def test_an_exported_folder_predicts_as_its_checkpoints(checkpoints, tmp_path):
    from idol_lightning.cli.export import main as export_main

    table = P.write_table(tmp_path / "walk.csv", seconds=8.0)
    with pytest.raises(SystemExit):
        export_main(["--ckpt", *map(str, checkpoints), "--out", str(tmp_path / "export")])
    for name, model in (("ckpt", ["--ckpt", *map(str, checkpoints)]),
                        ("export", ["--exported", str(tmp_path / "export")])):
        assert _predict([*model, "--input", str(table), "--out", str(tmp_path / name), "--no-figures",
                         "--calibration", "idol/building1"]) == 0
    a, b = (read_prediction(tmp_path / name / "predictions" / "walk.feather") for name in ("ckpt", "export"))
    np.testing.assert_allclose(a.pos, b.pos, atol=1e-5)
    np.testing.assert_allclose(a.q * np.sign(a.q[:, :1]), b.q * np.sign(b.q[:, :1]), atol=1e-5)


def test_an_orientnet_run_predicts_orientation_only(checkpoints, tmp_path, capsys):
    run = write_run(tmp_path / "run", checkpoints[0], "idol_lightning.modules.orientation_module.OrientationModule",
                    {"dataset": "idol"})
    table = P.write_table(tmp_path / "walk.csv", seconds=5.0)
    assert _predict(["--run", str(run), "--input", str(table), "--out", str(tmp_path / "out"),
                     "--calibration", "idol/building2"]) == 0
    pred = read_prediction(tmp_path / "out" / "predictions" / "walk.feather")
    assert pred.pos is None and pred.q is not None
    assert "walk: 5.0 s, final heading" in capsys.readouterr().out


def _bad(tmp_path, case):
    if case == "too_short":
        return P.write_table(tmp_path / "rec.csv", seconds=1.5)
    if case == "no_magnetometer":
        return P.write_table(tmp_path / "rec.csv", magnetometer=False)
    if case == "wrong_rate":
        return P.write_table(tmp_path / "rec.csv", rate_hz=50.0)
    path = P.write_table(tmp_path / "rec.csv")  # units_look_like_g: g values, m/s² declared (the default)
    frame = pd.read_csv(path)
    frame[["acc_x", "acc_y", "acc_z"]] /= P.G
    frame.to_csv(path, index=False)
    return path


@pytest.mark.parametrize("case, message", [
    ("too_short", rf"rec\.csv: 149 samples \(1\.5 s\) is shorter than one window of the position net \({WINDOW} "
                  rf"samples"),
    ("no_magnetometer", r"rec\.csv: no magnetometer readings, and this model's OrientNet reads the magnetometer"),
    ("wrong_rate", r"rec\.csv: columns acc_x, acc_y, acc_z: sample rate 49.9 Hz is far from the expected 100 Hz"),
    ("units_look_like_g", r"rec\.csv: accelerometer: median \|a\| = 1\.00 m/s², which looks like g"),
])
def test_bad_input_is_one_line_without_traceback(checkpoints, tmp_path, capsys, case, message):
    path = _bad(tmp_path, case)
    code = _predict(["--ckpt", *map(str, checkpoints), "--input", str(path), "--out", str(tmp_path / "out"),
                     "--calibration", "recording"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1
    import re

    assert re.search(message, err), err


def test_a_model_without_magnetometer_runs_on_a_recording_without_one(tmp_path):
    checkpoints = write_checkpoints(tmp_path / "ckpt", {}, magnetometer=False, recording={})
    table = P.write_table(tmp_path / "walk.csv", seconds=5.0, magnetometer=False)
    assert _predict(["--ckpt", *map(str, checkpoints), "--input", str(table), "--out", str(tmp_path / "out"),
                     "--no-figures"]) == 0


def test_a_position_run_on_ground_truth_orientation_says_what_to_give(checkpoints, tmp_path, capsys):
    run = write_run(tmp_path / "run", checkpoints[1], "idol_lightning.modules.position_module.PositionModule",
                    {"dataset": "idol", "orientation_source": {
                        "_target_": "idol_lightning.methods.orientation.sources.GroundTruthOrientation"}})
    table = P.write_table(tmp_path / "walk.csv", seconds=5.0)
    assert _predict(["--run", str(run), "--input", str(table), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "trained on the GroundTruthOrientation orientation" in err and "--ckpt ORIENTNET.ckpt" in err
