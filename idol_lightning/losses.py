"""Training losses."""
from __future__ import annotations

import math

import torch

from idol_lightning.geometry import boxminus


def manifold_nll(q_true: torch.Tensor, q_pred: torch.Tensor, chol: torch.Tensor,
                 mask: torch.Tensor | None = None) -> torch.Tensor:
    """Gaussian NLL of the orientation error on the manifold (paper Eq. 6), mean over steps.

    ``½ δᵀ Σ⁻¹ δ + ½ ln|Σ|`` with ``δ = q ⊟ q̂`` (rad, tangent frame of ``q̂``) and ``Σ = L Lᵀ``;
    ``q_true, q_pred (..., 4)``, ``chol (..., 3, 3)``, optional boolean ``mask (...)`` of steps to
    count. The constant ``(3/2) ln 2π`` is added so the value is a true NLL (nats per step).
    """
    delta = boxminus(q_true, q_pred)
    white = torch.linalg.solve_triangular(chol, delta[..., None], upper=False)[..., 0]
    half_logdet = torch.diagonal(chol, dim1=-2, dim2=-1).abs().log().sum(-1)
    nll = 0.5 * (white**2).sum(-1) + half_logdet + 1.5 * math.log(2.0 * math.pi)
    if mask is None:
        return nll.mean()
    mask = mask.to(nll.dtype)
    return (nll * mask).sum() / mask.sum().clamp_min(1.0)
