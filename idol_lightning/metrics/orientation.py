"""Orientation metrics (paper §Experiments, docs/metrics.md).

The error of one step is the angle ``|q_gt ⊟ q̂|`` (rad, in ``[0, π]``, the same for ``±q``); the
main number is ``RMSE = sqrt(mean |q_gt ⊟ q̂|²)``, also given as mean, median and the error CDF.

Shapes: quaternions ``(..., 4)`` (scalar first, device → world), an optional boolean ``mask (...)``
of the steps to score. Leading dimensions are pooled. Functions take torch tensors or numpy
arrays; reductions return 0-d float64 tensors (NaN when there is no valid step).
"""
from __future__ import annotations

from typing import Optional

import numpy as np
import torch
from torchmetrics import Metric
from torchmetrics.utilities import dim_zero_cat

from idol_lightning.geometry import angle_error, from_yaw, quat_conj, quat_mul, quat_rotate, yaw_of


def _tensor(x, dtype=torch.float64) -> torch.Tensor:
    """numpy arrays become (copied) tensors of ``dtype``; tensors pass through."""
    return torch.tensor(x, dtype=dtype) if isinstance(x, np.ndarray) else x


def _check_mask(errors: torch.Tensor, mask) -> torch.Tensor:
    if mask is None:
        return torch.ones_like(errors, dtype=torch.bool)
    mask = torch.as_tensor(_tensor(mask, torch.bool), device=errors.device).bool()
    if mask.shape != errors.shape:
        raise ValueError(f"mask {tuple(mask.shape)} does not match the orientations' leading shape "
                         f"{tuple(errors.shape)}")
    return mask


def orientation_errors(q_gt, q_est) -> torch.Tensor:
    """Angle errors ``|q_gt ⊟ q̂|`` (rad) of ``(..., 4)`` quaternions, shape ``(...)``."""
    q_gt, q_est = _tensor(q_gt), _tensor(q_est)
    if q_gt.shape != q_est.shape or q_gt.shape[-1] != 4:
        raise ValueError(f"orientations must both be (..., 4); got {tuple(q_gt.shape)} and {tuple(q_est.shape)}")
    return angle_error(q_gt, q_est.to(q_gt.dtype))


def orientation_sums(q_gt, q_est, mask=None) -> tuple[torch.Tensor, torch.Tensor]:
    """``(Σ |q_gt ⊟ q̂|², number of valid steps)`` as float64 0-d tensors."""
    err = orientation_errors(q_gt, q_est).double()
    valid = _check_mask(err, mask)
    return torch.where(valid, err**2, torch.zeros_like(err)).sum(), valid.sum().double()


def orientation_rmse(q_gt, q_est, mask=None) -> torch.Tensor:
    """``sqrt(mean |q_gt ⊟ q̂|²)`` in rad over the valid steps."""
    sum_sq, count = orientation_sums(q_gt, q_est, mask)
    return torch.sqrt(sum_sq / count)


def error_stats(errors) -> dict[str, torch.Tensor]:
    """``mean``, ``median``, ``rmse`` (rad) of a flat set of angle errors, and ``errors`` sorted (for a CDF).

    The median of an even count is the mean of the two middle values.
    """
    errors = _tensor(errors).reshape(-1).double()
    n = errors.numel()
    if n == 0:
        nan = torch.tensor(float("nan"), dtype=torch.float64, device=errors.device)
        return {"mean": nan, "median": nan, "rmse": nan, "errors": errors}
    ordered = errors.sort().values
    return {
        "mean": errors.mean(),
        "median": 0.5 * (ordered[(n - 1) // 2] + ordered[n // 2]),
        "rmse": torch.sqrt((errors**2).mean()),
        "errors": ordered,
    }


def error_cdf(errors) -> tuple[torch.Tensor, torch.Tensor]:
    """Empirical CDF: sorted errors and the share of errors ``≤`` each, ``(k+1)/n``."""
    ordered = _tensor(errors).reshape(-1).sort().values
    n = ordered.numel()
    return ordered, torch.arange(1, n + 1, dtype=torch.float64, device=ordered.device) / max(n, 1)


def align_orientation(q_est, q_gt, at: int = 0):
    """Re-express estimates from their own world frame in the ground truth's, using one step.

    ``q_gt[at] ⊗ q_est[at]⁻¹ ⊗ q_est`` for ``(..., N, 4)``: a constant world-frame rotation that
    makes the estimate exact at step ``at`` (never fitted over the whole trajectory; docs/metrics.md).
    """
    offset = quat_mul(q_gt[..., at : at + 1, :], quat_conj(q_est[..., at : at + 1, :]))
    return quat_mul(offset, q_est)


def heading_offset(q_est, q_gt, mask=None):
    """The constant heading (rad) that best maps estimates into the ground truth's frame.

    The circular mean over valid steps of the yaw of ``q_gt ⊗ q̂⁻¹`` (``(..., N, 4)`` each, optional
    boolean ``mask (..., N)``; leading dimensions are separate trajectories). Two z-up frames differ
    by a rotation about the vertical only (magnetic north or an arbitrary reference heading against
    the ground truth's north), so this leaves every tilt error and every heading change in place.
    It is BROAD's convention (Laidig et al. 2021, one heading offset per trial).
    """
    is_numpy = isinstance(q_est, np.ndarray)
    q_est, q_gt = _tensor(q_est), _tensor(q_gt)
    psi = yaw_of(quat_mul(q_gt, quat_conj(q_est)))
    valid = torch.isfinite(psi)
    if mask is not None:
        valid &= _tensor(mask, torch.bool)
    w = valid.to(psi.dtype)
    psi = torch.where(valid, psi, torch.zeros_like(psi))
    out = torch.atan2((w * torch.sin(psi)).sum(-1), (w * torch.cos(psi)).sum(-1))
    return out.numpy() if is_numpy else out


def align_heading(q_est, q_gt, mask=None):
    """``R_z(ψ) ⊗ q̂`` with ψ = :func:`heading_offset` (numpy in, numpy out)."""
    is_numpy = isinstance(q_est, np.ndarray)
    q = _tensor(q_est)
    psi = heading_offset(q, q_gt, mask)
    out = quat_mul(from_yaw(psi)[..., None, :].expand_as(q), q)
    return out.numpy() if is_numpy else out


#: Samples (start, stop) on which :func:`fitted_yaw_rmse` fits its yaw: 5–10 s at 100 Hz, after the
#: filters settle (the convention of the Tyrex benchmark's IDOL-layout README, Michel et al. 2018).
FIT_YAW_SAMPLES = (500, 1000)


def fitted_yaw_rmse(q_est, q_gt, fit: tuple[int, int] = FIT_YAW_SAMPLES) -> float:
    """Angle RMSE (rad) of one file after one constant yaw offset, fitted on samples ``fit``.

    ``q_est``, ``q_gt`` ``(N, 4)`` device → (own) world, scalar first. The offset is
    :func:`heading_offset` over steps ``fit[0] ≤ i < fit[1]`` with finite values; the RMSE is then
    taken over every step of the file where both are finite (the tilt error and any heading drift
    outside the fit span stay in). A file with no finite step in ``fit`` raises ``ValueError``.
    """
    q_est, q_gt = np.asarray(q_est, dtype=np.float64), np.asarray(q_gt, dtype=np.float64)
    finite = np.isfinite(q_est).all(-1) & np.isfinite(q_gt).all(-1)
    span = np.zeros(len(q_est), dtype=bool)
    span[fit[0]:fit[1]] = True
    if not (span & finite).any():
        raise ValueError(f"no finite step in samples [{fit[0]}, {fit[1]}) of a {len(q_est)}-sample file to fit "
                         f"the yaw offset on")
    aligned = align_heading(q_est, q_gt, span & finite)
    return float(orientation_rmse(aligned[finite], q_gt[finite]))


def tilt_errors(q_est, q_gt) -> np.ndarray:
    """Tilt errors (rad, in ``[0, π]``) of ``(N, 4)`` device → world quaternions: the angle between
    the estimated and the true vertical seen in the device frame, ``∠(R̂ᵀ ẑ, Rᵀ ẑ)``. Independent of
    the heading, so of either world frame's north; NaN where either is not finite."""
    q_est, q_gt = np.asarray(q_est, dtype=np.float64), np.asarray(q_gt, dtype=np.float64)
    up = np.tile([0.0, 0.0, 1.0], (len(q_est), 1))
    a = np.asarray(quat_rotate(quat_conj(q_est), up))
    b = np.asarray(quat_rotate(quat_conj(q_gt), up))
    cos = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.arccos(np.clip(cos, -1.0, 1.0))


def per_file_summary(rmse, samples) -> dict[str, float]:
    """``{"mean": mean of per-file RMSE, "pooled": sqrt(Σ nᵢ·RMSEᵢ² / Σ nᵢ)}`` (rad) for per-file
    ``rmse`` and the ``samples`` each was taken over (the duration-weighted pooled RMSE at one rate)."""
    rmse, n = np.asarray(rmse, dtype=np.float64), np.asarray(samples, dtype=np.float64)
    if rmse.shape != n.shape or rmse.size == 0:
        raise ValueError(f"{rmse.size} RMSE values for {n.size} sample counts")
    return {"mean": float(rmse.mean()), "pooled": float(np.sqrt((n * rmse**2).sum() / n.sum()))}


class OrientationRMSE(Metric):
    """``sqrt(mean |q_gt ⊟ q̂|²)`` (rad) pooled over all valid steps of all updates."""

    is_differentiable = False
    higher_is_better = False
    full_state_update = False

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.add_state("sum_sq", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")

    def update(self, preds: torch.Tensor, target: torch.Tensor, mask: Optional[torch.Tensor] = None) -> None:
        """``preds``/``target`` quaternions ``(..., 4)``, ``mask (...)`` boolean."""
        sum_sq, count = orientation_sums(target, preds, mask)
        self.sum_sq += sum_sq.to(self.sum_sq)
        self.count += count.to(self.count)

    def compute(self) -> torch.Tensor:
        return torch.sqrt(self.sum_sq / self.count)


class OrientationErrorStats(Metric):
    """Keeps every valid step's angle error; ``compute`` gives :func:`error_stats` (mean, median, rmse, errors)."""

    is_differentiable = False
    higher_is_better = False
    full_state_update = False

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.add_state("errors", default=[], dist_reduce_fx="cat")

    def update(self, preds: torch.Tensor, target: torch.Tensor, mask: Optional[torch.Tensor] = None) -> None:
        """``preds``/``target`` quaternions ``(..., 4)``, ``mask (...)`` boolean."""
        err = orientation_errors(target, preds).double()
        self.errors.append(err[_check_mask(err, mask)])

    def compute(self) -> dict[str, torch.Tensor]:
        errors = self.errors  # a list of tensors, or one tensor after a DDP sync
        if isinstance(errors, list):
            errors = dim_zero_cat(errors) if errors else torch.zeros(0, dtype=torch.float64, device=self.device)
        return error_stats(errors)
