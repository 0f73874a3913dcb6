"""Gyro denoiser of Brossard, Bonnabel & Barrau (RA-L 2020), "Denoising IMU Gyroscopes with Deep
Learning for Open-Loop Attitude Estimation".

A causal dilated 1-D CNN reads the normalised 6-axis IMU ``[a (g), ω (rad/s)]`` (device frame) and
outputs a gyro correction; the corrected rate is

    ω̂_k = C_ω · ω_k + δω_k,        C_ω = I₃ + A (A learned, initialised at 0)

which is integrated open loop for orientation. Layers (paper): kernel sizes (7, 7, 7, 7, 1),
dilations (1, 4, 16, 64, 1), channels 6 → 16 → 32 → 64 → 128 → 3, each hidden layer
conv → batch norm → GELU → dropout (0.1). The receptive field is ``1 + Σ (kᵢ − 1)·dᵢ = 511``
samples (5.1 s at 100 Hz). Causality comes from one left padding of the input by the receptive
field minus one, replicating the first sample (the device is taken to have been in that state
before), so ``δω_k`` depends on samples ``≤ k`` only (batch norm in eval mode).

Choices of ours: the last layer starts at zero and its output is scaled by ``correction_scale``
(rad/s), so training starts from plain gyro integration and the net's outputs are O(1); ``C_ω`` is
parameterised as ``I + A`` so weight decay pulls it towards the identity, not towards zero. Input
normalisation (paper: the training set's mean and standard deviation per channel) lives in
buffers that :meth:`GyroDenoiser.fit_normalisation` sets; the defaults (0, 1) leave inputs as they are.
"""
from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

INPUT_SIZE = 6  # [a (g), ω (rad/s)]
GYRO = slice(3, 6)


class GyroDenoiser(nn.Module):
    """Dilated causal CNN ``(B, T, 6) → ω̂ (B, T, 3)`` rad/s, device frame."""

    def __init__(self, channels: Sequence[int] = (16, 32, 64, 128), kernel_sizes: Sequence[int] = (7, 7, 7, 7),
                 dilations: Sequence[int] = (1, 4, 16, 64), dropout: float = 0.1,
                 correction_scale: float = 0.02, bn_momentum: float = 0.1) -> None:
        super().__init__()
        if not len(channels) == len(kernel_sizes) == len(dilations) or not channels:
            raise ValueError(f"GyroDenoiser: channels {list(channels)}, kernel_sizes {list(kernel_sizes)} and "
                             f"dilations {list(dilations)} must be non-empty and of equal length")
        if correction_scale <= 0:
            raise ValueError(f"GyroDenoiser: correction_scale must be > 0 rad/s, got {correction_scale}")
        # The constructor arguments, so that a checkpoint can rebuild the network (GyroDenoisingModule).
        self.config = {"channels": [int(c) for c in channels], "kernel_sizes": [int(k) for k in kernel_sizes],
                       "dilations": [int(d) for d in dilations], "dropout": float(dropout),
                       "correction_scale": float(correction_scale), "bn_momentum": float(bn_momentum)}
        layers: list[nn.Module] = []
        c_in = INPUT_SIZE
        for c_out, k, d in zip(channels, kernel_sizes, dilations):
            layers += [nn.Conv1d(c_in, c_out, int(k), dilation=int(d)), nn.BatchNorm1d(c_out, momentum=bn_momentum),
                       nn.GELU(), nn.Dropout(dropout)]
            c_in = c_out
        self.body = nn.Sequential(*layers)
        self.head = nn.Conv1d(c_in, 3, 1)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)
        self.receptive_field = 1 + sum((int(k) - 1) * int(d) for k, d in zip(kernel_sizes, dilations))
        self.correction_scale = float(correction_scale)
        self.calibration_offset = nn.Parameter(torch.zeros(3, 3))  # A in C_ω = I + A
        self.register_buffer("input_mean", torch.zeros(INPUT_SIZE))
        self.register_buffer("input_std", torch.ones(INPUT_SIZE))
        self.register_buffer("normalisation_fitted", torch.tensor(False))

    @property
    def calibration(self) -> torch.Tensor:
        """The 3×3 calibration-like matrix ``C_ω = I + A`` applied to the raw gyro."""
        return torch.eye(3, dtype=self.calibration_offset.dtype, device=self.calibration_offset.device) \
            + self.calibration_offset

    @torch.no_grad()
    def fit_normalisation(self, imu: torch.Tensor) -> None:
        """Set the input normalisation from samples ``imu (M, 6)`` (the training set's valid steps)."""
        if imu.ndim != 2 or imu.shape[1] != INPUT_SIZE or len(imu) < 2:
            raise ValueError(f"GyroDenoiser.fit_normalisation: need (M >= 2, {INPUT_SIZE}) samples, "
                             f"got {tuple(imu.shape)}")
        imu = imu.to(self.input_mean)
        self.input_mean.copy_(imu.mean(0))
        self.input_std.copy_(imu.std(0).clamp_min(1e-6))
        self.normalisation_fitted.fill_(True)

    def correction(self, imu: torch.Tensor) -> torch.Tensor:
        """The net's additive correction ``δω (B, T, 3)`` rad/s from ``imu (B, T, 6)``; causal."""
        if imu.ndim != 3 or imu.shape[-1] != INPUT_SIZE:
            raise ValueError(f"GyroDenoiser: input must be (B, T, {INPUT_SIZE}) [a (g), ω (rad/s)], "
                             f"got {tuple(imu.shape)}")
        z = ((imu - self.input_mean) / self.input_std).transpose(1, 2)  # (B, 6, T)
        pad = z[..., :1].expand(-1, -1, self.receptive_field - 1)
        h = self.body(torch.cat([pad, z], dim=-1))
        return self.correction_scale * self.head(h).transpose(1, 2)

    def forward(self, imu: torch.Tensor) -> torch.Tensor:
        """Corrected body rate ``ω̂ = C_ω ω + δω`` ``(B, T, 3)`` rad/s from ``imu (B, T, 6)``."""
        return imu[..., GYRO] @ self.calibration.T + self.correction(imu)
