"""Position metrics on 2-D (x-y, world frame) trajectories (paper §Experiments, docs/metrics.md).

Every error term is a 2-vector ``E_i`` and every metric is ``RMSE = sqrt(mean_i ‖E_i‖²)`` with the
L2 norm *inside* the mean (paper Eq. 4):

- ATE: ``E_i = x_i − x̂_i``.
- T-RTE: ``E_i = (x_j − x_i) − (x̂_j − x̂_i)`` with ``j`` the sample ``window_s`` (60 s) after ``i``;
  every start ``i`` whose window end lies in the trajectory. A trajectory whose valid span (first
  to last valid step) is shorter than one window gives one term instead, RoNIN's convention: the
  first-to-last displacement error scaled by ``window_s / duration`` (``short="scale"``, the
  default; ``short="skip"`` gives it no term).
- D-RTE: the same with ``j`` the first sample at which the ground truth has travelled
  ``distance_m`` (1 m) of path since ``i``.

RoNIN's evaluation averaged the squared error over the coordinates as well
(:func:`per_coordinate_rmse`), which is ``1/√2`` of the true value for any 2-D error.

Shapes: positions ``(..., N, D)`` with ``D ≥ 2`` (only x, y are scored), an optional boolean
``mask (..., N)`` of the steps to score (e.g. finite ground truth), optional timestamps
``t (N,)`` or ``(..., N)`` in s. Leading dimensions (a batch of trajectories) are pooled: the mean
runs over every valid term of every trajectory. The functions take torch tensors or numpy arrays
and return 0-d float64 tensors (NaN when there is no valid term).
"""
from __future__ import annotations

from typing import Optional

import numpy as np
import torch
from torchmetrics import Metric

from idol_lightning.geometry import yaw_of

# Window ends are looked up with this slack (s), so timestamps with float jitter still hit the
# sample exactly ``window_s`` later.
_TIME_TOL_S = 1e-4


def _tensor(x, dtype=torch.float64) -> torch.Tensor:
    """numpy arrays become (copied) tensors of ``dtype``; tensors pass through."""
    return torch.tensor(x, dtype=dtype) if isinstance(x, np.ndarray) else x


def _check_positions(gt: torch.Tensor, est: torch.Tensor, mask) -> torch.Tensor:
    """Validate shapes; return the boolean mask ``(..., N)`` (all true if ``mask`` is None)."""
    if gt.shape != est.shape:
        raise ValueError(f"ground truth positions {tuple(gt.shape)} and estimates {tuple(est.shape)} differ in shape")
    if gt.ndim < 2 or gt.shape[-1] < 2:
        raise ValueError(f"positions must have shape (..., N, D) with D >= 2, got {tuple(gt.shape)}")
    if mask is None:
        return torch.ones(gt.shape[:-1], dtype=torch.bool, device=gt.device)
    mask = torch.as_tensor(_tensor(mask, torch.bool), device=gt.device).bool()
    if mask.shape != gt.shape[:-1]:
        raise ValueError(f"mask {tuple(mask.shape)} does not match positions {tuple(gt.shape)}")
    return mask


def _rmse(sum_sq: torch.Tensor, count: torch.Tensor) -> torch.Tensor:
    return torch.sqrt(sum_sq / count)


def ate_sums(gt, est, mask=None) -> tuple[torch.Tensor, torch.Tensor]:
    """``(Σ ‖x_i − x̂_i‖², number of terms)`` over the valid steps (float64 0-d tensors)."""
    gt, est = _tensor(gt), _tensor(est)
    valid = _check_positions(gt, est, mask)
    sq = ((gt[..., :2] - est[..., :2]) ** 2).sum(-1).double()
    return torch.where(valid, sq, torch.zeros_like(sq)).sum(), valid.sum().double()


def rte_sums(gt, est, ends, valid) -> tuple[torch.Tensor, torch.Tensor]:
    """``(Σ ‖E_i‖², number of terms)`` of displacement errors over the windows ``i → ends[i]``.

    ``ends (..., N)`` integer window-end indices (any value where ``valid`` is false),
    ``valid (..., N)`` boolean: window ``i`` is scored.
    """
    gt, est = _tensor(gt), _tensor(est)
    _check_positions(gt, est, valid)
    n = gt.shape[-2]
    index = ends.clamp(0, n - 1)[..., None].expand(*ends.shape, 2)
    gt2, est2 = gt[..., :2], est[..., :2]
    err = (gt2.gather(-2, index) - gt2) - (est2.gather(-2, index) - est2)
    sq = (err**2).sum(-1).double()
    return torch.where(valid, sq, torch.zeros_like(sq)).sum(), valid.sum().double()


def time_window_ends(shape: torch.Size, window_s: float = 60.0, rate_hz: float = 100.0, t=None,
                     device=None) -> tuple[torch.Tensor, torch.Tensor]:
    """End index of the ``window_s`` window from each step and whether it lies in the trajectory.

    ``shape`` is the mask shape ``(..., N)``. Without timestamps the end is ``i + round(window_s ·
    rate_hz)``; with ``t`` (s, increasing, ``(N,)`` or ``(..., N)``) it is the first sample at
    or after ``t_i + window_s`` (within 0.1 ms).
    """
    n = shape[-1]
    if t is None:
        steps = int(round(window_s * rate_hz))
        if steps < 1:
            raise ValueError(f"window of {window_s} s at {rate_hz} Hz is shorter than one sample")
        ends = torch.arange(n, device=device) + steps
        return ends.expand(shape), (ends < n).expand(shape)
    t = _tensor(t).to(device=device, dtype=torch.float64)
    if t.shape[-1] != n:
        raise ValueError(f"timestamps have {t.shape[-1]} samples, positions {n}")
    t = (t - t[..., :1]).expand(shape).contiguous()
    ends = torch.searchsorted(t, t + (window_s - _TIME_TOL_S))
    return ends, ends < n


def distance_window_ends(gt, distance_m: float = 1.0, mask=None) -> tuple[torch.Tensor, torch.Tensor]:
    """End index of the window in which the ground truth travels ``distance_m`` of x-y path.

    For each step ``i`` the end is the first ``j`` with ``path[j] − path[i] ≥ distance_m``, where
    ``path`` is the cumulative x-y path length over the valid steps (invalid steps add nothing,
    the next valid step continues from the last valid one). Returns ``(ends, valid)``.
    """
    gt = _tensor(gt)
    valid = _check_positions(gt, gt, mask)
    xy = gt[..., :2].double()
    n = xy.shape[-2]
    # Index of the latest valid step at or before each step (-1 before the first valid one).
    arange = torch.arange(n, device=xy.device).expand(valid.shape)
    last = torch.where(valid, arange, torch.full_like(arange, -1)).cummax(-1).values
    held = xy.gather(-2, last.clamp_min(0)[..., None].expand(*last.shape, 2))
    seg = (held[..., 1:, :] - held[..., :-1, :]).norm(dim=-1)
    seg = torch.where(last[..., :-1] >= 0, seg, torch.zeros_like(seg))
    path = torch.cat([torch.zeros_like(seg[..., :1]), seg.cumsum(-1)], dim=-1).contiguous()
    ends = torch.searchsorted(path, path + distance_m)
    # path only grows at valid steps, so a found end is itself valid.
    return ends, valid & (ends < n)


def ate(gt, est, mask=None) -> torch.Tensor:
    """Absolute trajectory error ``sqrt(mean_i ‖x_i − x̂_i‖²)`` in m."""
    return _rmse(*ate_sums(gt, est, mask))


def rte(gt, est, ends, valid) -> torch.Tensor:
    """Relative trajectory error (m) over the windows ``i → ends[i]`` where ``valid`` (see :func:`rte_sums`)."""
    return _rmse(*rte_sums(gt, est, ends, valid))


SHORT_MODES = ("scale", "skip")


def short_span_sums(gt, est, ends, valid, window_s: float = 60.0, rate_hz: float = 100.0,
                    t=None) -> tuple[torch.Tensor, torch.Tensor]:
    """``(Σ ‖E‖², count)`` of the T-RTE terms of trajectories shorter than one window.

    Each trajectory (a row of the leading dimensions) whose window from its first valid step ends
    after its last valid step (``ends`` from :func:`time_window_ends`) gives one term: the error of
    the displacement from the first to the last valid step, times ``window_s / duration`` with
    ``duration`` from ``t`` (s) or ``(last − first) / rate_hz``. Rows with fewer than two valid
    steps, or at least one window long, give none (the latter are scored by their windows).
    """
    n = valid.shape[-1]
    arange = torch.arange(n, device=valid.device).expand(valid.shape)
    first = torch.where(valid, arange, torch.full_like(arange, n)).min(-1).values.clamp(max=n - 1)
    last = torch.where(valid, arange, torch.full_like(arange, -1)).max(-1).values
    first_end = ends.gather(-1, first[..., None])[..., 0]
    short = (last > first) & (first_end > last)
    last = last.clamp(min=0)
    if t is None:
        duration = (last - first).double() / rate_hz
    else:
        t = _tensor(t).to(device=valid.device, dtype=torch.float64).expand(valid.shape)
        duration = t.gather(-1, last[..., None])[..., 0] - t.gather(-1, first[..., None])[..., 0]
    gt2, est2 = gt[..., :2], est[..., :2]

    def at(x, index):
        return x.gather(-2, index[..., None, None].expand(*index.shape, 1, 2))[..., 0, :]

    err = (at(gt2, last) - at(gt2, first)) - (at(est2, last) - at(est2, first))
    scale = (window_s / duration).to(err.dtype)
    sq = ((err * scale[..., None]) ** 2).sum(-1).double()
    return torch.where(short, sq, torch.zeros_like(sq)).sum(), short.sum().double()


def trte_sums(gt, est, window_s: float = 60.0, rate_hz: float = 100.0, t=None, mask=None,
              short: str = "scale"):
    """``(Σ ‖E_i‖², count)`` of T-RTE; see :func:`trte`."""
    if short not in SHORT_MODES:
        raise ValueError(f"short must be one of {SHORT_MODES}, got {short!r}")
    gt, est = _tensor(gt), _tensor(est)
    valid = _check_positions(gt, est, mask)
    ends, in_range = time_window_ends(valid.shape, window_s, rate_hz, t, device=gt.device)
    end_valid = valid.gather(-1, ends.clamp(max=valid.shape[-1] - 1))
    sum_sq, count = rte_sums(gt, est, ends, valid & in_range & end_valid)
    if short == "scale":
        # Disjoint from the windows above (a short row has none); adds an exact 0 where no row is short.
        short_sq, short_count = short_span_sums(gt, est, ends, valid, window_s, rate_hz, t)
        sum_sq, count = sum_sq + short_sq, count + short_count
    return sum_sq, count


def trte(gt, est, window_s: float = 60.0, rate_hz: float = 100.0, t=None, mask=None,
         short: str = "scale") -> torch.Tensor:
    """Time-normalised RTE (m): displacement error over every window of ``window_s`` s.

    The window length is ``window_s · rate_hz`` samples, or taken from the timestamps ``t``. A
    window counts if both its start and end steps are valid.

    A trajectory whose valid span is shorter than one window (no window from its first valid step
    reaches its last one) has no such window. With ``short="scale"`` (default) it gives one term,
    RoNIN's convention for short sequences: the displacement error from its first to its last valid
    step, scaled by ``window_s / duration`` (a drift growing linearly in time, extrapolated to one
    window; :func:`short_span_sums`). With ``short="skip"`` it gives none (NaN if nothing else is
    scored). Trajectories at least one window long are scored by their windows either way.
    """
    return _rmse(*trte_sums(gt, est, window_s, rate_hz, t, mask, short))


def drte_sums(gt, est, distance_m: float = 1.0, mask=None):
    """``(Σ ‖E_i‖², count)`` of D-RTE; see :func:`drte`."""
    gt, est = _tensor(gt), _tensor(est)
    _check_positions(gt, est, mask)
    ends, valid = distance_window_ends(gt, distance_m, mask)
    return rte_sums(gt, est, ends, valid)


def drte(gt, est, distance_m: float = 1.0, mask=None) -> torch.Tensor:
    """Distance-normalised RTE (m): displacement error over windows where the ground truth travels ``distance_m``.

    Not symmetric in its arguments: the path length is the ground truth's.
    """
    return _rmse(*drte_sums(gt, est, distance_m, mask))


def per_coordinate_rmse(gt, est, mask=None) -> torch.Tensor:
    """RoNIN's ATE: ``sqrt(mean_{i,c} (x_ic − x̂_ic)²)``, averaging over the coordinates too.

    Kept only to show the bug: in 2-D it equals ``ate / √2`` for every error, isotropic or not.
    """
    sum_sq, count = ate_sums(gt, est, mask)
    return torch.sqrt(sum_sq / (2.0 * count))


def align_position(p_est, p_gt, q_est=None, q_gt=None, yaw: bool = False, at: int = 0, yaw_offset=None):
    """Bring an estimated trajectory into the ground-truth frame by its start, once (docs/metrics.md).

    Translates ``p_est (..., N, D)`` so that ``p_est[at] = p_gt[at]``; with ``yaw`` it first rotates
    x-y about the start point by the initial heading difference ``yaw(q_gt[at]) − yaw(q_est[at])``
    (orientations ``(..., N, 4)``), or by ``yaw_offset`` (rad, e.g. the orientations'
    :func:`~idol_lightning.metrics.orientation.heading_offset`) when given. Numpy in gives numpy out.
    """
    is_numpy = isinstance(p_est, np.ndarray)
    p_est = _tensor(p_est)
    p_gt = _tensor(p_gt).to(p_est.dtype)
    start = p_est[..., at : at + 1, :]
    rel = p_est - start
    if yaw_offset is not None:
        dyaw = _tensor(yaw_offset).to(rel.dtype)
    elif yaw:
        if q_est is None or q_gt is None:
            raise ValueError("align_position(yaw=True) needs the estimated and ground-truth orientations")
        dyaw = (yaw_of(_tensor(q_gt)[..., at, :]) - yaw_of(_tensor(q_est)[..., at, :])).to(rel.dtype)
    if yaw or yaw_offset is not None:
        c, s = torch.cos(dyaw)[..., None], torch.sin(dyaw)[..., None]
        x, y = rel[..., 0], rel[..., 1]
        rel = torch.cat([torch.stack([c * x - s * y, s * x + c * y], dim=-1), rel[..., 2:]], dim=-1)
    out = rel + p_gt[..., at : at + 1, :]
    return out.numpy() if is_numpy else out


class _RMSEMetric(Metric):
    """Pools ``Σ ‖E_i‖²`` and the number of terms; ``compute`` gives the RMSE (float64, m)."""

    is_differentiable = False
    higher_is_better = False
    full_state_update = False

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.add_state("sum_sq", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", default=torch.tensor(0.0, dtype=torch.float64), dist_reduce_fx="sum")

    def _accumulate(self, sums: tuple[torch.Tensor, torch.Tensor]) -> None:
        self.sum_sq += sums[0].to(self.sum_sq)
        self.count += sums[1].to(self.count)

    def compute(self) -> torch.Tensor:
        return _rmse(self.sum_sq, self.count)


class ATE(_RMSEMetric):
    """Absolute trajectory error (m), pooled over all valid steps of all updates."""

    def update(self, preds: torch.Tensor, target: torch.Tensor, mask: Optional[torch.Tensor] = None) -> None:
        """``preds``/``target`` positions ``(..., N, D)``, ``mask (..., N)`` boolean."""
        self._accumulate(ate_sums(target, preds, mask))


class TRTE(_RMSEMetric):
    """Time-normalised relative trajectory error (m) over windows of ``window_s`` s; a trajectory
    shorter than one window counts once, its end-to-end error scaled to the window (``short``)."""

    def __init__(self, window_s: float = 60.0, rate_hz: float = 100.0, short: str = "scale", **kwargs) -> None:
        super().__init__(**kwargs)
        if short not in SHORT_MODES:
            raise ValueError(f"short must be one of {SHORT_MODES}, got {short!r}")
        self.window_s, self.rate_hz, self.short = window_s, rate_hz, short

    def update(self, preds: torch.Tensor, target: torch.Tensor, mask: Optional[torch.Tensor] = None,
               t: Optional[torch.Tensor] = None) -> None:
        """``preds``/``target`` ``(..., N, D)``; ``t`` timestamps (s) replace the nominal rate.

        Each trajectory shorter than one window adds one term (see :func:`trte`, ``short``)."""
        self._accumulate(trte_sums(target, preds, self.window_s, self.rate_hz, t, mask, self.short))


class DRTE(_RMSEMetric):
    """Distance-normalised relative trajectory error (m) over ``distance_m`` of ground-truth path."""

    def __init__(self, distance_m: float = 1.0, **kwargs) -> None:
        super().__init__(**kwargs)
        self.distance_m = distance_m

    def update(self, preds: torch.Tensor, target: torch.Tensor, mask: Optional[torch.Tensor] = None) -> None:
        """``preds``/``target`` ``(..., N, D)`` (the path length is the target's)."""
        self._accumulate(drte_sums(target, preds, self.distance_m, mask))
