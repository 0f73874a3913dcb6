"""LightningModule for TLIO's network: window displacements in training, network-only trajectories at
validation and test.

Training batches are windows ``{"x": (B, T, 6), "p": (B, T, 2), "mask": (B, T), "dt": (B, T)}`` of
:class:`~idol_lightning.data.position_datamodule.PositionDataModule` with ``T`` the network's window
(``data.window`` = ``model.window``, 1 s), plus ``"z": (B, T)`` m with ``data.height: true``. The
target is the window's displacement, end minus start: ``p[T−1] − p[0]`` (x, y and, with ``height``,
z; m, world frame). Each window is first rotated about the vertical by its own random angle
(``yaw_augmentation``, :func:`~idol_lightning.data.augmentation.random_yaw`: the world frame's heading
is arbitrary). Windows with any invalid sample are left out of the loss.

Two training phases (TLIO's): for the first ``mse_epochs`` epochs the loss is the mean squared error
of the displacement (m², averaged over windows and axes); from then on the Gaussian negative
log-likelihood with the predicted diagonal covariance ``Σ = diag(σ²)``, ``σ = exp(û)``::

    NLL = mean over windows and axes of  û + (d̂ − d)² / (2 σ²)      (the constant ½ log 2π left out)

The MSE phase lets the displacement head converge before the variance can explain its errors away
(TLIO trains with the MSE first and switches once it has converged; its paper's schedule is about
10 epochs of MSE, then the likelihood). ``train/likelihood_phase`` logs 0 or 1 per epoch.

Validation and test (:meth:`TlioModule.trajectory_positions`) are **network only**, no filter:
windows every ``step`` samples, each window's x-y displacement divided by its duration is its mean
velocity at its centre time, linearly interpolated to every sample interval and integrated with the
interval's ``dt``. The stochastic-cloning EKF that fuses the same displacements with the IMU is
:class:`~idol_lightning.methods.position.tlio.TlioMethod`.
"""
from __future__ import annotations

from typing import Any, Callable, Optional

import torch

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.augmentation import random_yaw
from idol_lightning.models.tlio_net import TlioNet
from idol_lightning.modules.position_base import PositionTaskModule, network_from

EVAL_BATCH = 512  # windows per forward pass at validation and test (bounds memory on long trajectories)


def window_starts(n: int, window: int, step: int) -> torch.Tensor:
    """First samples of the windows over ``n`` samples: ``0, step, 2·step, …`` and, when those miss
    the end, one more window ending at the last sample (``n − window``). Empty when ``n < window``."""
    if n < window:
        return torch.zeros(0, dtype=torch.long)
    starts = torch.arange(0, n - window + 1, step)
    if int(starts[-1]) != n - window:
        starts = torch.cat([starts, torch.tensor([n - window])])
    return starts


def masked_losses(d_hat: torch.Tensor, log_sigma: torch.Tensor, target: torch.Tensor,
                  valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(MSE m², NLL)`` over the ``valid (B,)`` windows of ``d̂``, ``log σ`` and ``target (B, k)``
    (module doc); zero (with a graph) when no window is valid."""
    err2 = (d_hat - target) ** 2
    nll = log_sigma + 0.5 * err2 * torch.exp(-2.0 * log_sigma)
    weight = valid.to(d_hat.dtype)[:, None]
    count = valid.sum().clamp_min(1) * target.shape[-1]
    return (err2 * weight).sum() / count, (nll * weight).sum() / count


def _interp(x: torch.Tensor, xp: torch.Tensor, fp: torch.Tensor) -> torch.Tensor:
    """Piecewise-linear ``fp (M, c)`` given at increasing ``xp (M,)``, at ``x (N,)``; constant beyond
    the ends."""
    if len(xp) == 1:
        return fp.expand(len(x), -1)
    right = torch.searchsorted(xp, x).clamp(1, len(xp) - 1)
    left = right - 1
    w = ((x - xp[left]) / (xp[right] - xp[left])).clamp(0.0, 1.0)[:, None]
    return fp[left] * (1 - w) + fp[right] * w


class TlioModule(PositionTaskModule):
    """Trains TLIO's network (paper: Adam, lr 1e-4, batch 1024; MSE, then the Gaussian likelihood).

    Args:
        net: a :class:`~idol_lightning.models.tlio_net.TlioNet` (or ``net_config`` to build one: how
            :func:`~idol_lightning.modules.position_base.load_position_module` rebuilds it).
        mse_epochs: epochs trained with the MSE before the likelihood loss takes over (≥ 0).
        height: train the z displacement too (needs ``data.height: true``); False trains x-y only and
            the filter then uses x-y measurements only.
        yaw_augmentation: rotate each training window about the vertical by a random angle.
        step: samples between window starts at validation and test (network-only integration).
    """

    def __init__(self, net: Optional[TlioNet] = None,
                 optimizer: Optional[Callable[..., torch.optim.Optimizer]] = None,
                 scheduler: Optional[Callable[..., Any]] = None, mse_epochs: int = 5, height: bool = True,
                 yaw_augmentation: bool = True, step: int = 10, net_config: Optional[dict] = None) -> None:
        super().__init__(optimizer, scheduler)
        net = network_from(net, net_config, TlioNet, "TlioModule")
        if mse_epochs < 0:
            raise ConfigError(f"TlioModule: mse_epochs must be >= 0, got {mse_epochs}")
        if step < 1:
            raise ConfigError(f"TlioModule: step must be >= 1 sample, got {step}")
        self.save_hyperparameters(logger=False, ignore=["net", "net_config", "optimizer", "scheduler"])
        self.hparams["net_config"] = net.config
        self.net = net

    @property
    def axes(self) -> int:
        """World axes of the trained displacement: 3 (x, y, z) with ``height``, else 2."""
        return 3 if self.hparams.height else 2

    def uses_likelihood(self, epoch: int) -> bool:
        """Whether ``epoch`` (0-based) trains with the Gaussian NLL (else the MSE)."""
        return epoch >= self.hparams.mse_epochs

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.net(x)

    def training_losses(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        """The batch's displacement MSE (m²) and Gaussian NLL, after the yaw augmentation when
        ``yaw_augmentation``; windows with an invalid sample are left out."""
        x, pos, mask = batch["x"], batch["p"], batch["mask"]
        if x.shape[1] != self.net.window:
            raise ConfigError(f"TlioModule: training windows of {x.shape[1]} samples, the network takes "
                              f"{self.net.window}: set data.window={self.net.window} (model.window)")
        if self.hparams.height:
            if "z" not in batch:
                raise ConfigError("TlioModule: task.height=true trains the z displacement and needs the "
                                  "ground-truth height: set data.height=true")
            pos = torch.cat([pos, batch["z"][..., None]], dim=-1)
        if self.hparams.yaw_augmentation:
            x, pos = random_yaw(x, pos)
        target = pos[:, -1] - pos[:, 0]
        d_hat, log_sigma = self.net(x)
        return masked_losses(d_hat[:, :self.axes], log_sigma[:, :self.axes], target, mask.all(dim=1))

    def training_loss(self, batch: dict) -> torch.Tensor:
        """The loss of the current epoch's phase: the MSE, then the NLL (:meth:`uses_likelihood`)."""
        mse, nll = self.training_losses(batch)
        return nll if self.uses_likelihood(self.current_epoch) else mse

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        mse, nll = self.training_losses(batch)
        likelihood = self.uses_likelihood(self.current_epoch)
        loss = nll if likelihood else mse
        batch_size = batch["x"].shape[0]
        self.log_train_loss(loss, batch_size)
        self.log("train/mse", mse, on_step=False, on_epoch=True, batch_size=batch_size)
        self.log("train/nll", nll, on_step=False, on_epoch=True, batch_size=batch_size)
        self.log("train/likelihood_phase", float(likelihood), on_step=False, on_epoch=True, batch_size=batch_size)
        return loss

    @torch.no_grad()
    def displacements(self, x: torch.Tensor, starts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The network on the windows ``x[s : s + window]`` of one trajectory's ``x (N, 6)``:
        ``(d̂ (M, 3) m, log σ (M, 3))``, world frame, in batches of :data:`EVAL_BATCH`."""
        window = self.net.window
        offsets = torch.arange(window, device=x.device)
        out_d, out_s = [], []
        for chunk in torch.split(starts.to(x.device), EVAL_BATCH):
            d, s = self.net(x[chunk[:, None] + offsets])
            out_d.append(d)
            out_s.append(s)
        if not out_d:
            return x.new_zeros(0, 3), x.new_zeros(0, 3)
        return torch.cat(out_d), torch.cat(out_s)

    def trajectory_positions(self, x: torch.Tensor, dt: torch.Tensor, start_xy: torch.Tensor,
                             heading0: float = 0.0) -> torch.Tensor:
        """Network only (module doc): windows every ``step`` samples, their mean x-y velocities
        interpolated to every sample and integrated from ``start_xy``. ``heading0`` is not used (the
        displacements are world-frame vectors)."""
        n, window = x.shape[0], self.net.window
        if n < window:
            raise ValueError(f"TlioModule: a trajectory of {n} samples is shorter than the network's "
                             f"window of {window} samples")
        starts = window_starts(n, window, self.hparams.step)
        d_hat, _ = self.displacements(x, starts)
        t = torch.cumsum(torch.cat([dt.new_zeros(1), dt[1:]]).double(), dim=0)
        ends = starts.to(t.device) + window - 1
        t0, t1 = t[starts.to(t.device)], t[ends]
        rate = d_hat[:, :2].double() / (t1 - t0).clamp_min(1e-9)[:, None]  # m/s
        middle = 0.5 * (t[1:] + t[:-1])
        velocity = _interp(middle, 0.5 * (t0 + t1), rate)
        steps = velocity * (t[1:] - t[:-1])[:, None]
        pos = torch.cat([steps.new_zeros(1, 2), torch.cumsum(steps, dim=0)]) + start_xy.to(steps)
        return pos.to(x.dtype)
