"""The interface of an orientation source, the orientation ``q (N, 4)`` (device → the ground truth's
world frame, z up, scalar first) that rotates the IMU into the world frame for a position model, and
the ground truth as one. The phone's API and the learned orientation are the methods'
(:mod:`idol_lightning.methods.orientation.sources`); the data modules only need this interface.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Optional, Sequence

import numpy as np

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.validation import DataError


class OrientationSource(ABC):
    """Base class: :meth:`orientation` gives ``q (N, 4)`` device → ground-truth world frame."""

    name: str = "source"
    needs_preparation: bool = False  # True when prepare() must see validation trajectories first

    def prepare(self, validation: Sequence[Trajectory]) -> None:
        """Choose free settings on held-out training trajectories (default: none)."""

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        """Why the source cannot give an orientation for ``traj``, or None."""
        return None

    @abstractmethod
    def orientation(self, traj: Trajectory) -> np.ndarray:
        """``q (N, 4)`` for ``traj`` (checked by :meth:`__call__`)."""

    def __call__(self, traj: Trajectory) -> np.ndarray:
        reason = self.unavailable(traj)
        if reason is not None:
            raise DataError(traj.meta.source, f"orientation source '{self.name}' cannot run: {reason}")
        q = np.asarray(self.orientation(traj), dtype=np.float64)
        if q.shape != (len(traj), 4):
            raise ValueError(f"{traj.meta.source}: orientation source '{self.name}' returned shape {q.shape}, "
                             f"expected ({len(traj)}, 4)")
        return q

    def describe(self) -> dict[str, Any]:
        """Plain settings for run metadata and tables."""
        return {"name": self.name}

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.describe()})"


class GroundTruthOrientation(OrientationSource):
    """The ground-truth orientation ``q_gt`` (rows where it is not finite stay NaN and are masked)."""

    name = "ground_truth"

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        return None if traj.q_gt is not None else "the trajectory has no ground-truth orientation (q_gt)"

    def orientation(self, traj: Trajectory) -> np.ndarray:
        return traj.q_gt
