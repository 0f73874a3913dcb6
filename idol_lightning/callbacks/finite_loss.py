"""Stop training at the first non-finite loss, naming where it happened."""
from __future__ import annotations

import lightning as L
import torch


class NonFiniteLossError(RuntimeError):
    """Raised when a training step produced a NaN or infinite loss."""


class FiniteLossGuard(L.Callback):
    """Raise :class:`NonFiniteLossError` with epoch, global step and batch index on a bad loss."""

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch,
                           batch_idx: int) -> None:
        loss = outputs["loss"] if isinstance(outputs, dict) else outputs
        if loss is not None and not torch.isfinite(loss).all():
            raise NonFiniteLossError(
                f"non-finite training loss {loss.item()} at epoch {trainer.current_epoch}, "
                f"global step {trainer.global_step}, batch {batch_idx}; lower the learning rate, "
                f"enable gradient clipping (trainer.gradient_clip_val) or check the inputs"
            )
