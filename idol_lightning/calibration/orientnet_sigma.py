"""OrientNet's measurement covariance re-predicted from what the phone measures (beyond the paper).

Why: with its covariance Σ replaced by the true error, Table 1's chosen EKF beats the phone by
about 2× at paper scale (the oracle-σ diagnostic, ``evaluation/orientnet_diagnostics.py``), while
the network's own σ ranks its errors poorly (Spearman(σ, error) 0.38–0.53): the filter trusts
OrientNet through the stretches it gets wrong, mostly magnetic anomalies that last seconds.

:class:`SigmaModel` predicts, per step, the variance of OrientNet's error about the world's
vertical (heading) and about a horizontal axis (tilt), each as a log-linear function of causal
features (:data:`FEATURES`, :func:`sigma_features`):

    log σ_tilt² = w_tilt · f + b_tilt,   log σ_heading² = w_heading · f + b_heading

fitted by the Gaussian negative log-likelihood of the true error on held-out *training*
trajectories (never test data). The error is taken in the world frame, ``ε = R(q̂) δ`` with
``δ = q_gt ⊟ q̂`` in q̂'s tangent space (the device frame), because its causes are world-fixed: a
magnetic anomaly turns the heading, whatever the phone's attitude (a model per device axis learns
the attitudes of its fit trajectories). The EKF gets ``Σ = Rᵀ diag(σ_tilt², σ_tilt², σ_heading²) R``
in the device frame. The features are the network's own variances about the same axes, how far the calibrated field's magnitude and dip are from the building's
over the last 1 s and 5 s (an anomaly), how far the accelerometer's norm is from g (motion), the
rotation rate, and how far q̂ turned from what the gyro measured over the last 0.5 s and 5 s. Every
feature uses the samples up to the step (a filter could run it online).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from idol_lightning.filters import gyro_integration
from idol_lightning.calibration.magnetometer import MagCalibration
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.idol_layout import STANDARD_GRAVITY
from idol_lightning.geometry import boxminus, quat_conj, quat_mul, to_rotmat

AXES = ("tilt", "heading")  # the variances modelled: about a horizontal axis, about the vertical (world frame)
FEATURES = ("log_sigma2_tilt", "log_sigma2_heading",  # OrientNet's own Σ about the same axes (rad²)
            "field_norm_dev_1s", "field_norm_dev_5s",  # |‖m_cal‖ − 1| (calibrated field: unit norm)
            "dip_dev_1s", "dip_dev_5s",  # |dip − the building's| (rad)
            "acc_norm_dev_1s",  # |‖a‖ − g| / g
            "gyro_rate_1s",  # ‖ω‖ (rad/s)
            "net_vs_gyro_0.5s", "net_vs_gyro_5s")  # angle between q̂'s and the gyro's turn over 0.5 s (rad)
FLOOR = 0.01  # rad: the smallest σ fitted or predicted (as the oracle's floor)
CEILING = np.pi  # rad: the largest σ predicted
MAX_FIT_STEPS = 200_000  # steps the fit uses at most (evenly spaced), for speed


def _trailing_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Mean of ``x`` over the last ``n`` samples up to each step (fewer at the start); NaN counts as 0."""
    x = np.nan_to_num(np.asarray(x, dtype=np.float64))
    c = np.concatenate([[0.0], np.cumsum(x)])
    k = np.arange(1, len(x) + 1)
    start = np.maximum(k - n, 0)
    return (c[k] - c[start]) / (k - start)


def _turn_mismatch(q_net: np.ndarray, q_gyro: np.ndarray, lag: int) -> np.ndarray:
    """Angle (rad) between q̂'s relative rotation over the last ``lag`` steps and the gyro's, per step."""
    n = len(q_net)
    past = np.maximum(np.arange(n) - lag, 0)
    d_net = quat_mul(quat_conj(q_net[past]), q_net)
    d_gyro = quat_mul(quat_conj(q_gyro[past]), q_gyro)
    mismatch = quat_mul(quat_conj(d_gyro), d_net)
    return 2.0 * np.arccos(np.clip(np.abs(mismatch[:, 0]), 0.0, 1.0))  # the rotation angle, from its scalar part


def world_covariance(q: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """``R Σ Rᵀ (N, 3, 3)``: a covariance in q's tangent space (device frame) in the world frame, ``R = R(q)``."""
    rot = np.asarray(to_rotmat(np.asarray(q, dtype=np.float64)))
    return rot @ cov @ np.swapaxes(rot, 1, 2)


def tilt_heading(world: np.ndarray) -> np.ndarray:
    """``(N, 2)``: the mean of a world-frame covariance's two horizontal variances, and its vertical one."""
    return np.column_stack([(world[:, 0, 0] + world[:, 1, 1]) / 2.0, world[:, 2, 2]])


def dip_angle(traj: Trajectory, calibration: MagCalibration) -> np.ndarray:
    """The field's dip (rad) against the accelerometer's horizontal plane, per step (device frame)."""
    m = np.asarray(calibration.apply(traj.mag), dtype=np.float64)
    a = np.asarray(traj.acc, dtype=np.float64)
    m_unit = m / np.linalg.norm(m, axis=1, keepdims=True).clip(1e-9)
    a_unit = a / np.linalg.norm(a, axis=1, keepdims=True).clip(1e-9)
    return np.arcsin(np.clip(np.sum(m_unit * a_unit, axis=1), -1.0, 1.0))


def sigma_features(traj: Trajectory, q_net: np.ndarray, cov_net: np.ndarray, calibration: MagCalibration,
                   dip_ref: float) -> np.ndarray:
    """The features :data:`FEATURES` of ``traj``, ``(N, F)``, each a log of a non-negative quantity.

    ``q_net (N, 4)``, ``cov_net (N, 3, 3)``: OrientNet's output (device → world, rad²);
    ``calibration``: the magnetometer calibration OrientNet's input used; ``dip_ref`` (rad): the
    building's field dip (:meth:`SigmaModel.fit` takes the median over its trajectories).
    """
    rate = float(traj.rate)
    s1, s5, s05 = max(int(round(rate)), 1), max(int(round(5 * rate)), 1), max(int(round(0.5 * rate)), 1)
    m = np.asarray(calibration.apply(traj.mag), dtype=np.float64)
    field_dev = np.abs(np.linalg.norm(m, axis=1) - 1.0)
    dip_dev = np.abs(dip_angle(traj, calibration) - dip_ref)
    acc_dev = np.abs(np.linalg.norm(traj.acc, axis=1) - STANDARD_GRAVITY) / STANDARD_GRAVITY
    gyro_rate = np.linalg.norm(traj.gyr, axis=1)
    dt = np.diff(traj.t, prepend=traj.t[0])
    q_gyro = gyro_integration(traj.gyr, np.array([1.0, 0.0, 0.0, 0.0]), dt)
    columns = [np.log(np.clip(tilt_heading(world_covariance(q_net, cov_net)), FLOOR**2, None)),
               np.log(1e-3 + _trailing_mean(field_dev, s1)), np.log(1e-3 + _trailing_mean(field_dev, s5)),
               np.log(1e-3 + _trailing_mean(dip_dev, s1)), np.log(1e-3 + _trailing_mean(dip_dev, s5)),
               np.log(1e-2 + _trailing_mean(acc_dev, s1)), np.log(1e-2 + _trailing_mean(gyro_rate, s1)),
               np.log(1e-3 + _turn_mismatch(q_net, q_gyro, s05)),
               np.log(1e-3 + _trailing_mean(_turn_mismatch(q_net, q_gyro, s05), s5))]
    out = np.column_stack([c if c.ndim == 2 else c[:, None] for c in columns])
    return np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)


@dataclass
class SigmaModel:
    """``log σ_a² = [f_std, 1] · weights[:, a]`` for ``a`` in :data:`AXES`, ``f_std = (f − mean) / scale``
    (module doc)."""

    mean: np.ndarray  # (F,) feature means on the fit steps
    scale: np.ndarray  # (F,) feature standard deviations on the fit steps
    weights: np.ndarray  # (F + 1, 2): one column per axis of AXES, the bias last
    dip_ref: float  # rad, the building's dip (median over the fit trajectories)
    fit_nll: float  # mean NLL per step and rotation axis on the fit steps (nats, without the constant)
    fit_steps: int

    def log_variance(self, features: np.ndarray) -> np.ndarray:
        """``log σ² (N, 2)`` (rad², :data:`AXES`) from :func:`sigma_features`' ``(N, F)``, clipped to
        [FLOOR², CEILING²]."""
        x = np.column_stack([(features - self.mean) / self.scale, np.ones(len(features))])
        return np.clip(x @ self.weights, 2 * np.log(FLOOR), 2 * np.log(CEILING))

    def covariance(self, traj: Trajectory, q_net: np.ndarray, cov_net: np.ndarray,
                   calibration: MagCalibration) -> np.ndarray:
        """The predicted measurement covariance ``(N, 3, 3)`` rad² in ``q_net``'s tangent space (device frame):
        ``Rᵀ diag(σ_tilt², σ_tilt², σ_heading²) R``, ``R = R(q_net)``."""
        var = np.exp(self.log_variance(sigma_features(traj, q_net, cov_net, calibration, self.dip_ref)))
        world = np.zeros((len(var), 3, 3))
        world[:, 0, 0] = world[:, 1, 1] = var[:, 0]
        world[:, 2, 2] = var[:, 1]
        rot = np.asarray(to_rotmat(np.asarray(q_net, dtype=np.float64)))
        return np.swapaxes(rot, 1, 2) @ world @ rot

    @classmethod
    def fit(cls, samples: Sequence[tuple[Trajectory, np.ndarray, np.ndarray, MagCalibration]],
            ridge: float = 1e-3, iterations: int = 50) -> "SigmaModel":
        """Fit on ``samples``: ``(trajectory with q_gt, q_net, cov_net, calibration)`` each.

        Minimises, for each axis ``a`` of :data:`AXES`, the mean over steps of ``½ (s_a + y_a e^{−s_a})``
        plus ``½ ridge ‖w_a‖²`` (the bias unpenalised), with ``y_tilt = (ε_x² + ε_y²)/2 + FLOOR²`` and
        ``y_heading = ε_z² + FLOOR²`` (``ε``: the true error in the world frame, module doc): the
        Gaussian NLL up to a factor per axis, convex in the weights, solved by damped Newton steps.
        """
        usable = [s for s in samples if s[0].q_gt is not None and np.isfinite(s[0].q_gt).all(axis=1).any()]
        if not usable:
            raise ValueError("SigmaModel.fit: no trajectory with ground-truth orientation")
        dip_ref = float(np.nanmedian(np.concatenate([dip_angle(t, cal) for t, _, _, cal in usable])))
        feats, targets = [], []
        for traj, q_net, cov_net, cal in usable:
            known = np.isfinite(traj.q_gt).all(axis=1)
            delta = boxminus(np.where(known[:, None], traj.q_gt, q_net), q_net)
            world = np.einsum("nij,nj->ni", np.asarray(to_rotmat(np.asarray(q_net, dtype=np.float64))), delta)
            feats.append(sigma_features(traj, q_net, cov_net, cal, dip_ref)[known])
            targets.append(np.column_stack([(world[:, 0] ** 2 + world[:, 1] ** 2) / 2.0, world[:, 2] ** 2])[known]
                           + FLOOR**2)
        f, y = np.concatenate(feats), np.concatenate(targets)
        if len(f) > MAX_FIT_STEPS:
            keep = np.linspace(0, len(f) - 1, MAX_FIT_STEPS).astype(int)
            f, y = f[keep], y[keep]
        mean, scale = f.mean(axis=0), f.std(axis=0)
        scale = np.where(scale > 1e-9, scale, 1.0)
        x = np.column_stack([(f - mean) / scale, np.ones(len(f))])
        n, p = x.shape
        penalty = np.full(p, ridge)
        penalty[-1] = 0.0
        weights = np.zeros((p, len(AXES)))
        weights[-1] = np.log(y.mean(axis=0))

        def loss(w: np.ndarray, i: int) -> float:
            s = x @ w
            return float(np.mean(0.5 * (s + y[:, i] * np.exp(-s))) + 0.5 * np.sum(penalty * w**2))

        for i in range(len(AXES)):
            w = weights[:, i]
            for _ in range(iterations):
                s = x @ w
                r = y[:, i] * np.exp(-s)
                grad = x.T @ (0.5 * (1.0 - r)) / n + penalty * w
                hess = (x * (0.5 * r)[:, None]).T @ x / n + np.diag(penalty) + 1e-9 * np.eye(p)
                step = np.linalg.solve(hess, grad)
                current, t = loss(w, i), 1.0
                while t > 1e-4 and loss(w - t * step, i) > current:
                    t *= 0.5
                w = w - t * step
                if np.abs(t * step).max() < 1e-8:
                    break
            weights[:, i] = w
        s = x @ weights
        nll = float(np.mean(0.5 * (s + y * np.exp(-s))))
        return cls(mean=mean, scale=scale, weights=weights, dip_ref=dip_ref, fit_nll=nll, fit_steps=int(n))

    def describe(self) -> dict[str, Any]:
        """Plain numbers for tuning.json: the weights per feature and axis (on standardised features)."""
        names = [*FEATURES, "bias"]
        return {"features": list(FEATURES), "dip_ref": self.dip_ref, "fit_nll": self.fit_nll,
                "fit_steps": self.fit_steps,
                "weights": {axis: {name: float(w) for name, w in zip(names, self.weights[:, i])}
                            for i, axis in enumerate(AXES)}}

