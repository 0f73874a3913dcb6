"""IDOL's quaternion EKF with the gyroscope bias as three more states (beyond the paper).

The paper's filter (``orientation_ekf.py``) propagates with the raw gyro, so a turn-on bias
``b`` (rad/s) turns into a heading drift of ``b·t`` that only the network's measurements can pull
back; with a small process noise they pull slowly, with a large one the network's own errors come
through. Estimating the bias from the network's measurements removes that trade-off: between
measurements the state coasts on the *corrected* gyro, so the filter can trust the gyro for much
longer (magnetically distorted stretches, fast rotations) and still stays unbiased.

Error state ``δ = [δθ, δb]`` (rad in the device frame, rad/s), ``x_true = x ⊞ δθ``,
``b_true = b + δb``. Step ``k`` (``k ≥ 1``)::

    predict   ω̂ = ω_k − b,   x ← x ⊗ exp(ω̂·dt_k/2)
              F = [[Rᵀ, −dt_k·I], [0, I]]  (R: rotation of the increment)
              P ← F P Fᵀ + diag(q_scale·I₃, bias_walk·I₃)        (rad², (rad/s)² per step)
    update    H = [I₃, 0],  S = P_θθ + r_scale·R_k,  K = P Hᵀ S⁻¹
              [δθ, δb] = K (q_k ⊟ x),  x ← x ⊞ δθ,  b ← b + δb,  P ← (I − K H) P (symmetrised)

Outlier gate (``gate``, optional): OrientNet's errors are heavy-tailed (heading excursions of up to
a radian for a second or two where the building's field is distorted), which a Gaussian update
follows. With ``gate = g``, a measurement whose innovation ``ν = q_k ⊟ x`` lies at a squared
Mahalanobis distance ``d² = νᵀ S⁻¹ ν > g`` gets its covariance inflated, ``R_k ← (d²/g)·R_k``, before
the gain is computed: a soft χ² gate (``g = 16.27`` is χ²₃'s 99.9 % quantile). An outlier then
pulls the state about as far as a measurement at the gate would, and a persistent disagreement
(a wrong start) is still followed, slowly, so the filter cannot lock itself out the way a hard
gate that drops measurements can.

At ``k = 0`` the prior ``(q_0 measured, b = 0)``, ``P0 = diag(init_sigma²·I₃, bias_sigma²·I₃)`` is
updated with measurement 0. Batched over trajectories on numpy float64, no gradient: it is an
evaluation-time filter (the paper's EKF is the one that also runs inside training).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from idol_lightning.filters.orientation_ekf import _quat_exp, _rotmat


# numpy forms (the geometry module's take numpy through torch, which costs more than a whole filter
# step here); exp and the rotation matrix are the paper EKF's fast-path helpers.
def _quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton products of ``(B, 4)`` scalar-first quaternions."""
    pw, px, py, pz = p.T
    qw, qx, qy, qz = q.T
    return np.stack([pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw], axis=-1)


def _boxminus(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """``q1 ⊟ q2 = 2·log(q2⁻¹ ⊗ q1)`` (rad), the shorter way round."""
    conj = q2 * np.array([1.0, -1.0, -1.0, -1.0])
    e = _quat_mul(conj, q1)
    e = np.where(e[:, :1] < 0, -e, e)
    norm_v = np.linalg.norm(e[:, 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(norm_v, e[:, :1])
    return e[:, 1:] * np.where(norm_v > 1e-300, angle / np.maximum(norm_v, 1e-300), 2.0)


class GyroBiasEKF:
    """Quaternion EKF with a gyro-bias state (see the module doc).

    Args:
        q_scale: orientation process noise per step, rad² (the paper's ``Q`` without a bias state: 0.005).
        bias_walk: bias random-walk variance per step, (rad/s)².
        bias_sigma: prior σ of each bias component, rad/s (a phone gyro's turn-on bias: ~0.01–0.03).
        r_scale: factor on every measurement covariance.
        init_sigma: prior σ of the orientation about the first measurement, rad.
        gate: soft χ² gate on the innovation's squared Mahalanobis distance (see the module doc),
            or None for the plain Gaussian update.
    """

    def __init__(self, q_scale: float = 1e-7, bias_walk: float = 1e-10, bias_sigma: float = 0.02,
                 r_scale: float = 1.0, init_sigma: float = 1.0, gate: Optional[float] = None) -> None:
        for name, value, positive in (("q_scale", q_scale, False), ("bias_walk", bias_walk, False),
                                      ("bias_sigma", bias_sigma, True), ("r_scale", r_scale, True),
                                      ("init_sigma", init_sigma, True), ("gate", 1.0 if gate is None else gate, True)):
            if not (math.isfinite(value) and (value > 0 if positive else value >= 0)):
                raise ValueError(f"GyroBiasEKF: {name} must be finite and {'> 0' if positive else '>= 0'}, got {value}")
        self.q_scale, self.bias_walk, self.bias_sigma = float(q_scale), float(bias_walk), float(bias_sigma)
        self.r_scale, self.init_sigma = float(r_scale), float(init_sigma)
        self.gate = None if gate is None else float(gate)

    def __repr__(self) -> str:
        return (f"GyroBiasEKF(q_scale={self.q_scale:g}, bias_walk={self.bias_walk:g}, bias_sigma={self.bias_sigma:g}, "
                f"r_scale={self.r_scale:g}, init_sigma={self.init_sigma:g}, gate={self.gate})")

    def __call__(self, gyr: np.ndarray, dt: np.ndarray, meas_q: np.ndarray, meas_R: np.ndarray,
                 update_mask: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Filter ``B`` sequences of ``N`` steps.

        ``gyr (B, N, 3)`` rad/s (``gyr[:, k]`` propagates ``k−1 → k``), ``dt (B, N)`` s, ``meas_q (B,
        N, 4)``, ``meas_R (B, N, 3, 3)`` rad², ``update_mask (B, N)`` bool (False: no update). Returns
        orientations ``(B, N, 4)``, their covariance ``P_θθ (B, N, 3, 3)`` and the bias ``(B, N, 3)``.
        """
        gyr, dt = np.asarray(gyr, dtype=np.float64), np.asarray(dt, dtype=np.float64)
        meas_q, meas_R = np.asarray(meas_q, dtype=np.float64), np.asarray(meas_R, dtype=np.float64)
        if gyr.ndim != 3 or gyr.shape[-1] != 3:
            raise ValueError(f"GyroBiasEKF: gyr must be (B, N, 3), got {gyr.shape}")
        B, N = gyr.shape[:2]
        for name, array, shape in (("dt", dt, (B, N)), ("meas_q", meas_q, (B, N, 4)), ("meas_R", meas_R, (B, N, 3, 3))):
            if array.shape != shape:
                raise ValueError(f"GyroBiasEKF: {name} must be {shape}, got {array.shape}")
        use = np.ones((B, N), dtype=bool) if update_mask is None else np.asarray(update_mask, dtype=bool)
        if use.shape != (B, N):
            raise ValueError(f"GyroBiasEKF: update_mask must be {(B, N)}, got {use.shape}")
        q_out, P_out, b_out = np.empty((B, N, 4)), np.empty((B, N, 3, 3)), np.empty((B, N, 3))
        if N == 0:
            return q_out, P_out, b_out
        first = np.where(use[:, :1], meas_q[:, 0], np.array([1.0, 0.0, 0.0, 0.0]))
        x = first / np.linalg.norm(first, axis=-1, keepdims=True)
        b = np.zeros((B, 3))
        P = np.zeros((B, 6, 6))
        P[:, :3, :3] = self.init_sigma**2 * np.eye(3)
        P[:, 3:, 3:] = self.bias_sigma**2 * np.eye(3)
        Q = np.diag([self.q_scale] * 3 + [self.bias_walk] * 3)
        eye3, eye6 = np.eye(3), np.eye(6)
        for k in range(N):
            if k:
                dq = _quat_exp(0.5 * (gyr[:, k] - b) * dt[:, k, None])
                x = _quat_mul(x, dq)
                x /= np.linalg.norm(x, axis=-1, keepdims=True)
                F = np.broadcast_to(eye6, (B, 6, 6)).copy()
                F[:, :3, :3] = _rotmat(dq).transpose(0, 2, 1)
                F[:, :3, 3:] = -dt[:, k, None, None] * eye3
                P = F @ P @ F.transpose(0, 2, 1) + Q
            if use[:, k].any():
                R = self.r_scale * np.where(use[:, k, None, None], meas_R[:, k], eye3)
                z = np.where(use[:, k, None], meas_q[:, k], x)
                innovation = _boxminus(z, x)[..., None]
                S = P[:, :3, :3] + R
                if self.gate is not None:
                    d2 = (innovation.transpose(0, 2, 1) @ np.linalg.solve(S, innovation))[:, 0, 0]
                    S = P[:, :3, :3] + np.maximum(d2 / self.gate, 1.0)[:, None, None] * R
                K = np.linalg.solve(S, P[:, :3, :]).transpose(0, 2, 1)  # (B, 6, 3) = P Hᵀ S⁻¹
                K = K * use[:, k, None, None]
                d = (K @ innovation)[..., 0]
                x = _quat_mul(x, _quat_exp(0.5 * d[:, :3]))
                b = b + d[:, 3:]
                P = P - K @ P[:, :3, :]
                P = 0.5 * (P + P.transpose(0, 2, 1))
            q_out[:, k], P_out[:, k], b_out[:, k] = x, P[:, :3, :3], b
        return q_out, P_out, b_out
