"""The Tyrex README's orientation convention: one yaw per file fitted on samples 500–1000, angle RMSE
over the whole file, mean of per-file RMSE and the pooled RMSE (issue 22)."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from idol_lightning.metrics.orientation import fitted_yaw_rmse, per_file_summary

TYREX_ROOT = Path(os.environ.get("TYREX_ROOT", Path(__file__).resolve().parents[1].parent / "shared" / "data"
                                 / "tyrex_nexus5"))


def _q(rotation: Rotation) -> np.ndarray:
    return rotation.as_quat(scalar_first=True)


def test_hand_computed_case():
    """1200 samples, truth identity; the estimate is in a world turned by 1 rad about z, its heading
    0.3 rad off before sample 500 and its tilt 0.1 rad off from sample 1000: the fit on 500–1000
    finds the 1 rad exactly, so the errors are 0.3 (500 steps), 0 (500), 0.1 (200):
    RMSE = sqrt((500·0.09 + 200·0.01) / 1200)."""
    n = 1200
    err = np.zeros((n, 3))
    err[:500, 2] = 0.3
    err[1000:, 0] = 0.1
    q_est = _q(Rotation.from_euler("z", 1.0) * Rotation.from_rotvec(err))
    q_gt = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    assert fitted_yaw_rmse(q_est, q_gt) == pytest.approx(np.sqrt((500 * 0.09 + 200 * 0.01) / 1200), abs=1e-9)
    # fitted on the whole file instead, the offset would absorb part of the early heading error
    assert fitted_yaw_rmse(q_est, q_gt, fit=(0, n)) < fitted_yaw_rmse(q_est, q_gt) - 0.01


def test_prediction_folders_are_scored_per_file_and_per_group(tmp_path):
    """Two files: the hand-computed case above (group A) and an exact estimate in a turned world
    (group B); the mean is of the per-file RMSE, the pooled RMSE weighs them by samples."""
    from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
    from idol_lightning.evaluation.predictions import write_prediction
    from idol_lightning.evaluation.scorer import score_fitted_yaw

    trajs, n = [], {"a": 1200, "b": 1800}
    for name, steps in n.items():
        t = np.arange(steps) / 100.0
        meta = TrajectoryMeta(name=f"building1/known/{name}", dataset="idol", source=tmp_path / f"{name}.feather",
                              building=1, split="known", recording=name.upper())
        q_gt = np.tile([1.0, 0.0, 0.0, 0.0], (steps, 1))
        trajs.append(Trajectory(t=t, acc=np.zeros((steps, 3)), gyr=np.zeros((steps, 3)), mag=np.zeros((steps, 3)),
                                meta=meta, q_gt=q_gt))
        err = np.zeros((steps, 3))
        if name == "a":
            err[:500, 2], err[1000:, 0] = 0.3, 0.1
        write_prediction(tmp_path / "pred" / "building1" / "known" / f"{name}.feather", t,
                         q=_q(Rotation.from_euler("z", -2.0) * Rotation.from_rotvec(err)))
    result = score_fitted_yaw(trajs, tmp_path / "pred", group=lambda meta: meta.recording)
    rmse_a = np.sqrt((500 * 0.09 + 200 * 0.01) / 1200)
    assert result["files"]["building1/known/a"]["rmse"] == pytest.approx(rmse_a, abs=1e-9)
    assert result["files"]["building1/known/b"]["rmse"] == pytest.approx(0.0, abs=1e-7)
    assert result["groups"]["all"]["mean"] == pytest.approx(rmse_a / 2, abs=1e-9)
    assert result["groups"]["all"]["pooled"] == pytest.approx(rmse_a * np.sqrt(1200 / 3000), abs=1e-9)
    assert result["groups"]["A"] == pytest.approx({"files": 1, "mean": rmse_a, "pooled": rmse_a})
    with pytest.raises(FileNotFoundError, match="no prediction"):
        score_fitted_yaw(trajs, tmp_path / "elsewhere")
    # the project's RMSE per group: "heading" takes one offset over the whole file (circular mean)
    from idol_lightning.evaluation.scorer import grouped_rmse

    raw = grouped_rmse(trajs, tmp_path / "pred", align="none", group=lambda meta: meta.recording)
    assert raw["B"] == pytest.approx(2.0, abs=1e-6)  # the turned world is all error without alignment
    aligned = grouped_rmse(trajs, tmp_path / "pred", align="heading", group=lambda meta: meta.recording)
    assert aligned["B"] == pytest.approx(0.0, abs=1e-6) and 0.0 < aligned["A"] < 0.3


def test_a_file_without_the_fit_span_is_refused():
    q = np.tile([1.0, 0.0, 0.0, 0.0], (400, 1))
    with pytest.raises(ValueError, match=r"samples \[500, 1000\) of a 400-sample file"):
        fitted_yaw_rmse(q, q)


def test_mean_and_pooled():
    s = per_file_summary([0.1, 0.3], [100, 300])
    assert s["mean"] == pytest.approx(0.2) and s["pooled"] == pytest.approx(np.sqrt((1 + 27) / 400))


@pytest.mark.skipif(not TYREX_ROOT.is_dir(), reason=f"Tyrex Nexus 5 data not at {TYREX_ROOT} (set TYREX_ROOT)")
def test_reproduces_the_readme_rotation_vector_numbers():
    """The dataset README's Android rotation vector row (Michel et al. 2018; mean per file, pooled)."""
    from idol_lightning.data.idol_reader import IdolReaderConfig, read_idol_root
    from idol_lightning.evaluation.scorer import score_fitted_yaw

    readme = {"train": (0.284, 0.393, 0.121, 0.418), "known": (0.294, 0.425, 0.122, 0.398),
              "unknown": (0.284, 0.430, 0.100, 0.444)}  # mean (pooled), NoDist and Dist means
    for split, (mean, pooled, nodist, dist) in readme.items():
        trajs = read_idol_root(TYREX_ROOT, buildings=[1], splits=[split], cfg=IdolReaderConfig(extrinsic="identity"))
        groups = score_fitted_yaw(trajs, group=lambda m: "NoDist" if "_NoDist_" in m.recording else "Dist")["groups"]
        assert groups["all"]["mean"] == pytest.approx(mean, abs=1.5e-3)
        assert groups["all"]["pooled"] == pytest.approx(pooled, abs=1.5e-3)
        assert groups["NoDist"]["mean"] == pytest.approx(nodist, abs=1.5e-3)
        assert groups["Dist"]["mean"] == pytest.approx(dist, abs=1.5e-3)
