"""LightningModule for IDOL's joint fine-tuning: OrientNet + EKF + position net, end to end on the 5-D pose.

Paper §"Position Module Training": "using these initialized weights, the position network is
attached and then trained". The module starts from two trained runs, OrientNet's
(``orientation_checkpoint``) and the position net's (``position_checkpoint``), and trains on windows
from :class:`~idol_lightning.data.joint_datamodule.JointDataModule`:

1. OrientNet on ``x = [a/g, ω, B̃]`` gives ``q̂_k`` and ``Σ_k``; a differentiable quaternion EKF
   fuses them with the raw gyro into ``(q_ekf, P)`` (device → world; ``P`` rad², float64): ``ekf:
   paper`` the paper's (:class:`~idol_lightning.filters.orientation_ekf.OrientationEKF`), ``ekf:
   bias_gated`` the filter the position tables give IDOL (``orientnet_ekf_bias``: the gyro bias as
   three more states and the χ² gate on OrientNet's outliers), made differentiable with the gate's
   inflation smoothed (:class:`~idol_lightning.filters.gyro_bias_ekf.DifferentiableGyroBiasEKF`,
   ``gate_softness``); ``P`` is multiplied by ``cov_scale`` (Table 1's ``calibrate_sigma`` factor);
2. the world-frame features ``[R(q_ekf)·a − g·e_z, R(q_ekf)·ω]`` are computed from ``q_ekf`` on
   tensors (:func:`~idol_lightning.data.features.world_frame_features`), so the position loss reaches
   OrientNet through the rotation;
3. the loss is ``orientation_weight × manifold NLL of (q_ekf, P) against q_gt`` (nats per step) +
   ``position_weight × window MSE`` of the position net's relative positions (m²,
   :func:`~idol_lightning.modules.position_module.masked_window_mse`).

``freeze_orientnet`` keeps OrientNet fixed (no gradient, eval mode): only the position net learns,
on the learned orientation instead of the one it was trained on. Two optimizer parameter groups:
the position net at ``position_lr`` (paper 1e-3), OrientNet at ``orientnet_lr``.

Validation and test are those of :class:`~idol_lightning.modules.position_module.PositionModule`
(whole trajectories, chained windows of ``test_window`` samples from the true initial position;
``val/ate``), fed with OrientNet + EKF carried over the whole trajectory; they also report
``val/orient_rmse`` / ``test/orient_rmse`` (rad) of the EKF state, and test steps return the full
pose ``pos``, ``q`` and ``cov`` (= ``P``) for the prediction writer.

The checkpoint holds both networks' arguments (``orientnet_config``, ``net_config``) and weights,
not the paths it started from: ``JointModule.load_from_checkpoint(path)`` reads no other file.
``ekf_record`` (a ``tuning.json`` written by ``make table1``) sets the EKF's ``q_scale``, ``r_scale``
and ``cov_scale`` (and its filter, where the record names one) to what Table 1 chose on validation
trajectories for the method ``ekf_record_method``; the checkpoint keeps the values, not the path.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Optional

import torch

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.features import world_frame_features
from idol_lightning.filters.gyro_bias_ekf import DifferentiableGyroBiasEKF
from idol_lightning.filters.orientation_ekf import OrientationEKF
from idol_lightning.losses import manifold_nll
from idol_lightning.metrics import OrientationRMSE
from idol_lightning.models.covariance import covariance_from_cholesky
from idol_lightning.models.orientnet import OrientNet
from idol_lightning.models.position_net import PositionNet
from idol_lightning.modules.optimization import build_optimizers
from idol_lightning.modules.orientation_module import OrientationModule
from idol_lightning.modules.position_module import PositionModule, masked_window_mse


def _trained_net(module_cls: type, path: Optional[str], key: str, what: str) -> torch.nn.Module:
    """The network (``.net``) of a ``module_cls`` checkpoint at ``path`` (config key ``key``)."""
    if not path:
        raise ConfigError(f"JointModule: {key} is required: the checkpoint of a trained {what} run "
                         f"(<run>/checkpoints/epoch_*.ckpt)")
    try:
        return module_cls.load_from_checkpoint(str(path), map_location="cpu").net
    except (OSError, KeyError, RuntimeError, TypeError, ValueError) as err:
        raise ConfigError(f"{key}={path}: not a {module_cls.__name__} checkpoint ({err})") from err


EKFS = ("paper", "bias_gated")
_RECORDED = ("q_scale", "r_scale", "cov_scale")


def read_ekf_record(path: str, method: str) -> dict[str, Any]:
    """The EKF settings Table 1 chose for ``method`` in the ``tuning.json`` at ``path``: ``q_scale``,
    ``r_scale``, ``cov_scale`` and, where the method chose among filters (``orientnet_ekf_chosen``),
    ``ekf`` with the chosen variant's ``bias_walk``, ``bias_sigma`` and ``gate``."""
    try:
        record = json.loads(Path(path).read_text())
    except (OSError, ValueError) as err:
        raise ConfigError(f"task.ekf_record={path}: cannot read it as JSON ({err})") from err
    if not isinstance(record, dict) or not isinstance(record.get(method), dict):
        names = sorted(record) if isinstance(record, dict) else []
        raise ConfigError(f"task.ekf_record={path}: no record of method {method!r} (task.ekf_record_method); "
                          f"it has {names}")
    chosen = record[method]
    missing = [k for k in ("q_scale", "r_scale") if not isinstance(chosen.get(k), (int, float))]
    if missing:
        raise ConfigError(f"task.ekf_record={path}: {method} has no number for {missing}")
    settings = {k: float(chosen[k]) for k in _RECORDED if isinstance(chosen.get(k), (int, float))}
    if "gyro_bias" in chosen:
        gyro_bias = chosen["gyro_bias"]
        if gyro_bias and gyro_bias.get("accel_sigma") is not None:
            raise ConfigError(f"task.ekf_record={path}: {method} chose an EKF with the accelerometer tilt update, "
                              f"which the differentiable EKF of joint training does not have")
        settings["ekf"] = "paper" if gyro_bias is None else "bias_gated"
        settings.update({k: gyro_bias[k] for k in ("bias_walk", "bias_sigma", "gate") if gyro_bias and k in gyro_bias})
    return settings


class JointModule(PositionModule):
    """OrientNet + EKF + IDOL's position net trained together (a :class:`PositionModule` whose
    world-frame inputs come from its own OrientNet + EKF); ``self.net`` is the position net,
    ``self.orientnet`` OrientNet.

    ``orientation_checkpoint`` / ``position_checkpoint``: the runs to start from (required for a new
    run; a joint checkpoint restores ``orientnet_config`` / ``net_config`` instead). ``ekf``: ``paper``
    or ``bias_gated`` (module doc). ``q_scale`` (rad² per step), ``r_scale``, ``init_sigma`` (rad):
    both filters'; ``bias_walk`` ((rad/s)² per step), ``bias_sigma`` (rad/s), ``gate`` (χ²₃ value or
    None), ``gate_softness``: ``bias_gated``'s (``filters/gyro_bias_ekf.py``); ``cov_scale``: factor on
    ``P``; the same filter in training (prior at each window's first OrientNet output) and at
    validation and test. ``ekf_record`` / ``ekf_record_method``: take them from Table 1's record.
    """

    def __init__(self, orientation_checkpoint: Optional[str] = None, position_checkpoint: Optional[str] = None,
                 freeze_orientnet: bool = False, orientation_weight: float = 1.0, position_weight: float = 1.0,
                 orientnet_lr: float = 5e-4, position_lr: float = 1e-3,
                 optimizer: Optional[Callable[..., torch.optim.Optimizer]] = None,
                 scheduler: Optional[Callable[..., Any]] = None, q_scale: float = 0.005, r_scale: float = 1.0,
                 init_sigma: float = 1.0, test_window: int = 2000, orientnet_config: Optional[dict] = None,
                 net_config: Optional[dict] = None, ekf: str = "paper", bias_walk: float = 1e-10,
                 bias_sigma: float = 0.02, gate: Optional[float] = 16.27, gate_softness: float = 0.1,
                 cov_scale: float = 1.0, ekf_record: Optional[str] = None,
                 ekf_record_method: str = "orientnet_ekf_bias") -> None:
        if not (orientation_weight >= 0 and position_weight >= 0):
            raise ConfigError(f"JointModule: orientation_weight ({orientation_weight}) and position_weight "
                             f"({position_weight}) must be >= 0")
        if not (orientnet_lr >= 0 and position_lr >= 0):
            raise ConfigError(f"JointModule: orientnet_lr ({orientnet_lr}) and position_lr ({position_lr}) must be >= 0")
        if orientation_checkpoint or orientnet_config is None:
            orientnet = _trained_net(OrientationModule, orientation_checkpoint, "task.orientation_checkpoint",
                                     "OrientNet (task=orientation)")
        else:
            orientnet = OrientNet(**orientnet_config)
        if position_checkpoint or net_config is None:
            net = _trained_net(PositionModule, position_checkpoint, "task.position_checkpoint",
                               "position net (+experiment=idol_position)")
        else:
            net = PositionNet(**net_config)
        super().__init__(net=net, optimizer=optimizer, scheduler=scheduler, test_window=test_window)
        for key in ("orientation_checkpoint", "position_checkpoint", "ekf_record", "ekf_record_method"):
            self.hparams.pop(key, None)
        self.hparams["orientnet_config"] = orientnet.config
        if ekf_record:
            self.hparams.update(read_ekf_record(ekf_record, ekf_record_method))
        self.orientnet = orientnet.requires_grad_(not freeze_orientnet)
        self.ekf = self._filter()
        self.val_orient_rmse, self.test_orient_rmse = OrientationRMSE(), OrientationRMSE()

    def _filter(self) -> torch.nn.Module:
        """The EKF of ``hparams`` (``ekf``), its settings checked."""
        hp = self.hparams
        if hp.ekf not in EKFS:
            raise ConfigError(f"task.ekf={hp.ekf!r}: choose one of {list(EKFS)}")
        if not (hp.cov_scale > 0):
            raise ConfigError(f"task.cov_scale must be > 0, got {hp.cov_scale}")
        try:
            if hp.ekf == "paper":
                return OrientationEKF(q_scale=hp.q_scale, r_scale=hp.r_scale, init_sigma=hp.init_sigma)
            return DifferentiableGyroBiasEKF(q_scale=hp.q_scale, bias_walk=hp.bias_walk, bias_sigma=hp.bias_sigma,
                                             r_scale=hp.r_scale, init_sigma=hp.init_sigma, gate=hp.gate,
                                             gate_softness=hp.gate_softness)
        except ValueError as err:
            raise ConfigError(f"task (ekf={hp.ekf}): {err}") from err

    def train(self, mode: bool = True) -> "JointModule":
        """As ``nn.Module.train``; a frozen OrientNet stays in eval mode (no dropout)."""
        super().train(mode)
        if self.hparams.freeze_orientnet:
            self.orientnet.eval()
        return self

    def orientation(self, x: torch.Tensor, gyr: torch.Tensor, dt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """OrientNet on ``x (B, T, 9)`` fused by the EKF with ``gyr (B, T, 3)`` rad/s over ``dt (B, T)`` s:
        ``q_ekf (B, T, 4)`` device → world and ``P (B, T, 3, 3)`` rad², float64."""
        q, chol, _ = self.orientnet(x)
        q_ekf, P = self.ekf(gyr.double(), dt.double(), q.double(), covariance_from_cholesky(chol).double())
        return q_ekf, self.hparams.cov_scale * P

    def _world(self, batch: dict, q_ekf: torch.Tensor) -> dict:
        """``batch`` with ``x`` replaced by the position net's world-frame input ``(B, T, 6)`` under ``q_ekf``."""
        return {**batch, "x": world_frame_features(q_ekf, batch["acc"], batch["gyr"]).to(batch["acc"].dtype)}

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        q_ekf, P = self.orientation(batch["x"], batch["gyr"], batch["dt"])
        mask, hp, size = batch["mask"], self.hparams, batch["x"].shape[0]
        eye = 1e-9 * torch.eye(3, dtype=P.dtype, device=P.device)
        orientation_loss = manifold_nll(batch["q"].to(q_ekf), q_ekf, torch.linalg.cholesky(P + eye), mask)
        world = self._world(batch, q_ekf)
        position_loss = masked_window_mse(self.net.relative_positions(world["x"], batch["dt"]), batch["p"], mask)
        loss = hp.orientation_weight * orientation_loss + hp.position_weight * position_loss
        self.log("train/orientation_loss", orientation_loss, on_step=False, on_epoch=True, batch_size=size)
        self.log("train/position_loss", position_loss, on_step=False, on_epoch=True, batch_size=size)
        self.log_train_loss(loss, size)
        return loss

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        q_ekf, _ = self.orientation(batch["x"], batch["gyr"], batch["dt"])
        super().validation_step(self._world(batch, q_ekf), batch_idx)
        self.val_orient_rmse.update(q_ekf, batch["q"].to(q_ekf), batch["mask"])
        self.log("val/orient_rmse", self.val_orient_rmse, on_epoch=True, batch_size=1)

    def test_step(self, batch: dict, batch_idx: int) -> dict:
        q_ekf, P = self.orientation(batch["x"], batch["gyr"], batch["dt"])
        out = super().test_step(self._world(batch, q_ekf), batch_idx)
        self.test_orient_rmse.update(q_ekf, batch["q"].to(q_ekf), batch["mask"])
        self.log("test/orient_rmse", self.test_orient_rmse, on_epoch=True, batch_size=1)
        return {**out, "q": q_ekf[0].detach(), "cov": P[0].detach()}

    def configure_optimizers(self):
        groups = [{"params": list(self.net.parameters()), "lr": self.hparams.position_lr}]
        if not self.hparams.freeze_orientnet:
            groups.append({"params": list(self.orientnet.parameters()), "lr": self.hparams.orientnet_lr})
        return build_optimizers(self.optimizer_factory, self.scheduler_factory, groups, "val/ate")
