"""Where OrientNet's orientation error comes from, measured on test trajectories with ground truth.

Table 1 says how large the error is; these numbers say what it is made of, per building:

- **heading / tilt**: the error rotation ``q̂ ⊗ q⁻¹`` (world frame) split into its turn about the
  vertical (heading error, rad) and the angle between the estimated and true gravity directions
  in the device (tilt error, rad).
- **compass**: the heading a compass would give from the calibrated magnetometer with the *true*
  tilt, against the building's mean field direction (circular mean over the trajectories given).
  Its error is what the building's magnetic distortion (and the calibration's residual) does to
  a pure magnetic heading; ``corr(heading, compass)`` near 1 says the network follows the local
  field rather than the gyro through distorted stretches.
- **memory**: RMSE with the LSTM state carried through each trajectory (as evaluated) against the
  network restarted every ``reset_window / 2`` steps (overlapping windows of ``reset_window``
  steps, each scored on its second half after a half-window warm-up). Equal numbers mean the
  network forgets within half a window: it is a short-window estimator, not a filter.
- **σ**: Spearman rank correlation of the predicted ``σ = √tr Σ`` with the error, and the RMSE within
  each σ quintile: whether the covariance flags the large errors, which is what lets the EKF
  trust the gyro there.

:func:`diagnose` returns the numbers; :func:`write_diagnostics` writes them as markdown and JSON.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.stats import spearmanr

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.evaluation.scorer import aligned_errors
from idol_lightning.geometry import quat_conj, quat_mul, quat_rotate, yaw_of
from idol_lightning.inference import OrientationPredictor

LARGE_ERROR = 0.5  # rad: the share of steps beyond it is reported
_UP = np.array([0.0, 0.0, 1.0])


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def heading_error(q_est: np.ndarray, q_gt: np.ndarray) -> np.ndarray:
    """Heading part (rad, about the world vertical) of the world-frame error ``q_est ⊗ q_gt⁻¹``."""
    return yaw_of(quat_mul(q_est, quat_conj(q_gt)))


def tilt_error(q_est: np.ndarray, q_gt: np.ndarray) -> np.ndarray:
    """Angle (rad) between the world vertical seen in the device frame by ``q_est`` and by ``q_gt``."""
    up = np.broadcast_to(_UP, (len(q_gt), 3))
    cos = np.einsum("ij,ij->i", quat_rotate(quat_conj(q_est), up), quat_rotate(quat_conj(q_gt), up))
    return np.arccos(np.clip(cos, -1.0, 1.0))


def windowed_orientnet(predictor: OrientationPredictor, traj: Trajectory, window: int) -> np.ndarray:
    """OrientNet restarted from a zero state every ``window // 2`` steps: ``q (N, 4)``.

    Windows of ``window`` steps start every ``window // 2``; the first is kept whole, each later one
    from its second half (after a half-window warm-up); the last window ends at ``N``.
    """
    if window < 2:
        raise ValueError(f"windowed_orientnet: window must be >= 2, got {window}")
    x = predictor.inputs(traj)
    n, half = len(x), window // 2
    if n <= window:
        return predictor.network([x])[0][0].numpy()
    starts = list(range(0, n - window + 1, half))
    if starts[-1] + window < n:
        starts.append(n - window)
    q_windows = predictor.network([x[s:s + window] for s in starts])[0].numpy()
    q = np.empty((n, 4))
    q[:window] = q_windows[0]
    for k, s in enumerate(starts[1:], start=1):
        keep = s - starts[k - 1]  # the steps past the previous window's end
        q[s + window - keep:s + window] = q_windows[k, window - keep:]
    return q


def _rms(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


def diagnose(predictor: OrientationPredictor, trajectories: Sequence[Trajectory], reset_window: int = 400,
             quantiles: int = 5) -> dict[str, Any]:
    """The numbers of the module doc for one building's test ``trajectories`` (pooled over steps)."""
    usable = [t for t in trajectories if t.q_gt is not None]
    if not usable:
        raise ValueError("diagnose: no trajectory with ground-truth orientation")
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("error", "reset", "heading", "tilt", "sigma", "field")}
    for traj in usable:
        q, cov = predictor.orientnet(traj)
        valid = np.isfinite(aligned_errors(traj, q))
        q_gt = np.where(valid[:, None], traj.q_gt, np.array([1.0, 0.0, 0.0, 0.0]))
        parts["error"].append(aligned_errors(traj, q)[valid])
        parts["reset"].append(aligned_errors(traj, windowed_orientnet(predictor, traj, reset_window))[valid])
        parts["heading"].append(heading_error(q, q_gt)[valid])
        parts["tilt"].append(tilt_error(q, q_gt)[valid])
        parts["sigma"].append(np.sqrt(np.trace(cov, axis1=1, axis2=2))[valid])
        mag = np.asarray(predictor.calibration_for(traj).apply(traj.mag))
        field = quat_rotate(q_gt, mag)
        parts["field"].append(np.arctan2(field[:, 1], field[:, 0])[valid])
    v = {k: np.concatenate(p) for k, p in parts.items()}
    north = math.atan2(np.mean(np.sin(v["field"])), np.mean(np.cos(v["field"])))
    compass = -_wrap(v["field"] - north)  # the heading error of a compass with the true tilt
    edges = np.quantile(v["sigma"], np.linspace(0.0, 1.0, quantiles + 1))
    bins = np.clip(np.searchsorted(edges, v["sigma"], side="right") - 1, 0, quantiles - 1)
    return {
        "trajectories": [t.meta.name for t in usable],
        "steps": int(v["error"].size),
        "rmse": _rms(v["error"]),
        "median": float(np.median(v["error"])),
        "large_share": float(np.mean(v["error"] > LARGE_ERROR)),
        "heading_rmse": _rms(v["heading"]),
        "tilt_rmse": _rms(v["tilt"]),
        "compass_heading_rmse": _rms(compass),
        "heading_compass_corr": float(np.corrcoef(v["heading"], compass)[0, 1]),
        "reset_window": int(reset_window),
        "rmse_reset": _rms(v["reset"]),
        "sigma_error_spearman": float(spearmanr(v["sigma"], v["error"]).statistic),
        "sigma_quantile_edges": edges.tolist(),
        "rmse_by_sigma_quantile": [_rms(v["error"][bins == k]) for k in range(quantiles)],
    }


def write_diagnostics(results: Mapping[str, Mapping[str, Any]], out_dir: Path) -> dict[str, Path]:
    """``orientnet_diagnostics.md`` (a column per building) and ``.json`` in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    labels = list(results)
    rows = [
        ("orientation RMSE (rad), LSTM state carried", lambda r: f"{r['rmse']:.3f}"),
        ("… restarted every half window", lambda r: f"{r['rmse_reset']:.3f} (window {r['reset_window']})"),
        ("median error (rad)", lambda r: f"{r['median']:.3f}"),
        (f"steps with error > {LARGE_ERROR} rad", lambda r: f"{100 * r['large_share']:.1f} %"),
        ("heading error RMSE (rad)", lambda r: f"{r['heading_rmse']:.3f}"),
        ("tilt error RMSE (rad)", lambda r: f"{r['tilt_rmse']:.3f}"),
        ("compass heading error RMSE, true tilt (rad)", lambda r: f"{r['compass_heading_rmse']:.3f}"),
        ("corr(heading error, compass error)", lambda r: f"{r['heading_compass_corr']:.2f}"),
        ("Spearman(σ, error)", lambda r: f"{r['sigma_error_spearman']:.2f}"),
        ("RMSE per σ quintile (low → high σ)",
         lambda r: " / ".join(f"{x:.2f}" for x in r["rmse_by_sigma_quantile"])),
    ]
    lines = ["# OrientNet error diagnostics", "",
             "What the error is made of (`idol_lightning/evaluation/orientnet_diagnostics.py` explains each row).", "",
             "| | " + " | ".join(labels) + " |", "|---|" + "---:|" * len(labels)]
    lines += [f"| {name} | " + " | ".join(cell(results[k]) for k in labels) + " |" for name, cell in rows]
    md, js = out_dir / "orientnet_diagnostics.md", out_dir / "orientnet_diagnostics.json"
    md.write_text("\n".join(lines) + "\n")
    js.write_text(json.dumps(results, indent=2) + "\n")
    return {"md": md, "json": js}
