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

Smooth gate (``gate_softness = τ > 0``): the inflation ``max(u, 1)`` of ``u = d²/g`` has a kink at
the gate, where its derivative jumps from 0 to 1/g. With ``τ > 0`` it is replaced by the softplus
``1 + τ·log(1 + exp((u − 1)/τ))``, smooth in ``u`` (so in OrientNet's ``q_k`` and ``Σ_k``), within
``τ·log 2`` of ``max(u, 1)`` everywhere and equal to it as ``τ → 0``; ``τ = 0`` is the kinked soft
gate above. The inflation, not a weight on the update, is what is smoothed: the update stays a
Kalman update with a (larger) ``R_k``, so ``P`` stays consistent with the gain that was used, and an
outlier still moves the state by a bounded amount rather than by zero or by all of it.

Accelerometer tilt update (``accel_sigma``, optional; beyond the paper and the OrientNet EKF): at a
step whose specific force ``a_k`` (m/s², device frame) has a norm within ``accel_gate`` of ``g`` (the
device is not accelerating much, and no axis is clipped: a clipped axis alone is ≥ 2 g), a second
update takes ``a_k`` as a measurement of gravity in the device frame::

    h = Rᵀ·[0, 0, g]  (R = R(x), device → world, z up),   H = [[h]×, 0],   R_a = accel_sigma²·I₃
    [δθ, δb] = K (a_k − h),   K = P Hᵀ (H P Hᵀ + R_a)⁻¹,   P ← (I − K H) P

(``h(x ⊞ δθ) ≈ h + [h]× δθ`` for the right perturbation ``x ⊞ δθ``). ``H`` is blind to a rotation
about the vertical, so the update corrects the tilt and leaves the heading to OrientNet; the phone's
own fusion and every classical filter take their tilt from the accelerometer in this way, where
OrientNet's tilt comes from a network (7–10° on a real phone against the rotation vector's 1.8°,
docs/real_phones.md). ``accel_sigma`` is a per-axis σ, m/s², that covers the body's own acceleration
at the accepted steps (treated as white noise: at 100 Hz a σ of a few m/s² still pulls firmly).
The update is in :class:`GyroBiasEKF` only (evaluation); :class:`DifferentiableGyroBiasEKF` has none.

At ``k = 0`` the prior ``(q_0 measured, b = 0)``, ``P0 = diag(init_sigma²·I₃, bias_sigma²·I₃)`` is
updated with measurement 0. With ``bias_sigma = bias_walk = 0`` the bias stays exactly 0: the
filter without a bias state (the paper's EKF with the covariance transported by the gyro increment),
which the gate can still be given. :class:`GyroBiasEKF` is batched over trajectories on numpy
float64, without gradient (evaluation). :class:`DifferentiableGyroBiasEKF` is the same filter on
torch tensors, differentiable in OrientNet's ``q_k`` and ``Σ_k`` (and the gyro), for training end to
end (``modules/joint_module.py``); where no gradient is needed on the CPU it runs
:class:`GyroBiasEKF` instead (the same results to float64 rounding; ``tests/test_gyro_bias_ekf.py``).

Every setting is a number or one value per sequence of the batch, so a grid of settings runs as
one batched call on copies of a trajectory: a step costs about the same for 1 sequence as for 16
(numpy's per-call overhead dominates), which is what makes a validation grid search affordable.
"""
from __future__ import annotations

from typing import Optional, Sequence, Union

import numpy as np
import torch
from torch import nn

from idol_lightning.data.idol_layout import STANDARD_GRAVITY
from idol_lightning.filters.orientation_ekf import _fast_path_applies, _quat_exp, _rotmat
from idol_lightning.filters.tlio_ekf import _skew_batch
from idol_lightning.geometry import boxminus, boxplus, from_rotvec, normalize, quat_mul, to_rotmat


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


Setting = Union[float, Sequence[float], np.ndarray]  # a number, or one value per sequence of a batch


def inflation(u: np.ndarray, softness: Union[float, np.ndarray]) -> np.ndarray:
    """The gate's factor on ``R_k`` at ``u = d²/g``: ``max(u, 1)`` where ``softness`` is 0, else
    ``1 + τ·log(1 + exp((u − 1)/τ))`` with ``τ = softness`` (the module doc's smooth gate)."""
    tau = np.where(softness > 0, softness, 1.0)
    return np.where(softness > 0, 1.0 + tau * np.logaddexp(0.0, (u - 1.0) / tau), np.maximum(u, 1.0))


def _setting(name: str, value: Setting, positive: bool, infinite: bool = False) -> Union[float, np.ndarray]:
    """``value`` as a float (a number) or a 1-D float array (one per sequence), checked: finite
    (or +inf where ``infinite``) and ``> 0`` (``positive``) or ``>= 0``."""
    array = np.asarray(value, dtype=np.float64)
    ok = (array > 0 if positive else array >= 0) & (np.isfinite(array) | (infinite & (array == np.inf)))
    if array.ndim > 1 or array.size == 0 or not ok.all():
        raise ValueError(f"GyroBiasEKF: {name} must be finite and {'> 0' if positive else '>= 0'} "
                         f"(a number or one value per sequence), got {value}")
    return float(array) if array.ndim == 0 else array


def _shown(value: Union[None, float, np.ndarray]) -> str:
    return str(value) if value is None else f"{value:g}" if isinstance(value, float) else f"[{len(value)} values]"


def _per_sequence(name: str, value: Union[float, np.ndarray], batch: int) -> np.ndarray:
    """``value`` broadcast to ``(batch,)``; a sequence of another length is an error."""
    if isinstance(value, np.ndarray) and len(value) != batch:
        raise ValueError(f"GyroBiasEKF: {name} has {len(value)} values for a batch of {batch} sequences")
    return np.broadcast_to(value, (batch,))


class GyroBiasEKF:
    """Quaternion EKF with a gyro-bias state (see the module doc).

    Each argument is a number, or a 1-D sequence with one value per sequence of the batch filtered
    by :meth:`__call__` (a grid of settings in one call).

    Args:
        q_scale: orientation process noise per step, rad² (the paper's ``Q`` without a bias state: 0.005).
        bias_walk: bias random-walk variance per step, (rad/s)².
        bias_sigma: prior σ of each bias component, rad/s (a phone gyro's turn-on bias: ~0.01–0.03;
            0 with ``bias_walk = 0``: no bias state).
        r_scale: factor on every measurement covariance.
        init_sigma: prior σ of the orientation about the first measurement, rad.
        gate: soft χ² gate on the innovation's squared Mahalanobis distance (see the module doc),
            or None for the plain Gaussian update (``inf`` for one sequence of the batch: no gate there).
        gate_softness: ``τ`` of the smooth gate (see the module doc; dimensionless, relative to the
            gate); 0 is the kinked ``max(d²/g, 1)``.
        accel_sigma: σ of the accelerometer tilt update per axis, m/s² (see the module doc), or None
            for no such update (``inf`` for one sequence of the batch: none there); with it,
            :meth:`__call__` needs ``acc``.
        accel_gate: the update is made only where ``|‖a_k‖ − g| ≤ accel_gate`` (m/s²; ``inf``: always).
        gravity: ``g``, m/s².
    """

    def __init__(self, q_scale: Setting = 1e-7, bias_walk: Setting = 1e-10, bias_sigma: Setting = 0.02,
                 r_scale: Setting = 1.0, init_sigma: Setting = 1.0, gate: Optional[Setting] = None,
                 gate_softness: Setting = 0.0, accel_sigma: Optional[Setting] = None, accel_gate: Setting = 1.0,
                 gravity: float = STANDARD_GRAVITY) -> None:
        self.q_scale = _setting("q_scale", q_scale, positive=False)
        self.bias_walk = _setting("bias_walk", bias_walk, positive=False)
        self.bias_sigma = _setting("bias_sigma", bias_sigma, positive=False)
        self.r_scale = _setting("r_scale", r_scale, positive=True)
        self.init_sigma = _setting("init_sigma", init_sigma, positive=True)
        self.gate = None if gate is None else _setting("gate", gate, positive=True, infinite=True)
        self.gate_softness = _setting("gate_softness", gate_softness, positive=False)
        self.accel_sigma = None if accel_sigma is None else _setting("accel_sigma", accel_sigma, positive=True,
                                                                     infinite=True)
        self.accel_gate = _setting("accel_gate", accel_gate, positive=False, infinite=True)
        self.gravity = float(_setting("gravity", gravity, positive=True))

    def __repr__(self) -> str:
        shown = ", ".join(f"{k}={_shown(getattr(self, k))}"
                          for k in ("q_scale", "bias_walk", "bias_sigma", "r_scale", "init_sigma", "gate",
                                    "gate_softness", "accel_sigma", "accel_gate"))
        return f"GyroBiasEKF({shown})"

    def __call__(self, gyr: np.ndarray, dt: np.ndarray, meas_q: np.ndarray, meas_R: np.ndarray,
                 update_mask: Optional[np.ndarray] = None, acc: Optional[np.ndarray] = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Filter ``B`` sequences of ``N`` steps.

        ``gyr (B, N, 3)`` rad/s (``gyr[:, k]`` propagates ``k−1 → k``), ``dt (B, N)`` s, ``meas_q (B,
        N, 4)``, ``meas_R (B, N, 3, 3)`` rad², ``update_mask (B, N)`` bool (False: no OrientNet update),
        ``acc (B, N, 3)`` m/s² specific force in the device frame (required with ``accel_sigma``, else
        not read). Returns orientations ``(B, N, 4)``, their covariance ``P_θθ (B, N, 3, 3)`` and the
        bias ``(B, N, 3)``.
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
        tilt = None
        if self.accel_sigma is not None:
            if acc is None or np.shape(acc) != (B, N, 3):
                raise ValueError(f"GyroBiasEKF: accel_sigma is set, so acc must be {(B, N, 3)}, got "
                                 f"{None if acc is None else np.shape(acc)}")
            acc = np.asarray(acc, dtype=np.float64)
            sigma = _per_sequence("accel_sigma", self.accel_sigma, B)
            gate_a = _per_sequence("accel_gate", self.accel_gate, B)[:, None]
            near_g = np.abs(np.linalg.norm(acc, axis=-1) - self.gravity) <= gate_a
            tilt = near_g & np.isfinite(sigma)[:, None] & np.isfinite(acc).all(-1)  # (B, N) steps updated
            R_acc = np.where(np.isfinite(sigma), sigma, 1.0)[:, None, None] ** 2 * np.eye(3)
        q_out, P_out, b_out = np.empty((B, N, 4)), np.empty((B, N, 3, 3)), np.empty((B, N, 3))
        if N == 0:
            return q_out, P_out, b_out
        q_scale, bias_walk, bias_sigma, r_scale, init_sigma = (
            _per_sequence(k, getattr(self, k), B) for k in ("q_scale", "bias_walk", "bias_sigma", "r_scale", "init_sigma"))
        gate = None if self.gate is None else _per_sequence("gate", self.gate, B)[:, None, None]
        softness = _per_sequence("gate_softness", self.gate_softness, B)[:, None, None]
        first = np.where(use[:, :1], meas_q[:, 0], np.array([1.0, 0.0, 0.0, 0.0]))
        x = first / np.linalg.norm(first, axis=-1, keepdims=True)
        b = np.zeros((B, 3))
        eye3, eye6 = np.eye(3), np.eye(6)
        P = np.zeros((B, 6, 6))
        P[:, :3, :3] = (init_sigma**2)[:, None, None] * eye3
        P[:, 3:, 3:] = (bias_sigma**2)[:, None, None] * eye3
        Q = np.zeros((B, 6, 6))
        Q[:, :3, :3] = q_scale[:, None, None] * eye3
        Q[:, 3:, 3:] = bias_walk[:, None, None] * eye3
        r_scale = r_scale[:, None, None]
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
                R = r_scale * np.where(use[:, k, None, None], meas_R[:, k], eye3)
                z = np.where(use[:, k, None], meas_q[:, k], x)
                innovation = _boxminus(z, x)[..., None]
                S = P[:, :3, :3] + R
                if gate is not None:
                    d2 = innovation.transpose(0, 2, 1) @ np.linalg.solve(S, innovation)  # (B, 1, 1)
                    S = P[:, :3, :3] + inflation(d2 / gate, softness) * R
                K = np.linalg.solve(S, P[:, :3, :]).transpose(0, 2, 1)  # (B, 6, 3) = P Hᵀ S⁻¹
                K = K * use[:, k, None, None]
                d = (K @ innovation)[..., 0]
                x = _quat_mul(x, _quat_exp(0.5 * d[:, :3]))
                b = b + d[:, 3:]
                P = P - K @ P[:, :3, :]
                P = 0.5 * (P + P.transpose(0, 2, 1))
            if tilt is not None and tilt[:, k].any():
                x, b, P = self._tilt_update(x, b, P, acc[:, k], tilt[:, k], R_acc)
            q_out[:, k], P_out[:, k], b_out[:, k] = x, P[:, :3, :3], b
        return q_out, P_out, b_out

    def _tilt_update(self, x: np.ndarray, b: np.ndarray, P: np.ndarray, a: np.ndarray, take: np.ndarray,
                     R_acc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The accelerometer update of one step (module doc) where ``take (B,)``; unchanged elsewhere."""
        h = self.gravity * _rotmat(x)[:, 2, :]  # Rᵀ·[0, 0, g], the device frame
        H = _skew_batch(h)  # [h]×, the orientation block of H
        HP = H @ P[:, :3, :]  # (B, 3, 6)
        S = HP[:, :, :3] @ H.transpose(0, 2, 1) + R_acc
        K = np.linalg.solve(S, HP).transpose(0, 2, 1) * take[:, None, None]  # (B, 6, 3) = P Hᵀ S⁻¹
        d = (K @ (a - h)[..., None])[..., 0]
        P = P - K @ HP
        return _quat_mul(x, _quat_exp(0.5 * d[:, :3])), b + d[:, 3:], 0.5 * (P + P.transpose(0, 2, 1))


class DifferentiableGyroBiasEKF(nn.Module):
    """:class:`GyroBiasEKF` on torch tensors, differentiable (see the module doc), one setting for the
    whole batch. Arguments as :class:`GyroBiasEKF`'s (numbers); ``gate_softness > 0`` makes the gate
    smooth, so the gradient has no jump where an innovation crosses it.

    The reference path takes each step as a few dozen batched torch operations (any device, float32
    or float64). Without a gradient on the CPU, :meth:`forward` and :meth:`states` run
    :class:`GyroBiasEKF` (numpy float64) and cast back to the input's dtype.
    """

    def __init__(self, q_scale: float = 1e-7, bias_walk: float = 1e-10, bias_sigma: float = 0.02,
                 r_scale: float = 1.0, init_sigma: float = 1.0, gate: Optional[float] = None,
                 gate_softness: float = 0.0) -> None:
        super().__init__()
        values = {"q_scale": q_scale, "bias_walk": bias_walk, "bias_sigma": bias_sigma, "r_scale": r_scale,
                  "init_sigma": init_sigma, "gate": gate, "gate_softness": gate_softness}
        for name, value in values.items():
            if value is not None and np.ndim(value) != 0:
                raise ValueError(f"DifferentiableGyroBiasEKF: {name} must be one number, got {value}")
        self.numpy_filter = GyroBiasEKF(**values)  # checks the values
        for name, value in values.items():
            setattr(self, name, None if value is None else float(value))

    def extra_repr(self) -> str:
        return repr(self.numpy_filter)[len("GyroBiasEKF("):-1]

    def forward(self, gyr: torch.Tensor, dt: torch.Tensor, meas_q: torch.Tensor, meas_R: torch.Tensor,
                update_mask: Optional[torch.Tensor] = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Orientations ``(B, N, 4)`` and ``P_θθ (B, N, 3, 3)`` rad² (the call of
        :class:`~idol_lightning.filters.orientation_ekf.OrientationEKF`); :meth:`states` adds the bias."""
        q, P, _ = self.states(gyr, dt, meas_q, meas_R, update_mask)
        return q, P

    def states(self, gyr: torch.Tensor, dt: torch.Tensor, meas_q: torch.Tensor, meas_R: torch.Tensor,
               update_mask: Optional[torch.Tensor] = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Filter ``B`` sequences of ``N`` steps: shapes and units as :meth:`GyroBiasEKF.__call__`
        (``dt`` may be a scalar); returns orientations ``(B, N, 4)``, ``P_θθ (B, N, 3, 3)`` rad² and
        the bias ``(B, N, 3)`` rad/s."""
        dt = torch.as_tensor(dt, dtype=gyr.dtype, device=gyr.device)
        if gyr.ndim != 3 or gyr.shape[-1] != 3:
            raise ValueError(f"DifferentiableGyroBiasEKF: gyr must be (B, N, 3), got {tuple(gyr.shape)}")
        B, N = gyr.shape[:2]
        dt = dt.expand(B, N) if dt.ndim == 0 else dt
        for name, array, shape in (("dt", dt, (B, N)), ("meas_q", meas_q, (B, N, 4)),
                                   ("meas_R", meas_R, (B, N, 3, 3))):
            if tuple(array.shape) != shape:
                raise ValueError(f"DifferentiableGyroBiasEKF: {name} must be {shape}, got {tuple(array.shape)}")
        if update_mask is not None and tuple(update_mask.shape) != (B, N):
            raise ValueError(f"DifferentiableGyroBiasEKF: update_mask must be {(B, N)}, got {tuple(update_mask.shape)}")
        if _fast_path_applies(gyr, dt, meas_q, meas_R):
            mask = None if update_mask is None else update_mask.detach().cpu().numpy().astype(bool)
            out = self.numpy_filter(*(t.detach().double().numpy() for t in (gyr, dt, meas_q, meas_R)), update_mask=mask)
            return tuple(torch.from_numpy(a).to(gyr.dtype) for a in out)
        return self._reference(gyr, dt, meas_q, meas_R, update_mask)

    def _reference(self, gyr, dt, meas_q, meas_R, update_mask):
        """:meth:`states` with torch operations (differentiable, any device)."""
        B, N = gyr.shape[:2]
        like = {"dtype": gyr.dtype, "device": gyr.device}
        eye3 = torch.eye(3, **like)
        use = torch.ones(B, N, dtype=torch.bool, device=gyr.device) if update_mask is None else update_mask.bool()
        first = torch.where(use[:, :1], meas_q[:, 0], torch.tensor([1.0, 0.0, 0.0, 0.0], **like))
        x, b = normalize(first), torch.zeros(B, 3, **like)
        P = torch.block_diag(self.init_sigma**2 * eye3, self.bias_sigma**2 * eye3).expand(B, 6, 6)
        Q = torch.block_diag(self.q_scale * eye3, self.bias_walk * eye3)
        lower = torch.cat([torch.zeros(3, 3, **like), eye3], -1).expand(B, 3, 6)  # F's bias rows [0, I]
        qs, Ps, bs = [], [], []
        if N == 0:
            return gyr.new_zeros(B, 0, 4), gyr.new_zeros(B, 0, 3, 3), gyr.new_zeros(B, 0, 3)
        for k in range(N):
            if k:
                dq = from_rotvec((gyr[:, k] - b) * dt[:, k, None])
                x = normalize(quat_mul(x, dq))
                upper = torch.cat([to_rotmat(dq).transpose(-1, -2), -dt[:, k, None, None] * eye3], -1)
                F = torch.cat([upper, lower], -2)  # [[Rᵀ, −dt·I], [0, I]]
                P = F @ P @ F.transpose(-1, -2) + Q
            x, b, P = self._update(x, b, P, meas_q[:, k], meas_R[:, k], use[:, k], eye3)
            qs.append(x)
            Ps.append(P[:, :3, :3])
            bs.append(b)
        return torch.stack(qs, 1), torch.stack(Ps, 1), torch.stack(bs, 1)

    def _update(self, x, b, P, z, R, use, eye3):
        """The measurement update of one step (state unchanged where ``use`` is False; the masked
        measurement is never read, so NaNs there reach neither values nor gradients)."""
        keep = use[:, None, None]
        R = self.r_scale * torch.where(keep, R, eye3)
        innovation = boxminus(torch.where(use[:, None], z, x.detach()), x)[..., None]  # (B, 3, 1)
        S = P[:, :3, :3] + R
        if self.gate is not None:
            d2 = (innovation * torch.linalg.solve(S, innovation)).sum((-2, -1))[:, None, None]
            u, tau = d2 / self.gate, self.gate_softness
            factor = 1.0 + tau * torch.logaddexp(torch.zeros_like(u), (u - 1.0) / tau) if tau > 0 else \
                torch.clamp_min(u, 1.0)
            S = P[:, :3, :3] + factor * R
        K = torch.linalg.solve(S, P[:, :3, :]).transpose(-1, -2) * keep  # (B, 6, 3) = P Hᵀ S⁻¹
        d = (K @ innovation)[..., 0]
        P = P - K @ P[:, :3, :]
        return boxplus(x, d[:, :3]), b + d[:, 3:], 0.5 * (P + P.transpose(-1, -2))
