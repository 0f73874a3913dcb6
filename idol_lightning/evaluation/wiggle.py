"""The sideways oscillation ("wiggle") of ground-truth and predicted paths at the gait's frequencies.

For each trajectory and each method's prediction file (the format of
:mod:`idol_lightning.evaluation.predictions`), over the walking samples of the ground truth
(:func:`~idol_lightning.metrics.wiggle.walking_mask`):

- ``lateral_stride``: the band amplitude (m) of the path's lateral offset from its own smoothed
  course in the stride band (``[1 − w, 1 + w] ×`` the stride frequency, half the ground truth's step
  frequency), ``lateral_step`` the same in the step band;
- ``error_lateral_stride`` / ``error_lateral_step``: the band amplitude of the lateral component of
  the position error (estimate − ground truth, along the ground truth's course); ``error_forward_step``
  the forward component in the step band (the surge);
- ``gain_stride`` and ``phase_stride_deg``: how the path's lateral offset follows the ground truth's
  in the stride band (:func:`~idol_lightning.metrics.wiggle.band_transfer`: 1 and 0° for a path that
  reproduces the true sway, 0 for one without it);
- ``stride_hz``: the stride frequency used.

The ground truth is reported as the method ``ground_truth`` (its error is 0). Band amplitudes are
:func:`~idol_lightning.metrics.wiggle.band_amplitude` (m, the amplitude of the one sinusoid with the
band's power). Pooled rows average the per-trajectory powers (the squares) and take the root.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.evaluation.predictions import (
    prediction_path,
    read_prediction,
    resample_prediction,
    write_prediction,
)
from idol_lightning.evaluation.scorer import score
from idol_lightning.methods.orientation.sources import ApiOrientation, GroundTruthOrientation
from idol_lightning.methods.position.learned import LearnedPositionMethod
from idol_lightning.metrics.wiggle import (
    SEGMENT_S,
    band_amplitude,
    band_transfer,
    path_offsets,
    project_error,
    step_frequency,
    walking_mask,
    welch_psd,
)

GROUND_TRUTH = "ground_truth"
ORIENTATIONS = {"ground_truth": GroundTruthOrientation, "api": ApiOrientation}
BAND_HALF_WIDTH = 0.2  # the bands are [0.8, 1.2] × the stride and step frequencies
KEYS = ("lateral_stride", "lateral_step", "error_lateral_stride", "error_lateral_step", "error_forward_step")


def _bands(stride_hz: float, w: float) -> dict[str, tuple[float, float]]:
    return {"stride": ((1 - w) * stride_hz, (1 + w) * stride_hz),
            "step": (2 * (1 - w) * stride_hz, 2 * (1 + w) * stride_hz)}


def trajectory_wiggle(traj: Trajectory, estimates: Mapping[str, np.ndarray], band_half_width: float = BAND_HALF_WIDTH,
                      segment_s: float = SEGMENT_S) -> dict[str, dict[str, float]]:
    """``{method: {key: m, "stride_hz": Hz}}`` for one trajectory (module docstring).

    ``estimates[name] (N, 2)`` m on the trajectory's timestamps; the ground truth ``traj.p_gt`` must be
    finite (x, y and z: the step frequency comes from the height).
    """
    if traj.p_gt is None or not np.isfinite(traj.p_gt).all():
        raise ValueError(f"{traj.meta.name}: the wiggle needs a finite ground-truth position")
    rate = 1.0 / float(np.median(np.diff(traj.t)))
    gt = path_offsets(traj.p_gt, rate)
    walking = walking_mask(gt.speed)
    stride_hz = 0.5 * step_frequency(traj.p_gt[:, 2], walking, rate, segment_s=segment_s)
    bands = _bands(stride_hz, band_half_width)

    def amp(x: np.ndarray, band: str) -> float:
        f, psd, count = welch_psd(x, walking, rate, segment_s)
        return band_amplitude(f, psd, bands[band]) if count else float("nan")

    out: dict[str, dict[str, float]] = {}
    for name, p in {GROUND_TRUTH: traj.p_gt, **estimates}.items():
        own = path_offsets(p, rate)
        e_lat, e_fwd = project_error(p, traj.p_gt, rate)
        out[name] = {"lateral_stride": amp(own.lateral, "stride"), "lateral_step": amp(own.lateral, "step"),
                     "error_lateral_stride": amp(e_lat, "stride"), "error_lateral_step": amp(e_lat, "step"),
                     "error_forward_step": amp(e_fwd, "step"), "stride_hz": stride_hz}
        h = band_transfer(gt.lateral, own.lateral, walking, rate, bands["stride"], segment_s)
        out[name].update(gain_stride=abs(h), phase_stride_deg=float(np.degrees(np.angle(h))))
    return out


def wiggle_table(trajectories: Sequence[Trajectory], pred_dirs: Mapping[str, Path],
                 band_half_width: float = BAND_HALF_WIDTH) -> dict[str, dict[str, dict[str, float]]]:
    """``{trajectory name: {method: values}}`` plus pooled ``"all"`` (root of the mean power) for the
    methods' prediction folders ``pred_dirs`` (``{method: PRED_DIR}``)."""
    table: dict[str, dict[str, dict[str, float]]] = {}
    for traj in trajectories:
        estimates = {}
        for method, folder in pred_dirs.items():
            pred, inside = resample_prediction(read_prediction(prediction_path(folder, traj.meta.name)), traj.t)
            if pred.pos is None or not inside.all():
                raise ValueError(f"{prediction_path(folder, traj.meta.name)}: needs positions over the whole trajectory")
            estimates[method] = pred.pos[:, :2]
        table[traj.meta.name] = trajectory_wiggle(traj, estimates, band_half_width)
    methods = [GROUND_TRUTH, *pred_dirs]
    table["all"] = {m: {k: float(np.sqrt(np.nanmean([row[m][k] ** 2 for row in table.values()]))) for k in KEYS}
                    for m in methods}
    for m in methods:  # gain, phase and frequency: the mean over trajectories
        for k in ("stride_hz", "gain_stride", "phase_stride_deg"):
            table["all"][m][k] = float(np.nanmean([table[n][m][k] for n in table if n != "all"]))
    return table


def predict_folder(checkpoint: Path, trajectories: Sequence[Trajectory], out: Path,
                   orientation: str = "ground_truth", test_window: int | None = None) -> dict:
    """Write a position checkpoint's predictions of ``trajectories`` to ``out`` (one file each) with
    the orientation source ``orientation`` (``ground_truth`` or ``api``: the phone's, aligned on the
    first 5 s) and return their scores (:func:`~idol_lightning.evaluation.scorer.score`)."""
    if orientation not in ORIENTATIONS:
        raise ValueError(f"orientation must be one of {sorted(ORIENTATIONS)}, got {orientation!r}")
    method = LearnedPositionMethod(str(checkpoint), ORIENTATIONS[orientation](), test_window=test_window)
    for traj in trajectories:
        write_prediction(prediction_path(out, traj.meta.name), traj.t, pos=method(traj).pos)
    return score(trajectories, out)


def wiggle_markdown(table: Mapping[str, Mapping[str, Mapping[str, float]]]) -> str:
    """A markdown table, amplitudes in cm, one row per trajectory and method."""
    head = ("| trajectory | method | stride Hz | lateral, stride band | lateral, step band "
            "| lateral error, stride band | lateral error, step band | forward error, step band "
            "| gain, phase on the true sway |")
    lines = [head, "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, methods in table.items():
        for method, v in methods.items():
            cells = " | ".join(f"{100 * v[k]:.1f}" for k in KEYS)
            lines.append(f"| {name} | {method} | {v['stride_hz']:.2f} | {cells} "
                         f"| {v['gain_stride']:.1f}, {v['phase_stride_deg']:.0f}° |")
    return "\n".join(lines) + "\n"
