"""Every ``logger`` option with every ``callbacks`` option of conf/ runs ``train.py``'s pipeline for one
batch of fit, validation and test (in this process, on the tiny data; not ``fast_dev_run``, which
silences the loggers and checkpoints), and ``python train.py logger=none`` runs as typed: callbacks that
need a logger (the LR monitor) are left out when there is none, and ``callbacks=none`` still writes the
prediction files the test stage scores (issue 23)."""
from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest
from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint

from conftest import compose
from idol_lightning.utils.instantiate import without_logger_callbacks

pytestmark = pytest.mark.usefixtures("one_torch_thread")
REPO = Path(__file__).resolve().parents[1]
LOGGERS = sorted(p.stem for p in (REPO / "conf" / "logger").glob("*.yaml"))
CALLBACKS = sorted(p.stem for p in (REPO / "conf" / "callbacks").glob("*.yaml"))
#: One batch of a small OrientNet on the tiny data: fit, validation and test, logged and checkpointed.
ONE_BATCH = ["trainer.max_epochs=1", "trainer.limit_train_batches=1",
             "trainer.limit_val_batches=1", "trainer.limit_test_batches=1", "trainer.num_sanity_val_steps=0",
             "trainer.log_every_n_steps=1", "data.batch_size=8", "data.window=100", "model.hidden_size=8",
             "model.head_width=8"]


def test_the_groups_are_the_ones_the_readme_lists():
    assert LOGGERS == ["csv", "default", "none", "wandb"]
    assert CALLBACKS == ["default", "eval", "none", "position"]


#: Fast: every logger with the default callbacks (the LR monitor) and no logger with every callbacks
#: option; the other pairs are slow (about 1 s each on an idle core, 3 s on a loaded one).
COMBINATIONS = [pytest.param(logger, callbacks, id=f"{logger}-{callbacks}",
                             marks=() if callbacks == "default" or logger == "none" else pytest.mark.slow)
                for logger in LOGGERS for callbacks in CALLBACKS]


@pytest.mark.parametrize("logger, callbacks", COMBINATIONS)
def test_every_logger_with_every_callbacks_option_runs(logger, callbacks, tiny_root, tmp_path, monkeypatch):
    from idol_lightning.pipeline import train

    monkeypatch.setenv("WANDB_MODE", "disabled")
    out = tmp_path / "run"
    cfg = compose("train", [f"data.root={tiny_root}", f"logger={logger}", f"callbacks={callbacks}", *ONE_BATCH], out)
    metrics = train(cfg)
    assert metrics["output_dir"] == str(out) and "test/orient_rmse" in metrics, sorted(metrics)
    assert sorted((out / "predictions").rglob("*.feather")) and (out / "metrics.json").is_file()
    assert ("lr-Adam" in metrics) == (logger != "none" and callbacks in ("default", "position"))
    assert bool(list(out.glob("csv/*/metrics.csv"))) == (logger in ("csv", "default"))
    assert bool(list(out.glob("wandb/*"))) == (logger in ("wandb", "default"))
    assert (out / "checkpoints" / "last.ckpt").is_file() == (callbacks in ("default", "position"))


def test_callbacks_that_need_a_logger_are_left_out_without_one(caplog):
    callbacks = [LearningRateMonitor(), ModelCheckpoint()]
    assert without_logger_callbacks(callbacks, [object()]) == callbacks
    with caplog.at_level(logging.INFO):
        kept = without_logger_callbacks(callbacks, [])
    assert kept == callbacks[1:] and "running without LearningRateMonitor" in caplog.text


def test_train_py_logger_none_as_typed(tiny_root, tmp_path):
    """The README's ``logger=none`` through ``train.py``, with the default callbacks (the LR monitor)."""
    env = {**os.environ, "WANDB_MODE": "disabled", "IDOL_ROOT": str(tmp_path), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(REPO / "train.py"), "logger=none", f"data.root={tiny_root}", *ONE_BATCH,
                           f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=600)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "Traceback" not in out, out[-3000:]
    assert "running without LearningRateMonitor" in out
