"""``status.json`` kept current while a run trains: running, the epochs done, the training time so far.

A cell of ``make reproduce`` at paper scale trains for hours and may be stopped (SIGTERM, a machine
that goes away) and resumed from its ``last.ckpt`` several times; its cost is the training time of
all its segments. :class:`RunStatus` writes ``{"status": "running", "pid", "overrides", "epoch",
"max_epochs", "training_s"}`` when fitting starts and after every training epoch, where
``training_s`` (s) adds this segment's time to that of the earlier segments the folder's
``status.json`` recorded (:func:`idol_lightning.runs.carried_training_s`; only when the fit resumes
a checkpoint). A segment killed without notice loses at most the time since its last epoch, which
is also the work it loses. ``train.py`` writes the final ``completed`` / ``failed`` status with
:attr:`RunStatus.training_s`.
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Optional, Sequence

import lightning as L

from idol_lightning.runs import RUNNING, carried_training_s, write_status


class RunStatus(L.Callback):
    """Keep ``<job_dir>/status.json`` at ``running`` with progress and the training time (global rank 0)."""

    def __init__(self, job_dir: Path, overrides: Sequence[str] = ()) -> None:
        self.job_dir = Path(job_dir)
        self.overrides = list(overrides)
        self._carried = 0.0
        self._started: Optional[float] = None

    @property
    def training_s(self) -> float:
        """Seconds of training in this folder: earlier segments plus this one so far (0 before fit)."""
        now = time.monotonic()
        return round(self._carried + (now - self._started if self._started is not None else 0.0), 1)

    def _write(self, trainer: L.Trainer, epoch: int) -> None:
        if trainer.is_global_zero:
            max_epochs = trainer.max_epochs if trainer.max_epochs is not None and trainer.max_epochs >= 0 else None
            write_status(self.job_dir, RUNNING, pid=os.getpid(), overrides=self.overrides, epoch=epoch,
                         max_epochs=max_epochs, training_s=self.training_s)

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        # running from the start of fitting, so that no table evaluates this folder's checkpoints meanwhile
        self._carried = carried_training_s(self.job_dir) if trainer.ckpt_path else 0.0
        self._started = time.monotonic()
        self._write(trainer, trainer.current_epoch)

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._write(trainer, trainer.current_epoch)  # the epoch a resumed checkpoint restored

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._write(trainer, trainer.current_epoch + 1)
