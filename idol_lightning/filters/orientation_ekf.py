"""IDOL's quaternion EKF: gyro propagation fused with OrientNet's orientation and covariance.

Paper §"Estimating orientation" (DESIGN §3). Batched over trajectories ``B`` and differentiable, so
it can run inside training.

State (per trajectory): orientation ``x`` (device → world, scalar first) and the 3×3 covariance
``P`` (rad²) of the error ``δ`` in the local tangent space, ``x_true = x ⊞ δ`` (``δ`` in the device
frame, DESIGN §1).

Step ``k`` (``k ≥ 1``): the gyro sample ``ω_k`` and ``dt_k = t_k − t_{k−1}`` propagate the state from
``k−1`` to ``k``, then measurement ``k`` updates it::

    predict   x ← x ⊞ ω_k·dt_k = x ⊗ exp(ω_k·dt_k/2)        (exact for a constant rate; the paper's
              P ← P + Q,  Q = q_scale·I₃ (rad² per step)        additive form approximates it)
    update    K = P (P + R_k)⁻¹                                  (torch.linalg.solve, no inverse)
              x ← x ⊞ K (q_k ⊟ x)
              P ← (I − K) P (I − K)ᵀ + K R_k Kᵀ, symmetrised   (Joseph form)

``x`` is renormalised after each prediction. At ``k = 0`` there is no propagation (``gyr[:, 0]`` and
``dt[:, 0]`` are not used): the prior ``(q0, P0)`` is updated with measurement 0.

Covariance transport: with ``transport_covariance=True`` the prediction is the exact first-order
propagation of the local error, ``P ← Rᵀ P R + Q`` with ``R`` the rotation matrix of the gyro
increment (``δ`` is expressed in the moving device frame, so it rotates by ``Rᵀ``). The default
``False`` is the paper's ``P ← P + Q``; the two agree whenever ``P`` is isotropic.

The Joseph form equals ``(I − K)P`` for the optimal gain but stays symmetric positive definite under
rounding (float32 in training) and for any ``K``; the result is symmetrised ``(P + Pᵀ)/2``.
"""
from __future__ import annotations

from typing import Optional, Union

import torch
from torch import nn

from idol_lightning.geometry import boxminus, boxplus, from_rotvec, normalize, quat_mul, to_rotmat

Tensor = torch.Tensor


class OrientationEKF(nn.Module):
    """Quaternion EKF with gyro prediction and orientation measurements (IDOL).

    Args:
        q_scale: process noise ``Q = q_scale·I₃`` added per step, rad² (paper: 0.005).
        init_sigma: standard deviation (rad) of the default prior ``P0 = init_sigma²·I₃``.
        transport_covariance: rotate ``P`` by the gyro increment in the prediction (see module doc).
    """

    def __init__(self, q_scale: float = 0.005, init_sigma: float = 1.0, transport_covariance: bool = False):
        super().__init__()
        if q_scale < 0:
            raise ValueError(f"OrientationEKF: q_scale must be >= 0, got {q_scale}")
        if init_sigma <= 0:
            raise ValueError(f"OrientationEKF: init_sigma must be > 0, got {init_sigma}")
        self.q_scale = float(q_scale)
        self.init_sigma = float(init_sigma)
        self.transport_covariance = bool(transport_covariance)

    def extra_repr(self) -> str:
        return (f"q_scale={self.q_scale}, init_sigma={self.init_sigma}, "
                f"transport_covariance={self.transport_covariance}")

    # ----------------------------------------------------------------------------------------------
    # Single steps (batched over leading dimension B)

    def _process_noise(self, P: Tensor) -> Tensor:
        return self.q_scale * torch.eye(3, dtype=P.dtype, device=P.device)

    def _propagate(self, x: Tensor, P: Tensor, dq: Tensor, rot: Optional[Tensor]) -> tuple[Tensor, Tensor]:
        """Apply a gyro increment ``dq = exp(ω·dt/2)`` (its rotation matrix ``rot`` if transporting)."""
        x = normalize(quat_mul(x, dq))
        if rot is not None:
            P = rot.transpose(-1, -2) @ P @ rot
        return x, P + self._process_noise(P)

    def predict(self, x: Tensor, P: Tensor, gyr: Tensor, dt: Union[Tensor, float]) -> tuple[Tensor, Tensor]:
        """Propagate ``x (B,4)``, ``P (B,3,3)`` by ``gyr (B,3)`` rad/s over ``dt`` s (``(B,)`` or scalar)."""
        dt = torch.as_tensor(dt, dtype=gyr.dtype, device=gyr.device)
        rotvec = gyr * (dt[..., None] if dt.ndim else dt)
        dq = from_rotvec(rotvec)  # = exp(ω·dt/2); x ⊗ dq is boxplus(x, ω·dt)
        rot = to_rotmat(dq) if self.transport_covariance else None
        return self._propagate(x, P, dq, rot)

    def update(self, x: Tensor, P: Tensor, meas_q: Tensor, meas_R: Tensor,
               mask: Optional[Tensor] = None) -> tuple[Tensor, Tensor]:
        """Measurement update with ``meas_q (B,4)`` and its covariance ``meas_R (B,3,3)`` rad².

        ``mask (B,)`` bool: where False the state passes unchanged (the masked measurement is never
        used, so NaNs there do not reach values or gradients).
        """
        if mask is not None:
            keep = mask[..., None]
            meas_q = torch.where(keep, meas_q, x.detach())
            meas_R = torch.where(keep[..., None], meas_R, torch.eye(3, dtype=P.dtype, device=P.device))
        S = P + meas_R
        # K = P S⁻¹  ⇔  Kᵀ = S⁻ᵀ Pᵀ = S⁻¹ P  (P, S symmetric).
        K = torch.linalg.solve(S, P).transpose(-1, -2)
        innovation = boxminus(meas_q, x)
        x_new = boxplus(x, (K @ innovation[..., None])[..., 0])
        I_K = torch.eye(3, dtype=P.dtype, device=P.device) - K
        P_new = I_K @ P @ I_K.transpose(-1, -2) + K @ meas_R @ K.transpose(-1, -2)
        P_new = 0.5 * (P_new + P_new.transpose(-1, -2))
        if mask is not None:
            x_new = torch.where(mask[..., None], x_new, x)
            P_new = torch.where(mask[..., None, None], P_new, P)
        return x_new, P_new

    def step(self, x: Tensor, P: Tensor, gyr: Tensor, dt: Union[Tensor, float],
             meas_q: Optional[Tensor] = None, meas_R: Optional[Tensor] = None) -> tuple[Tensor, Tensor]:
        """One streaming step: predict with ``gyr`` over ``dt``, then update if a measurement is given.

        Shapes as in :meth:`predict` / :meth:`update` (batch 1 for streaming: ``x (1,4)``).
        """
        x, P = self.predict(x, P, gyr, dt)
        if meas_q is None:
            return x, P
        if meas_R is None:
            raise ValueError("OrientationEKF.step: meas_q given without meas_R")
        return self.update(x, P, meas_q, meas_R)

    def initial_state(self, meas_q0: Tensor) -> tuple[Tensor, Tensor]:
        """Default prior: the first measurement with ``P0 = init_sigma²·I₃``."""
        B = meas_q0.shape[0]
        P0 = (self.init_sigma**2) * torch.eye(3, dtype=meas_q0.dtype, device=meas_q0.device).expand(B, 3, 3)
        return normalize(meas_q0), P0

    # ----------------------------------------------------------------------------------------------
    # Whole sequences

    def forward(self, gyr: Tensor, dt: Union[Tensor, float], meas_q: Tensor, meas_R: Tensor,
                q0: Optional[Tensor] = None, P0: Optional[Tensor] = None,
                update_mask: Optional[Tensor] = None) -> tuple[Tensor, Tensor]:
        """Filter whole sequences.

        Args:
            gyr: ``(B, N, 3)`` rad/s, device frame; ``gyr[:, k]`` propagates ``k−1 → k``.
            dt: ``(B, N)`` s with ``dt[:, k] = t_k − t_{k−1}``, or a scalar.
            meas_q: ``(B, N, 4)`` measured orientations (device → world).
            meas_R: ``(B, N, 3, 3)`` their covariances, rad², in the measurement's tangent space.
            q0: ``(B, 4)`` prior orientation at sample 0 (default: ``meas_q[:, 0]``).
            P0: ``(B, 3, 3)`` prior covariance (default ``init_sigma²·I₃``).
            update_mask: ``(B, N)`` bool, False where the measurement is skipped (default: all used).

        Returns:
            ``q (B, N, 4)`` filtered orientations and ``P (B, N, 3, 3)`` their covariances (after the
            update at each step).
        """
        dt = torch.as_tensor(dt, dtype=gyr.dtype, device=gyr.device)
        self._check(gyr, dt, meas_q, meas_R, q0, P0, update_mask)
        B, N = gyr.shape[:2]
        rotvec = gyr[:, 1:] * (dt[:, 1:, None] if dt.ndim else dt)
        dq = from_rotvec(rotvec)  # (B, N−1, 4) all increments at once
        rot = to_rotmat(dq) if self.transport_covariance else None

        x_init, P_init = self.initial_state(meas_q[:, 0])
        x = x_init if q0 is None else normalize(q0)
        P = P_init if P0 is None else P0
        mask = None if update_mask is None else update_mask.to(torch.bool)

        xs, Ps = [], []
        for k in range(N):
            if k > 0:
                x, P = self._propagate(x, P, dq[:, k - 1], None if rot is None else rot[:, k - 1])
            x, P = self.update(x, P, meas_q[:, k], meas_R[:, k], None if mask is None else mask[:, k])
            xs.append(x)
            Ps.append(P)
        return torch.stack(xs, dim=1), torch.stack(Ps, dim=1)

    @staticmethod
    def _check(gyr, dt, meas_q, meas_R, q0, P0, update_mask) -> None:
        def fail(what: str) -> None:
            raise ValueError(f"OrientationEKF.forward: {what}")

        if gyr.ndim != 3 or gyr.shape[-1] != 3:
            fail(f"gyr must be (B, N, 3), got {tuple(gyr.shape)}")
        B, N = gyr.shape[:2]
        if N < 1:
            fail("sequences are empty (N = 0)")
        if tuple(meas_q.shape) != (B, N, 4):
            fail(f"meas_q must be {(B, N, 4)}, got {tuple(meas_q.shape)}")
        if tuple(meas_R.shape) != (B, N, 3, 3):
            fail(f"meas_R must be {(B, N, 3, 3)}, got {tuple(meas_R.shape)}")
        if dt.ndim and tuple(dt.shape) != (B, N):
            fail(f"dt must be a scalar or {(B, N)}, got {tuple(dt.shape)}")
        if q0 is not None and tuple(q0.shape) != (B, 4):
            fail(f"q0 must be {(B, 4)}, got {tuple(q0.shape)}")
        if P0 is not None and tuple(P0.shape) != (B, 3, 3):
            fail(f"P0 must be {(B, 3, 3)}, got {tuple(P0.shape)}")
        if update_mask is not None and tuple(update_mask.shape) != (B, N):
            fail(f"update_mask must be {(B, N)}, got {tuple(update_mask.shape)}")
