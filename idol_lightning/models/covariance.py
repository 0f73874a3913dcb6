"""3×3 orientation covariance from six network outputs, always positive definite.

The paper (after Russell et al. 2019) predicts 3 log standard deviations and 3 correlation
coefficients. Bounding each correlation to (-1, 1) alone does not make the correlation matrix
positive definite (e.g. ρ12 = ρ13 = 0.9, ρ23 = -0.9), so the default ``partial_correlation`` form
reads the three numbers as *partial* correlations (ρ12, ρ13, ρ23·1), each squashed by ``tanh``;
every such triple gives a valid correlation matrix (the "C-vine" construction), and the first two
are the plain correlations ρ12, ρ13 of the paper. ``cholesky`` is the common alternative: log of
the Cholesky diagonal plus three free off-diagonal entries.

Both return the lower Cholesky factor ``L`` of ``Σ = L Lᵀ`` (rad², local tangent frame of the
predicted orientation), which the loss and the EKF use without forming an inverse.
"""
from __future__ import annotations

import torch

PARAMETERISATIONS = ("partial_correlation", "cholesky")


def covariance_cholesky(raw: torch.Tensor, kind: str = "partial_correlation",
                        min_log_sigma: float = -7.0, max_log_sigma: float = 2.0,
                        max_correlation: float = 0.999) -> torch.Tensor:
    """Lower Cholesky factor ``(..., 3, 3)`` of the covariance from ``raw (..., 6)``.

    ``raw[..., :3]`` are log σ (clamped to ``[min_log_sigma, max_log_sigma]`` for stability);
    ``raw[..., 3:]`` are the correlation parameters of ``kind`` (partial correlations are bounded
    by ``max_correlation`` so that Σ stays well conditioned in float32).
    """
    if kind not in PARAMETERISATIONS:
        raise ValueError(f"unknown covariance parameterisation {kind!r}; choose one of {PARAMETERISATIONS}")
    log_sigma = raw[..., :3].clamp(min_log_sigma, max_log_sigma)
    sigma = log_sigma.exp()
    zero = torch.zeros_like(sigma[..., 0])
    if kind == "cholesky":
        a, b, c = raw[..., 3], raw[..., 4], raw[..., 5]
        rows = [
            torch.stack([sigma[..., 0], zero, zero], -1),
            torch.stack([a, sigma[..., 1], zero], -1),
            torch.stack([b, c, sigma[..., 2]], -1),
        ]
        return torch.stack(rows, -2)
    r12, r13, r23_1 = (max_correlation * torch.tanh(raw[..., 3:])).unbind(-1)
    s13 = torch.sqrt(1.0 - r13**2)
    corr_chol = torch.stack(
        [
            torch.stack([torch.ones_like(r12), zero, zero], -1),
            torch.stack([r12, torch.sqrt(1.0 - r12**2), zero], -1),
            torch.stack([r13, r23_1 * s13, s13 * torch.sqrt(1.0 - r23_1**2)], -1),
        ],
        -2,
    )
    return sigma[..., :, None] * corr_chol  # L_Σ = diag(σ) · L_corr


def covariance_from_cholesky(chol: torch.Tensor) -> torch.Tensor:
    """``Σ = L Lᵀ``."""
    return chol @ chol.transpose(-1, -2)
