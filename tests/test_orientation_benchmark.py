"""The orientation benchmark: prediction files, Table 1 equal to the scorer's numbers, figures, benchmark_columns()."""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from omegaconf import OmegaConf

from idol_lightning import geometry as G
from idol_lightning.calibration.magnetometer import fit_ellipsoid
from idol_lightning.methods import orientation as om
from idol_lightning.evaluation import prediction_path, read_prediction
from idol_lightning.evaluation.figures import cdf_figure, error_over_time_figure, sigma_figure
from idol_lightning.metrics.alignment import aligned_errors
from idol_lightning.evaluation.tables import benchmark_columns, run_orientation_benchmark
from test_orientation_methods import all_methods, methods_config, save_checkpoint, synthetic_trajectory

pytestmark = pytest.mark.usefixtures("one_torch_thread")

PNG = b"\x89PNG\r\n\x1a\n"


class Perturbed(om.OrientationMethod):
    """The ground truth turned by a constant ``angle`` (rad) in the device frame, optionally in a
    world frame yawed by ``frame_yaw``."""

    align = "none"

    def __init__(self, name: str, angle: float = 0.0, frame_yaw: float = 0.0, align: str = "none") -> None:
        self.angle, self.frame_yaw, self.align = angle, frame_yaw, align
        super().__init__(name)

    def estimate(self, traj):
        q = G.boxplus(traj.q_gt, np.tile([0.0, self.angle, 0.0], (len(traj), 1)))
        return om.MethodOutput(q=G.quat_mul(G.from_yaw(np.array(self.frame_yaw)), q))


class NoisyVqf(om.ClassicalMethod):
    """VQF with its output disturbed by 0.05 rad per axis of white noise."""

    def estimate(self, traj):
        q = super().estimate(traj).q
        noise = 0.05 * np.random.default_rng(0).standard_normal((len(traj), 3))
        return om.MethodOutput(q=G.boxplus(q, noise))


@pytest.fixture(scope="module")
def trajectories():
    return [synthetic_trajectory("building1/known/0", 1, seconds=10.0, seed=0),
            synthetic_trajectory("building1/known/1", 1, seconds=10.0, seed=1),
            synthetic_trajectory("building2/known/0", 2, seconds=10.0, seed=2)]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, trajectories):
    path = tmp_path_factory.mktemp("ckpt") / "orientnet.ckpt"
    return str(save_checkpoint(path, fit_ellipsoid(trajectories[0].mag)))


@pytest.fixture(scope="module")
def run(tmp_path_factory, trajectories, checkpoint):
    methods = [*all_methods(checkpoint), NoisyVqf("vqf", name="vqf_noisy"), Perturbed("truth"),
               Perturbed("tilted", angle=0.1), Perturbed("other_frame", frame_yaw=1.0, align="start")]
    out_dir = tmp_path_factory.mktemp("bench")
    return out_dir, methods, run_orientation_benchmark(trajectories, methods, out_dir,
                                                       example="building1/known/1", notes=["Data: synthetic."])


def test_one_prediction_file_per_method_and_trajectory(run, trajectories):
    out_dir, methods, result = run
    for method in methods:
        for traj in trajectories:
            pred = read_prediction(prediction_path(out_dir / "predictions" / method.name, traj.meta.name))
            np.testing.assert_array_equal(pred.t, traj.t)
            assert pred.q.shape == (len(traj), 4)
            assert (pred.cov is not None) == method.name.startswith("orientnet"), method.name
        assert (out_dir / "scores" / method.name / "metrics.json").is_file()
    assert set(result["rows"]) == {m.name for m in methods} and not result["skipped"]
    assert set(result["seconds"]) == set(result["rows"])


def test_table_numbers_are_the_scorers(run):
    out_dir, _, result = run
    assert result["groups"] == ["building1", "building2"]
    with open(result["tables"]["csv"]) as f:
        csv_rows = {r["method"]: r for r in csv.DictReader(f)}
    assert list(csv_rows) == list(result["rows"])
    for name, row in result["rows"].items():
        scored = result["results"][name]
        assert row["building1"] == pytest.approx(scored["groups"]["building1/known"]["orient_rmse"], rel=1e-12)
        assert row["building2"] == pytest.approx(scored["groups"]["building2/known"]["orient_rmse"], rel=1e-12)
        for key, scorer_key in (("all", "orient_rmse"), ("mean", "orient_mean"), ("median", "orient_median")):
            assert row[key] == pytest.approx(scored["summary"][scorer_key], rel=1e-12), (name, key)
        for key in ("within_1sigma", "within_2sigma", "within_3sigma"):
            if name.startswith("orientnet"):
                assert row[key] == pytest.approx(scored["summary"][key], rel=1e-12)
                assert 0.0 <= row[key] <= 1.0
            else:
                assert key not in row and csv_rows[name][key] == ""
        for key, value in row.items():
            assert float(csv_rows[name][key]) == value  # the CSV keeps full precision
    md = result["tables"]["markdown"].read_text()
    assert f"| tilted | {result['rows']['tilted']['building1']:.4f} |" in md
    assert "Data: synthetic." in md and "orientnet: none" in md and "api: heading" in md


def test_errors_and_alignment_per_method(run, trajectories):
    _, methods, result = run
    rows = result["rows"]
    assert rows["truth"]["all"] < 1e-7
    assert rows["tilted"]["all"] == pytest.approx(0.1, rel=1e-6)  # a perturbed output scores worse
    assert rows["vqf_noisy"]["all"] > rows["vqf"]["all"] + 0.02
    # "start" alignment undoes a constant world-frame offset; "none" would keep it.
    assert rows["other_frame"]["all"] < 1e-7
    assert rows["api"]["all"] < 0.05 < unaligned_api_error(trajectories[0])
    assert rows["gyro"]["all"] < 0.1 and rows["madgwick"]["all"] < 0.03
    # aligned_errors reproduces the scorer's per-trajectory numbers (the figures use it).
    by_name = {m.name: m for m in methods}
    for name in ("api", "gyro", "orientnet_ekf"):
        for traj in trajectories:
            pred = read_prediction(prediction_path(run[0] / "predictions" / name, traj.meta.name))
            e = aligned_errors(traj, pred.q, by_name[name].align)
            expected = result["results"][name]["trajectories"][traj.meta.name]["orient_rmse"]
            assert math.sqrt(np.nanmean(e ** 2)) == pytest.approx(expected, rel=1e-9)


def unaligned_api_error(traj) -> float:
    """The API's error were it scored without alignment (its frame is yawed)."""
    return float(np.sqrt(np.mean(G.angle_error(traj.q_gt, traj.q_api) ** 2)))


def test_figures_are_written(run):
    _, _, result = run
    figures = result["figures"]
    assert set(figures) == {"cdf", "error_over_time", "sigma_orientnet", "sigma_orientnet_ekf"}
    for path in figures.values():
        assert path.stat().st_size > 5000 and path.read_bytes()[:8] == PNG


def test_figure_api_directly(tmp_path):
    rng = np.random.default_rng(0)
    t = np.arange(500) / 100.0
    err = np.abs(rng.normal(0, 0.1, 500))
    err[:10] = np.nan  # not scored
    paths = [cdf_figure({"a": err[10:], "b": 2 * err[10:], "empty": np.zeros(0)}, tmp_path / "sub" / "cdf.png"),
             error_over_time_figure(t, {"a": err, "b": 2 * err}, tmp_path / "time.png"),
             sigma_figure(t, err, np.full(500, 0.1), tmp_path / "sigma.png")]
    for path in paths:
        assert path.read_bytes()[:8] == PNG and path.stat().st_size > 5000


def test_methods_that_cannot_run_everywhere_are_skipped(tmp_path):
    trajs = [synthetic_trajectory("building1/known/0", seconds=3.0),
             synthetic_trajectory("building1/known/1", seconds=3.0, seed=1, api=False)]
    result = run_orientation_benchmark(trajs, [om.ApiMethod(), om.GyroMethod()], tmp_path)
    assert list(result["rows"]) == ["gyro"] and "q_api" in result["skipped"]["api"]
    assert not (tmp_path / "predictions" / "api").exists()
    assert "Skipped: api" in result["tables"]["markdown"].read_text()
    with pytest.raises(ValueError, match="repeated: \\['gyro'\\]"):
        run_orientation_benchmark(trajs, [om.GyroMethod(), om.GyroMethod()], tmp_path)
    with pytest.raises(ValueError, match="example trajectory 'nope'"):
        run_orientation_benchmark(trajs, [om.GyroMethod()], tmp_path, example="nope")


def test_table1_assembles_methods_by_building(tmp_path, trajectories, checkpoint):
    cfg = methods_config()
    cfg = OmegaConf.masked_copy(cfg, ["api", "gyro", "vqf", "orientnet"])
    experiments = [("building1", checkpoint, trajectories[:2]), ("building2", None, trajectories[2:])]
    result = benchmark_columns(experiments, cfg, tmp_path, notes=["Attribution line."])
    b1, b2 = result["buildings"]["building1"], result["buildings"]["building2"]
    assert list(b1["rows"]) == ["api", "gyro", "vqf", "orientnet"] and list(b2["rows"]) == ["api", "gyro", "vqf"]
    rows = result["rows"]
    for name in ("api", "gyro", "vqf"):
        s1, s2 = b1["results"][name]["summary"], b2["results"][name]["summary"]
        assert rows[name]["building1"] == pytest.approx(s1["orient_rmse"], rel=1e-12)
        assert rows[name]["building2"] == pytest.approx(s2["orient_rmse"], rel=1e-12)
        pooled = math.sqrt((s1["orient_rmse"] ** 2 * s1["orient_steps"] + s2["orient_rmse"] ** 2 * s2["orient_steps"])
                           / (s1["orient_steps"] + s2["orient_steps"]))
        assert rows[name]["all"] == pytest.approx(pooled, rel=1e-9)
    # OrientNet ran in building 1 only (no checkpoint for building 2): no pooled columns for it.
    assert set(rows["orientnet"]) == {"building1"}
    with open(result["tables"]["csv"]) as f:
        table = list(csv.reader(f))
    assert table[0] == ["method", "building1", "building2", "all", "mean", "median"]
    assert table[4][0] == "orientnet" and table[4][2:] == ["", "", "", ""]
    md = result["tables"]["markdown"].read_text()
    assert "Skipped: orientnet in building2." in md and "Attribution line." in md
    assert (tmp_path / "building1" / "table1.csv").is_file()
    assert result["figures"]["cdf"].read_bytes()[:8] == PNG
