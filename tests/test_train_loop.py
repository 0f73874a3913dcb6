"""The real train loop through ``train.py`` and an evaluation from its checkpoint through ``eval.py``."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

REPO = Path(__file__).resolve().parents[1]


def _run(script: str, overrides: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "WANDB_MODE": "offline", "IDOL_ROOT": str(cwd), "PYTHONHASHSEED": "0",
           "OMP_NUM_THREADS": "1"}  # small LSTMs run faster on one thread
    proc = subprocess.run([sys.executable, str(REPO / script), *overrides], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    return proc


def test_fast_dev_run_through_train_py(tiny_root, tmp_path):
    out = tmp_path / "run"
    _run("train.py", ["+debug=fast_dev_run", f"data.root={tiny_root}", f"hydra.run.dir={out}"], tmp_path)
    assert (out / "config.yaml").is_file()
    meta = json.loads((out / "run_metadata.json").read_text())
    assert meta["seed"] == 42 and len(meta["data_fingerprint"]) == 40
    predictions = sorted((out / "predictions").rglob("*.feather"))
    assert predictions, "the test stage wrote no prediction files"
    frame = pd.read_feather(predictions[0])
    assert {"timestamp", "orientW", "orientX", "orientY", "orientZ"} <= set(frame.columns)


def test_train_then_eval_from_checkpoint(tiny_root, tmp_path):
    out = tmp_path / "train"
    common = [f"data.root={tiny_root}", "data.batch_size=16"]
    _run("train.py", [*common, "logger=wandb", "trainer.max_epochs=2", f"hydra.run.dir={out}"], tmp_path)
    assert (out / "checkpoints" / "last.ckpt").is_file()
    best = sorted((out / "checkpoints").glob("epoch_*.ckpt"))
    assert len(best) == 1, "expected exactly one best checkpoint"
    assert list((out / "wandb").glob("offline-run-*")), "no offline W&B run was written"
    trained = json.loads((out / "metrics.json").read_text())["summary"]

    ev = tmp_path / "eval"
    _run("eval.py", [*common, "logger=csv", f"ckpt_path={best[0]}", f"hydra.run.dir={ev}"], tmp_path)
    evaluated = json.loads((ev / "metrics.json").read_text())["summary"]
    # The checkpoint restores weights and the magnetometer calibration: same numbers as the train run's test.
    assert evaluated["orient_rmse"] == pytest.approx(trained["orient_rmse"], rel=1e-6)
    assert evaluated["within_1sigma"] == pytest.approx(trained["within_1sigma"], rel=1e-6)
    assert (ev / "metrics.md").is_file()


def test_ekf_inside_training_through_train_py(tiny_root, tmp_path):
    out = tmp_path / "run"
    _run("train.py", [f"data.root={tiny_root}", "data.batch_size=16", "data.window=100", "trainer.max_epochs=1",
                      "model.hidden_size=8", "model.head_width=8", "task.ekf_q_scale=0.005", "logger=csv",
                      "~callbacks.progress_bar", f"hydra.run.dir={out}"], tmp_path)
    metrics = pd.read_csv(next((out / "csv").rglob("metrics.csv")))
    for key in ("train/ekf_loss", "val/ekf_rmse", "val/orient_rmse"):
        assert metrics[key].notna().any(), key
    assert (metrics["val/ekf_rmse"].dropna() >= 0).all()


def test_ddp_two_cpu_processes(tiny_root, tmp_path):
    """Lightning DDP (gloo) with 2 CPU processes: each rank writes its test trajectories, rank 0 scores."""
    out = tmp_path / "ddp"
    _run("train.py", ["trainer=ddp", "trainer.accelerator=cpu", "trainer.devices=2", "+debug=fast_dev_run",
                      f"data.root={tiny_root}", f"hydra.run.dir={out}"], tmp_path)
    log = (out / "train.log").read_text()
    assert "Initializing distributed: GLOBAL_RANK: 1, MEMBER: 2/2" in log
    assert json.loads((out / "metrics.json").read_text())["summary"]["orient_steps"] > 0
