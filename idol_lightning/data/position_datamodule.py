"""LightningDataModule for the position task: world-frame IMU windows → x-y ground-truth positions.

The selection of buildings, folders and the fit / validation / test split are those of
:class:`~idol_lightning.data.datamodule.OrientationDataModule` (the same ``data`` config keys). What
differs is what a sample holds: the IMU rotated into the world frame by the configured orientation
source (``orientation_source``: ground truth, the phone's API aligned at the start, or OrientNet +
EKF; :mod:`idol_lightning.methods.orientation.sources`) and the ground-truth x-y position. The orientation
is computed once per trajectory and kept with its arrays.

Items: ``{"x": (T, 6) [a_lin m/s², ω rad/s] world frame, "p": (T, 2) m world x-y, "mask": (T,)
bool, "dt": (T,) s}``; training windows are views of ``window`` samples every ``stride`` samples
(the curriculum callback changes ``window`` between epochs through ``set_train_window``). With
``height: true`` items also hold ``"z": (T,)`` m, the ground-truth height (world z, up), for models
that predict vertical displacement too (TLIO); ``mask`` then also requires a finite height.
"""
from __future__ import annotations

import logging
from typing import Any, Optional

import numpy as np

from idol_lightning.data.datamodule import OrientationDataModule, _plain
from idol_lightning.data.features import valid_position_mask, world_frame_inputs
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.orientation_source import GroundTruthOrientation, OrientationSource

log = logging.getLogger(__name__)


class PositionDataModule(OrientationDataModule):
    """Windows of world-frame ``[a_lin, ω] → x-y position`` for training; whole trajectories for val/test.

    ``orientation_source``: an :class:`~idol_lightning.methods.orientation.sources.OrientationSource`
    (``conf/orientation/*.yaml``); default ground truth. All other arguments as
    :class:`~idol_lightning.data.datamodule.OrientationDataModule`; ``calibration`` applies only to
    the learned orientation source, which uses its own checkpoint's calibration, so it is ``none`` here
    by default. ``height``: add the ground-truth height ``"z"`` (m) to every item (module doc).
    Keyword arguments go to the parent class (the config checker knows its parameters).
    """

    def __init__(self, root: Optional[str], orientation_source: Optional[OrientationSource] = None,
                 calibration: str = "none", height: bool = False, **kwargs: Any) -> None:
        self.height = bool(height)
        super().__init__(root, calibration=calibration, **kwargs)
        self.orientation_source = orientation_source if orientation_source is not None else GroundTruthOrientation()
        # Plain settings only in the checkpoint (the source object is rebuilt from the run's config).
        self.hparams.pop("orientation_source", None)
        for key, value in list(self.hparams.items()):  # checkpoints load with weights_only: no OmegaConf
            self.hparams[key] = _plain(value)
        self.hparams["orientation"] = self.orientation_source.describe()
        self._orientations: dict[str, np.ndarray] = {}
        self._prepared = False

    def orientation(self, traj: Trajectory) -> np.ndarray:
        """The source's ``q (N, 4)`` for ``traj``, computed once (the source is prepared on the
        validation trajectories first: tuned variants are tuned there, never on test data)."""
        if not self._prepared:
            self.orientation_source.prepare(self.val_trajectories or self.fit_trajectories[:1])
            self._prepared = True
        name = traj.meta.name
        if name not in self._orientations:
            self._orientations[name] = self.orientation_source(traj)
        return self._orientations[name]

    def _arrays(self, trajectories: list[Trajectory]) -> dict[str, list[np.ndarray]]:
        xs, ps, masks, dts, zs = [], [], [], [], []
        for traj in trajectories:
            q = self.orientation(traj)
            valid = valid_position_mask(traj, q)
            if self.height:
                valid &= np.isfinite(traj.p_gt[:, 2])
                zs.append(np.where(valid, np.nan_to_num(traj.p_gt[:, 2]), 0.0).astype(np.float32))
            xs.append(world_frame_inputs(traj, q))
            ps.append(np.where(valid[:, None], np.nan_to_num(traj.p_gt[:, :2]), 0.0).astype(np.float32))
            masks.append(valid)
            dts.append(np.diff(traj.t, prepend=traj.t[0]).astype(np.float32))  # s, dt[k] = t_k − t_{k−1}
        arrays = {"x": xs, "p": ps, "mask": masks, "dt": dts}
        if self.height:
            arrays["z"] = zs
        return arrays
