"""IDOL's joint fine-tuning: OrientNet + EKF + position net from two trained runs, end to end."""
from __future__ import annotations

import functools
from pathlib import Path

import lightning as L
import numpy as np
import pandas as pd
import pytest
import torch

from idol_lightning.callbacks import PredictionWriter
from idol_lightning.data.joint_datamodule import JointDataModule
from idol_lightning.methods.position.joint import JointMethod
from idol_lightning.methods.position import LearnedPositionMethod
from idol_lightning.modules.joint_module import JointModule
from idol_lightning.methods.orientation.sources import LearnedOrientation

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SMALL_ORIENTNET = {"hidden_size": 8, "num_layers": 1, "head_width": 8, "dropout": 0.0,
                   "covariance": "partial_correlation"}
SMALL_POSITION_NET = {"hidden_size": 8, "num_layers": 1, "fc_sizes": [8, 8], "dropout": 0.0, "bidirectional": True}


def _best(run: Path) -> Path:
    """The checkpoint a table would read: the best epoch, or last.ckpt for position runs (they keep the final epoch)."""
    from idol_lightning.runs import best_checkpoint

    return best_checkpoint(run)


@pytest.fixture(scope="module")
def runs(tiny_root, tmp_path_factory) -> dict[str, Path]:
    """A tiny OrientNet run and a tiny position run (one short epoch each, through train.py)."""
    from test_train_loop import _run

    tmp = tmp_path_factory.mktemp("joint")
    quick = [f"data.root={tiny_root}", "trainer.max_epochs=1", "trainer.limit_train_batches=2",
             "trainer.limit_val_batches=1", "test=false", "logger=none", "~callbacks.progress_bar",
             "~callbacks.lr_monitor"]
    _run("train.py", [*quick, "model.hidden_size=8", "model.num_layers=1", "model.head_width=8", "data.window=100",
                      f"hydra.run.dir={tmp / 'orientnet'}"], tmp)
    _run("train.py", ["+experiment=idol_position", *quick, "model.hidden_size=8", "model.num_layers=1",
                      "model.fc_sizes=[8,8]", "callbacks.curriculum=null", "data.window=200",
                      f"hydra.run.dir={tmp / 'position'}"], tmp)
    return {"orientation": _best(tmp / "orientnet"), "position": _best(tmp / "position"), "tmp": tmp}


def test_joint_fast_dev_run_through_train_py(runs, tiny_root):
    from test_train_loop import _run

    out = runs["tmp"] / "joint_fast"
    _run("train.py", ["+experiment=idol_joint", "+debug=fast_dev_run", f"data.root={tiny_root}",
                      f"task.orientation_checkpoint={runs['orientation']}",
                      f"task.position_checkpoint={runs['position']}", "callbacks.curriculum.start=200",
                      "callbacks.curriculum.end=200", "task.test_window=500", f"hydra.run.dir={out}"], runs["tmp"])
    files = sorted((out / "predictions").rglob("*.feather"))
    assert files, "the joint test stage wrote no prediction files"
    frame = pd.read_feather(files[0])
    assert {"timestamp", "posX", "posY", "orientW", "orientX", "orientY", "orientZ"} <= set(frame.columns)
    assert np.isfinite(frame[["posX", "posY", "orientW"]].to_numpy()).all()


def test_joint_fast_dev_run_with_the_bias_gated_ekf_through_train_py(runs, tiny_root):
    """The tables' filter inside the joint model (task.ekf=bias_gated), its settings from a Table-1
    record; the checkpoint keeps them, and the joint method runs it on whole recordings."""
    import json

    from test_train_loop import _run

    record = runs["tmp"] / "tuning.json"
    record.write_text(json.dumps({"orientnet_ekf_bias": {"q_scale": 1e-6, "r_scale": 10.0, "cov_scale": 4.0}}))
    out = runs["tmp"] / "joint_bias"
    _run("train.py", ["+experiment=idol_joint", "+debug=fast_dev_run", f"data.root={tiny_root}",
                      f"task.orientation_checkpoint={runs['orientation']}",
                      f"task.position_checkpoint={runs['position']}", "callbacks.curriculum.start=200",
                      "callbacks.curriculum.end=200", "task.test_window=500", "task.ekf=bias_gated",
                      f"task.ekf_record={record}", f"hydra.run.dir={out}"], runs["tmp"])
    files = sorted((out / "predictions").rglob("*.feather"))
    assert files, "the joint test stage wrote no prediction files"
    assert np.isfinite(pd.read_feather(files[0])[["posX", "posY", "orientW"]].to_numpy()).all()
    (checkpoint,) = sorted((out / "checkpoints").glob("*.ckpt"))[-1:]
    module = JointModule.load_from_checkpoint(str(checkpoint), map_location="cpu")
    assert type(module.ekf).__name__ == "DifferentiableGyroBiasEKF"
    assert (module.ekf.q_scale, module.ekf.r_scale, module.hparams.cov_scale) == (1e-6, 10.0, 4.0)
    assert "ekf_record" not in module.hparams


@pytest.mark.parametrize("ekf", ["paper", "bias_gated"])
def test_position_gradients_reach_orientnet_through_either_ekf(ekf):
    module = JointModule(orientnet_config=SMALL_ORIENTNET, net_config=SMALL_POSITION_NET, orientation_weight=0.0,
                         ekf=ekf, q_scale=1e-6, r_scale=10.0)
    module.train()
    loss = module.training_step(_batch(T=30), 0)
    loss.backward()
    grads = [p.grad for p in module.orientnet.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads) and any(g.abs().sum() > 0 for g in grads)


def test_the_tables_joint_row_measures_a_joint_run_trained_as_makes_cell(runs, tiny_root):
    """make's joint cell names the OrientNet run by its folder (``${idol.best_checkpoint:FOLDER}``, the
    file found when the run starts) and writes under ``<position runs>/idol_joint/b1``; Table 2's
    ``idol_joint`` row finds that run there and measures it on building 1's known and unknown files."""
    import json
    import math

    from omegaconf import OmegaConf

    from idol_lightning.evaluation.tables import load_spec, run_table
    from test_train_loop import _run

    repo = Path(__file__).resolve().parents[1]
    record = runs["tmp"] / "tuning_for_table.json"
    record.write_text(json.dumps({"orientnet_ekf_bias": {"q_scale": 1e-6, "r_scale": 10.0, "cov_scale": 4.0}}))
    position_runs = runs["tmp"] / "position_runs"
    out = position_runs / "idol_joint" / "b1"
    orientnet_run = runs["orientation"].parent.parent
    _run("train.py", ["+experiment=idol_joint", "+debug=fast_dev_run", f"data.root={tiny_root}", "building=b1",
                      "subjects=all", f"task.position_checkpoint={runs['position']}",
                      "task.orientation_checkpoint=${idol.best_checkpoint:" + str(orientnet_run) + "}",
                      "task.ekf=bias_gated", f"task.ekf_record={record}", "callbacks.curriculum.start=200",
                      "callbacks.curriculum.end=200", "task.test_window=500", f"hydra.run.dir={out}"], runs["tmp"])
    saved = OmegaConf.load(out / "config.yaml")
    assert saved.task.orientation_checkpoint == saved.data.orientation_checkpoint == str(runs["orientation"])

    spec = OmegaConf.load(repo / "conf/tables/table2.yaml")
    spec.methods, spec.wandb = ["idol_joint"], False
    OmegaConf.save(spec, runs["tmp"] / "table2_joint.yaml")
    result = run_table(load_spec(runs["tmp"] / "table2_joint.yaml"), runs["tmp"] / "table2_joint",
                       position_runs=position_runs, wandb=False)
    assert not result["failed"], result["failed"]
    row = result["rows"]["idol_joint"]
    assert all(math.isfinite(row[f"{split}/{metric}"]) for split in ("known", "unknown")
               for metric in ("ate", "t_rte", "d_rte", "orient_rmse")), row


def test_an_unfinished_orientnet_run_named_by_folder_is_one_line(runs, tiny_root, tmp_path):
    """``${idol.best_checkpoint:FOLDER}`` on a run that has not finished: train.py stops with one line naming it."""
    import os
    import subprocess
    import sys

    from idol_lightning.runs import RUNNING, write_status

    folder = tmp_path / "orientnet_running"
    write_status(folder, RUNNING)
    repo = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, str(repo / "train.py"), "+experiment=idol_joint", f"data.root={tiny_root}",
                           f"task.position_checkpoint={runs['position']}",
                           "task.orientation_checkpoint=${idol.best_checkpoint:" + str(folder) + "}",
                           f"hydra.run.dir={tmp_path / 'joint'}"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=300, env={**os.environ, "WANDB_MODE": "disabled", "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 2, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and f"{folder}: not finished" in proc.stderr, proc.stderr[-2000:]


def test_the_ekf_record_and_its_errors(tmp_path):
    import json

    from idol_lightning.modules.joint_module import read_ekf_record

    path = tmp_path / "tuning.json"
    path.write_text(json.dumps({
        "orientnet_ekf_bias": {"q_scale": 1e-7, "r_scale": 100.0, "cov_scale": 3.0, "rmse": 0.1},
        "orientnet_ekf_chosen": {"variant": "gate99", "q_scale": 5e-3, "r_scale": 1.0, "cov_scale": 2.0,
                                 "gyro_bias": {"bias_walk": 0.0, "bias_sigma": 0.0, "gate": 11.34}},
        "paper_chosen": {"variant": "paper", "q_scale": 5e-3, "r_scale": 3.0, "gyro_bias": None},
        "accel_chosen": {"variant": "gate99_accel2", "q_scale": 1e-6, "r_scale": 1.0,
                         "gyro_bias": {"bias_walk": 0.0, "bias_sigma": 0.0, "gate": 11.34, "accel_sigma": 2.0}}}))
    assert read_ekf_record(str(path), "orientnet_ekf_bias") == {"q_scale": 1e-7, "r_scale": 100.0, "cov_scale": 3.0}
    assert read_ekf_record(str(path), "orientnet_ekf_chosen") == {
        "q_scale": 5e-3, "r_scale": 1.0, "cov_scale": 2.0, "ekf": "bias_gated", "bias_walk": 0.0,
        "bias_sigma": 0.0, "gate": 11.34}
    assert read_ekf_record(str(path), "paper_chosen")["ekf"] == "paper"
    with pytest.raises(ValueError, match="accel_chosen chose an EKF with the accelerometer tilt update"):
        read_ekf_record(str(path), "accel_chosen")  # the differentiable EKF has no such update
    with pytest.raises(ValueError, match="no record of method 'missing'"):
        read_ekf_record(str(path), "missing")
    with pytest.raises(ValueError, match="cannot read it as JSON"):
        read_ekf_record(str(tmp_path / "absent.json"), "orientnet_ekf_bias")
    with pytest.raises(ValueError, match="task.ekf='kalman'"):
        JointModule(orientnet_config=SMALL_ORIENTNET, net_config=SMALL_POSITION_NET, ekf="kalman")
    with pytest.raises(ValueError, match="gate must be"):
        JointModule(orientnet_config=SMALL_ORIENTNET, net_config=SMALL_POSITION_NET, ekf="bias_gated", gate=-1.0)


def test_checkpoints_are_required_and_named():
    with pytest.raises(ValueError, match="task.orientation_checkpoint"):
        JointModule(position_checkpoint="x.ckpt")
    with pytest.raises(ValueError, match="task.position_checkpoint"):
        JointModule(orientnet_config=SMALL_ORIENTNET)
    with pytest.raises(ValueError, match="data.orientation_checkpoint"):
        JointDataModule(root="somewhere")


def _batch(B: int = 2, T: int = 60) -> dict:
    g = torch.Generator().manual_seed(0)
    acc = torch.randn(B, T, 3, generator=g) + torch.tensor([0.0, 0.0, 9.81])
    gyr = 0.3 * torch.randn(B, T, 3, generator=g)
    x = torch.cat([acc / 9.81, gyr, torch.randn(B, T, 3, generator=g)], -1)
    q = torch.nn.functional.normalize(torch.randn(B, T, 4, generator=g), dim=-1)
    p = torch.cumsum(0.01 * torch.randn(B, T, 2, generator=g), 1)
    return {"x": x, "acc": acc, "gyr": gyr, "q": q, "p": p, "mask": torch.ones(B, T, dtype=torch.bool),
            "dt": torch.full((B, T), 0.01)}


@pytest.mark.parametrize("freeze", [False, True])
def test_position_gradients_reach_orientnet_unless_frozen(freeze):
    module = JointModule(orientnet_config=SMALL_ORIENTNET, net_config=SMALL_POSITION_NET, freeze_orientnet=freeze,
                         orientation_weight=0.0)  # the position loss alone
    module.train()
    module.training_step(_batch(), 0).backward()
    grads = [p.grad for p in module.orientnet.parameters()]
    if freeze:
        assert all(g is None for g in grads) and not module.orientnet.training
    else:
        assert any(g is not None and g.abs().sum() > 0 for g in grads)
    assert all(p.grad is not None for p in module.net.parameters())
    module.optimizer_factory = functools.partial(torch.optim.Adam)
    lrs = [group["lr"] for group in module.configure_optimizers().param_groups]
    assert lrs == ([1e-3] if freeze else [1e-3, 5e-4])


def test_frozen_zero_lr_joint_reproduces_the_separate_pipeline(runs, tiny_root, tmp_path):
    """One training step with OrientNet frozen and lr 0: the joint model's positions are those of
    OrientNet + EKF → world frame → position net run separately (LearnedPositionMethod on the learned source)."""
    datamodule = JointDataModule(str(tiny_root), orientation_checkpoint=str(runs["orientation"]), window=200,
                                 batch_size=4)
    module = JointModule(orientation_checkpoint=str(runs["orientation"]), position_checkpoint=str(runs["position"]),
                         freeze_orientnet=True, position_lr=0.0, test_window=500,
                         optimizer=functools.partial(torch.optim.Adam))
    trainer = L.Trainer(max_steps=1, limit_val_batches=0, num_sanity_val_steps=0, limit_test_batches=1,
                        logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu",
                        callbacks=[PredictionWriter(str(tmp_path / "predictions"))])
    trainer.fit(module, datamodule=datamodule)
    path = tmp_path / "joint.ckpt"
    trainer.save_checkpoint(path)
    trainer.test(module, datamodule=datamodule)  # the first test trajectory, through the module's test_step

    traj = datamodule.test_trajectories[0]
    joint = pd.read_feather(tmp_path / "predictions" / f"{traj.meta.name}.feather")
    learned = LearnedOrientation(str(runs["orientation"]), variant="orientnet_ekf")
    separate = LearnedPositionMethod(str(runs["position"]), learned, test_window=500)(traj)
    np.testing.assert_allclose(joint[["posX", "posY"]].to_numpy(), separate.pos, atol=1e-5)
    q = joint[["orientW", "orientX", "orientY", "orientZ"]].to_numpy()
    np.testing.assert_allclose(np.abs((q * separate.q).sum(-1)), 1.0, atol=1e-6)

    restored = JointMethod(str(path), test_window=500)(traj)  # the joint checkpoint alone (weights + calibration)
    np.testing.assert_allclose(restored.pos, separate.pos, atol=1e-5)
    assert restored.cov.shape == (len(traj), 3, 3)
    # A joint checkpoint also serves as a position checkpoint (its position net on another source).
    np.testing.assert_allclose(LearnedPositionMethod(str(path), learned, test_window=500)(traj).pos, separate.pos, atol=1e-5)
    with pytest.raises(ValueError, match="not a JointModule"):
        JointMethod(str(runs["position"]))(traj)


def test_learned_orientation_is_computed_once_per_process_for_the_same_inputs(runs, tiny_root, monkeypatch):
    """Table 4 builds one source per row on the same OrientNet: the second row reuses the first's output,
    and a retrained checkpoint (new mtime) is computed again."""
    import os

    from idol_lightning.methods.orientation import sources as orientation_sources
    from idol_lightning.data.idol_reader import read_idol_root

    traj = read_idol_root(tiny_root)[0]
    first = LearnedOrientation(str(runs["orientation"]), variant="orientnet_ekf")(traj)
    (method,) = [m for k, m in orientation_sources._TUNED.items() if k[2] == str(runs["orientation"])
                 and k[0] == "orientnet_ekf"]

    def recompute(*args, **kwargs):
        raise AssertionError("the learned orientation was computed again")

    monkeypatch.setattr(method, "estimate", recompute)
    again = LearnedOrientation(str(runs["orientation"]), variant="orientnet_ekf")(traj)
    np.testing.assert_array_equal(again, first)
    again[:] = 0.0  # callers get a copy, never the cached array
    np.testing.assert_array_equal(LearnedOrientation(str(runs["orientation"]), variant="orientnet_ekf")(traj), first)

    stat = os.stat(runs["orientation"])
    os.utime(runs["orientation"], ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    monkeypatch.setattr(orientation_sources, "_TUNED", {})
    retrained = LearnedOrientation(str(runs["orientation"]), variant="orientnet_ekf")
    np.testing.assert_allclose(retrained(traj), first)  # same weights, computed anew (the cache key changed)
    assert any(k[3] == stat.st_mtime_ns + 1_000_000 for k in orientation_sources._TUNED)
