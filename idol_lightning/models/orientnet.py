"""OrientNet (paper §"Estimating 3D Orientation"): IMU → absolute orientation and its covariance.

Input per step ``[a, ω, B]`` (9 values: specific force in g, angular rate in rad/s, calibrated
magnetometer on the unit sphere, all in the device frame), a 2-layer LSTM (100 hidden), then two
heads of two fully connected layers each: a quaternion (normalised, device → world) and six numbers
that parameterise the 3×3 covariance of the orientation error ``q ⊟ q̂`` (see ``covariance.py``).
"""
from __future__ import annotations

from typing import Optional

import torch
from torch import nn

from idol_lightning.geometry import normalize
from idol_lightning.models.covariance import covariance_cholesky

INPUT_SIZE = 9


def _head(hidden: int, width: int, out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(hidden, width), nn.ReLU(), nn.Linear(width, out))


class OrientNet(nn.Module):
    """2-layer LSTM with an orientation head and a covariance head."""

    def __init__(self, hidden_size: int = 100, num_layers: int = 2, head_width: int = 100,
                 dropout: float = 0.0, covariance: str = "partial_correlation") -> None:
        super().__init__()
        self.config = {"hidden_size": hidden_size, "num_layers": num_layers, "head_width": head_width,
                       "dropout": dropout, "covariance": covariance}
        self.lstm = nn.LSTM(INPUT_SIZE, hidden_size, num_layers=num_layers, batch_first=True,
                            dropout=dropout if num_layers > 1 else 0.0)
        self.orientation_head = _head(hidden_size, head_width, 4)
        self.covariance_head = _head(hidden_size, head_width, 6)
        self.covariance = covariance
        # Start near "identity orientation, σ ≈ 0.5 rad" so the NLL is well behaved at step 0.
        with torch.no_grad():
            self.orientation_head[-1].bias.copy_(torch.tensor([1.0, 0.0, 0.0, 0.0]))
            self.covariance_head[-1].bias.copy_(torch.tensor([-0.7, -0.7, -0.7, 0.0, 0.0, 0.0]))

    def forward(self, x: torch.Tensor, state: Optional[tuple[torch.Tensor, torch.Tensor]] = None):
        """``x (B, T, 9)`` → ``q (B, T, 4)``, Cholesky factor ``L (B, T, 3, 3)``, LSTM state.

        Pass the returned state back in to continue a trajectory (streaming / chunked inference).
        """
        h, state = self.lstm(x, state)
        q = normalize(self.orientation_head(h))
        chol = covariance_cholesky(self.covariance_head(h), self.covariance)
        return q, chol, state
