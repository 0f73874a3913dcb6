"""IDOL fine-tuned end to end as a position method (``conf/methods/position.yaml``: ``idol_joint``)."""
from __future__ import annotations

import functools
from typing import Optional

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.methods.base import MethodOutput
from idol_lightning.methods.position.base import PositionMethod, initial_position


class JointMethod(PositionMethod):
    """A :class:`~idol_lightning.modules.joint_module.JointModule` checkpoint (``+experiment=idol_joint``)
    run as the full pipeline (:meth:`~idol_lightning.inference.PipelinePredictor.from_joint_checkpoint`):
    its own OrientNet + EKF with the checkpoint's EKF settings and magnetometer calibration, the IMU
    rotated into the world frame by that orientation, its position net over chained windows of
    ``test_window`` samples (default: the checkpoint's), from the initial pose. The output is the
    full pose: ``q``, the EKF's ``cov`` (``P``, rad²) and ``pos`` (m). It takes no orientation source.
    """

    needs_checkpoint = "position"

    def __init__(self, checkpoint: str, test_window: Optional[int] = None, name: Optional[str] = None) -> None:
        if not checkpoint:
            raise ValueError("JointMethod: a joint checkpoint path is required")
        self.checkpoint, self.test_window = str(checkpoint), test_window
        super().__init__(name=name)

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        return None if traj.p_gt is not None else "no ground-truth position for the initial pose (p_gt)"

    @functools.cached_property
    def predictor(self):
        """The joint checkpoint's pipeline (``inference.PipelinePredictor``), loaded on first use (CPU)."""
        from idol_lightning.inference import PipelinePredictor

        return PipelinePredictor.from_joint_checkpoint(self.checkpoint, window=self.test_window)

    def estimate(self, traj: Trajectory) -> MethodOutput:
        first, start = initial_position(traj)
        out = self.predictor.predict(traj)
        return MethodOutput(pos=out.pos - out.pos[first] + start, q=out.q, cov=out.P)
