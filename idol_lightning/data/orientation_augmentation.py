"""Training-time augmentation of OrientNet's windows that leaves the physics unchanged (issue 12).

Frames and units (docs/data.md). The device frame is the phone's (or BROAD's sensor); the world
frame is z up (ENU for BROAD, the building frame turned by its yaw in the simulator). ``q`` maps
device → world (Hamilton, scalar first) and ``R = R(q)``. A training window is
:class:`~idol_lightning.data.datamodule.OrientationDataModule`'s: ``x = [a, ω, m]`` with ``a`` the
specific force in the device frame in units of standard gravity (``acc / 9.80665``; +1 on the axis
pointing up when still, so ``a = Rᵀ (p̈ / g + γ)`` with ``γ ≈ e_z`` the world-frame specific force at
rest), ``ω`` the body rate (rad/s, device frame), ``m`` the calibrated magnetometer (device frame,
dimensionless: the building calibration's unit sphere, about µT / field strength); ``q`` the truth
(the identity where it is not scored), ``mask`` the scored steps, ``dt`` s.

Two transforms, each a rigid change of the recorded motion, so every sensor stays consistent:

1. :func:`rotate_about_vertical`: the whole walk *and the building* turned by ``ψ`` about the
   world vertical, the Earth's field fixed. ``q' = R_z(ψ) ⊗ q``; ``a`` and ``ω`` do not change (a
   constant rotation about the gravity axis changes neither the body rates nor the specific force
   relative to the device). The field in the world is ``b = R m = e + d`` with ``e`` the site's
   Earth field and ``d`` the local anomaly; the anomaly turns with the building (and a magnet fixed to
   the device turns with the device, which is the same), so ``b' = e + R_z(ψ) d`` and
   ``m' = R'ᵀ b' = m + Rᵀ (R_z(−ψ) − I) e``. With no anomaly this is exactly what a device at
   ``R'`` in the field ``e`` reads; ``|m'| = |m|`` then, while with an anomaly ``|m'| = |e +
   R_z(ψ) d|`` (the anomaly now adds to the Earth's field at another angle). Only the horizontal
   part of ``e`` matters: ``R_z(−ψ) − I`` annihilates the vertical.
2. :func:`warp_window`: the motion played at speed factor ``s`` (``s > 1`` faster): pose
   ``p'(t) = p(s t)``, ``R'(t) = R(s t)``. Then ``ω'(t) = s ω(s t)``; the linear acceleration
   scales by ``s²`` while gravity does not, so ``a'(t) = s² a(s t) + (1 − s²) R(s t)ᵀ γ``; the
   magnetometer depends on the pose only, ``m'(t) = m(s t)``; ``q'(t) = q(s t)`` (slerp). The
   window's samples are taken at fractional indices ``start + s·k`` of the original (linear
   interpolation of ``x`` and ``dt``, slerp of the truth; a step is scored where both neighbours
   are). Not physical, and small on these sensors: the gyro's bias and noise scale with ``s`` too
   and the accelerometer's noise with ``s²``; interpolation low-passes for ``s < 1`` and takes
   every ``s``-th sample for ``s > 1``.

``γ`` and ``e`` (:class:`SiteField`, world frame, the units of ``x``) are estimated from the fit
trajectories themselves: ``γ`` = the mean of ``R a`` and ``e`` = the mean of ``R m`` over every
sample with finite truth. No source holds them for BROAD; the simulator writes its Earth field in
µT (``simulation.json``), but the network's input is calibrated, and the estimate in the
calibrated units includes whatever the calibration leaves. The anomalies average out of the
horizontal part of the mean (the vertical part does not matter, above).

The physics needs the truth at every step of the window, also where it is not scored; where the
optical truth is lost (BROAD: 0.1–8 % of a trial's samples, in gaps of up to 13 s),
:func:`fill_truth_gaps` bridges it with the gyro, integrated from both ends of the gap and blended
(the gyro's sample alignment to the truth, :func:`gyro_lag`, found on the known truth).

:class:`AugmentedWindowDataset` applies both to the training windows: the sampler
(:class:`AugmentationSampler`, the same ``(seed, epoch)`` order that
:class:`~idol_lightning.utils.resumable_sampler.DeterministicResume` installs otherwise) tags each
index with its epoch, and each window's ``ψ`` (uniform in [0, 2π)) and ``s`` (log-uniform in the
configured range, so that ``s`` and ``1/s`` are equally likely) are drawn from ``(seed, epoch,
index)`` alone: reproducible under the seed and exact across a mid-epoch resume.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Mapping, Optional, Sequence

import numpy as np
import torch
from scipy.spatial.transform import Rotation
from torch.utils.data import Dataset

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.windows import WindowDataset
from idol_lightning.geometry import integrate_gyro
from idol_lightning.utils.resumable_sampler import ResumableRandomSampler, derived_seed

log = logging.getLogger(__name__)

_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
#: The window arrays of the orientation task (the augmentation rewrites all of them).
WINDOW_KEYS = frozenset({"x", "q", "mask", "dt"})


# ----------------------------------------------------------------------------- config
@dataclass(frozen=True)
class AugmentationConfig:
    """``data.augmentation``: ``yaw`` (bool) turns each window's walk and building about the vertical
    by a uniform random angle; ``time_warp`` (``[s_min, s_max]`` or null) plays it at a speed factor
    drawn log-uniform in that range. Both off: no augmentation (the default)."""

    yaw: bool = False
    time_warp: Optional[tuple[float, float]] = None

    @property
    def enabled(self) -> bool:
        return self.yaw or self.time_warp is not None

    @classmethod
    def from_dict(cls, d: Optional[Mapping[str, Any]]) -> "AugmentationConfig":
        """From the config node (None: off); unknown keys and bad values raise :class:`ConfigError`."""
        if d is None:
            return cls()
        if not isinstance(d, Mapping):
            raise ConfigError(f"data.augmentation: expected a mapping (yaw, time_warp) or null, got {d!r}")
        unknown = sorted(set(d) - {"yaw", "time_warp"})
        if unknown:
            raise ConfigError(f"data.augmentation.{unknown[0]}: unknown key (known: yaw, time_warp)")
        yaw = d.get("yaw", False)
        if not isinstance(yaw, bool):
            raise ConfigError(f"data.augmentation.yaw: expected true or false, got {yaw!r}")
        warp = d.get("time_warp")
        if warp is not None:
            ok = (isinstance(warp, Sequence) and not isinstance(warp, str) and len(warp) == 2
                  and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in warp))
            if not ok or not 0 < warp[0] <= warp[1]:
                raise ConfigError(f"data.augmentation.time_warp: expected [s_min, s_max] with 0 < s_min <= s_max "
                                  f"(speed factors, e.g. [0.8, 1.25]) or null, got {warp!r}")
            warp = (float(warp[0]), float(warp[1]))
        return cls(yaw=yaw, time_warp=warp)


@dataclass(frozen=True)
class SiteField:
    """The site's constant world-frame vectors in the units of ``x``: ``gravity`` the specific force at
    rest (≈ e_z, units of standard gravity), ``earth_field`` the Earth's magnetic field (calibrated
    units, ≈ unit norm)."""

    gravity: np.ndarray
    earth_field: np.ndarray

    @classmethod
    def estimate(cls, xs: Sequence[np.ndarray], truths: Sequence[np.ndarray]) -> "SiteField":
        """Means of ``R a`` and ``R m`` over the samples of ``xs`` (``(N, 9)``) with finite truth
        ``truths`` (``(N, 4)``, NaN where unknown) and finite readings."""
        acc, mag = [], []
        for x, q in zip(xs, truths):
            ok = np.isfinite(q).all(axis=1) & np.isfinite(x).all(axis=1)
            if ok.any():
                rot = _rotation(q[ok])
                acc.append(rot.apply(x[ok, 0:3]))
                mag.append(rot.apply(x[ok, 6:9]))
        if not acc:
            raise ValueError("no sample with a finite truth orientation to estimate the site's field from")
        return cls(gravity=np.concatenate(acc).mean(axis=0), earth_field=np.concatenate(mag).mean(axis=0))

    def describe(self) -> str:
        e, g = self.earth_field, self.gravity
        tilt = math.degrees(math.acos(np.clip(g[2] / np.linalg.norm(g), -1.0, 1.0)))
        dip = math.degrees(math.atan2(-e[2], np.linalg.norm(e[:2])))
        return (f"gravity {np.round(g, 4).tolist()} (|γ| {np.linalg.norm(g):.4f} g, {tilt:.2f}° from z), Earth field "
                f"{np.round(e, 4).tolist()} (|e| {np.linalg.norm(e):.3f}, horizontal {np.linalg.norm(e[:2]):.3f}, "
                f"inclination {dip:.1f}°)")


# ------------------------------------------------------------------------- rotations
def _rotation(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(np.asarray(q, dtype=np.float64), scalar_first=True)


def _quat(rot: Rotation) -> np.ndarray:
    return rot.as_quat(scalar_first=True)


def yaw_rotation(psi: float) -> np.ndarray:
    """``R_z(ψ)``, 3×3: a rotation by ``psi`` rad about the world z axis."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotate_about_vertical(q: np.ndarray, mag: np.ndarray, psi: float,
                          earth_field: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The walk and building turned by ``psi`` rad about the world vertical, the Earth's field fixed
    (module doc, 1): ``q (N, 4)`` device → world, ``mag (N, 3)`` device frame, ``earth_field (3,)``
    world frame in ``mag``'s units. Returns ``(q', m')`` with ``q' = R_z(ψ) ⊗ q`` and
    ``m' = m + Rᵀ (R_z(−ψ) − I) e``; rows of ``q`` that are not finite keep ``m``."""
    q = np.asarray(q, dtype=np.float64)
    mag = np.asarray(mag, dtype=np.float64)
    finite = np.isfinite(q).all(axis=1)
    rot = _rotation(np.where(finite[:, None], q, _IDENTITY))
    turn = Rotation.from_rotvec([0.0, 0.0, psi])
    delta = rot.inv().apply((yaw_rotation(-psi) - np.eye(3)) @ np.asarray(earth_field, dtype=np.float64))
    q_new = np.where(finite[:, None], _quat(turn * rot), q)
    return q_new, mag + np.where(finite[:, None], delta, 0.0)


def slerp_at(q: np.ndarray, i: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Slerp of ``q (N, 4)`` (unit, finite) between rows ``i`` and ``i + 1`` at fractions ``w``."""
    return _blend(q[i], q[i + 1], w)


def warp_window(x: np.ndarray, q: np.ndarray, mask: np.ndarray, dt: np.ndarray, start: int, length: int,
                speed: float, gravity: np.ndarray) -> dict[str, np.ndarray]:
    """Samples ``start + speed·k`` (``k < length``) of one trajectory, the motion ``speed`` times as fast
    (module doc, 2). ``x (N, 9)`` ``[a, ω, m]`` (units of the module doc), ``q (N, 4)`` the truth at
    every step (device → world, finite; :func:`fill_truth_gaps`), ``mask (N,)`` the scored steps,
    ``dt (N,)`` s, ``gravity (3,)`` γ. Needs ``start + speed·(length − 1) <= N − 1``. Returns ``x``,
    ``q`` (the truth, resampled), ``mask`` and ``dt`` of the window (float64 / bool)."""
    n = len(x)
    tau = start + speed * np.arange(length, dtype=np.float64)
    if tau[-1] > n - 1 + 1e-9:
        raise ValueError(f"window of {length} samples from {start} at speed {speed} runs past the end ({n} samples)")
    i = np.clip(np.floor(tau).astype(np.int64), 0, max(n - 2, 0))
    w = np.clip(tau - i, 0.0, 1.0)
    if n == 1:
        i, w = np.zeros_like(i), np.zeros_like(w)
        x, q, mask, dt = (np.concatenate([a, a]) for a in (x, q, mask, dt))

    def lerp(a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=np.float64)
        ww = w if a.ndim == 1 else w[:, None]
        return a[i] * (1.0 - ww) + a[i + 1] * ww

    xw = lerp(x)
    qw = slerp_at(q, i, w)
    down = _rotation(qw).inv().apply(np.asarray(gravity, dtype=np.float64))  # Rᵀ γ, device frame
    xw[:, 0:3] = speed ** 2 * xw[:, 0:3] + (1.0 - speed ** 2) * down
    xw[:, 3:6] *= speed
    scored = np.asarray(mask, dtype=bool)
    return {"x": xw, "q": qw, "mask": scored[i] & (scored[i + 1] | (w == 0.0)), "dt": lerp(dt)}


def gyro_lag(q: np.ndarray, gyr: np.ndarray, t: np.ndarray, lags: Sequence[int] = range(-3, 4)) -> int:
    """The shift ``ℓ`` (samples) for which ``q_{k+1} = q_k ⊗ exp(ω_{k+ℓ} dt_k)`` fits the known truth best
    (mean one-step angle error): 0 where a gyro sample is the rate after it, 1 where it is the rate
    over the interval before it (BROAD resampled to 100 Hz: 1 on every trial). ``q (N, 4)`` device →
    world (NaN where unknown), ``gyr (N, 3)`` rad/s, ``t (N,)`` s; 0 when too few steps are known."""
    q = np.asarray(q, dtype=np.float64)
    gyr = np.nan_to_num(np.asarray(gyr, dtype=np.float64))
    known = np.isfinite(q).all(axis=1)
    margin = max(abs(min(lags)), abs(max(lags)))
    k = np.arange(margin, len(q) - 1 - margin)
    k = k[known[k] & known[k + 1]]
    if len(k) < 10:
        return 0
    dt = np.diff(np.asarray(t, dtype=np.float64))[k]
    step = _rotation(q[k]).inv() * _rotation(q[k + 1])
    errors = [np.mean((Rotation.from_rotvec(gyr[k + lag] * dt[:, None]).inv() * step).magnitude()) for lag in lags]
    return int(list(lags)[int(np.argmin(errors))])


def fill_truth_gaps(q: np.ndarray, gyr: np.ndarray, t: np.ndarray, lag: Optional[int] = None) -> np.ndarray:
    """``q (N, 4)`` (device → world, NaN where unknown) with every gap bridged by the gyro ``gyr (N, 3)``
    rad/s at times ``t (N,)`` s: integrated forward from the sample before the gap and backward
    from the one after it, blended by slerp with the weight growing across the gap (one side only at
    a trajectory's ends). The step ``q_k → q_{k+1}`` uses ``ω_{k+lag}`` (None: :func:`gyro_lag`).
    All NaN: returned unchanged."""
    q = np.array(q, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    known = np.isfinite(q).all(axis=1)
    if known.all() or not known.any():
        return q
    lag = gyro_lag(q, gyr, t) if lag is None else int(lag)
    gyr = np.nan_to_num(np.asarray(gyr, dtype=np.float64))
    rate = gyr[np.clip(np.arange(len(q) - 1) + lag, 0, len(q) - 1)]  # rate[k]: the step q_k → q_{k+1}
    dt = np.diff(t)  # dt[k] = t[k+1] − t[k]
    lost = ~known
    starts = np.flatnonzero(lost & ~np.r_[False, lost[:-1]])
    stops = np.flatnonzero(lost & ~np.r_[lost[1:], False]) + 1  # exclusive
    for a, b in zip(starts, stops):
        fwd = bwd = None
        if a > 0:  # from q[a-1] over steps a-1 .. b-2 to samples a .. b-1
            fwd = integrate_gyro(q[a - 1], rate[a - 1:b - 1], dt[a - 1:b - 1])[1:]
        if b < len(q):  # backward from q[b]: q_k = q_{k+1} ⊗ exp(−rate_k dt_k), k = b-1 .. a
            back = integrate_gyro(q[b], -rate[a:b][::-1].copy(), dt[a:b][::-1].copy())  # copies: torch takes no negative strides
            bwd = back[1:][::-1]
        if fwd is None:
            q[a:b] = bwd
        elif bwd is None:
            q[a:b] = fwd
        else:
            weight = (np.arange(a, b) - (a - 1)) / (b - (a - 1))
            q[a:b] = _blend(fwd, bwd, weight)
    return q


def _blend(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Row-wise slerp from ``q0`` to ``q1`` at fractions ``w``."""
    r0 = _rotation(q0)
    return _quat(r0 * Rotation.from_rotvec((r0.inv() * _rotation(q1)).as_rotvec() * w[:, None]))


# ---------------------------------------------------------------------------- dataset
class AugmentationSampler(ResumableRandomSampler):
    """:class:`ResumableRandomSampler`'s order of ``(seed, epoch)``, each index tagged with its epoch
    (items ``(index, epoch)``), so that :class:`AugmentedWindowDataset` draws from ``(seed, epoch,
    index)``."""

    def order(self, epoch: int) -> list[tuple[int, int]]:
        return [(int(i), int(epoch)) for i in self.permutation(epoch)]


class AugmentedWindowDataset(Dataset):
    """The windows of ``windows`` (the orientation task's :class:`WindowDataset`: ``x``, ``q``,
    ``mask``, ``dt``), each time warped and/or turned about the vertical (module doc).

    ``truths``: per trajectory of ``windows``, the truth at every step (``(N, 4)`` float64,
    :func:`fill_truth_gaps`; NaN rows get no yaw correction of the magnetometer and the identity in
    the warp); ``site``: γ and e. Items are keyed ``(index, epoch)`` (:class:`AugmentationSampler`)
    or by the index alone (epoch :attr:`epoch`). The window length follows ``windows`` (curriculum).
    """

    def __init__(self, windows: WindowDataset, truths: Sequence[np.ndarray], site: SiteField,
                 config: AugmentationConfig, seed: int = 0) -> None:
        if set(windows.arrays) != WINDOW_KEYS:
            raise ConfigError(f"data.augmentation is for OrientNet's windows ({sorted(WINDOW_KEYS)}), not "
                              f"{sorted(windows.arrays)}")
        if len(truths) != len(windows.lengths) or any(len(q) != n for q, n in zip(truths, windows.lengths)):
            raise ValueError("one truth array per trajectory of the windows, of its length")
        self.windows, self.site, self.config, self.seed = windows, site, config, int(seed)
        self.truths = [np.where(np.isfinite(q).all(axis=1)[:, None], q, _IDENTITY) for q in truths]
        self.truth_known = [np.isfinite(q).all(axis=1) for q in truths]
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.windows)

    def draw(self, index: int, epoch: int) -> tuple[float, float]:
        """``(ψ rad, s)`` of window ``index`` in ``epoch`` (0 and 1 for a transform that is off)."""
        rng = np.random.default_rng(derived_seed(self.seed, epoch, index))
        psi, speed = rng.uniform(0.0, 2.0 * math.pi), rng.uniform(0.0, 1.0)
        lo, hi = self.config.time_warp or (1.0, 1.0)
        speed = math.exp(math.log(lo) + speed * (math.log(hi) - math.log(lo))) if hi > lo else lo
        return (psi if self.config.yaw else 0.0), speed

    def __getitem__(self, key) -> dict[str, torch.Tensor]:
        index, epoch = (key if isinstance(key, tuple) else (key, self.epoch))
        index = int(index)
        traj, start = int(self.windows.index[0][index]), int(self.windows.index[1][index])
        length, n = self.windows.window, int(self.windows.lengths[traj])
        psi, speed = self.draw(index, int(epoch))
        arrays = {k: v[traj] for k, v in self.windows.arrays.items()}
        truth, known = self.truths[traj], self.truth_known[traj]
        if speed != 1.0:
            speed = min(speed, (n - 1) / max(length - 1, 1))  # a trajectory too short for the window at s
            start = int(min(start, math.floor(n - 1 - speed * (length - 1) + 1e-9)))
            out = warp_window(arrays["x"], truth, arrays["mask"], arrays["dt"], start, length, speed, self.site.gravity)
            q_truth = out["q"]
            tau = start + speed * np.arange(length)
            i = np.clip(np.floor(tau).astype(np.int64), 0, max(n - 2, 0))
            has_truth = known[i] & known[np.minimum(i + 1, n - 1)]
        else:
            sl = slice(start, start + length)
            out = {"x": arrays["x"][sl].astype(np.float64), "mask": arrays["mask"][sl].astype(bool),
                   "dt": arrays["dt"][sl].astype(np.float64)}
            q_truth, has_truth = truth[sl], known[sl]
        if psi != 0.0:
            q_rot, mag = rotate_about_vertical(np.where(has_truth[:, None], q_truth, np.nan), out["x"][:, 6:9],
                                               psi, self.site.earth_field)
            out["x"][:, 6:9] = mag
            q_truth = np.where(has_truth[:, None], q_rot, q_truth)
        q_target = np.where(out["mask"][:, None], q_truth, _IDENTITY)  # as the DataModule: identity where not scored
        return {"x": torch.from_numpy(out["x"].astype(np.float32)), "q": torch.from_numpy(q_target.astype(np.float32)),
                "mask": torch.from_numpy(out["mask"]), "dt": torch.from_numpy(out["dt"].astype(np.float32))}
