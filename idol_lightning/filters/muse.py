"""MUSE orientation (Shen, Gowda, Roy Choudhury, MobiCom 2018, "Closing the gaps in inertial motion
tracking"), implemented from the paper's description.

Gyro integration is the backbone. During motion it is corrected towards the magnetometer only (the
paper found the field direction more reliable than gravity, which motion corrupts); while the device
is detected static it is corrected towards the full gravity + magnetometer orientation (TRIAD).
Both corrections blend towards a target orientation in the tangent space::

    q ← q ⊞ α (q_target ⊟ q),        α = 1 − exp(−dt/τ)

- static: ``q_target`` is the TRIAD orientation of (acc, mag) (3 degrees of freedom);
- moving: ``q_target = r ⊗ q`` with ``r`` the smallest world-frame rotation taking the measured
  field ``q ⊗ m̂`` onto the reference field ``m_ref`` (2 degrees of freedom; the rotation about the
  field stays the gyro's until the next static period).

World frame: the filter's own, z up and y along magnetic north (x east), fixed by the initial
orientation, the TRIAD of the mean of the first ``init_window`` s; ``m_ref`` is the initial field
direction in it. Compare with ground truth after aligning once by the initial orientation.

Speed: the recursion is written as ``q_k = W_k ⊗ G_k`` with ``G_k`` the plain gyro integration and
``u_k = G_k ⊗ m̂_k`` computed vectorised; only the correction ``W`` is recursive. It is applied at
``correction_rate_hz`` (blocks of ``M`` samples, ``α`` for ``M·dt``) on the block's summed field
``Σ u_k`` and mean static target, which differs from per-sample correction by ``O(α²)`` and lets the
scalar loop (``math``) run on ``N/M`` steps; every sample of block ``j`` gets ``W_j`` (the block's
correction: a lookahead below one correction period). ``correction_rate_hz=None`` corrects at every
sample (``M = 1``, the exact per-sample recursion).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from idol_lightning.filters.classical import check_imu_inputs
from idol_lightning.geometry import from_rotmat, integrate_gyro, normalize, quat_conj, quat_mul, quat_rotate


@dataclass(frozen=True)
class MuseParams:
    """MUSE tuning. Times in s, so the behaviour does not depend on the sample rate."""

    tau_mag: float = 1.0  # time constant of the magnetometer-only correction during motion
    tau_static: float = 0.2  # time constant of the gravity + magnetometer correction at rest
    static_window: float = 0.3  # every sample of this trailing window must look static
    static_acc_tol: float = 0.3  # m/s², bound on | |acc| − gravity |
    static_gyr_tol: float = 0.15  # rad/s, bound on |gyr|
    init_window: float = 0.1  # averaged for the initial orientation and the field reference
    gravity: float = 9.80665  # m/s²
    correction_rate_hz: Optional[float] = 25.0  # None: correct at every sample

    def __post_init__(self) -> None:
        for name in ("tau_mag", "tau_static", "static_window", "static_acc_tol", "static_gyr_tol",
                     "init_window", "gravity"):
            if not getattr(self, name) > 0:
                raise ValueError(f"MuseParams: '{name}' must be > 0, got {getattr(self, name)}")
        if self.correction_rate_hz is not None and not self.correction_rate_hz > 0:
            raise ValueError(f"MuseParams: 'correction_rate_hz' must be > 0 or None, got {self.correction_rate_hz}")


def triad(acc: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """Orientation ``(…,4)`` device → (x east, y magnetic north, z up) from specific force and field."""
    up = acc / np.linalg.norm(acc, axis=-1, keepdims=True)
    east = np.cross(mag, up)
    east /= np.linalg.norm(east, axis=-1, keepdims=True)
    north = np.cross(up, east)
    # Rows are the world axes in device coordinates: v_world = R @ v_device.
    return from_rotmat(np.stack([east, north, up], axis=-2))


def static_mask(acc: np.ndarray, gyr: np.ndarray, rate_hz: float, params: MuseParams) -> np.ndarray:
    """``(N,)`` bool: the trailing ``static_window`` has |acc| ≈ g and a small rate throughout."""
    calm = (np.abs(np.linalg.norm(acc, axis=1) - params.gravity) < params.static_acc_tol) & (
        np.linalg.norm(gyr, axis=1) < params.static_gyr_tol)
    w = max(1, int(round(params.static_window * rate_hz)))
    restless = np.concatenate([[0], np.cumsum(~calm)])
    start = np.maximum(np.arange(1, len(calm) + 1) - w, 0)
    full = np.arange(1, len(calm) + 1) >= w
    return full & (restless[1:] - restless[start] == 0)


def muse(acc, gyr, mag, rate_hz: float, params: MuseParams = MuseParams()) -> np.ndarray:
    """MUSE orientation ``q (N,4)``, device → the filter's world frame (see module doc).

    ``acc (N,3)`` specific force m/s², ``gyr (N,3)`` rad/s, ``mag (N,3)`` calibrated field (any unit),
    at ``rate_hz``. ``gyr[k]`` propagates sample ``k−1 → k``.
    """
    acc, gyr, mag = check_imu_inputs("muse", acc, gyr, mag, rate_hz)
    if mag is None:
        raise ValueError("muse: 'mag' is required (MUSE is magnetometer-corrected)")
    for name, a in (("acc", acc), ("mag", mag)):
        if (np.linalg.norm(a, axis=1) == 0).any():
            raise ValueError(f"muse: '{name}' has all-zero samples (no direction)")
    n, dt = len(acc), 1.0 / float(rate_hz)
    m_hat = mag / np.linalg.norm(mag, axis=1, keepdims=True)
    n0 = min(n, max(1, int(round(params.init_window * rate_hz))))
    q0 = triad(acc[:n0].mean(0), m_hat[:n0].mean(0))
    m_ref = quat_rotate(q0, m_hat[:n0].mean(0))
    m_ref /= np.linalg.norm(m_ref)

    G = integrate_gyro(np.array([1.0, 0.0, 0.0, 0.0]), gyr[1:], dt)  # device → gyro frame at sample 0
    u = quat_rotate(G, m_hat)[1:]  # field in the gyro frame
    static = static_mask(acc, gyr, rate_hz, params)[1:]
    T = np.zeros((n - 1, 4))  # static targets for W: q_target ⊗ G⁻¹ (static rows only)
    if static.any():
        T[static] = quat_mul(triad(acc[1:][static], m_hat[1:][static]), quat_conj(G[1:][static]))

    # Blocks of M samples over 1..N−1.
    M = 1 if params.correction_rate_hz is None else max(1, int(round(rate_hz / params.correction_rate_hz)))
    starts = np.arange(0, n - 1, M)
    lengths = np.diff(np.append(starts, n - 1))
    u_sum = np.add.reduceat(u, starts, axis=0)
    still = np.add.reduceat(static.astype(np.int64), starts) == lengths
    block = np.repeat(np.arange(len(starts)), lengths)
    sign = np.where((T * T[starts][block]).sum(1) < 0, -1.0, 1.0)  # one hemisphere per block
    T_sum = np.add.reduceat(T * sign[:, None], starts, axis=0)
    T_mean = T_sum / np.maximum(np.linalg.norm(T_sum, axis=1, keepdims=True), 1e-300)
    a_mag = 1.0 - np.exp(-lengths * dt / params.tau_mag)
    a_static = 1.0 - np.exp(-lengths * dt / params.tau_static)

    W = _correction_loop(q0, u_sum, T_mean, still, m_ref, a_mag, a_static)
    W = np.concatenate([q0[None], np.repeat(W, lengths, axis=0)])
    return normalize(quat_mul(W, G))


def _correction_loop(w0, u, T, static, m_ref, a_mag, a_static) -> np.ndarray:
    """The recursive part: ``W_j = exp(α_j φ_j / 2) ⊗ W_{j−1}``, one row per correction step ``j``.

    ``φ_j`` (world frame) takes ``W_{j−1} ⊗ u_j`` onto ``m_ref`` (moving) or ``W_{j−1}`` to the
    target ``T_j`` (static). Scalar ``math``: per-step numpy calls would cost far more than the
    arithmetic.
    """
    ww, wx, wy, wz = (float(c) for c in w0)
    mx, my, mz = (float(c) for c in m_ref)
    out = []
    append = out.append
    for (ux, uy, uz), (tw, tx, ty, tz), still, am, ast in zip(
            u.tolist(), T.tolist(), static.tolist(), a_mag.tolist(), a_static.tolist()):
        if still:
            # e = T ⊗ W⁻¹, φ = 2·log(e) (shortest rotation), then scale by α.
            ew = tw * ww + tx * wx + ty * wy + tz * wz
            ex = -tw * wx + tx * ww - ty * wz + tz * wy
            ey = -tw * wy + tx * wz + ty * ww - tz * wx
            ez = -tw * wz - tx * wy + ty * wx + tz * ww
            if ew < 0.0:
                ew, ex, ey, ez = -ew, -ex, -ey, -ez
            s = math.sqrt(ex * ex + ey * ey + ez * ez)
            if s < 1e-15:
                append((ww, wx, wy, wz))
                continue
            half = ast * math.atan2(s, ew)  # α · angle / 2
            scale = math.sin(half) / s
            cw, cx, cy, cz = math.cos(half), ex * scale, ey * scale, ez * scale
        else:
            # v = W ⊗ u ⊗ W⁻¹, the measured field direction in the world frame.
            tx = 2.0 * (wy * uz - wz * uy)
            ty = 2.0 * (wz * ux - wx * uz)
            tz = 2.0 * (wx * uy - wy * ux)
            vx = ux + ww * tx + wy * tz - wz * ty
            vy = uy + ww * ty + wz * tx - wx * tz
            vz = uz + ww * tz + wx * ty - wy * tx
            # Rotation v → m_ref: axis v × m, angle atan2(|v × m|, v · m).
            cx_, cy_, cz_ = vy * mz - vz * my, vz * mx - vx * mz, vx * my - vy * mx
            s = math.sqrt(cx_ * cx_ + cy_ * cy_ + cz_ * cz_)
            if s < 1e-15:
                append((ww, wx, wy, wz))
                continue
            half = 0.5 * am * math.atan2(s, vx * mx + vy * my + vz * mz)
            scale = math.sin(half) / s
            cw, cx, cy, cz = math.cos(half), cx_ * scale, cy_ * scale, cz_ * scale
        # W ← c ⊗ W, renormalised.
        ww, wx, wy, wz = (cw * ww - cx * wx - cy * wy - cz * wz,
                          cw * wx + cx * ww + cy * wz - cz * wy,
                          cw * wy - cx * wz + cy * ww + cz * wx,
                          cw * wz + cx * wy - cy * wx + cz * ww)
        n = math.sqrt(ww * ww + wx * wx + wy * wy + wz * wz)
        ww, wx, wy, wz = ww / n, wx / n, wy / n, wz / n
        append((ww, wx, wy, wz))
    return np.array(out).reshape(-1, 4)
