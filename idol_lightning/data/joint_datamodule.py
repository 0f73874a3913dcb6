"""LightningDataModule for IDOL's joint fine-tuning: OrientNet's inputs, the raw IMU and the 5-D pose.

Selection and splits are those of :class:`~idol_lightning.data.datamodule.OrientationDataModule`
(the same ``data`` config keys). A sample holds what the joint module needs to run OrientNet, the
EKF and the position net end to end, and the ground truth of both:

``{"x": (T, 9) [a/g, ω rad/s, B̃ unit sphere] OrientNet's input, "acc": (T, 3) m/s² and "gyr":
(T, 3) rad/s raw device-frame IMU, "q": (T, 4) ground-truth orientation device → world,
"p": (T, 2) ground-truth world x-y m, "mask": (T,) bool, "dt": (T,) s}``.

The magnetometer calibration is the OrientNet checkpoint's (``orientation_checkpoint``): the
network was trained on readings calibrated with it, so no new fit is made. It is kept in this
module's state, so the joint checkpoint carries it as well (key ``"JointDataModule"``).
"""
from __future__ import annotations

from typing import Any, Literal, Optional

import numpy as np

from idol_lightning.calibration.checkpoint import calibration_for, checkpoint_calibrations
from idol_lightning.config_schema import ConfigError
from idol_lightning.data.datamodule import OrientationDataModule, _plain
from idol_lightning.data.features import valid_position_mask
from idol_lightning.data.trajectory import Trajectory


class JointDataModule(OrientationDataModule):
    """Windows of OrientNet input + raw IMU → ground-truth orientation and x-y position for training;
    whole trajectories for validation and test.

    ``orientation_checkpoint``: the OrientNet checkpoint whose magnetometer calibrations are used
    (required). Other arguments as :class:`~idol_lightning.data.datamodule.OrientationDataModule`
    (``window`` and ``stride`` in samples; the curriculum callback may set the window per epoch);
    ``calibration`` can only be ``"checkpoint"`` (the data config's key, named for clarity).
    """

    def __init__(self, root: Optional[str], orientation_checkpoint: Optional[str] = None, window: int = 2000,
                 calibration: Literal["checkpoint"] = "checkpoint", **kwargs: Any) -> None:
        if not orientation_checkpoint:
            raise ConfigError("data.orientation_checkpoint is not set: the OrientNet checkpoint whose magnetometer "
                             "calibration the network was trained with (task.orientation_checkpoint)")
        super().__init__(root, window=window, calibration=calibration, **kwargs)
        for key, value in list(self.hparams.items()):  # checkpoints load with weights_only: no OmegaConf
            self.hparams[key] = _plain(value)
        calibrations, self._checkpoint_recording = checkpoint_calibrations(str(orientation_checkpoint))
        self.calibrations = dict(calibrations)

    def calibrate(self, traj: Trajectory) -> np.ndarray:
        """Calibrated magnetometer of ``traj`` (unit sphere) with the OrientNet checkpoint's calibration
        of its building (its only one when it has one; as OrientNet inference does)."""
        return np.asarray(calibration_for(traj, self.calibrations, self._checkpoint_recording).apply(traj.mag))

    def _arrays(self, trajectories: list[Trajectory]) -> dict[str, list[np.ndarray]]:
        arrays = super()._arrays(trajectories)  # x, q, mask (orientation), dt
        accs, gyrs, ps = [], [], []
        for i, traj in enumerate(trajectories):
            valid = arrays["mask"][i] & valid_position_mask(traj, traj.q_gt)
            arrays["mask"][i] = valid
            accs.append(np.nan_to_num(traj.acc).astype(np.float32))
            gyrs.append(np.nan_to_num(traj.gyr).astype(np.float32))
            ps.append(np.where(valid[:, None], np.nan_to_num(traj.p_gt[:, :2]), 0.0).astype(np.float32))
        return {**arrays, "acc": accs, "gyr": gyrs, "p": ps}
