"""The one method interface: ``method(traj) -> MethodOutput`` with a ``name`` and a scoring ``align``.

A method estimates orientation, position or both for one trajectory. Its output is checked here
(shapes, finiteness) and written by the runner as one prediction file per trajectory
(:mod:`idol_lightning.evaluation.predictions`). ``align`` is the scorer's alignment mode for the
method's output (``idol_lightning.metrics.alignment.ALIGN_MODES``): ``"none"`` for estimates already in
the ground truth's frame (every position method starts from the known initial pose), ``"heading"``
for orientations in the method's own z-up frame.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, Optional, Sequence

import numpy as np

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.metrics.alignment import ALIGN_MODES


@dataclass
class MethodOutput:
    """One trajectory's estimate: ``q (N, 4)`` unit, device → the method's world frame; its error
    covariance ``cov (N, 3, 3)`` rad² where predicted; ``pos (N, 2)`` m, world x-y."""

    q: Optional[np.ndarray] = None
    cov: Optional[np.ndarray] = None
    pos: Optional[np.ndarray] = None


class Method(ABC):
    """Base class: subclasses implement :meth:`estimate`; :meth:`__call__` checks its output."""

    name: str = "method"
    align: str = "none"
    # Kind of checkpoint the method needs ("orientnet", "brossard", "position"), or None.
    needs_checkpoint: ClassVar[Optional[str]] = None
    # Kind of checkpoint the method uses when given one (filled in by ``instantiate_methods``).
    uses_checkpoint: ClassVar[Optional[str]] = None
    needs_tuning: bool = False  # True until tune_on has run, for methods with a tuning grid

    def __init__(self, name: Optional[str] = None, align: Optional[str] = None) -> None:
        if name is not None:
            self.name = name
        if align is not None:
            if align not in ALIGN_MODES:
                raise ValueError(f"{type(self).__name__}: align must be one of {ALIGN_MODES}, got {align!r}")
            self.align = align

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        """Why the method cannot run on ``traj`` (a missing input), or None."""
        return None

    def tune_on(self, trajectories: Sequence[Trajectory]) -> Optional[dict[str, Any]]:
        """Choose the method's free settings on held-out training trajectories; None if it has none."""
        return None

    @abstractmethod
    def estimate(self, traj: Trajectory) -> MethodOutput:
        """The method's raw output on ``traj`` (checked by :meth:`__call__`)."""

    def __call__(self, traj: Trajectory) -> MethodOutput:
        reason = self.unavailable(traj)
        if reason is not None:
            raise ValueError(f"{traj.meta.source}: method '{self.name}' cannot run: {reason}")
        out = self.estimate(traj)
        n = len(traj)
        if out.q is None and out.pos is None:
            raise ValueError(f"{traj.meta.source}: method '{self.name}' returned neither orientation nor position")
        q = None
        if out.q is not None:
            q = np.asarray(out.q, dtype=np.float64)
            if q.shape != (n, 4) or not np.isfinite(q).all():
                raise ValueError(f"{traj.meta.source}: method '{self.name}' returned orientations of shape "
                                 f"{q.shape} (expected ({n}, 4), all finite)")
            q = q / np.linalg.norm(q, axis=1, keepdims=True)
        cov = None if out.cov is None else np.asarray(out.cov, dtype=np.float64)
        if cov is not None and (cov.shape != (n, 3, 3) or not np.isfinite(cov).all()):
            raise ValueError(f"{traj.meta.source}: method '{self.name}' returned covariances of shape {cov.shape} "
                             f"(expected ({n}, 3, 3), all finite)")
        pos = None if out.pos is None else np.asarray(out.pos, dtype=np.float64)
        if pos is not None and (pos.shape != (n, 2) or not np.isfinite(pos).all()):
            raise ValueError(f"{traj.meta.source}: method '{self.name}' returned positions of shape {pos.shape} "
                             f"(expected ({n}, 2), all finite)")
        return MethodOutput(q=q, cov=cov, pos=pos)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, align={self.align!r})"
