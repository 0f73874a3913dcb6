"""Brossard et al. (RA-L 2020) orientation baseline: the learned gyro denoiser, integrated open loop, as a method."""
from __future__ import annotations

import functools
from typing import Optional, Union

import numpy as np
import torch

from idol_lightning.filters.classical import check_imu_inputs
from idol_lightning.data.idol_layout import STANDARD_GRAVITY
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.geometry import integrate_gyro, normalize
from idol_lightning.methods.base import MethodOutput
from idol_lightning.models.gyro_denoiser import GyroDenoiser
from idol_lightning.methods.orientation.base import (
    BROSSARD, IDENTITY, OrientationMethod, from_true_start, need_ground_truth,
)
from idol_lightning.modules.gyro_denoising_module import GyroDenoisingModule


def brossard(module_or_net: Union[GyroDenoisingModule, GyroDenoiser], acc, gyr, rate_hz: float, q0) -> np.ndarray:
    """Orientations ``q (N, 4)`` (device → the frame of ``q0``) from the denoised gyro.

    ``acc (N, 3)`` specific force in m/s² and ``gyr (N, 3)`` rad/s (device frame, the canonical
    trajectory's units) at ``rate_hz``; ``q0 (4,)`` the true initial orientation. The whole
    trajectory goes through the network at once (eval mode, causal), then
    ``q[0] = q0, q[k] = q[k−1] ⊗ exp(ω̂_k/(2·rate_hz))`` (``gyr[0]`` only feeds the network, as in
    ``gyro_integration``). The network's training mode is restored afterwards.
    """
    acc, gyr, _ = check_imu_inputs("brossard", acc, gyr, None, rate_hz)
    q0 = np.asarray(q0, dtype=np.float64)
    if q0.shape != (4,) or not np.isfinite(q0).all() or np.linalg.norm(q0) < 1e-6:
        raise ValueError(f"brossard: 'q0' must be a finite non-zero quaternion (4,), got {q0}")
    net = module_or_net.net if isinstance(module_or_net, GyroDenoisingModule) else module_or_net
    if not isinstance(net, GyroDenoiser):
        raise TypeError(f"brossard: expected a GyroDenoisingModule or GyroDenoiser, got {type(module_or_net).__name__}")
    param = next(net.parameters())
    imu = torch.as_tensor(np.concatenate([acc / STANDARD_GRAVITY, gyr], axis=1), dtype=param.dtype, device=param.device)
    was_training = net.training
    net.eval()
    try:
        with torch.inference_mode():
            gyr_hat = net(imu[None])[0].double().cpu()
    finally:
        net.train(was_training)
    q = integrate_gyro(normalize(torch.from_numpy(q0)), gyr_hat[1:], 1.0 / float(rate_hz))
    return normalize(q).numpy()


class BrossardMethod(OrientationMethod):
    """Brossard et al. 2020: the learned gyro denoiser (``GyroDenoisingModule`` checkpoint), integrated
    open loop (:func:`brossard`) from the true initial
    orientation (at the ground truth's first finite step)."""

    name = "brossard"
    align = "none"
    needs_checkpoint = BROSSARD

    def __init__(self, checkpoint: str, name: Optional[str] = None) -> None:
        if not checkpoint:
            raise ValueError("BrossardMethod: a checkpoint path is required")
        self.checkpoint = str(checkpoint)
        super().__init__(name)

    @functools.cached_property
    def module(self) -> GyroDenoisingModule:
        """The trained denoiser, loaded on first use (CPU)."""
        return GyroDenoisingModule.load_from_checkpoint(self.checkpoint, map_location="cpu").eval()

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        return need_ground_truth(traj)

    def estimate(self, traj: Trajectory) -> MethodOutput:
        q_rel = brossard(self.module, traj.acc, traj.gyr, traj.rate, IDENTITY)
        return MethodOutput(q=from_true_start(traj, q_rel))
