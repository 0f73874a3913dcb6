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
- **oracle σ** (:func:`oracle_sigma_ekf`): the EKF of Table 1's chosen row (its variant and
  ``q_scale``, ``r_scale`` as tuned on validation data) on the same OrientNet outputs ``q̂``, once
  with the network's own Σ (Table 1's row, on the same steps) and once with Σ replaced by an oracle
  built from the true error, ``Σ = diag(max(δᵢ², floor²))``, ``δ = q ⊟ q̂`` (:func:`oracle_covariance`):
  every bad stretch flagged exactly by its size. Then also with ``q_scale``, ``r_scale`` re-chosen for
  the oracle on the same validation trajectories. An oracle far below the phone API's RMSE says the
  network's Σ fails to flag its bad stretches (the EKF trusts it when it is wrong); one that stays
  near the API's says ``q̂`` itself is too wrong for too long for any weighting to fix.

:func:`diagnose` returns the numbers; :func:`write_diagnostics` writes them as markdown and JSON.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from scipy.stats import spearmanr

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.methods.orientation import OrientNetEkfMethod, describe_filter, with_ground_truth
from idol_lightning.metrics.alignment import aligned_errors
from idol_lightning.geometry import boxminus, quat_conj, quat_mul, quat_rotate, yaw_of
from idol_lightning.inference import OrientationPredictor

LARGE_ERROR = 0.5  # rad: the share of steps beyond it is reported
# rad: the oracle's σ per axis is never below it. A zero σ where q̂ happens to be right would make
# the filter take q̂ exactly there; 0.01 rad is well below the errors at stake (Table 1: >= 0.1 rad).
ORACLE_FLOOR = 0.01
ORACLE = "oracle_sigma_ekf"  # the key of :func:`oracle_sigma_ekf`'s result in a building's diagnostics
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


def oracle_covariance(q_net: np.ndarray, cov_net: np.ndarray, q_gt: np.ndarray,
                      floor: float = ORACLE_FLOOR) -> np.ndarray:
    """The oracle covariance ``(N, 3, 3)`` rad² of OrientNet's orientations ``q_net (N, 4)``:
    ``diag(max(δᵢ², floor²))`` with ``δ = q_gt ⊟ q_net = 2·log(q_net⁻¹ ⊗ q_gt)`` the true error (rad,
    in ``q_net``'s tangent space, the device frame: the ``δ`` of ``manifold_nll`` and the space of the
    EKF's measurement covariance). ``floor`` (rad, > 0) bounds each σ from below. Where ``q_gt (N, 4)``
    is not finite the network's own ``cov_net (N, 3, 3)`` is kept."""
    if not floor > 0:
        raise ValueError(f"oracle_covariance: floor must be > 0 rad, got {floor}")
    known = np.isfinite(q_gt).all(axis=1)
    delta = boxminus(np.where(known[:, None], q_gt, q_net), q_net)
    oracle = np.maximum(delta**2, floor**2)[:, :, None] * np.eye(3)
    return np.where(known[:, None, None], oracle, cov_net)


def oracle_sigma_ekf(method: OrientNetEkfMethod, trajectories: Sequence[Trajectory],
                     validation: Sequence[Trajectory] = (), floor: float = ORACLE_FLOOR) -> dict[str, Any]:
    """The EKF of ``method`` (a tuned :class:`OrientNetEkfMethod`: its variant ``gyro_bias``,
    ``q_scale`` rad² per step, ``r_scale``, ``init_sigma``) on OrientNet's orientations ``q̂`` for the
    ``trajectories`` with ground truth, fed once the network's own Σ and once :func:`oracle_covariance`
    (``floor`` rad) in its place. With ``validation`` (the trajectories ``method`` was tuned on) and a
    tuning grid, ``(q_scale, r_scale)`` is also re-chosen for the oracle: the grid's cell of lowest
    validation RMSE with the oracle Σ (same variant), then run on ``trajectories``.

    RMSE: rad, the angle between the filtered and the true orientation (device → world, no alignment,
    as Table 1 scores OrientNet + EKF) over every scored step of ``trajectories``; ``own_sigma_rmse``
    is Table 1's row. Returns ``{"method": its name, "filter": words, "variant" (where the method chose one), "q_scale",
    "r_scale", "floor", "own_sigma_rmse", "oracle_rmse", "oracle_retuned": None | {"q_scale",
    "r_scale", "validation_rmse", "rmse"}}``.
    """
    if method.needs_tuning:
        raise ValueError(f"oracle_sigma_ekf: method '{method.name}' is not tuned yet (tune_on first)")
    test = with_ground_truth(trajectories)
    if not test:
        raise ValueError("oracle_sigma_ekf: no trajectory with ground-truth orientation")

    def measurements(trajs: Sequence[Trajectory]) -> tuple[list, list]:
        """OrientNet's ``(q̂, Σ)`` on each of ``trajs``, and the same ``q̂`` with the oracle Σ."""
        own = [method.measurements(t) for t in trajs]
        return own, [(q, oracle_covariance(q, cov, t.q_gt, floor)) for t, (q, cov) in zip(trajs, own)]

    cell = (method.q_scale, method.r_scale)
    own, with_oracle = measurements(test)
    chosen = {"variant": method.tuning["variant"]} if "variant" in (method.tuning or {}) else {}
    result = {"method": method.name, "filter": describe_filter(method.gyro_bias), **chosen, "q_scale": method.q_scale,
              "r_scale": method.r_scale, "floor": float(floor), "own_sigma_rmse": method.rmse_with(test, own)[cell],
              "oracle_rmse": method.rmse_with(test, with_oracle)[cell], "oracle_retuned": None}
    tuned_on = with_ground_truth(validation)
    if tuned_on and method.tuning_cells():
        grid = method.rmse_with(tuned_on, measurements(tuned_on)[1], method.tuning_cells())
        best = min(grid, key=grid.get)
        result["oracle_retuned"] = {"q_scale": best[0], "r_scale": best[1], "validation_rmse": grid[best],
                                    "rmse": method.rmse_with(test, with_oracle, [best])[best]}
    return result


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
    oracles = [r[ORACLE] for r in results.values() if r.get(ORACLE)]
    if oracles:
        def oracle(text: Callable[[Mapping[str, Any]], str]) -> Callable[[Mapping[str, Any]], str]:
            return lambda r: text(r[ORACLE]) if r.get(ORACLE) else "–"

        def retuned(o: Mapping[str, Any]) -> str:
            t = o["oracle_retuned"]
            return "–" if t is None else f"{t['rmse']:.3f} (q {t['q_scale']:g}, r {t['r_scale']:g})"

        rows += [
            ("OrientNet + EKF (chosen), its own Σ: RMSE (rad)",
             oracle(lambda o: f"{o['own_sigma_rmse']:.3f} ({o.get('variant', o['filter'])}, q {o['q_scale']:g}, "
                              f"r {o['r_scale']:g})")),
            ("OrientNet + EKF (chosen), Σ replaced by the true error (oracle): RMSE (rad)",
             oracle(lambda o: f"{o['oracle_rmse']:.3f}")),
            ("… oracle Σ, q_scale and r_scale re-tuned for it on validation: RMSE (rad)", oracle(retuned)),
        ]
    lines = ["# OrientNet error diagnostics", "",
             "What the error is made of (`idol_lightning/evaluation/orientnet_diagnostics.py` explains each row).", "",
             "| | " + " | ".join(labels) + " |", "|---|" + "---:|" * len(labels)]
    lines += [f"| {name} | " + " | ".join(cell(results[k]) for k in labels) + " |" for name, cell in rows]
    if oracles:
        lines += ["", f"Oracle Σ = diag(max(δᵢ², floor²)), δ = q ⊟ q̂ the true error of OrientNet's q̂ (rad, "
                      f"device frame), floor {oracles[0]['floor']:g} rad; the filter (variant, q_scale, r_scale) "
                      f"is {oracles[0]['method']}'s as tuned on validation data, its own-Σ row Table 1's number. "
                      f"An oracle far below the phone API's RMSE (table1.md) says Σ fails to flag OrientNet's bad "
                      f"stretches; one near the API's or above says q̂ is too wrong for too long for any weighting "
                      f"to fix."]
    md, js = out_dir / "orientnet_diagnostics.md", out_dir / "orientnet_diagnostics.json"
    md.write_text("\n".join(lines) + "\n")
    js.write_text(json.dumps(results, indent=2) + "\n")
    return {"md": md, "json": js}
