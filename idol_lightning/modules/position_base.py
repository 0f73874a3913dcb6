"""What every position LightningModule shares: whole-trajectory validation and test, metrics, optimiser.

A position model (IDOL's position net, IONet, RoNIN-LSTM / TCN / ResNet, TLIO's network) trains on
windows of :class:`~idol_lightning.data.position_datamodule.PositionDataModule` in its own
``training_step`` and implements one method, :meth:`PositionTaskModule.trajectory_positions`: the
world x-y positions (m) of a whole trajectory from its world-frame inputs. Validation and test run
whole trajectories (batch of one) through it the way the model is deployed, starting at the ground
truth's first valid position (the initial pose every method is given), and report ATE, T-RTE and
D-RTE (m, L2 norm inside the mean); test steps return the positions for the prediction writer.

The checkpoint records the module's class (``CLASS_KEY``), so :func:`load_position_module` rebuilds
any of them from the file alone (evaluation, ``idol-eval`` tables, the streaming pipeline).
"""
from __future__ import annotations

from typing import Any, Callable, Optional

import hydra
import lightning as L
import torch
from torch import nn
from torchmetrics import MeanMetric

from idol_lightning.metrics import ATE, DRTE, TRTE
from idol_lightning.modules.optimization import build_optimizers

CLASS_KEY = "position_module_class"  # checkpoint entry: "<module>.<class>" of the position module
# The classes of checkpoints written before CLASS_KEY existed (by name: the subclasses import this module).
LEGACY_JOINT = "idol_lightning.modules.joint_module.JointModule"
LEGACY_POSITION = "idol_lightning.modules.position_module.PositionModule"
HEADING_DISTANCE = 1.0  # m walked along the ground-truth path that give the initial walking direction
HEADING_WINDOW = 200  # samples (2 s at 100 Hz): the fallback when the path never gets that far


def initial_heading(p: torch.Tensor, mask: torch.Tensor, distance: float = HEADING_DISTANCE,
                    samples: int = HEADING_WINDOW) -> float:
    """The walking direction at the start (rad, world frame, from +x towards +y): the angle from the
    first valid sample of ``p (N, 2)`` m to the first valid one ``distance`` m away from it (a
    recording that starts standing still would otherwise give the direction of position noise);
    when none is that far, to the last valid one within ``samples``; 0 when the subject never moves.
    Part of the initial pose for models that integrate heading changes (IONet); models that predict
    world-frame vectors ignore it."""
    valid = torch.nonzero(mask).flatten()
    if len(valid) < 2:
        return 0.0
    first = int(valid[0])
    offsets = p[valid] - p[first]
    far = torch.nonzero(offsets.norm(dim=-1) >= distance).flatten()
    if len(far):
        d = offsets[int(far[0])]
    else:
        inside = valid[valid <= first + samples]
        d = p[int(inside[-1])] - p[first]
    return float(torch.atan2(d[1], d[0])) if float(d.norm()) > 1e-6 else 0.0


def network_from(net: Optional[nn.Module], net_config: Optional[dict], net_cls: Any, owner: str) -> nn.Module:
    """``net`` as given (a new run: Hydra builds it from ``model``), else ``net_cls(**net_config)``
    (a checkpoint: the module saved its network's ``config`` as ``net_config``)."""
    if net is not None:
        return net
    if net_config is None:
        raise ValueError(f"{owner}: give either net or net_config")
    return net_cls(**net_config)


class PositionTaskModule(L.LightningModule):
    """Base of the position modules: subclasses build their network, write :meth:`training_loss`,
    ``training_step`` and :meth:`trajectory_positions`; ``optimizer`` / ``scheduler`` are partial factories (config)."""

    def __init__(self, optimizer: Optional[Callable[..., torch.optim.Optimizer]] = None,
                 scheduler: Optional[Callable[..., Any]] = None) -> None:
        super().__init__()
        self.optimizer_factory, self.scheduler_factory = optimizer, scheduler
        self.train_loss = MeanMetric()
        self.val_ate, self.val_trte = ATE(), TRTE()
        self.test_ate, self.test_trte, self.test_drte = ATE(), TRTE(), DRTE()

    def trajectory_positions(self, x: torch.Tensor, dt: torch.Tensor, start_xy: torch.Tensor,
                             heading0: float = 0.0) -> torch.Tensor:
        """World x-y ``(N, 2)`` m of one trajectory, ``start_xy`` at its first sample.

        ``x (N, 6)`` world-frame ``[a_lin m/s², ω rad/s]``
        (:func:`~idol_lightning.data.features.world_frame_inputs`), ``dt (N,)`` s with
        ``dt[k] = t_k − t_{k−1}``; ``heading0`` rad the initial walking direction
        (:func:`initial_heading`), for models that integrate heading changes."""
        raise NotImplementedError

    def training_loss(self, batch: dict) -> torch.Tensor:
        """The loss of one training batch, plain torch without logging (``training_step`` logs it;
        ``make bench`` times it in a bare-torch loop against Lightning's)."""
        raise NotImplementedError

    def log_train_loss(self, loss: torch.Tensor, batch_size: int) -> None:
        self.train_loss(loss)
        self.log("train/loss", self.train_loss, on_step=True, on_epoch=True, prog_bar=True, batch_size=batch_size)

    def _trajectory(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Positions of the batch's one trajectory, its ground truth and mask (batch dim kept)."""
        x, p, mask, dt = batch["x"][0], batch["p"][0], batch["mask"][0], batch["dt"][0]
        first = int(torch.argmax(mask.int())) if mask.any() else 0
        pos = self.trajectory_positions(x, dt, p[first], heading0=initial_heading(p, mask))
        pos = pos - pos[first] + p[first]  # the known initial pose is at the first valid step
        return pos[None], p[None], mask[None]

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        pos, p, mask = self._trajectory(batch)
        self.val_ate.update(pos, p, mask)
        self.val_trte.update(pos, p, mask, t=batch["t"])
        self.log("val/ate", self.val_ate, on_epoch=True, prog_bar=True, batch_size=1)
        self.log("val/t_rte", self.val_trte, on_epoch=True, batch_size=1)

    def test_step(self, batch: dict, batch_idx: int) -> dict:
        pos, p, mask = self._trajectory(batch)
        self.test_ate.update(pos, p, mask)
        self.test_trte.update(pos, p, mask, t=batch["t"])
        self.test_drte.update(pos, p, mask)
        self.log("test/ate", self.test_ate, on_epoch=True, batch_size=1)
        self.log("test/t_rte", self.test_trte, on_epoch=True, batch_size=1)
        self.log("test/d_rte", self.test_drte, on_epoch=True, batch_size=1)
        return {"name": batch["name"][0], "t": batch["t"][0], "pos": pos[0].detach()}

    def configure_optimizers(self):
        return build_optimizers(self.optimizer_factory, self.scheduler_factory, self.parameters(), "val/ate")

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint[CLASS_KEY] = f"{type(self).__module__}.{type(self).__qualname__}"


def load_position_module(path: str, map_location: str = "cpu") -> PositionTaskModule:
    """The position module of a checkpoint, in eval mode, of the class it recorded (``CLASS_KEY``).

    Checkpoints written before the class was recorded are IDOL's: a
    :class:`~idol_lightning.modules.joint_module.JointModule` when they hold OrientNet too
    (``orientnet_config`` in the hyperparameters), else a
    :class:`~idol_lightning.modules.position_module.PositionModule`.
    """
    checkpoint = torch.load(path, map_location=map_location, weights_only=True)
    name = checkpoint.get(CLASS_KEY)
    if name is None:
        name = LEGACY_JOINT if "orientnet_config" in checkpoint.get("hyper_parameters", {}) else LEGACY_POSITION
    module_cls = hydra.utils.get_class(name)
    if not (isinstance(module_cls, type) and issubclass(module_cls, PositionTaskModule)):
        raise ValueError(f"{path}: {name} is not a position module")
    return module_cls.load_from_checkpoint(path, map_location=map_location).eval()
