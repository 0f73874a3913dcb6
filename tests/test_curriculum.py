"""The sequence-length curriculum: the schedule of every mode, the DataModule's window switch, and real
runs through train.py (``callbacks=position``) that serve the scheduled windows, killed and resumed with
``ckpt_path=last`` mid-epoch and at an epoch end, ending with the weights of an uninterrupted run."""
from __future__ import annotations

import json
import signal
from pathlib import Path
from typing import Optional

import lightning as L
import numpy as np
import pandas as pd
import pytest
import torch
from test_resume import _checkpoint, _pause_at, _start, _wait, _wait_for
from torch.utils.data import DataLoader

from idol_lightning.callbacks import SequenceCurriculum
from idol_lightning.data.datamodule import OrientationDataModule
from idol_lightning.data.windows import WindowDataset
from idol_lightning.utils.instantiate import instantiate_collection


class BatchProbe(L.Callback):
    """Test hook run inside train.py: append ``[epoch, batch_idx, batch size, window length]`` of every
    training batch to the JSON-lines file ``path``."""

    def __init__(self, path: str) -> None:
        self.path = Path(path)

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        with self.path.open("a") as f:
            f.write(json.dumps([trainer.current_epoch, batch_idx, *batch["x"].shape[:2]]) + "\n")


# ------------------------------------------------------------------------------------ schedule
def test_linear_schedule_rounds_and_reaches_end():
    paper = SequenceCurriculum(start=100, end=2000, duration=15, round_to=100)
    # 100 + 1900 t / 15 samples, to the nearest 100: t = 1 → 226.7 → 200, t = 7 → 986.7 → 1000
    assert [paper.schedule(t) for t in (0, 1, 2, 7, 14, 15, 30)] == [100, 200, 400, 1000, 1900, 2000, 2000]
    assert paper.length_at(0.5) == 1100 and paper.length_at(-1.0) == 100 and paper.length_at(2.0) == 2000
    assert SequenceCurriculum(start=100, end=2000, duration=15, round_to=50).schedule(1) == 250


def test_geometric_schedule():
    curriculum = SequenceCurriculum(start=100, end=1600, mode="geometric", duration=4, unit="step")
    assert [curriculum.schedule(t) for t in range(6)] == [100, 200, 400, 800, 1600, 1600]  # doubling per step
    assert SequenceCurriculum(start=100, end=2000, mode="geometric", duration=10, round_to=50).schedule(5) == 450


def test_staircase_schedules_and_drop_back():
    stages = SequenceCurriculum(start=100, end=1000, mode="step", n_stages=4, duration=9, round_to=50)
    assert [stages.schedule(t) for t in range(11)] == [100] * 3 + [400] * 3 + [700] * 3 + [1000] * 2
    explicit = SequenceCurriculum(start=100, mode="step", steps=[[5, 1000], [2, 250]], drop_to=300, drop_at=8,
                                  round_to=100)  # given lengths are kept (250), in any order
    assert [explicit.schedule(t) for t in range(10)] == [100, 100, 250, 250, 250, 1000, 1000, 1000, 300, 300]
    assert explicit.length_at(0.8) == 1000  # the ramp alone: t = 0.8 · 15 = 12, no drop
    linear = SequenceCurriculum(start=100, end=2000, duration=10, round_to=100, drop_to=500, drop_at=12)
    assert [linear.schedule(t) for t in (10, 11, 12, 20)] == [2000, 2000, 500, 500]


def test_batch_size_rules():
    bounded = SequenceCurriculum(max_samples_per_batch=25600, base_batch_size=64)
    assert [bounded.batch_size_for(n) for n in (100, 400, 500, 2000, 50000)] == [64, 64, 51, 12, 1]
    mapped = SequenceCurriculum(batch_sizes={1000: 16, 500: 32})
    assert [mapped.batch_size_for(n) for n in (100, 500, 999, 1000, 2000)] == [None, 32, 32, 16, 16]
    assert SequenceCurriculum().batch_size_for(2000) is None  # the DataModule's batch size


@pytest.mark.parametrize("kwargs, match", [
    ({"mode": "step"}, "either steps"),
    ({"mode": "step", "n_stages": 1}, "at least 2"),
    ({"n_stages": 3}, "belong to mode='step'"),
    ({"drop_to": 500}, "go together"),
    ({"max_samples_per_batch": 1000}, "needs base_batch_size"),
    ({"max_samples_per_batch": 1000, "base_batch_size": 8, "batch_sizes": {100: 4}}, "not both"),
    ({"round_to": 0}, "must be positive"),
])
def test_bad_schedules_fail_at_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SequenceCurriculum(**kwargs)


# ------------------------------------------------------------------ any DataModule, unit="step"
class _Windows(L.LightningDataModule):
    """The least a DataModule needs for the curriculum: ``set_train_window`` and a fresh loader per call."""

    def __init__(self) -> None:
        super().__init__()
        self.train_set = WindowDataset({"x": [np.zeros((400, 1), np.float32)]}, window=50, stride=20)
        self.batch_size = 4

    def set_train_window(self, window: int, batch_size: Optional[int] = None) -> None:
        self.train_set.set_window(window)
        self.batch_size = batch_size or 4

    def train_dataloader(self) -> DataLoader:
        return DataLoader(self.train_set, batch_size=self.batch_size)


class _Recorder(L.LightningModule):
    """Records ``(epoch, window length)`` of every training batch."""

    def __init__(self) -> None:
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(1))
        self.seen: list[tuple[int, int]] = []

    def training_step(self, batch, batch_idx):
        self.seen.append((self.current_epoch, batch["x"].shape[1]))
        return (self.w * batch["x"]).sum()

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)


def test_step_unit_switches_at_the_epoch_start_after_the_step():
    # 400 samples, windows every 20 in batches of 4: 50 samples → 18 windows, 5 steps; 100 → 16, 4 steps;
    # 200 → 11, 3 steps. The length of an epoch is the schedule at the global step it starts at: 0, 5, 9, 13.
    curriculum = SequenceCurriculum(start=50, unit="step", mode="step", steps=[[5, 100], [12, 200]])
    module = _Recorder()
    trainer = L.Trainer(max_epochs=4, callbacks=[curriculum], logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False)
    trainer.fit(module, datamodule=_Windows())
    per_epoch = {epoch: length for epoch, length in module.seen}
    assert per_epoch == {0: 50, 1: 100, 2: 100, 3: 200} and len(module.seen) == 5 + 4 + 4 + 3
    assert trainer.callback_metrics["train/seq_len"] == 200 and trainer.callback_metrics["train/batch_size"] == 4


# ------------------------------------------------------------------------------ the DataModule
def test_set_train_window_reindexes_and_sets_the_batch(tiny_root):
    datamodule = OrientationDataModule(str(tiny_root), window=100, stride=200, batch_size=8)
    datamodule.setup("fit")
    windows_100 = len(datamodule.train_set)
    datamodule.set_train_window(300, batch_size=5)
    loader = datamodule.train_dataloader()
    assert loader.batch_size == 5 and next(iter(loader))["x"].shape[:2] == (5, 300)
    assert 0 < len(datamodule.train_set) < windows_100
    datamodule.set_train_window(200)
    assert datamodule.train_dataloader().batch_size == 8  # None: back to the configured batch size
    with pytest.raises(ValueError, match="window of 1000000 samples: no fit trajectory is that long"):
        datamodule.set_train_window(1_000_000)
    assert datamodule.train_set.window == 200  # unchanged by the failed switch


def test_callbacks_position_config_and_null_disables(tmp_path):
    from conftest import compose

    def curricula(overrides: list[str]) -> list:
        cfg = compose("train", ["data.root=unused", "callbacks=position", *overrides], tmp_path)
        return [c for c in instantiate_collection(cfg.callbacks) if isinstance(c, SequenceCurriculum)]

    (paper,) = curricula(["data.batch_size=64"])
    assert (paper.start, paper.end, paper.duration, paper.unit, paper.round_to) == (100, 2000, 15, "epoch", 100)
    assert paper.batch_size_for(paper.schedule(15)) == 12 and paper.batch_size_for(100) == 64
    assert curricula(["callbacks.curriculum=null"]) == []


# -------------------------------------------------------------------------------- real training
# 24 windows of 100 samples every 200 in the tiny preset's one fit trajectory. Served (length, batch):
# epoch 0 (100, 8): 3 steps; epoch 1 (300, 5, the batch bounded by 1600 samples): 5 steps, 4..8;
# epoch 2 (200, 8), the drop back: 3 steps, 9..11. last.ckpt every 2 steps and at every epoch end; the
# killed runs write it every 2 steps only (on_train_batch_end), so that a resume from the end of an epoch
# starts from the state of that epoch's last batch and the curriculum has to switch before the next one.
SCHEDULE = {0: (100, 8), 1: (300, 5), 2: (200, 8)}
RUN = ["data.batch_size=8", "data.window=100", "data.stride=200", "model.hidden_size=8", "model.head_width=8",
       "model.dropout=0.3", "trainer.max_epochs=3", "trainer.limit_val_batches=1", "trainer.num_sanity_val_steps=0",
       "callbacks.last_checkpoint.every_n_train_steps=2", "logger=csv", "test=false", "~callbacks.progress_bar",
       "callbacks=position", "callbacks.curriculum.end=300", "callbacks.curriculum.duration=1",
       "callbacks.curriculum.drop_to=200", "callbacks.curriculum.drop_at=2",
       "callbacks.curriculum.max_samples_per_batch=1600"]
STEP_CHECKPOINTS_ONLY = "callbacks.model_checkpoint.save_last=false"


def _probe(path: Path) -> list[str]:
    return ["+callbacks.probe._target_=test_curriculum.BatchProbe", f"+callbacks.probe.path={path}"]


def _batches(path: Path) -> list[list[int]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _served(batches: list[list[int]]) -> dict[int, tuple[int, int]]:
    """Per epoch: (window length, largest batch); every batch of an epoch has the same length."""
    out: dict[int, tuple[int, int]] = {}
    for epoch, _, batch, length in batches:
        assert out.get(epoch, (length, 0))[0] == length, f"epoch {epoch} mixes window lengths"
        out[epoch] = (length, max(batch, out.get(epoch, (0, 0))[1]))
    return out


def test_curriculum_through_train_py_survives_kill_and_resume(tiny_root, tmp_path):
    common = [f"data.root={tiny_root}", *RUN]
    ref_dir, run_dir = tmp_path / "reference", tmp_path / "killed"
    killed = [*common, f"hydra.run.dir={run_dir}", STEP_CHECKPOINTS_ONLY]
    reference = _start([*common, f"hydra.run.dir={ref_dir}", *_probe(tmp_path / "reference.jsonl")], tmp_path,
                       tmp_path / "reference.log")

    # 1. SIGKILL at step 6 (epoch 1, batch 2): last.ckpt is the step-4 one, one batch into the 300-sample epoch.
    log1, marker1 = tmp_path / "run1.log", tmp_path / "paused1"
    run = _start([*killed, *_pause_at(6, marker1)], tmp_path, log1)
    _wait_for(marker1, run, log1)
    run.send_signal(signal.SIGKILL)
    assert _wait(run, log1) == -signal.SIGKILL
    last = run_dir / "checkpoints" / "last.ckpt"
    state = _checkpoint(last)
    assert state["global_step"] == 4
    assert state["callbacks"]["SequenceCurriculum"] == {"epoch": 1, "seq_len": 300, "batch_size": 5}

    # 2. Resume mid-epoch: the first batch continues epoch 1 at the scheduled 300 samples in batches of 5.
    #    SIGKILL again at step 9 (epoch 2's first batch): last.ckpt is then the one of epoch 1's last batch.
    log2, marker2, probe2 = tmp_path / "run2.log", tmp_path / "paused2", tmp_path / "run2.jsonl"
    run = _start([*killed, "ckpt_path=last", *_pause_at(9, marker2), *_probe(probe2)], tmp_path, log2)
    _wait_for(marker2, run, log2)
    run.send_signal(signal.SIGKILL)
    assert _wait(run, log2) == -signal.SIGKILL
    resumed = _batches(probe2)
    assert resumed[0] == [1, 1, 5, 300] and [b[:2] for b in resumed[:4]] == [[1, 1], [1, 2], [1, 3], [1, 4]]
    state = _checkpoint(last)
    assert state["global_step"] == 8
    assert state["callbacks"]["SequenceCurriculum"] == {"epoch": 1, "seq_len": 300, "batch_size": 5}

    # 3. Resume from the end of epoch 1 (last.ckpt at every epoch end again): epoch 2 starts at the drop
    #    back to 200 samples in batches of 8, and the run ends with the reference's weights.
    log3, probe3 = tmp_path / "run3.log", tmp_path / "run3.jsonl"
    assert _wait(_start([*common, f"hydra.run.dir={run_dir}", "ckpt_path=last", *_probe(probe3)], tmp_path, log3),
                 log3) == 0, log3.read_text()[-3000:]
    assert _served(_batches(probe3)) == {2: SCHEDULE[2]} and _batches(probe3)[0][:2] == [2, 0]
    assert _wait(reference, tmp_path / "reference.log") == 0, (tmp_path / "reference.log").read_text()[-3000:]

    assert _served(_batches(tmp_path / "reference.jsonl")) == SCHEDULE
    metrics = pd.read_csv(next((ref_dir / "csv").rglob("metrics.csv")))
    logged = metrics.dropna(subset=["train/seq_len"]).set_index("epoch")
    assert logged["train/seq_len"].to_dict() == {e: float(n) for e, (n, _) in SCHEDULE.items()}
    assert logged["train/batch_size"].to_dict() == {e: float(b) for e, (_, b) in SCHEDULE.items()}

    final, uninterrupted = _checkpoint(last), _checkpoint(ref_dir / "checkpoints" / "last.ckpt")
    assert final["global_step"] == uninterrupted["global_step"] == 11
    for name, weight in uninterrupted["state_dict"].items():  # other processes: within 1e-5, as test_resume
        torch.testing.assert_close(final["state_dict"][name], weight, rtol=1e-5, atol=1e-7,
                                   msg=f"{name} differs after resuming")
