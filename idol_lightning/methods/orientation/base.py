"""The orientation methods' shared base: :class:`OrientationMethod`, checkpoint kinds, and the helpers
every orientation method uses (the time steps, the true initial orientation, the OrientNet loader).

Alignment modes (``align``, the scorer's ``ALIGN_MODES``; docs/metrics.md):

- ``"heading"``: the estimate lives in the method's own z-up world frame (the phone's CoreMotion
  frame, a filter's magnetic-north ENU frame), which differs from the ground truth's by a heading
  only; it is rotated about the vertical by one heading offset per trajectory, the circular mean
  over its steps (BROAD's convention): API, Madgwick, Mahony, VQF, MUSE. Aligning once by the
  initial orientation instead (``align: start``, docs/metrics.md): a single-step alignment turns the filter's
  start-up transient (its first heading from one, possibly distorted, magnetometer sample; its
  first tilt from one accelerometer sample in motion) into a constant error for the whole
  trajectory, which penalised the baselines by up to 1.2 rad on ``mini``. The fitted heading only
  favours them; ``align: start`` in ``conf/methods/orientation.yaml`` restores the old rule.
- ``"none"``: the estimate is already in the ground truth's frame. Relative methods (gyro
  integration, Brossard et al.) start from the true initial orientation; OrientNet and
  OrientNet + EKF are absolute (trained to output the world frame) and must not be aligned.
"""
from __future__ import annotations

import functools
from typing import Optional, Sequence

import numpy as np

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.methods.base import Method, MethodOutput
from idol_lightning.metrics import align_orientation
from idol_lightning.runs import BROSSARD, ORIENTNET, POSITION  # noqa: F401 (the checkpoint kinds, re-exported)

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])  # the unit quaternion, scalar first


class OrientationMethod(Method):
    """An orientation method (:class:`~idol_lightning.methods.base.Method` whose output has ``q``)."""

    name: str = "method"
    align: str = "heading"  # one of the scorer's ALIGN_MODES (module doc)

    def __call__(self, traj: Trajectory) -> MethodOutput:
        out = super().__call__(traj)
        if out.q is None:
            raise ValueError(f"{traj.meta.source}: orientation method '{self.name}' returned no orientation")
        return out


def step_dt(traj: Trajectory) -> np.ndarray:
    """``dt[k] = t_k − t_{k−1}`` (s), ``dt[0] = 0``."""
    return np.diff(traj.t, prepend=traj.t[0])


def first_finite(q: np.ndarray) -> int:
    return int(np.argmax(np.isfinite(q).all(axis=1)))


def from_true_start(traj: Trajectory, q_rel: np.ndarray) -> np.ndarray:
    """Relative orientations ``q_rel`` re-expressed so they equal the ground truth at its first finite step."""
    return align_orientation(q_rel, traj.q_gt, at=first_finite(traj.q_gt))


def with_ground_truth(trajectories: Sequence[Trajectory]) -> list[Trajectory]:
    """The trajectories with a finite ground-truth orientation somewhere (the ones a tuning or a score can use)."""
    return [t for t in trajectories if need_ground_truth(t) is None]


def need_ground_truth(traj: Trajectory) -> Optional[str]:
    if traj.q_gt is None or not np.isfinite(traj.q_gt).all(axis=1).any():
        return "no finite ground-truth orientation to start from"
    return None


@functools.lru_cache(maxsize=4)
def orientnet_predictor(checkpoint: str):
    """The ``OrientationPredictor`` of an OrientNet checkpoint, loaded once and shared."""
    from idol_lightning.inference import OrientationPredictor

    return OrientationPredictor.from_checkpoint(checkpoint)


