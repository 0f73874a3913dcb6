"""TLIO: its network, its module's losses and network-only trajectories, a training run through
train.py as a user types it, and TlioMethod (network + stochastic-cloning EKF) from that run's checkpoint."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import torch

from idol_lightning.config_schema import ConfigError
from idol_lightning.models.tlio_net import TlioNet
from idol_lightning.modules.tlio_module import TlioModule, masked_losses, window_starts

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_net_output_shapes_and_clamped_log_sigma():
    net = TlioNet(log_sigma_min=-2.0, log_sigma_max=0.5).eval()
    d, log_sigma = net(100.0 * torch.randn(4, 100, 6))
    assert d.shape == log_sigma.shape == (4, 3)
    assert log_sigma.min() >= -2.0 and log_sigma.max() <= 0.5
    with pytest.raises(ValueError, match=r"\(B, 100, 6\)"):
        net(torch.randn(4, 99, 6))
    assert TlioNet(window=200).config["window"] == 200  # TLIO's own 1 s at 200 Hz builds too


def test_window_starts_cover_the_trajectory():
    assert window_starts(130, 100, 10).tolist() == [0, 10, 20, 30]
    assert window_starts(135, 100, 10).tolist() == [0, 10, 20, 30, 35]  # one more ends at the last sample
    assert window_starts(100, 100, 10).tolist() == [0]
    assert len(window_starts(99, 100, 10)) == 0


def test_losses_are_zero_for_the_truth_and_the_likelihood_is_best_at_the_true_sigma():
    target = torch.tensor([[0.5, -0.2, 0.1], [1.0, 0.0, 0.0]])
    valid = torch.tensor([True, False])
    mse, _ = masked_losses(target.clone(), torch.zeros(2, 3), target, valid)
    assert mse == 0
    err = torch.tensor([[0.3, 0.3, 0.3]])
    nll = [masked_losses(err, torch.full((1, 3), math.log(s)), torch.zeros(1, 3), torch.tensor([True]))[1]
           for s in (0.15, 0.3, 0.6)]
    assert nll[1] < nll[0] and nll[1] < nll[2]  # û + e²/(2σ²) is smallest at σ = |e|
    wrong = target + 1.0
    wrong[1] += 100.0  # the invalid window is not scored
    assert masked_losses(wrong, torch.zeros(2, 3), target, valid)[0] == pytest.approx(1.0)


def test_the_mse_phase_then_the_likelihood():
    module = TlioModule(TlioNet(), mse_epochs=3)
    assert [module.uses_likelihood(e) for e in range(5)] == [False, False, False, True, True]
    with pytest.raises(ConfigError, match="mse_epochs"):
        TlioModule(TlioNet(), mse_epochs=-1)


def test_height_needs_the_data_option_and_the_window_the_networks():
    module = TlioModule(TlioNet(), height=True)
    batch = {"x": torch.randn(2, 100, 6), "p": torch.randn(2, 100, 2), "mask": torch.ones(2, 100, dtype=torch.bool),
             "dt": torch.full((2, 100), 0.01)}
    with pytest.raises(ConfigError, match="data.height=true"):
        module.training_step(batch, 0)
    with pytest.raises(ConfigError, match="data.window=100"):
        module.training_step({**batch, "x": torch.randn(2, 50, 6)}, 0)


def test_network_only_integration_of_true_displacements_gives_back_the_walk(monkeypatch):
    """The window displacements of a smooth walk (no motion faster than the 1-s window: a step's sway
    is averaged out by design), integrated at every sample, give back the walk."""
    n = 3000
    t = np.arange(n) * 0.01
    p = np.stack([10 * np.sin(0.08 * t), 5 * np.sin(0.16 * t), 1.2 + 0 * t], 1)
    module = TlioModule(TlioNet(), step=10)

    def true_displacements(x, starts):
        d = torch.from_numpy(p[starts.numpy() + 99] - p[starts.numpy()]).float()
        return d, torch.zeros_like(d)

    monkeypatch.setattr(module, "displacements", true_displacements)
    dt = torch.from_numpy(np.diff(t, prepend=t[0])).float()
    pos = module.trajectory_positions(torch.zeros(n, 6), dt, torch.tensor(p[0, :2]).float())
    assert pos.shape == (n, 2) and torch.allclose(pos[0], torch.tensor(p[0, :2]).float())
    err = np.linalg.norm(pos.double().numpy() - p[:, :2], axis=1)
    # a window's mean velocity is not quite the velocity at its centre (6.5 mm here), and the last half
    # window holds the last window's velocity (1.2 cm at the end of 30 s): nothing accumulates
    assert err.max() < 0.02  # m
    with pytest.raises(ValueError, match="shorter than the network's window"):
        module.trajectory_positions(torch.zeros(50, 6), dt[:50], torch.zeros(2))


def test_height_option_adds_the_ground_truth_z(tiny_root):
    from idol_lightning.data.position_datamodule import PositionDataModule

    kwargs = {"window": 100, "stride": 100, "val_fraction": 0.0}
    with_z = PositionDataModule(str(tiny_root), height=True, **kwargs)
    with_z.setup("fit")
    item = with_z.train_set[3]
    assert set(item) == {"x", "p", "mask", "dt", "z"} and item["z"].shape == (100,)
    traj = with_z.fit_trajectories[0]
    np.testing.assert_allclose(with_z.train_set.arrays["z"][0], traj.p_gt[:, 2], atol=1e-5)
    plain = PositionDataModule(str(tiny_root), **kwargs)
    plain.setup("fit")
    assert set(plain.train_set[3]) == {"x", "p", "mask", "dt"}
    torch.testing.assert_close(plain.train_set[3]["p"], item["p"])


@pytest.fixture(scope="module")
def tlio_run(tiny_root, tmp_path_factory):
    """Two epochs of ``+experiment=tlio_position`` on tiny (MSE, then the likelihood), as typed."""
    from test_train_loop import _run

    tmp = tmp_path_factory.mktemp("tlio")
    out = tmp / "run"
    _run("train.py", ["+experiment=tlio_position", f"data.root={tiny_root}", "subjects=all", "logger=csv",
                      "trainer.max_epochs=2", "task.mse_epochs=1", f"hydra.run.dir={out}"], tmp)
    return out


def test_training_through_train_py_switches_to_the_likelihood_at_the_configured_epoch(tlio_run):
    assert (tlio_run / "checkpoints" / "last.ckpt").is_file()
    metrics = pd.read_csv(next((tlio_run / "csv").rglob("metrics.csv")))
    phase = metrics.dropna(subset=["train/likelihood_phase"]).set_index("epoch")["train/likelihood_phase"]
    assert phase.to_dict() == {0: 0.0, 1: 1.0}
    assert metrics["val/ate"].notna().any() and metrics["test/ate"].notna().any()
    files = sorted((tlio_run / "predictions").rglob("*.feather"))
    assert files and {"timestamp", "posX", "posY"} <= set(pd.read_feather(files[0]).columns)


@pytest.fixture(scope="module")
def tiny_trajectory(tiny_root):
    from idol_lightning.data.idol_reader import read_idol_root

    return read_idol_root(tiny_root, buildings=[1], splits=["known"])[0]


@pytest.mark.parametrize("use_filter", [True, False])
@pytest.mark.parametrize("source", ["ground_truth", "api"])
def test_tlio_method_starts_at_the_initial_pose(tlio_run, tiny_trajectory, use_filter, source):
    from idol_lightning.methods.position import initial_position
    from idol_lightning.methods.position.tlio import TlioMethod
    from idol_lightning.methods.orientation.sources import ApiOrientation, GroundTruthOrientation

    orientation = GroundTruthOrientation() if source == "ground_truth" else ApiOrientation()
    method = TlioMethod(str(tlio_run / "checkpoints" / "last.ckpt"), orientation, filter=use_filter)
    traj = tiny_trajectory
    out = method(traj)
    first, start = initial_position(traj)
    n = len(traj)
    assert out.pos.shape == (n, 2) and out.q.shape == (n, 4)
    assert np.isfinite(out.pos).all() and np.isfinite(out.q).all()
    np.testing.assert_allclose(out.pos[first], start, atol=1e-9)
    assert np.abs(out.pos - traj.p_gt[:, :2]).max() < 100.0  # m: a trained-for-seconds network, yet bounded
    source_q = orientation(traj)
    if use_filter:  # the filter's own attitude: the source's at the start, then the gyro's and the updates'
        assert abs(np.dot(out.q[first], source_q[first])) == pytest.approx(1.0, abs=1e-9)
        assert method.step == 10 and method.ekf.meas_cov_scale == 10.0
    else:  # the source's orientation (q and −q are the same rotation)
        np.testing.assert_allclose(np.abs(np.sum(out.q * source_q, axis=1)), 1.0, atol=1e-9)


def test_tlio_method_settings_and_short_trajectories(tlio_run, tiny_trajectory):
    from idol_lightning.methods.position.tlio import TlioMethod

    checkpoint = str(tlio_run / "checkpoints" / "last.ckpt")
    with pytest.raises(ConfigError, match="ekf settings"):
        TlioMethod(checkpoint, ekf={"gyro_noise": -1.0})
    with pytest.raises(ConfigError, match="ekf settings"):
        TlioMethod(checkpoint, ekf={"gyro_nois": 1e-3})
    method = TlioMethod(checkpoint, step=20, ekf={"meas_cov_scale": 2.0})
    assert method.ekf.meas_cov_scale == 2.0 and method.step == 20
    assert "fewer than the network's window" in method.unavailable(tiny_trajectory.slice(0, 50))


def test_position_nees_report_on_tiny(tlio_run, tiny_trajectory):
    from idol_lightning.methods.position.tlio import tlio_position_nees

    report = tlio_position_nees(str(tlio_run / "checkpoints" / "last.ckpt"), [tiny_trajectory])
    t, nees = report.trajectories[tiny_trajectory.meta.name]
    assert len(t) == len(nees) and np.isfinite(nees).mean() > 0.9
    assert report.mean > 0 and 0 <= report.within_95 <= 1
    assert "NEES over 1 trajectories" in str(report)


def test_nees_calibration_scales_the_network_covariance_to_a_consistent_filter(tlio_run, tiny_trajectory):
    from idol_lightning.methods.position.tlio import TlioMethod

    method = TlioMethod(str(tlio_run / "checkpoints" / "last.ckpt"), calibrate_nees=True)
    assert method.needs_tuning and not TlioMethod(str(tlio_run / "checkpoints" / "last.ckpt")).needs_tuning
    info = method.tune_on([tiny_trajectory])
    assert info["trajectories"] == [tiny_trajectory.meta.name] and len(info["steps"]) == 2
    assert method.ekf.meas_cov_scale == pytest.approx(info["meas_cov_scale"])
    assert method._nees([tiny_trajectory]).mean == pytest.approx(2.0, rel=0.25)  # from mean NEES 5-17 at the default
