"""A run killed mid-epoch (SIGKILL, then SIGTERM) resumes from last.ckpt with ckpt_path=last and ends
with exactly the weights of an uninterrupted run of the same seed; its status.json says where it
stopped and adds up the training time of its segments."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import lightning as L
import numpy as np
import pytest
import torch

from idol_lightning.runs import carried_training_s, read_status
from idol_lightning.utils.resumable_sampler import DeterministicResume, ResumableRandomSampler

REPO = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent


class PauseAtStep(L.Callback):
    """Test hook run inside train.py: at global step ``step`` write ``marker`` and wait for SIGTERM
    (Lightning's handler sets ``trainer.received_sigterm``) or a SIGKILL from the test."""

    def __init__(self, step: int, marker: str) -> None:
        self.step, self.marker = step, Path(marker)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        if trainer.global_step == self.step:
            self.marker.write_text(str(os.getpid()))
            while not trainer.received_sigterm:
                time.sleep(0.02)


# 50 tiny windows in batches of 8: 7 steps per epoch, 14 in all; last.ckpt every 2 steps.
TINY = ["data.batch_size=8", "data.window=100", "data.stride=200", "model.hidden_size=8", "model.head_width=8",
        "model.dropout=0.3",  # in-step randomness, so the per-batch reseeding is exercised too
        "trainer.max_epochs=2", "trainer.limit_val_batches=1", "trainer.num_sanity_val_steps=0",
        "callbacks.last_checkpoint.every_n_train_steps=2", "logger=csv", "test=false"]


def _start(overrides: list[str], cwd: Path, log: Path) -> subprocess.Popen:
    env = {**os.environ, "WANDB_MODE": "disabled", "IDOL_ROOT": str(cwd), "PYTHONHASHSEED": "0", "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, str(REPO / "train.py"), *overrides], cwd=cwd, env=env,
                            stdout=log.open("w"), stderr=subprocess.STDOUT)


def _wait(proc: subprocess.Popen, log: Path, timeout: float = 300) -> int:
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError(f"train.py did not finish in {timeout} s:\n{log.read_text()[-3000:]}") from None


def _pause_at(step: int, marker: Path) -> list[str]:
    return ["+callbacks.pause._target_=test_resume.PauseAtStep", f"+callbacks.pause.step={step}",
            f"+callbacks.pause.marker={marker}"]


def _wait_for(marker: Path, proc: subprocess.Popen, log: Path, timeout: float = 300) -> None:
    deadline = time.monotonic() + timeout
    while not marker.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"train.py never reached the pause step:\n{log.read_text()[-3000:]}")
        time.sleep(0.05)


def _checkpoint(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=False)


def test_killed_run_resumes_to_identical_weights(tiny_root, tmp_path):
    # both train/ recordings fit (no validation split): epochs long enough for the kill points below
    common = [f"data.root={tiny_root}", *TINY, "data.val_fraction=0"]
    ref_dir, run_dir = tmp_path / "reference", tmp_path / "killed"
    reference = _start([*common, f"hydra.run.dir={ref_dir}"], tmp_path, tmp_path / "reference.log")

    # 1. SIGKILL at step 3 (epoch 0, batch 2): nothing can run, last.ckpt is the step-2 one.
    log1, marker1 = tmp_path / "run1.log", tmp_path / "paused1"
    run = _start([*common, f"hydra.run.dir={run_dir}", *_pause_at(3, marker1)], tmp_path, log1)
    _wait_for(marker1, run, log1)
    run.send_signal(signal.SIGKILL)
    assert _wait(run, log1) == -signal.SIGKILL
    last = run_dir / "checkpoints" / "last.ckpt"
    assert _checkpoint(last)["global_step"] == 2
    status = read_status(run_dir)  # killed without notice: still "running", in its first epoch
    assert (status["status"], status["epoch"], status["max_epochs"]) == ("running", 0, 2)
    assert not list(last.parent.glob("*.tmp")), "a completed checkpoint write left a temporary file"

    # 2. Resume, then SIGTERM at step 9 (epoch 1, batch 1): Lightning ends the batch, last.ckpt is written.
    log2, marker2 = tmp_path / "run2.log", tmp_path / "paused2"
    run = _start([*common, f"hydra.run.dir={run_dir}", "ckpt_path=last", *_pause_at(9, marker2)], tmp_path, log2)
    _wait_for(marker2, run, log2)
    run.send_signal(signal.SIGTERM)
    assert _wait(run, log2) == 128 + signal.SIGTERM, log2.read_text()[-3000:]
    state = _checkpoint(last)
    assert state["global_step"] == 9
    assert state["callbacks"]["DeterministicResume"] == {"seed": 42, "epoch": 1, "batches_done": 2}
    assert "ckpt_path=last" in log2.read_text()  # the log says how to continue
    stopped = read_status(run_dir)
    assert stopped["status"] == "failed" and stopped["error"] == "stopped by SIGTERM"
    assert 0 < stopped["training_s"] <= stopped["wall_s"] + carried_training_s(run_dir) + 1

    # 3. Resume to the end.
    log3 = tmp_path / "run3.log"
    assert _wait(_start([*common, f"hydra.run.dir={run_dir}", "ckpt_path=last"], tmp_path, log3), log3) == 0, \
        log3.read_text()[-3000:]
    assert _wait(reference, tmp_path / "reference.log") == 0, (tmp_path / "reference.log").read_text()[-3000:]

    # the completed cell's training time adds the stopped segments' to its own
    finished, reference_status = read_status(run_dir), read_status(ref_dir)
    assert finished["status"] == reference_status["status"] == "completed"
    assert finished["training_s"] > stopped["training_s"]
    assert 0 < reference_status["training_s"] <= reference_status["wall_s"]

    resumed, uninterrupted = _checkpoint(last), _checkpoint(ref_dir / "checkpoints" / "last.ckpt")
    assert resumed["global_step"] == uninterrupted["global_step"] == 14
    assert resumed["state_dict"].keys() == uninterrupted["state_dict"].keys()
    # Other processes: within 1e-5 (relative) rather than bit for bit; a resume that repeats, skips or
    # reorders a batch, or loses the optimiser state or the dropout RNG, moves weights by ~1e-3 (lr).
    for name, weight in uninterrupted["state_dict"].items():
        torch.testing.assert_close(resumed["state_dict"][name], weight, rtol=1e-5, atol=1e-7,
                                   msg=f"{name} differs after resuming")


# ----------------------------------------------------------------------------------------- units
def test_sampler_order_depends_on_seed_and_epoch_only():
    a, b = ResumableRandomSampler(50, seed=1), ResumableRandomSampler(50, seed=1)
    a.set_epoch(3)
    b.set_epoch(3)
    torch.manual_seed(0)
    first = list(a)
    torch.manual_seed(1)  # the global RNG plays no part
    assert list(b) == first and sorted(first) == list(range(50))
    b.set_epoch(4)
    assert list(b) != first
    assert list(ResumableRandomSampler(50, seed=2).permutation(3)) != first
    assert len(a) == 50


def test_sampler_resume_yields_the_rest_of_the_epoch_once():
    sampler = ResumableRandomSampler(20, seed=0)
    full = sampler.permutation(1).tolist()
    sampler.resume(1, 8)
    sampler.set_epoch(1)  # Lightning's call at the start of the resumed epoch keeps the position
    assert list(sampler) == full[8:]
    assert list(sampler) == full  # the next pass is whole again
    sampler.resume(1, 8)
    sampler.set_epoch(2)  # a different epoch drops the pending resume
    assert list(sampler) == sampler.permutation(2).tolist()
    with pytest.raises(ValueError, match="outside"):
        sampler.resume(0, 21)
    assert np.array_equal(np.sort(sampler.permutation(5)), np.arange(20))


class _Recorder(L.LightningModule):
    """Records the indices of every training batch."""

    def __init__(self) -> None:
        super().__init__()
        self.w = torch.nn.Parameter(torch.zeros(1))
        self.seen: list[int] = []

    def training_step(self, batch, batch_idx):
        self.seen += batch[0].flatten().long().tolist()
        return (self.w * batch[0]).sum()

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)

    def train_dataloader(self):
        dataset = torch.utils.data.TensorDataset(torch.arange(40.0)[:, None])
        return torch.utils.data.DataLoader(dataset, batch_size=4, shuffle=True)


def test_callback_gives_a_shuffled_loader_the_seeded_order():
    module = _Recorder()
    trainer = L.Trainer(max_epochs=2, callbacks=[DeterministicResume(seed=5)], logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False)
    trainer.fit(module)
    assert isinstance(trainer.train_dataloader.sampler, ResumableRandomSampler)
    order = ResumableRandomSampler(40, seed=5)
    assert module.seen == order.permutation(0).tolist() + order.permutation(1).tolist()
    assert "train_dataloader" not in vars(module)  # the hook is removed after fit


def test_carried_training_time_counts_only_runs_that_stopped(tmp_path):
    from idol_lightning.runs import write_status

    assert carried_training_s(tmp_path) == 0.0  # no status.json
    write_status(tmp_path, "running", epoch=3, training_s=120.5)  # killed without notice
    assert carried_training_s(tmp_path) == 120.5
    write_status(tmp_path, "failed", error="stopped by SIGTERM", wall_s=80.0)  # written before training_s existed
    assert carried_training_s(tmp_path) == 80.0
    write_status(tmp_path, "completed", training_s=500.0)  # FORCE=1 trains a completed cell afresh
    assert carried_training_s(tmp_path) == 0.0
