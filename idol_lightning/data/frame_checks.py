"""Frames and units decided from the data of one recording (docs/data.md, "Checking a download").

Each check takes the arrays of one recording at a uniform rate: ``t (N,)`` s; quaternions ``(N, 4)``
scalar first, body → world; vectors ``(N, 3)`` in the body frame. Rows with NaN/inf are left out.

- :func:`world_tilt`: the tilt of a ground-truth world against gravity, from the mean specific force
  of an IMU that the orientation describes, rotated into that world (a still or walking IMU averages
  to gravity's specific force, +g up), and the rotation that levels it.
- :func:`magnetometer_frame`: whether magnetometer readings turn with the device. In the body frame a
  static field obeys ``dm/dt = −ω × (m − b)`` (``b`` the hard iron, fitted); expressed in a world frame
  the readings stay constant while the device turns.
- :func:`body_rotation_fit`: the rotation ``R`` with ``ω_truth ≈ R ω_gyro`` between the body rate of a
  ground-truth orientation and a gyroscope (an extrinsic, ``v_truth_body = R v_gyro``).
- :func:`heading_offset_deg`: the constant heading between two orientations of one body.
- :func:`gravity_up`: the mean specific force along the world's up axis (m/s²), and its body norm.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.spatial.transform import Rotation

from idol_lightning.geometry import boxminus, from_rotvec, normalize, quat_conj, quat_mul, quat_rotate, yaw_of

MIN_RATE = 0.5  # rad/s: samples turning faster than this decide the rotation checks
MAG_BLOCK_S = 0.2  # s: the magnetometer test differentiates block means over this span
MAG_MIN_TURNING_S = 5.0  # s of turning needed for a verdict
MAG_EXPLAINED = 0.5  # body verdict: −ω×(m−b) explains at least this fraction of the change while turning
MAG_TURNING_FIELD_UT = 8.0  # µT: below this field component across the rotation axis, nothing turns
RATE_SPAN_S = 0.1  # s: body rates from orientation differences over this span


def _finite_rows(*arrays: np.ndarray) -> np.ndarray:
    ok = np.ones(len(arrays[0]), dtype=bool)
    for a in arrays:
        ok &= np.isfinite(a).all(axis=1) if a.ndim == 2 else np.isfinite(a)
    return ok


@dataclass(frozen=True)
class Tilt:
    """The tilt of a world frame against gravity."""

    deg: float  # angle between the world's +z and the measured up direction
    up: np.ndarray  # (3,) unit: the measured up direction in that world
    levelling: np.ndarray  # (4,) quaternion: world → levelled world (takes ``up`` to +z, no yaw added)
    flipped: bool  # the mean specific force pointed down (an IMU of the opposite sign convention)
    samples: int


def world_tilt(q: np.ndarray, specific_force: np.ndarray) -> Optional[Tilt]:
    """Tilt of the world of ``q`` (body → world) from the body's mean ``specific_force`` (any unit and
    sign convention: the direction is what counts, flipped to point up). None if no usable row."""
    q = np.asarray(q, dtype=np.float64)
    f = np.asarray(specific_force, dtype=np.float64)
    ok = _finite_rows(q, f) & (np.linalg.norm(np.nan_to_num(q), axis=1) > 0.5)
    if not ok.any():
        return None
    mean = quat_rotate(normalize(q[ok]), f[ok]).mean(axis=0)
    if not np.linalg.norm(mean) > 0:
        return None
    up = mean / np.linalg.norm(mean)
    flipped = bool(up[2] < 0)
    if flipped:
        up = -up
    axis = np.cross(up, [0.0, 0.0, 1.0])
    angle = float(np.arctan2(np.linalg.norm(axis), up[2]))
    rotvec = axis / np.linalg.norm(axis) * angle if np.linalg.norm(axis) > 0 else np.zeros(3)
    return Tilt(deg=float(np.degrees(angle)), up=up, levelling=from_rotvec(rotvec), flipped=flipped,
                samples=int(ok.sum()))


def level(levelling: np.ndarray, q: np.ndarray, p: Optional[np.ndarray] = None) -> tuple[np.ndarray, Optional[np.ndarray]]:
    """``q`` and positions ``p`` (m) rotated into the levelled world: ``L ⊗ q``, ``L p`` (about the
    world's origin). NaN rows stay NaN."""
    L = np.broadcast_to(levelling, q.shape).copy()
    q_out = quat_mul(L, q)
    p_out = None if p is None else quat_rotate(np.broadcast_to(levelling, (len(p), 4)).copy(), p)
    return q_out, p_out


@dataclass(frozen=True)
class MagFrameTest:
    """Whether the magnetometer turns with the device (see the module docstring)."""

    verdict: str  # "body", "world" or "undecided"
    explained: float  # fraction of the readings' change while turning that −ω × (m − b) explains
    turning_field_uT: float  # median |ω̂ × (m − b)|: the field component that turning should rotate
    change_uT_s: float  # rms dm/dt while turning
    turning_s: float  # s of turning used
    hard_iron: np.ndarray  # (3,) µT, the fitted b (its component along a single rotation axis is arbitrary)

    @property
    def summary(self) -> str:
        return (f"{self.verdict} (explained {self.explained:.2f}, turning field {self.turning_field_uT:.1f} µT, "
                f"{self.turning_s:.0f} s turning)")


def _blocks(t: np.ndarray, *arrays: np.ndarray, span_s: float) -> list[np.ndarray]:
    """Block means of ``t`` and ``arrays`` over ``span_s``; blocks holding a non-finite row dropped."""
    period = float(np.median(np.diff(t)))
    k = max(1, int(round(span_s / period)))
    n = len(t) // k
    out = [x[: n * k].reshape(n, k, *x.shape[1:]) for x in (t, *arrays)]
    ok = np.ones(n, dtype=bool)
    for x in out[1:]:
        ok &= np.isfinite(x).all(axis=(1, 2))
    return [x[ok].mean(axis=1) for x in out]


def magnetometer_frame(t: np.ndarray, gyr: np.ndarray, mag: np.ndarray) -> MagFrameTest:
    """Test whether ``mag (N, 3)`` µT is in the body frame of ``gyr (N, 3)`` rad/s (module docstring).

    Block means over :data:`MAG_BLOCK_S` are differenced; blocks turning faster than :data:`MIN_RATE`
    enter a least-squares fit of the hard iron ``b`` in ``dm/dt + ω × m = ω × b``. Verdict ``world``
    when the field component across the rotation axis is below :data:`MAG_TURNING_FIELD_UT` (the
    readings do not turn), ``body`` when the model explains at least :data:`MAG_EXPLAINED` of the
    change, else ``undecided`` (too little turning, a disturbed field, or axes that differ from the gyro's).
    """
    t = np.asarray(t, dtype=np.float64)
    tb, wb, mb = _blocks(t, np.asarray(gyr, np.float64), np.asarray(mag, np.float64), span_s=MAG_BLOCK_S)
    nan = MagFrameTest("undecided", float("nan"), float("nan"), float("nan"), 0.0, np.full(3, np.nan))
    if len(tb) < 3:
        return nan
    dt = np.diff(tb)
    d = np.diff(mb, axis=0) / dt[:, None]
    w = 0.5 * (wb[1:] + wb[:-1])
    m = 0.5 * (mb[1:] + mb[:-1])
    turning = np.linalg.norm(w, axis=1) > MIN_RATE
    turning_s = float(dt[turning].sum())
    if turning_s < MAG_MIN_TURNING_S:
        return MagFrameTest("undecided", float("nan"), float("nan"), float("nan"), turning_s, np.full(3, np.nan))
    d, w, m = d[turning], w[turning], m[turning]
    skew = np.zeros((len(w), 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    y = d + np.cross(w, m)
    b, *_ = np.linalg.lstsq(skew.reshape(-1, 3), y.reshape(-1), rcond=None)
    predicted = -np.cross(w, m - b)
    change = float(np.sqrt(np.mean(np.sum(d**2, axis=1))))
    residual = float(np.sqrt(np.mean(np.sum((d - predicted) ** 2, axis=1))))
    explained = 1.0 - (residual / change) ** 2 if change > 0 else 0.0
    across = np.linalg.norm(np.cross(w / np.linalg.norm(w, axis=1, keepdims=True), m - b), axis=1)
    field = float(np.median(across))
    if field < MAG_TURNING_FIELD_UT:
        verdict = "world"
    elif explained >= MAG_EXPLAINED:
        verdict = "body"
    else:
        verdict = "undecided"
    return MagFrameTest(verdict, float(explained), field, change, turning_s, b)


def rate_pairs(t: np.ndarray, q: np.ndarray, gyr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(ω_truth, ω_gyro)`` (M, 3) rad/s over spans of :data:`RATE_SPAN_S`: the body rate of ``q``
    (from ``q_k ⊟ q_{k+n}``) and the mean of ``gyr`` over the same span; spans turning faster than
    :data:`MIN_RATE` and holding finite rows only."""
    t = np.asarray(t, dtype=np.float64)
    q, gyr = np.asarray(q, np.float64), np.asarray(gyr, np.float64)
    period = float(np.median(np.diff(t)))
    n = max(1, int(round(RATE_SPAN_S / period)))
    if len(t) <= n:
        return np.zeros((0, 3)), np.zeros((0, 3))
    starts = np.arange(0, len(t) - n, n)
    stops = starts + n
    ok = _finite_rows(q, gyr)
    run = np.cumsum(np.concatenate([[0], ~ok]))  # rows not finite before index i
    clean = run[stops + 1] - run[starts] == 0
    starts, stops = starts[clean], stops[clean]
    truth = boxminus(normalize(q[stops]), normalize(q[starts])) / (t[stops] - t[starts])[:, None]
    csum = np.concatenate([np.zeros((1, 3)), np.cumsum(np.nan_to_num(gyr), axis=0)])
    # mean over rows starts..stops-1 (the gyro samples between the two orientations)
    gyro = (csum[stops] - csum[starts]) / (stops - starts)[:, None]
    fast = (np.linalg.norm(truth, axis=1) > MIN_RATE) & (np.linalg.norm(gyro, axis=1) > MIN_RATE)
    return truth[fast], gyro[fast]


@dataclass(frozen=True)
class RotationFit:
    """``ω_truth ≈ R ω_gyro`` fitted on turning spans."""

    R: np.ndarray  # (3, 3)
    residual_deg: float  # rms angle between R ω_gyro and ω_truth over the spans used
    spans: int

    def angle_to(self, candidate: np.ndarray) -> float:
        """deg between the fit and ``candidate`` (3, 3)."""
        return float(np.degrees((Rotation.from_matrix(self.R) * Rotation.from_matrix(candidate).inv()).magnitude()))


def body_rotation_fit(truth: np.ndarray, gyro: np.ndarray) -> Optional[RotationFit]:
    """Least-squares rotation between rate pairs (:func:`rate_pairs`, pooled over any number of
    recordings); None with fewer than 10 spans."""
    if len(truth) < 10:
        return None
    rotation, _ = Rotation.align_vectors(truth, gyro)
    mapped = rotation.apply(gyro)
    cos = np.einsum("ij,ij->i", mapped, truth) / (np.linalg.norm(mapped, axis=1) * np.linalg.norm(truth, axis=1))
    residual = float(np.degrees(np.sqrt(np.mean(np.arccos(np.clip(cos, -1.0, 1.0)) ** 2))))
    return RotationFit(R=rotation.as_matrix(), residual_deg=residual, spans=len(truth))


def heading_offset_deg(q_est: np.ndarray, q_truth: np.ndarray) -> tuple[float, float]:
    """``(ψ, spread)`` deg: the circular mean of the yaw of ``q_truth ⊗ q_est⁻¹`` (the heading that
    maps ``q_est``'s world onto ``q_truth``'s), and the 95th percentile of its deviation from ψ
    (how much the offset wanders within the recording). NaN when no row is finite."""
    ok = _finite_rows(q_est, q_truth)
    if not ok.any():
        return float("nan"), float("nan")
    psi = np.asarray(yaw_of(quat_mul(normalize(q_truth[ok]), quat_conj(normalize(q_est[ok])))))
    mean = float(np.arctan2(np.sin(psi).mean(), np.cos(psi).mean()))
    deviation = np.abs(np.angle(np.exp(1j * (psi - mean))))
    return float(np.degrees(mean)), float(np.degrees(np.percentile(deviation, 95)))


def gravity_up(q: np.ndarray, acc: np.ndarray) -> tuple[float, float]:
    """``(up, norm)`` m/s²: the mean of ``acc`` (specific force, body) rotated by ``q`` along the
    world's +z, and the median of ``|acc|``. A correct conversion gives ≈ +9.81 for both."""
    ok = _finite_rows(q, acc)
    if not ok.any():
        return float("nan"), float("nan")
    up = float(quat_rotate(normalize(q[ok]), acc[ok])[:, 2].mean())
    return up, float(np.median(np.linalg.norm(acc[ok], axis=1)))
