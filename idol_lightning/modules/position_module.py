"""LightningModule for IDOL's position net: window MSE in training, chained windows over whole trajectories.

Training batches are windows ``{"x": (B, T, 6), "p": (B, T, 2), "mask": (B, T), "dt": (B, T)}`` from
:class:`~idol_lightning.data.position_datamodule.PositionDataModule` (``x`` world-frame
``[a_lin m/s², ω rad/s]``, ``p`` ground-truth x-y in m). The loss is the paper's
``MSE(x_t − x_1, x̂_t − x̂_1)`` over the window's valid steps (m², averaged over steps and the two
coordinates). The window length comes from the data (the curriculum callback grows it, 100 → 2000).
With ``local_weight`` λ > 0 the loss adds λ times the MSE of the displacements over ``local_horizon``
steps, ``(x_{t+h} − x_t)`` against ``(x̂_{t+h} − x̂_t)`` (:func:`masked_local_mse`): on a long window
the paper's loss is dominated by the slowly growing drift and nearly blind to an oscillation of the
velocity (a velocity error at frequency ``f`` moves the position by ``1/(2πf)`` of it, while a constant
one grows over the whole window), so the net's velocity keeps a sideways oscillation at the stride
frequency that the ground-truth path does not have (docs/position.md, "Why IDOL's paths wiggle").

Validation and test run whole trajectories (batch of one) the way the model is deployed: windows of
``test_window`` samples, chained so that each starts where the previous one ended, the LSTM state not
carried across windows, the first window starting at the ground truth's initial position (the
initial pose every method is given). They report ATE, T-RTE and D-RTE (m, L2 norm inside the mean);
test steps return the positions for the prediction writer.
"""
from __future__ import annotations

from typing import Any, Callable, Optional

import torch

from idol_lightning.config_schema import ConfigError
from idol_lightning.models.position_net import PositionNet, chain_windows, window_starts
from idol_lightning.modules.position_base import PositionTaskModule, network_from


def masked_window_mse(rel_hat: torch.Tensor, p: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``mean ‖(x_t − x_1) − (x̂_t − x̂_1)‖² / 2`` over valid steps of windows whose first step is valid (m²).

    ``rel_hat (B, T, 2)`` predicted positions relative to the window start, ``p (B, T, 2)`` ground
    truth x-y (m), ``mask (B, T)``.
    """
    rel = p - p[:, :1]
    valid = mask & mask[:, :1]
    sq = ((rel_hat - rel) ** 2).mean(-1)
    count = valid.sum().clamp_min(1)
    return torch.where(valid, sq, torch.zeros_like(sq)).sum() / count


def masked_local_mse(rel_hat: torch.Tensor, p: torch.Tensor, mask: torch.Tensor, horizon: int) -> torch.Tensor:
    """``mean ‖(x_{t+h} − x_t) − (x̂_{t+h} − x̂_t)‖² / 2`` over the ``t`` with both steps valid (m²).

    ``rel_hat (B, T, 2)`` predicted positions relative to the window start (any offset cancels),
    ``p (B, T, 2)`` ground truth x-y (m), ``mask (B, T)``, ``horizon`` h ≥ 1 steps; 0 when the window
    is not longer than ``h``.
    """
    if horizon < 1:
        raise ValueError(f"masked_local_mse: horizon must be >= 1 step, got {horizon}")
    if p.shape[1] <= horizon:
        return rel_hat.sum() * 0.0
    d_hat = rel_hat[:, horizon:] - rel_hat[:, :-horizon]
    d = p[:, horizon:] - p[:, :-horizon]
    valid = mask[:, horizon:] & mask[:, :-horizon]
    sq = ((d_hat - d) ** 2).mean(-1)
    return torch.where(valid, sq, torch.zeros_like(sq)).sum() / valid.sum().clamp_min(1)


def trajectory_positions(net: PositionNet, x: torch.Tensor, dt: torch.Tensor, start_xy: torch.Tensor,
                         window: int) -> torch.Tensor:
    """Chained whole-trajectory positions ``(N, 2)`` (m) from one trajectory's ``x (N, 6)``, ``dt (N,)``.

    All windows of the trajectory run as one batch (the last, shorter one zero-padded at its end:
    the BiLSTM's backward pass sees the padding, so it is run on its own instead when shorter).
    """
    n = x.shape[0]
    starts = window_starts(n, window)
    full = [s for s in starts if s + window <= n]
    relative: list[torch.Tensor] = []
    if full:
        xs = torch.stack([x[s:s + window] for s in full])
        dts = torch.stack([dt[s:s + window] for s in full])
        relative += list(net.relative_positions(xs, dts))
    for s in starts[len(full):]:
        relative.append(net.relative_positions(x[None, s:], dt[None, s:])[0])
    return chain_windows(relative, starts, n, start_xy)


class PositionModule(PositionTaskModule):
    """Trains IDOL's position net (paper: Adam, lr 1e-3, batch 64, curriculum 100 → 2000 samples).

    ``local_weight`` (λ, 0: the paper's loss alone) and ``local_horizon`` (h steps): the local
    displacement term of the loss (module docstring)."""

    def __init__(self, net: Optional[PositionNet] = None,
                 optimizer: Optional[Callable[..., torch.optim.Optimizer]] = None,
                 scheduler: Optional[Callable[..., Any]] = None, test_window: int = 2000,
                 net_config: Optional[dict] = None, local_weight: float = 0.0, local_horizon: int = 50) -> None:
        super().__init__(optimizer, scheduler)
        net = network_from(net, net_config, PositionNet, "PositionModule")
        if test_window < 2:
            raise ConfigError(f"PositionModule: test_window must be >= 2 samples, got {test_window}")
        if local_weight < 0 or local_horizon < 1:
            raise ConfigError(f"PositionModule: local_weight must be >= 0 and local_horizon >= 1 step, "
                              f"got {local_weight} and {local_horizon}")
        self.save_hyperparameters(logger=False, ignore=["net", "net_config", "optimizer", "scheduler"])
        self.hparams["net_config"] = net.config
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def training_loss(self, batch: dict) -> torch.Tensor:
        """The batch's window MSE (m², :func:`masked_window_mse`) + λ × the local displacement MSE
        (:func:`masked_local_mse`) when ``local_weight`` λ > 0."""
        rel_hat = self.net.relative_positions(batch["x"], batch["dt"])
        loss = masked_window_mse(rel_hat, batch["p"], batch["mask"])
        weight = self.hparams.local_weight
        if weight > 0:
            loss = loss + weight * masked_local_mse(rel_hat, batch["p"], batch["mask"], self.hparams.local_horizon)
        return loss

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        loss = self.training_loss(batch)
        self.log_train_loss(loss, batch["x"].shape[0])
        return loss

    def trajectory_positions(self, x: torch.Tensor, dt: torch.Tensor, start_xy: torch.Tensor,
                             heading0: float = 0.0) -> torch.Tensor:
        """Chained windows of ``test_window`` samples (:func:`trajectory_positions`)."""
        return trajectory_positions(self.net, x, dt, start_xy, self.hparams.test_window)
