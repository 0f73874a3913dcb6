"""IDOL's quaternion EKF: gyro propagation fused with OrientNet's orientation and covariance.

Paper §"Estimating orientation" (docs/methods.md). Batched over trajectories ``B`` and differentiable, so
it can run inside training.

State (per trajectory): orientation ``x`` (device → world, scalar first) and the 3×3 covariance
``P`` (rad²) of the error ``δ`` in the local tangent space, ``x_true = x ⊞ δ`` (``δ`` in the device
frame, docs/data.md).

Step ``k`` (``k ≥ 1``): the gyro sample ``ω_k`` and ``dt_k = t_k − t_{k−1}`` propagate the state from
``k−1`` to ``k``, then measurement ``k`` updates it::

    predict   x ← x ⊞ ω_k·dt_k = x ⊗ exp(ω_k·dt_k/2)        (exact for a constant rate; the paper's
              P ← P + Q,  Q = q_scale·I₃ (rad² per step)        additive form approximates it)
    update    K = P (P + R_k)⁻¹                                  (torch.linalg.solve, no inverse)
              x ← x ⊞ K (q_k ⊟ x)
              P ← (I − K) P (I − K)ᵀ + K R_k Kᵀ, symmetrised   (Joseph form)

``x`` is renormalised after each prediction. At ``k = 0`` there is no propagation (``gyr[:, 0]`` and
``dt[:, 0]`` are not used): the prior ``(q0, P0)`` is updated with measurement 0.

Measurement covariance scale: ``r_scale`` multiplies every ``R_k`` (default 1, the paper's). The
network's errors are correlated over seconds, while the filter treats each of its 100 measurements
per second as independent evidence; ``r_scale > 1`` accounts for that (a tuned, not a paper, value).

Covariance transport: with ``transport_covariance=True`` the prediction is the exact first-order
propagation of the local error, ``P ← Rᵀ P R + Q`` with ``R`` the rotation matrix of the gyro
increment (``δ`` is expressed in the moving device frame, so it rotates by ``Rᵀ``). The default
``False`` is the paper's ``P ← P + Q``; the two agree whenever ``P`` is isotropic.

The Joseph form equals ``(I − K)P`` for the optimal gain but stays symmetric positive definite under
rounding (float32 in training) and for any ``K``; the result is symmetrised ``(P + Pᵀ)/2``.

Speed (docs/benchmarks.md). The reference path is written with the shared quaternion operations on torch
tensors: differentiable, any device, but each step is ~100 small torch calls. When no gradient is
needed and the tensors are on the CPU, :meth:`forward` and :meth:`step` take a float64 fast path
with the same results (to rounding; cast back to the input dtype): one numba-compiled recursion
(:func:`_filter`, serial, one trajectory after the other) on scalars, in blocks of ``_BLOCK`` steps,
the same for every batch size. It computes the gyro increment of each step itself, writes the
products out on components and updates the covariance as ``P ← K R``, which equals ``(I − K)P`` and
the Joseph form for the optimal gain and, unlike ``(I − K)P``, has no cancellation when ``R ≪ P``.
Measured (2-core CPU, one torch thread, float64): batch 1 × 100 steps (1 s of streaming) 0.05 ms
per call, of which the recursion is ~15 µs and the rest argument checks and torch ↔ numpy
conversions; batch 64 × 6000 steps 0.07 s (~130–180 ns per trajectory-step at any batch size, with
or without transport); one ``step`` ~25 µs. (The former Python-float / numpy recursions: 0.45 ms
and 0.42 s.) The kernel is compiled on first use (~2 s) and cached in ``__pycache__`` (a later
process loads it in ~0.3–0.6 s, plus ~0.2 s to import numba).
"""
from __future__ import annotations

import math
from typing import Optional, Union

import numpy as np
import torch
from torch import nn

from idol_lightning.geometry import boxminus, boxplus, from_rotvec, normalize, quat_mul, to_rotmat

Tensor = torch.Tensor

_BLOCK = 4096  # fast path: steps per block (bounds its float64 temporaries)


class OrientationEKF(nn.Module):
    """Quaternion EKF with gyro prediction and orientation measurements (IDOL).

    Args:
        q_scale: process noise ``Q = q_scale·I₃`` added per step, rad² (paper: 0.005).
        init_sigma: standard deviation (rad) of the default prior ``P0 = init_sigma²·I₃``.
        transport_covariance: rotate ``P`` by the gyro increment in the prediction (see module doc).
        r_scale: factor on every measurement covariance ``R_k`` (paper: 1; see module doc).
    """

    def __init__(self, q_scale: float = 0.005, init_sigma: float = 1.0, transport_covariance: bool = False,
                 r_scale: float = 1.0):
        super().__init__()
        if not q_scale >= 0:
            raise ValueError(f"OrientationEKF: q_scale must be >= 0, got {q_scale}")
        if not init_sigma > 0:
            raise ValueError(f"OrientationEKF: init_sigma must be > 0, got {init_sigma}")
        if not (r_scale > 0 and math.isfinite(r_scale)):
            raise ValueError(f"OrientationEKF: r_scale must be finite and > 0, got {r_scale}")
        self.q_scale = float(q_scale)
        self.init_sigma = float(init_sigma)
        self.transport_covariance = bool(transport_covariance)
        self.r_scale = float(r_scale)

    def extra_repr(self) -> str:
        return (f"q_scale={self.q_scale}, init_sigma={self.init_sigma}, "
                f"transport_covariance={self.transport_covariance}, r_scale={self.r_scale}")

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
        if self.r_scale != 1.0:
            meas_R = self.r_scale * meas_R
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
        if meas_q is not None and meas_R is None:
            raise ValueError("OrientationEKF.step: meas_q given without meas_R")
        dt = torch.as_tensor(dt, dtype=gyr.dtype, device=gyr.device)
        if _fast_path_applies(x, P, gyr, dt, meas_q, meas_R):
            return self._step_fast(x, P, gyr, dt, meas_q, meas_R)
        x, P = self.predict(x, P, gyr, dt)
        if meas_q is None:
            return x, P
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
        mask = None if update_mask is None else update_mask.to(torch.bool)
        if _fast_path_applies(gyr, dt, meas_q, meas_R, q0, P0):
            return self._forward_fast(gyr, dt, meas_q, meas_R, q0, P0, mask)
        return self._forward_reference(gyr, dt, meas_q, meas_R, q0, P0, mask)

    def _forward_reference(self, gyr: Tensor, dt: Tensor, meas_q: Tensor, meas_R: Tensor, q0: Optional[Tensor],
                           P0: Optional[Tensor], mask: Optional[Tensor]) -> tuple[Tensor, Tensor]:
        """:meth:`forward` with the shared torch operations (differentiable, any device)."""
        N = gyr.shape[1]
        rotvec = gyr[:, 1:] * (dt[:, 1:, None] if dt.ndim else dt)
        dq = from_rotvec(rotvec)  # (B, N−1, 4) all increments at once
        rot = to_rotmat(dq) if self.transport_covariance else None

        x_init, P_init = self.initial_state(meas_q[:, 0])
        x = x_init if q0 is None else normalize(q0)
        P = P_init if P0 is None else P0

        xs, Ps = [], []
        for k in range(N):
            if k > 0:
                x, P = self._propagate(x, P, dq[:, k - 1], None if rot is None else rot[:, k - 1])
            x, P = self.update(x, P, meas_q[:, k], meas_R[:, k], None if mask is None else mask[:, k])
            xs.append(x)
            Ps.append(P)
        return torch.stack(xs, dim=1), torch.stack(Ps, dim=1)

    # ----------------------------------------------------------------------------------------------
    # Fast path (no gradient, CPU): float64, same results as the reference to rounding

    def _forward_fast(self, gyr: Tensor, dt: Tensor, meas_q: Tensor, meas_R: Tensor, q0: Optional[Tensor],
                      P0: Optional[Tensor], mask: Optional[Tensor]) -> tuple[Tensor, Tensor]:
        """:meth:`forward` in blocks of ``_BLOCK`` steps, the state carried from block to block."""
        B, N = gyr.shape[:2]
        x = _float64(meas_q[:, 0] if q0 is None else q0)
        x = x / np.linalg.norm(x, axis=-1, keepdims=True)
        P = np.empty((B, 3, 3))
        P[:] = self.init_sigma**2 * np.eye(3) if P0 is None else _float64(P0)
        kernel = _kernel()
        q_out = P_out = None
        for start in range(0, N, _BLOCK):
            block = slice(start, min(start + _BLOCK, N))
            n = block.stop - start
            use = np.ones((B, n), dtype=np.bool_) if mask is None else np.ascontiguousarray(mask[:, block].numpy())
            steps = np.full((B, n), float(dt)) if dt.ndim == 0 else _float64(dt[:, block])
            qs, Ps, x, P = kernel(_float64(gyr[:, block]), steps, _float64(meas_q[:, block]),
                                  _float64(meas_R[:, block]), use, x, P, self.q_scale, self.r_scale,
                                  self.transport_covariance, start > 0)
            if n == N:  # one block (streaming chunks, most recordings): no copy for float64
                return torch.from_numpy(qs).to(gyr.dtype), torch.from_numpy(Ps).to(gyr.dtype)
            if q_out is None:
                q_out = torch.empty(B, N, 4, dtype=gyr.dtype)
                P_out = torch.empty(B, N, 3, 3, dtype=gyr.dtype)
            q_out[:, block] = torch.from_numpy(qs)
            P_out[:, block] = torch.from_numpy(Ps)
        return q_out, P_out

    def _step_fast(self, x: Tensor, P: Tensor, gyr: Tensor, dt: Tensor, meas_q: Optional[Tensor],
                   meas_R: Optional[Tensor]) -> tuple[Tensor, Tensor]:
        """:meth:`step` as a one-step block of the compiled recursion."""
        B = gyr.shape[0]
        steps = np.empty((B, 1))
        steps[:, 0] = dt.detach().numpy()  # dt scalar or (B,)
        if meas_q is None:
            z, R, use = np.zeros((B, 1, 4)), np.zeros((B, 1, 3, 3)), np.zeros((B, 1), dtype=np.bool_)
        else:
            z, R, use = _float64(meas_q)[:, None], _float64(meas_R)[:, None], np.ones((B, 1), dtype=np.bool_)
        _, _, x_new, P_new = _kernel()(_float64(gyr)[:, None], steps, z, R, use, _float64(x), _float64(P),
                                       self.q_scale, self.r_scale, self.transport_covariance, True)
        return torch.from_numpy(x_new).to(x.dtype), torch.from_numpy(P_new).to(P.dtype)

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


# --------------------------------------------------------------------------------------------------
# Fast path helpers. Quaternions (w, x, y, z) as in the geometry module.


def _fast_path_applies(*tensors: Optional[Tensor]) -> bool:
    """Float32/64 CPU tensors of which none needs a gradient."""
    given = [t for t in tensors if t is not None]
    if any(t.device.type != "cpu" or t.dtype not in (torch.float32, torch.float64) for t in given):
        return False
    return not (torch.is_grad_enabled() and any(t.requires_grad for t in given))


def _float64(t: Tensor) -> np.ndarray:
    """A C-contiguous, writable float64 array of ``t`` (``t``'s own memory when it already is one): the
    kernel's argument types never change, so it is compiled once."""
    a = np.ascontiguousarray(t.detach().numpy(), dtype=np.float64)
    return a if a.flags.writeable else a.copy()


# numpy forms of quat_exp and to_rotmat (used by gyro_bias_ekf.py): the shared ones take numpy through
# torch, which costs more than the rest of a small batch's step.
def _quat_exp(h: np.ndarray) -> np.ndarray:
    """``exp((0, h)) = (cos|h|, sin|h|·h/|h|)`` for ``h (..., 3)``."""
    theta = np.linalg.norm(h, axis=-1, keepdims=True)
    sinc = np.sin(theta) / np.maximum(theta, 1e-300)  # h = 0 gives (1, 0, 0, 0)
    return np.concatenate([np.cos(theta), sinc * h], axis=-1)


def _rotmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions ``q (..., 4)``."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                     2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                     2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1
                    ).reshape(*q.shape[:-1], 3, 3)


def _filter(gyr, dt, z, R, use, x0, P0, q_scale, r_scale, transport, propagate_first):
    """The recursion for a block of ``n`` steps of ``B`` trajectories (compiled by :func:`_kernel`).

    Float64 C-contiguous arrays: ``gyr (B, n, 3)`` rad/s, ``dt (B, n)`` s, measurements ``z (B, n, 4)``
    and ``R (B, n, 3, 3)`` (scaled here by ``r_scale``; only the upper triangle is read), ``use (B, n)``
    bool (False: no update, ``z`` and ``R`` not read), the state before the block ``x0 (B, 4)``, ``P0
    (B, 3, 3)``. Step ``k`` propagates by ``gyr[:, k]·dt[:, k]`` (``k = 0`` only if ``propagate_first``),
    then updates. Returns the block's ``q (B, n, 4)``, ``P (B, n, 3, 3)`` and the final ``x (B, 4)``,
    ``P (B, 3, 3)``. ``P`` is carried as its upper triangle ``p00, p01, p02, p11, p12, p22``.
    """
    B, n = z.shape[0], z.shape[1]
    qs, Ps = np.empty((B, n, 4)), np.empty((B, n, 3, 3))
    x_end, P_end = np.empty((B, 4)), np.empty((B, 3, 3))
    for b in range(B):
        w1, x1, y1, z1 = x0[b, 0], x0[b, 1], x0[b, 2], x0[b, 3]
        p00, p01, p02, p11, p12, p22 = P0[b, 0, 0], P0[b, 0, 1], P0[b, 0, 2], P0[b, 1, 1], P0[b, 1, 2], P0[b, 2, 2]
        for k in range(n):
            if k > 0 or propagate_first:
                # x ← normalize(x ⊗ dq), dq = exp(ω·dt/2).
                step = dt[b, k]  # half the rotation vector, rounded as the reference's from_rotvec(ω·dt)
                hx, hy, hz = 0.5 * (gyr[b, k, 0] * step), 0.5 * (gyr[b, k, 1] * step), 0.5 * (gyr[b, k, 2] * step)
                theta = math.sqrt(hx * hx + hy * hy + hz * hz)
                s = math.sin(theta) / theta if theta > 0.0 else 1.0
                w2, x2, y2, z2 = math.cos(theta), s * hx, s * hy, s * hz
                w, a, c, d = (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                              w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)
                norm = math.sqrt(w * w + a * a + c * c + d * d)
                w1, x1, y1, z1 = w / norm, a / norm, c / norm, d / norm
                if transport:  # P ← rotᵀ P rot, rot the rotation matrix of dq: M = P rot, then rotᵀ M
                    r00, r01, r02 = 1 - 2 * (y2 * y2 + z2 * z2), 2 * (x2 * y2 - w2 * z2), 2 * (x2 * z2 + w2 * y2)
                    r10, r11, r12 = 2 * (x2 * y2 + w2 * z2), 1 - 2 * (x2 * x2 + z2 * z2), 2 * (y2 * z2 - w2 * x2)
                    r20, r21, r22 = 2 * (x2 * z2 - w2 * y2), 2 * (y2 * z2 + w2 * x2), 1 - 2 * (x2 * x2 + y2 * y2)
                    m00, m01, m02 = (p00 * r00 + p01 * r10 + p02 * r20, p00 * r01 + p01 * r11 + p02 * r21,
                                     p00 * r02 + p01 * r12 + p02 * r22)
                    m10, m11, m12 = (p01 * r00 + p11 * r10 + p12 * r20, p01 * r01 + p11 * r11 + p12 * r21,
                                     p01 * r02 + p11 * r12 + p12 * r22)
                    m20, m21, m22 = (p02 * r00 + p12 * r10 + p22 * r20, p02 * r01 + p12 * r11 + p22 * r21,
                                     p02 * r02 + p12 * r12 + p22 * r22)
                    p00, p01, p02 = (r00 * m00 + r10 * m10 + r20 * m20, r00 * m01 + r10 * m11 + r20 * m21,
                                     r00 * m02 + r10 * m12 + r20 * m22)
                    p11, p12 = r01 * m01 + r11 * m11 + r21 * m21, r01 * m02 + r11 * m12 + r21 * m22
                    p22 = r02 * m02 + r12 * m12 + r22 * m22
                p00, p11, p22 = p00 + q_scale, p11 + q_scale, p22 + q_scale
            if use[b, k]:
                # K = P (P + R)⁻¹ = P adj(S) / det(S).
                r00, r01, r02 = r_scale * R[b, k, 0, 0], r_scale * R[b, k, 0, 1], r_scale * R[b, k, 0, 2]
                r11, r12, r22 = r_scale * R[b, k, 1, 1], r_scale * R[b, k, 1, 2], r_scale * R[b, k, 2, 2]
                s00, s01, s02, s11, s12, s22 = p00 + r00, p01 + r01, p02 + r02, p11 + r11, p12 + r12, p22 + r22
                a00, a01, a02 = s11 * s22 - s12 * s12, s02 * s12 - s01 * s22, s01 * s12 - s02 * s11
                a11, a12, a22 = s00 * s22 - s02 * s02, s01 * s02 - s00 * s12, s00 * s11 - s01 * s01
                i = 1.0 / (s00 * a00 + s01 * a01 + s02 * a02)
                k00, k01, k02 = ((p00 * a00 + p01 * a01 + p02 * a02) * i, (p00 * a01 + p01 * a11 + p02 * a12) * i,
                                 (p00 * a02 + p01 * a12 + p02 * a22) * i)
                k10, k11, k12 = ((p01 * a00 + p11 * a01 + p12 * a02) * i, (p01 * a01 + p11 * a11 + p12 * a12) * i,
                                 (p01 * a02 + p11 * a12 + p12 * a22) * i)
                k20, k21, k22 = ((p02 * a00 + p12 * a01 + p22 * a02) * i, (p02 * a01 + p12 * a11 + p22 * a12) * i,
                                 (p02 * a02 + p12 * a12 + p22 * a22) * i)
                # Innovation z ⊟ x = 2·log(x* ⊗ z), with log's canonical sign (w ≥ 0).
                w2, x2, y2, z2 = z[b, k, 0], z[b, k, 1], z[b, k, 2], z[b, k, 3]
                w, ex, ey, ez = (w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2, w1 * x2 - x1 * w2 - y1 * z2 + z1 * y2,
                                 w1 * y2 + x1 * z2 - y1 * w2 - z1 * x2, w1 * z2 - x1 * y2 + y1 * x2 - z1 * w2)
                if w < 0.0:
                    w, ex, ey, ez = -w, -ex, -ey, -ez
                norm_v = math.sqrt(ex * ex + ey * ey + ez * ez)
                ratio = math.atan2(norm_v, w) / norm_v if norm_v > 0.0 else 1.0 / w  # = innovation / (2 v)
                vx, vy, vz = ratio * ex, ratio * ey, ratio * ez
                # x ← x ⊞ K·innovation = x ⊗ exp((0, h)), h = K·innovation/2.
                hx, hy, hz = (k00 * vx + k01 * vy + k02 * vz, k10 * vx + k11 * vy + k12 * vz,
                              k20 * vx + k21 * vy + k22 * vz)
                theta = math.sqrt(hx * hx + hy * hy + hz * hz)
                s = math.sin(theta) / theta if theta > 0.0 else 1.0
                w2, x2, y2, z2 = math.cos(theta), s * hx, s * hy, s * hz
                w1, x1, y1, z1 = (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                                  w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)
                # P ← K R (= (I − K) P for this K; no cancellation when R ≪ P), its upper triangle.
                p00, p01, p02 = (k00 * r00 + k01 * r01 + k02 * r02, k00 * r01 + k01 * r11 + k02 * r12,
                                 k00 * r02 + k01 * r12 + k02 * r22)
                p11, p12 = k10 * r01 + k11 * r11 + k12 * r12, k10 * r02 + k11 * r12 + k12 * r22
                p22 = k20 * r02 + k21 * r12 + k22 * r22
            qs[b, k, 0], qs[b, k, 1], qs[b, k, 2], qs[b, k, 3] = w1, x1, y1, z1
            Ps[b, k, 0, 0], Ps[b, k, 0, 1], Ps[b, k, 0, 2] = p00, p01, p02
            Ps[b, k, 1, 0], Ps[b, k, 1, 1], Ps[b, k, 1, 2] = p01, p11, p12
            Ps[b, k, 2, 0], Ps[b, k, 2, 1], Ps[b, k, 2, 2] = p02, p12, p22
        x_end[b, 0], x_end[b, 1], x_end[b, 2], x_end[b, 3] = w1, x1, y1, z1
        P_end[b, 0, 0], P_end[b, 0, 1], P_end[b, 0, 2] = p00, p01, p02
        P_end[b, 1, 0], P_end[b, 1, 1], P_end[b, 1, 2] = p01, p11, p12
        P_end[b, 2, 0], P_end[b, 2, 1], P_end[b, 2, 2] = p02, p12, p22
    return qs, Ps, x_end, P_end


_compiled = None


def _kernel():
    """:func:`_filter` compiled by numba on first use (numba is imported only then: most users of this
    module never need it). ``cache=True`` stores the machine code in ``__pycache__``, so later
    processes load it instead of compiling."""
    global _compiled
    if _compiled is None:
        import numba

        _compiled = numba.njit(cache=True, nogil=True)(_filter)
    return _compiled
