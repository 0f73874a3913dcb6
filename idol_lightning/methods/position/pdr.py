"""Pedestrian dead reckoning (PDR): count steps, give each a length and a heading, chain them.

The paper's PDR baseline (§Experiments, after RoNIN) "regresses a heading and distance every
physical step" with a fixed stride of 0.67 m and the phone's heading. Here:

1. :func:`detect_steps`: peaks of the low-passed accelerometer magnitude ``|f|`` (one per step: the
   body's vertical bounce peaks once per step). The magnitude does not depend on how the phone is
   held, so no orientation is needed to count.
2. :func:`stride_lengths`: a fixed length per step (the paper's 0.67 m) or Weinberg's model.
3. :func:`pdr_positions`: each step advances the position by its stride along the walking heading
   at the step.

:class:`PdrMethod` is the position method of the tables: PDR on any orientation source.

Frames and units: ``acc`` is specific force (m/s², device frame, about +9.81 on the up axis at
rest), ``t`` s, headings rad in the world frame (z up, counter-clockwise from world x), positions
m in the world x-y plane. Quaternions are scalar first and map device → world.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
from scipy.signal import butter, find_peaks, sosfiltfilt
from scipy.stats import circmean

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.geometry import yaw_of
from idol_lightning.methods.base import MethodOutput
from idol_lightning.methods.orientation.base import IDENTITY
from idol_lightning.methods.orientation.sources import OrientationSource
from idol_lightning.methods.position.base import PositionMethod, initial_position

PAPER_STRIDE_M = 0.67  # m per step, the paper's PDR baseline
MAX_STEP_S = 1.0  # s, the longest a single step is taken to last (longer gaps are pauses)
# Weinberg (2002, Analog Devices application note AN-602, "Using the ADXL202 in pedometer and
# personal navigation applications") models a step as ``K · (a_max − a_min)^{1/4}`` and calibrates
# ``K`` per person; it has no universal value. The default makes a peak-to-peak swing of the
# low-passed magnitude of WEINBERG_REFERENCE_SWING (4 m/s², about ±2 m/s², a typical handheld
# walk) give the paper's 0.67 m, so the two models agree on an average walker.
WEINBERG_REFERENCE_SWING = 4.0  # m/s²
WEINBERG_K = PAPER_STRIDE_M / WEINBERG_REFERENCE_SWING**0.25  # m / (m/s²)^{1/4}, ≈ 0.474


def _check_times(t: np.ndarray) -> np.ndarray:
    """``t`` as float64; it must have shape ``(N,)``, ``N ≥ 2``, and increase strictly."""
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or len(t) < 2:
        raise ValueError(f"timestamps must have shape (N,) with N >= 2, got {t.shape}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("timestamps must be strictly increasing")
    return t


def _rate(t: np.ndarray) -> float:
    """Median sample rate (Hz) of timestamps ``t`` (s)."""
    return float(1.0 / np.median(np.diff(_check_times(t))))


def filtered_magnitude(acc: np.ndarray, t: np.ndarray, cutoff_hz: float = 3.0, order: int = 4) -> np.ndarray:
    """``|acc|`` (m/s², ``(N,)``) low-passed by a zero-phase Butterworth filter.

    ``acc (N, 3)`` m/s², ``t (N,)`` s (near-uniform sampling is assumed; the rate is the median).
    ``order`` is that of the Butterworth design; forward-backward filtering doubles it and removes
    the delay, so peaks stay at the samples where they occur.
    """
    acc = np.asarray(acc, dtype=np.float64)
    if acc.ndim != 2 or acc.shape[1] != 3 or len(acc) != len(t):
        raise ValueError(f"acc must have shape (N, 3) with N = len(t) = {len(t)}, got {acc.shape}")
    fs = _rate(t)
    if not 0.0 < cutoff_hz < 0.5 * fs:
        raise ValueError(f"cutoff_hz must lie in (0, {0.5 * fs:g}) Hz (half the {fs:g} Hz rate), got {cutoff_hz}")
    sos = butter(order, cutoff_hz, btype="low", fs=fs, output="sos")
    padlen = min(3 * (2 * len(sos) + 1), len(acc) - 1)
    return sosfiltfilt(sos, np.linalg.norm(acc, axis=1), padlen=padlen)


def detect_steps(acc: np.ndarray, t: np.ndarray, cutoff_hz: float = 3.0, order: int = 4,
                 min_interval_s: float = 0.3, min_height: float = 0.5, min_prominence: float = 0.8) -> np.ndarray:
    """Sample indices (``(S,)`` int, increasing) of the steps in a recording.

    A step is a peak of the low-passed magnitude ``m = |acc|`` (:func:`filtered_magnitude`,
    Butterworth of ``order`` at ``cutoff_hz`` Hz, zero phase) that

    - rises at least ``min_height`` m/s² above the recording's median of ``m`` (≈ g: while walking
      the vertical acceleration averages zero, so the median is the resting level),
    - has a prominence of at least ``min_prominence`` m/s² (the drop to the deeper of the troughs on
      either side before a higher peak; a bounce of amplitude A has 2A),
    - lies at least ``min_interval_s`` s after the previous step (the higher peak wins), i.e. at
      most ``1 / min_interval_s`` steps per second.

    ``acc (N, 3)`` is specific force in m/s² in any device frame (the magnitude is independent of
    the phone's attitude), ``t (N,)`` s. Standing still leaves ``m`` flat at g, so pauses give no
    steps; sharp handling (shaking the phone) does give spurious ones.
    """
    m = filtered_magnitude(acc, t, cutoff_hz, order)
    distance = max(1, int(round(min_interval_s * _rate(t))))
    peaks, _ = find_peaks(m, height=float(np.median(m)) + min_height, prominence=min_prominence, distance=distance)
    return peaks


def _check_steps(steps: np.ndarray, n: int) -> np.ndarray:
    """``steps`` as int indices; they must be strictly increasing and lie in ``[0, n)``."""
    steps = np.asarray(steps)
    if steps.ndim != 1 or (len(steps) and not np.issubdtype(steps.dtype, np.integer)):
        raise ValueError(f"steps must be a 1-D array of sample indices, got shape {steps.shape} dtype {steps.dtype}")
    steps = steps.astype(np.int64)
    if len(steps) and (steps[0] < 0 or steps[-1] >= n or np.any(np.diff(steps) <= 0)):
        raise ValueError(f"steps must be strictly increasing indices in [0, {n})")
    return steps


def _step_starts(t: np.ndarray, steps: np.ndarray, max_step_s: float) -> np.ndarray:
    """Time (s) at which each step begins: the previous step, or ``max_step_s`` before it if later."""
    if max_step_s <= 0:
        raise ValueError(f"max_step_s must be positive, got {max_step_s}")
    t_step = t[steps]
    previous = np.concatenate([[-np.inf], t_step[:-1]])
    return np.maximum(previous, t_step - max_step_s)


def stride_lengths(acc: np.ndarray, t: np.ndarray, steps: np.ndarray, model: str = "fixed",
                   stride_m: float = PAPER_STRIDE_M, weinberg_k: float = WEINBERG_K, cutoff_hz: float = 3.0,
                   order: int = 4, max_step_s: float = MAX_STEP_S) -> np.ndarray:
    """Length (m, ``(S,)``) of each step.

    - ``model="fixed"``: ``stride_m`` for every step (the paper: 0.67 m).
    - ``model="weinberg"``: ``weinberg_k · (a_max − a_min)^{1/4}`` with ``a_max``, ``a_min`` (m/s²)
      the extremes of the low-passed magnitude (same filter as :func:`detect_steps`) over the step's
      interval, from the previous step (at most ``max_step_s`` s back) to this one. ``weinberg_k``
      is in m/(m/s²)^{1/4}; see :data:`WEINBERG_K` for the default and its origin. A harder bounce
      gives a longer step.

    ``acc (N, 3)`` m/s² (device frame), ``t (N,)`` s, ``steps (S,)`` sample indices.
    """
    steps = _check_steps(steps, len(t))
    if model == "fixed":
        return np.full(len(steps), float(stride_m))
    if model != "weinberg":
        raise ValueError(f"unknown stride model {model!r}; expected 'fixed' or 'weinberg'")
    t = np.asarray(t, dtype=np.float64)
    m = filtered_magnitude(acc, t, cutoff_hz, order)
    starts = np.searchsorted(t, _step_starts(t, steps, max_step_s), side="left")
    swing = np.array([np.ptp(m[a:s + 1]) for a, s in zip(starts, steps)])
    return weinberg_k * swing**0.25


def pdr_positions(t: np.ndarray, steps: np.ndarray, strides: np.ndarray, heading: np.ndarray,
                  start_xy=(0.0, 0.0), interpolation: str = "linear", max_step_s: float = MAX_STEP_S) -> np.ndarray:
    """World x-y positions (m, ``(N, 2)``) from steps, their lengths and the walking heading.

    Step ``k`` (sample ``steps[k]``) moves ``strides[k]`` m along ``heading[steps[k]]`` (rad, world
    yaw of the walking direction, counter-clockwise from world x); the path starts at ``start_xy``.
    Between steps:

    - ``interpolation="linear"``: each step's displacement is spread uniformly in time over the
      step, from the previous step (or ``max_step_s`` s before this one if that is later, so a step
      after a pause is not smeared over the pause) to the step's sample; the path is continuous.
    - ``interpolation="previous"``: piecewise constant, the position jumps at each step's sample.

    ``t (N,)`` s, ``steps (S,)`` sample indices, ``strides (S,)`` m, ``heading (N,)`` rad.
    """
    t = np.asarray(t, dtype=np.float64)
    steps = _check_steps(steps, len(t))
    strides = np.asarray(strides, dtype=np.float64)
    heading = np.asarray(heading, dtype=np.float64)
    if strides.shape != steps.shape:
        raise ValueError(f"strides {strides.shape} must match steps {steps.shape}")
    if heading.shape != t.shape:
        raise ValueError(f"heading must have shape (N,) = {t.shape}, got {heading.shape}")
    start = np.asarray(start_xy, dtype=np.float64).reshape(2)
    h = heading[steps]
    moves = strides[:, None] * np.column_stack([np.cos(h), np.sin(h)])
    knots = start + np.concatenate([np.zeros((1, 2)), np.cumsum(moves, axis=0)])  # knots[j]: after j steps
    if interpolation == "previous":
        return knots[np.searchsorted(steps, np.arange(len(t)), side="right")]
    if interpolation != "linear":
        raise ValueError(f"unknown interpolation {interpolation!r}; expected 'linear' or 'previous'")
    if len(steps) == 0:
        return np.tile(start, (len(t), 1))
    # Step k runs from (begin_k, knots[k]) to (t[steps[k]], knots[k + 1]); np.interp holds the ends.
    times = np.column_stack([_step_starts(t, steps, max_step_s), t[steps]]).ravel()
    values = np.stack([knots[:-1], knots[1:]], axis=1).reshape(-1, 2)
    return np.column_stack([np.interp(t, times, values[:, i]) for i in range(2)])


def pdr(acc: np.ndarray, t: np.ndarray, heading: np.ndarray, model: str = "fixed", stride_m: float = PAPER_STRIDE_M,
        weinberg_k: float = WEINBERG_K, start_xy=(0.0, 0.0), interpolation: str = "linear", cutoff_hz: float = 3.0,
        order: int = 4, min_interval_s: float = 0.3, min_height: float = 0.5, min_prominence: float = 0.8,
        max_step_s: float = MAX_STEP_S) -> np.ndarray:
    """PDR positions (m, ``(N, 2)``, world x-y) of a recording: :func:`detect_steps` →
    :func:`stride_lengths` → :func:`pdr_positions` (see them for the arguments).

    ``acc (N, 3)`` m/s² device frame, ``t (N,)`` s, ``heading (N,)`` rad world yaw of the walking
    direction (e.g. :func:`walking_heading` of an orientation estimate).
    """
    steps = detect_steps(acc, t, cutoff_hz, order, min_interval_s, min_height, min_prominence)
    strides = stride_lengths(acc, t, steps, model, stride_m, weinberg_k, cutoff_hz, order, max_step_s)
    return pdr_positions(t, steps, strides, heading, start_xy, interpolation, max_step_s)


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped to ``[-π, π)``."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def walking_heading(q: np.ndarray, heading_offset: float = 0.0) -> np.ndarray:
    """Walking heading (rad, ``(N,)``, world yaw in ``[-π, π)``) from device orientations ``q (N, 4)``.

    The yaw of the device x axis projected on the world floor (:func:`~idol_lightning.geometry.yaw_of`)
    plus ``heading_offset`` (rad, constant): the grip angle from the device x axis to the walking
    direction (e.g. π/2 when the phone's top, its y axis, points ahead). Undefined while the x axis
    points straight up or down.
    """
    return _wrap(yaw_of(np.asarray(q, dtype=np.float64)) + heading_offset)


def fit_heading_offset(device_yaw: np.ndarray, p_gt: np.ndarray, t: np.ndarray, seconds: float = 10.0,
                       min_speed: float = 0.3, window_s: float = 1.0) -> float:
    """Constant offset (rad, in ``[-π, π)``) from ``device_yaw`` to the ground-truth walking direction.

    The walking direction is that of the ground-truth velocity, the displacement over ``window_s`` s
    centred on each sample (one stride of two steps at 1 s, which cancels the lateral sway of the
    gait and the ground truth's jitter). Over the first ``seconds`` s of motion (from the first
    sample faster than ``min_speed`` m/s), the offset is the circular mean of
    ``direction − device_yaw`` over the samples faster than ``min_speed``. Then
    ``walking_heading(q, offset)`` uses only the initial pose; the offset also absorbs any constant
    yaw between the orientation's world frame and the ground truth's.

    ``device_yaw (N,)`` rad (e.g. ``yaw_of(q)``), ``p_gt (N, ≥2)`` m world, ``t (N,)`` s.
    """
    t = _check_times(t)
    device_yaw = np.asarray(device_yaw, dtype=np.float64)
    p = np.asarray(p_gt, dtype=np.float64)
    if device_yaw.shape != t.shape or p.ndim != 2 or p.shape[0] != len(t) or p.shape[1] < 2:
        raise ValueError(f"device_yaw must have shape (N,) and p_gt (N, >=2) with N = {len(t)}, "
                         f"got {device_yaw.shape} and {p.shape}")
    ahead = np.minimum(t + 0.5 * window_s, t[-1])
    behind = np.maximum(t - 0.5 * window_s, t[0])
    displacement = np.column_stack([np.interp(ahead, t, p[:, i]) - np.interp(behind, t, p[:, i]) for i in range(2)])
    velocity = displacement / (ahead - behind)[:, None]
    moving = np.linalg.norm(velocity, axis=1) > min_speed
    if not moving.any():
        raise ValueError(f"the ground truth never moves faster than {min_speed} m/s")
    chosen = moving & (t <= t[np.argmax(moving)] + seconds)
    direction = np.arctan2(velocity[chosen, 1], velocity[chosen, 0])
    return float(_wrap(circmean(direction - device_yaw[chosen], high=np.pi, low=-np.pi)))


class PdrMethod(PositionMethod):
    """Pedestrian dead reckoning (paper: a step every detected accelerometer peak, 0.67 m, heading
    from the phone's orientation).

    The walking direction is the device heading from the orientation source plus one constant grip
    offset fitted on the first ``align_s`` seconds of the ground-truth path (the initial pose; a
    subject may hold the phone at 90° to the walking direction). ``stride_model``: ``"fixed"``
    (``stride_m``) or ``"weinberg"``.
    """

    def __init__(self, orientation: Optional[OrientationSource] = None, stride_m: float = 0.67,
                 stride_model: str = "fixed", align_s: float = 10.0, name: Optional[str] = None) -> None:
        if not stride_m > 0:
            raise ValueError(f"PdrMethod: stride_m must be > 0 m, got {stride_m}")
        if stride_model not in ("fixed", "weinberg"):
            raise ValueError(f"PdrMethod: stride_model must be 'fixed' or 'weinberg', got {stride_model!r}")
        self.stride_m, self.stride_model, self.align_s = float(stride_m), stride_model, float(align_s)
        super().__init__(orientation, name)

    def estimate(self, traj: Trajectory) -> MethodOutput:
        q = self.orientation(traj)
        q = np.where(np.isfinite(q).all(axis=1, keepdims=True), q, IDENTITY)
        yaw = yaw_of(q)
        p_gt = np.nan_to_num(traj.p_gt[:, :2])
        offset = fit_heading_offset(yaw, p_gt, traj.t, seconds=self.align_s)
        heading = walking_heading(q, offset)
        pos = pdr(traj.acc, traj.t, heading, model=self.stride_model, stride_m=self.stride_m,
                  start_xy=initial_position(traj)[1])
        return MethodOutput(pos=pos, q=q)
