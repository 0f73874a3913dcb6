"""Tiny trained-looking runs for the deploy tests: seeded small untrained networks saved as Lightning
checkpoints, in run folders as train.py writes them (config.yaml, run_metadata.json, checkpoints/)."""
from __future__ import annotations

import json
from pathlib import Path

import lightning
import numpy as np
import torch
from omegaconf import OmegaConf

from idol_lightning.calibration.magnetometer import MagCalibration
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.models.orientnet import OrientNet
from idol_lightning.models.position_net import PositionNet
from idol_lightning.modules.orientation_module import OrientationModule
from idol_lightning.modules.position_module import PositionModule

WINDOW = 250  # samples


def sphere_calibration(traj: Trajectory) -> MagCalibration:
    offset = np.nanmean(traj.mag, axis=0)
    radius = float(np.nanmean(np.linalg.norm(traj.mag - offset, axis=1)))
    return MagCalibration(offset, np.eye(3) / radius, radius)


def write_checkpoints(folder: Path, calibrations: dict[str, MagCalibration], magnetometer: bool = True,
                      recording: dict | None = None) -> tuple[Path, Path]:
    """``orientnet.ckpt`` (with ``calibrations``, or per-recording ``recording`` options) and ``position.ckpt``."""
    torch.manual_seed(0)
    orientation = OrientationModule(net=OrientNet(hidden_size=8, head_width=8, magnetometer=magnetometer),
                                    optimizer=None)
    position = PositionModule(net=PositionNet(hidden_size=8, fc_sizes=(8, 8)), test_window=WINDOW)
    with torch.no_grad():  # positions that move along the trajectory
        position.net.head[-1].weight.mul_(20.0)
    folder.mkdir(parents=True, exist_ok=True)
    state = ({"recording": recording} if recording is not None else
             {"calibrations": {k: c.to_dict() for k, c in calibrations.items()}})
    version = lightning.__version__
    torch.save({"state_dict": orientation.state_dict(), "hyper_parameters": dict(orientation.hparams),
                "pytorch-lightning_version": version, "OrientationDataModule": state}, folder / "orientnet.ckpt")
    torch.save({"state_dict": position.state_dict(), "hyper_parameters": dict(position.hparams),
                "pytorch-lightning_version": version}, folder / "position.ckpt")
    return folder / "orientnet.ckpt", folder / "position.ckpt"


def write_run(folder: Path, checkpoint: Path, task_target: str, data: dict) -> Path:
    """A run folder whose best checkpoint is ``checkpoint`` (copied to checkpoints/last.ckpt)."""
    (folder / "checkpoints").mkdir(parents=True, exist_ok=True)
    (folder / "checkpoints" / "last.ckpt").write_bytes(Path(checkpoint).read_bytes())
    OmegaConf.save(OmegaConf.create({"task": {"_target_": task_target}, "data": data}), folder / "config.yaml")
    (folder / "run_metadata.json").write_text(json.dumps({}))
    return folder


def position_run(folder: Path, orientnet: Path, position: Path) -> Path:
    """A position run whose orientation source is the learned one from ``orientnet``."""
    return write_run(folder, position, "idol_lightning.modules.position_module.PositionModule",
                     {"dataset": "idol", "orientation_source": {
                         "_target_": "idol_lightning.methods.orientation.sources.LearnedOrientation",
                         "checkpoint": str(orientnet), "variant": "orientnet_ekf"}})
