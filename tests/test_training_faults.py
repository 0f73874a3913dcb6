"""Training faults: a non-finite loss stops the run naming step and batch; gradient clipping from the
config takes effect; checkpoint writes are atomic (a crash or a kill mid-write keeps the previous one)."""
from __future__ import annotations

import functools
import os
import pickle
import signal
import subprocess
import sys
import textwrap

import hydra
import lightning as L
import pytest
import torch
from omegaconf import OmegaConf
from torch.utils.data import DataLoader, TensorDataset

from conftest import compose
from idol_lightning.callbacks import FiniteLossGuard
from idol_lightning.callbacks.finite_loss import NonFiniteLossError
from idol_lightning.utils.atomic_checkpoint import AtomicCheckpointIO, CheckpointOnSigterm, atomic_torch_save
from idol_lightning.utils.instantiate import instantiate_collection


class _Linear(L.LightningModule):
    """y = w·x with SGD(lr); the loss becomes NaN from batch ``nan_from`` on."""

    def __init__(self, lr: float = 1.0, nan_from: int | None = None) -> None:
        super().__init__()
        self.layer = torch.nn.Linear(4, 1, bias=False)
        self.lr, self.nan_from = lr, nan_from

    def training_step(self, batch, batch_idx):
        x, y = batch
        loss = ((self.layer(x) - y) ** 2).mean()
        return loss * float("nan") if self.nan_from is not None and batch_idx >= self.nan_from else loss

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=self.lr)


def _loader(batches: int = 6) -> DataLoader:
    g = torch.Generator().manual_seed(0)
    x = torch.randn(batches * 4, 4, generator=g)
    return DataLoader(TensorDataset(x, 100.0 * x.sum(dim=1, keepdim=True)), batch_size=4)


def _trainer(**kwargs) -> L.Trainer:
    return L.Trainer(accelerator="cpu", max_epochs=1, logger=False, enable_checkpointing=False,
                     enable_progress_bar=False, enable_model_summary=False, **kwargs)


def test_nonfinite_loss_stops_naming_step_and_batch():
    with pytest.raises(NonFiniteLossError, match=r"epoch 0, global step \d+, batch 3"):
        _trainer(callbacks=[FiniteLossGuard()]).fit(_Linear(nan_from=3), _loader())


def test_default_callbacks_guard_the_loss_and_save_on_sigterm(tmp_path):
    callbacks = instantiate_collection(compose("train", [], tmp_path).callbacks)
    assert any(isinstance(c, FiniteLossGuard) for c in callbacks)
    assert any(isinstance(c, CheckpointOnSigterm) for c in callbacks)


@pytest.mark.parametrize("clip", [None, 0.01])
def test_gradient_clip_val_from_config_takes_effect(clip, tmp_path):
    cfg = compose("train", [f"trainer.gradient_clip_val={'null' if clip is None else clip}",
                            "trainer.limit_train_batches=1", "trainer.max_epochs=1"], tmp_path)
    trainer = hydra.utils.instantiate(cfg.trainer, logger=False, enable_checkpointing=False,
                                      enable_progress_bar=False, enable_model_summary=False)
    module = _Linear(lr=1.0)
    before = module.layer.weight.detach().clone()
    trainer.fit(module, _loader())
    step = (module.layer.weight.detach() - before).norm().item()  # = lr · |clipped gradient|
    if clip is None:
        assert step > 10.0  # the raw gradient of this loss is large
    else:
        assert step == pytest.approx(clip, rel=1e-4)


# ------------------------------------------------------------------------------ atomic checkpoints
def test_trainer_config_writes_checkpoints_atomically(tmp_path):
    trainer = hydra.utils.instantiate(compose("train", [], tmp_path).trainer, logger=False)
    assert isinstance(trainer.strategy.checkpoint_io, AtomicCheckpointIO)


def test_failed_write_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    io, path = AtomicCheckpointIO(), tmp_path / "checkpoints" / "last.ckpt"
    io.save_checkpoint({"step": 1, "w": torch.arange(4.0)}, path)
    real_save = torch.save

    def crash_half_way(obj, f, *args, **kwargs):
        real_save(obj, f, *args, **kwargs)
        f.truncate(f.tell() // 2)  # half a file, then the crash
        raise OSError("disk gone")

    monkeypatch.setattr(torch, "save", crash_half_way)
    with pytest.raises(OSError, match="disk gone"):
        io.save_checkpoint({"step": 2, "w": torch.zeros(4)}, path)
    monkeypatch.undo()
    loaded = io.load_checkpoint(path)
    assert loaded["step"] == 1 and torch.equal(loaded["w"], torch.arange(4.0))
    assert sorted(p.name for p in path.parent.iterdir()) == ["last.ckpt"]  # no temporary file left


KILL_DURING_WRITE = textwrap.dedent("""
    import os, signal, sys, torch
    from idol_lightning.utils.atomic_checkpoint import atomic_torch_save
    path = sys.argv[1]
    atomic_torch_save({"step": 1, "w": torch.arange(1000.0)}, path)
    real_save = torch.save
    def killed_half_way(obj, f, *args, **kwargs):
        real_save(obj, f, *args, **kwargs)
        f.truncate(f.tell() // 2)
        f.flush()
        os.kill(os.getpid(), signal.SIGKILL)
    torch.save = killed_half_way
    atomic_torch_save({"step": 2, "w": torch.zeros(1000)}, path)
""")


def test_kill_during_write_keeps_the_previous_checkpoint(tmp_path):
    path = tmp_path / "last.ckpt"
    proc = subprocess.run([sys.executable, "-c", KILL_DURING_WRITE, str(path)], capture_output=True, text=True,
                          timeout=120, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    loaded = torch.load(path, weights_only=True)
    assert loaded["step"] == 1 and torch.equal(loaded["w"], torch.arange(1000.0))
    partial = [p for p in tmp_path.iterdir() if p.name != "last.ckpt"]
    assert len(partial) == 1 and partial[0].stat().st_size > 0  # the killed write did happen, beside the target
    with pytest.raises(Exception):
        torch.load(partial[0], weights_only=True)


def test_loading_accepts_config_containers_but_no_code(tmp_path):
    io = AtomicCheckpointIO()
    io.save_checkpoint({"hparams": OmegaConf.create({"buildings": [1], "reader": {"extrinsic": "idol"}})},
                       tmp_path / "config.ckpt")
    assert io.load_checkpoint(tmp_path / "config.ckpt")["hparams"].reader.extrinsic == "idol"
    io.save_checkpoint({"call": functools.partial(print, "hello")}, tmp_path / "code.ckpt")
    with pytest.raises(pickle.UnpicklingError, match="functools.partial"):
        io.load_checkpoint(tmp_path / "code.ckpt")
    assert io.load_checkpoint(tmp_path / "code.ckpt", weights_only=False)["call"].args == ("hello",)


def test_atomic_save_replaces_the_file(tmp_path):
    path = tmp_path / "a" / "x.ckpt"
    atomic_torch_save({"v": 1}, path)
    atomic_torch_save({"v": 2}, path)
    assert torch.load(path, weights_only=True) == {"v": 2}
    assert [p.name for p in path.parent.iterdir()] == ["x.ckpt"]
