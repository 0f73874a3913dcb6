"""``idol-predict``: a trained pipeline on recordings, with or without ground truth (docs/own_recordings.md).

A model (:func:`load_model`) is a training run's folder, checkpoints, or a folder written by
``idol-export``; inputs (:func:`read_inputs`) are IDOL-layout roots or files (with or without ground
truth), Sensor Logger exports and plain tables (:mod:`idol_lightning.data.importers`). For every
recording :func:`predict` writes ``OUT/predictions/<name>.feather`` (the project's prediction format:
orientation, its covariance, position), ``OUT/figures/<name>.png`` (trajectory and heading over
time) and a one-line summary (duration, distance walked, final position); for the recordings with
ground truth it scores the predictions as ``idol-eval score`` does (``OUT/metrics.json``).

The magnetometer calibration is the checkpoint's (per building, or per recording for a model trained
with ``data.calibration=recording``), or this recording's own (``calibration="recording"``). A
recording with ground truth starts at its first ground-truth position (the known initial pose every
method is given), one without at (0, 0).
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from idol_lightning.calibration.magnetometer import MagCalibration
from idol_lightning.calibration.per_recording import RecordingCalibrator
from idol_lightning.config_schema import ConfigError
from idol_lightning.data import idol_layout as L
from idol_lightning.calibration.checkpoint import calibration_for
from idol_lightning.data import importers
from idol_lightning.data.idol_reader import IdolReaderConfig, discover, read_idol_file, read_metadata, trajectory_meta
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.validation import DataError, ValidationConfig, read_feather_table
from idol_lightning.deploy.export import PIPELINE_FILE, ExportedPipeline
from idol_lightning import runs
from idol_lightning.evaluation.predictions import prediction_path, write_prediction
from idol_lightning.evaluation.scorer import score, write_report
from idol_lightning.geometry import yaw_of
from idol_lightning.inference import OrientationPredictor, PipelineOutput, PipelinePredictor, PositionPredictor

log = logging.getLogger(__name__)

CALIBRATIONS = ("checkpoint", "recording")  # or a checkpoint key such as idol/building1
_NO_CALIBRATION = MagCalibration(np.zeros(3), np.eye(3), 1.0)  # for an OrientNet that ignores the magnetometer


@dataclass
class Model:
    """What runs on a recording: the torch pipeline (``pipeline``), OrientNet + EKF alone
    (``orientation`` with ``ekf`` settings), or an export folder (``exported``)."""

    label: str
    orientation: Optional[OrientationPredictor] = None
    pipeline: Optional[PipelinePredictor] = None
    exported: Optional[ExportedPipeline] = None
    ekf: dict = field(default_factory=lambda: {"q_scale": 0.005, "r_scale": 1.0, "init_sigma": 1.0})
    reader: dict = field(default_factory=dict)  # the run's IDOL reader options (data.reader)

    @property
    def magnetometer(self) -> bool:
        """Whether OrientNet reads the magnetometer."""
        if self.exported is not None:
            return self.exported.magnetometer
        return bool(self._orientation.module.net.magnetometer)

    @property
    def window(self) -> Optional[int]:
        """The position net's window (samples); None without a position net."""
        if self.exported is not None:
            return self.exported.window
        return None if self.pipeline is None else self.pipeline.position.window

    @property
    def has_position(self) -> bool:
        return self.pipeline is not None or (self.exported is not None and self.exported.position is not None)

    @property
    def _orientation(self) -> OrientationPredictor:
        return self.pipeline.orientation if self.pipeline is not None else self.orientation

    @property
    def recording_calibrator(self) -> Optional[RecordingCalibrator]:
        return (self.exported or self._orientation).recording

    @property
    def calibrations(self) -> dict[str, MagCalibration]:
        return (self.exported or self._orientation).calibrations

    def run(self, traj: Trajectory, start_xy: Sequence[float], calibration: MagCalibration) -> PipelineOutput:
        """``q``, ``P`` and (with a position net) ``pos`` for the whole of ``traj``."""
        if self.exported is not None:
            return self.exported.predict(traj, start_xy, calibration)
        if self.pipeline is not None:
            return self.pipeline.predict(traj, start_xy, calibration)
        q, P = self.orientation.orientnet_ekf(traj, self.ekf["q_scale"], calibration, self.ekf["r_scale"],
                                              self.ekf["init_sigma"])
        return PipelineOutput(q, P, None, np.asarray(traj.t), 0)


def _orientation_checkpoint_of(folder: Path, cfg) -> Optional[str]:
    """The OrientNet checkpoint a position run's learned orientation source names (None for another source)."""
    from omegaconf import OmegaConf

    source = OmegaConf.select(cfg, "data.orientation_source") or OmegaConf.select(cfg, "orientation")
    target = str(OmegaConf.select(source, "_target_") or "") if source is not None else ""
    if not target.endswith("LearnedOrientation"):
        name = target.rsplit(".", 1)[-1] or "none"
        raise ConfigError(f"{folder / 'config.yaml'}: its position net was trained on the {name} orientation, "
                          f"which a recording without ground truth does not have; give an OrientNet checkpoint "
                          f"(--ckpt ORIENTNET.ckpt {runs.best_checkpoint(folder)})")
    checkpoint = OmegaConf.select(source, "checkpoint")
    if not checkpoint:
        raise ConfigError(f"{folder / 'config.yaml'}: its learned orientation picks the Table-1 OrientNet run of "
                          f"each building; give that checkpoint (--ckpt ORIENTNET.ckpt {runs.best_checkpoint(folder)})")
    return str(checkpoint)


def load_model(run: Optional[Path] = None, checkpoints: Sequence[Path] = (), exported: Optional[Path] = None,
               window: Optional[int] = None, ekf: Optional[dict] = None) -> Model:
    """The model of a run folder, of one or two checkpoints (an OrientNet one [and a position one],
    or a joint one), or of an export folder. ``window`` overrides the position net's (samples);
    ``ekf`` (``q_scale`` rad² per step, ``r_scale``, ``init_sigma`` rad) the EKF settings of a
    pipeline built from separate checkpoints (default: the paper's)."""
    from omegaconf import OmegaConf

    ekf = {"q_scale": 0.005, "r_scale": 1.0, "init_sigma": 1.0, **(ekf or {})}
    if sum(x is not None and x != [] and x != () for x in (run, exported)) + bool(checkpoints) != 1:
        raise ConfigError("give one model: a run folder, checkpoints, or an export folder")
    if exported is not None:
        if not (Path(exported) / PIPELINE_FILE).is_file():
            raise FileNotFoundError(f"{exported}: no {PIPELINE_FILE}; is it a folder written by idol-export?")
        model = ExportedPipeline(exported)
        if window is not None:
            model.window = int(window) if model.position is not None else None
        return Model(label=f"export {exported}", exported=model)
    reader: dict = {}
    if run is not None:
        run = Path(run)
        if not (run / "config.yaml").is_file():
            raise FileNotFoundError(f"{run / 'config.yaml'}: not found; a run folder is what train.py writes "
                                    f"(outputs/train/runs/<run>)")
        cfg = OmegaConf.load(run / "config.yaml")
        node = OmegaConf.select(cfg, "data.reader")
        reader = OmegaConf.to_container(node, resolve=True) if node is not None else {}
        kind, checkpoint = runs.task_kind(run, cfg), runs.best_checkpoint(run)
        target = str(OmegaConf.select(cfg, "task._target_"))
        if kind == runs.BROSSARD:
            raise ConfigError(f"{run}: a Brossard gyro-denoiser run; idol-predict runs OrientNet and IDOL's pipeline")
        if kind == runs.ORIENTNET:
            checkpoints = [checkpoint]
        elif target.endswith("JointModule"):
            checkpoints = [checkpoint]
        else:
            checkpoints = [_orientation_checkpoint_of(run, cfg), checkpoint]
    for path in checkpoints:
        if not Path(path).is_file():
            raise FileNotFoundError(f"{path}: checkpoint not found")
    label = f"run {run}" if run is not None else " + ".join(map(str, checkpoints))
    if len(checkpoints) == 2:
        pipeline = PipelinePredictor(OrientationPredictor.from_checkpoint(checkpoints[0]),
                                     PositionPredictor.from_checkpoint(checkpoints[1], window), **ekf)
        return Model(label=label, pipeline=pipeline, reader=reader)
    if len(checkpoints) != 1:
        raise ConfigError(f"give one or two checkpoints (OrientNet [position]), got {len(checkpoints)}")
    import torch

    hparams = torch.load(checkpoints[0], map_location="cpu", weights_only=False).get("hyper_parameters", {})
    if "orientation_checkpoint" in hparams:  # a JointModule checkpoint: the whole pipeline
        return Model(label=label, pipeline=PipelinePredictor.from_joint_checkpoint(checkpoints[0], window),
                     reader=reader)
    return Model(label=label, orientation=OrientationPredictor.from_checkpoint(checkpoints[0]), ekf=ekf,
                 reader=reader)


def _has_truth(path: Path) -> bool:
    """Whether an IDOL-layout file has all its columns and finite ground-truth orientations."""
    table = read_feather_table(path)
    if not set(L.REQUIRED_COLUMNS) <= set(table.column_names):
        return False
    return bool(np.isfinite(table.column(L.GT_ORIENT[0]).to_numpy(zero_copy_only=False).astype(float)).any())


def _read_idol(path: Path, meta, reader: IdolReaderConfig) -> list[Trajectory]:
    """An IDOL-layout file by the IDOL reader when it has ground truth, else its phone columns."""
    if _has_truth(path):
        return read_idol_file(path, meta, reader)
    return importers.read_phone_table(path, importers.IDOL_PHONE, meta, reader.validation)


def read_inputs(paths: Sequence[Path], reader: Optional[dict] = None, fmt: str = "auto",
                mapping: Optional[importers.ColumnMapping] = None,
                options: importers.SensorLoggerOptions = importers.SensorLoggerOptions()) -> list[Trajectory]:
    """Every recording under ``paths``: an IDOL root (each file as ``building<k>/<split>/<stem>``), an
    IDOL-layout file, a Sensor Logger export (zip or folder), a table, or a folder of those."""
    try:
        cfg = IdolReaderConfig(**(reader or {}))
    except (TypeError, ValueError) as err:
        raise ConfigError(f"reader options {reader}: {err}") from None
    trajectories: list[Trajectory] = []
    for path in map(Path, paths):
        if not path.exists():
            raise FileNotFoundError(f"{path}: no such file or folder")
        if path.is_dir() and not importers.is_sensor_logger(path) and any(path.glob("building*/*/metadata.json")):
            for building, split, folder in discover(path):
                for stem, entry in read_metadata(folder).items():
                    file = folder / f"{stem}.feather"
                    trajectories += _read_idol(file, trajectory_meta(building, split, file, entry), cfg)
        elif path.is_dir() and not importers.is_sensor_logger(path):
            found = sorted(p for p in path.iterdir() if p.suffix.lower() in (*importers.TABLE_SUFFIXES, ".zip")
                           or importers.is_sensor_logger(p))
            if not found:
                raise DataError(path, "no recording in this folder (an IDOL root, Sensor Logger exports, tables)")
            trajectories += read_inputs(found, reader, fmt, mapping, options)
        elif path.suffix == ".feather" and mapping is None and _is_idol_file(path):
            trajectories += _read_idol(path, trajectory_meta(None, None, path), cfg)
        else:
            trajectories += importers.read_recording(path, fmt, mapping, options, cfg=cfg.validation)
    return trajectories


def _is_idol_file(path: Path) -> bool:
    return set(L.PHONE_ACC) <= set(read_feather_table(path).column_names)


def choose_calibration(model: Model, traj: Trajectory, how: str) -> MagCalibration:
    """The magnetometer calibration for ``traj`` (module docstring); ``how``: :data:`CALIBRATIONS` or a key."""
    if not model.magnetometer:
        return _NO_CALIBRATION
    if how == "recording":
        return (model.recording_calibrator or RecordingCalibrator())(traj)
    if how != "checkpoint":
        if how not in model.calibrations:
            raise ConfigError(f"--calibration {how}: the model has {sorted(model.calibrations)} "
                              f"(or use checkpoint | recording)")
        return model.calibrations[how]
    key = f"{traj.meta.dataset}/building{traj.meta.building}"
    if model.recording_calibrator is None and key not in model.calibrations and len(model.calibrations) == 1 \
            and traj.meta.building is None:
        log.warning("%s: calibrated with the model's %s magnetometer calibration, fitted on the phone it was "
                    "trained with; --calibration recording fits this phone's own", traj.meta.source,
                    next(iter(model.calibrations)))
    try:
        return calibration_for(traj, model.calibrations, model.recording_calibrator)
    except KeyError:
        raise DataError(traj.meta.source, f"no magnetometer calibration for {key}; the model has "
                                          f"{sorted(model.calibrations)}: choose one (--calibration KEY) or fit "
                                          f"this recording's own (--calibration recording)") from None


def check_recording(model: Model, traj: Trajectory) -> None:
    """Raise :class:`DataError` when ``model`` cannot run on ``traj``: no magnetometer for an OrientNet
    that reads it, or shorter than one window of the position net."""
    if model.magnetometer and not importers.has_magnetometer(traj):
        raise DataError(traj.meta.source, "no magnetometer readings, and this model's OrientNet reads the "
                                          "magnetometer (model.magnetometer=true): record with the magnetometer "
                                          "on, or use a model trained with model.magnetometer=false")
    window = model.window
    if window is not None and len(traj) < window:
        raise DataError(traj.meta.source, f"{len(traj)} samples ({traj.duration:.1f} s) is shorter than one window "
                                          f"of the position net ({window} samples, {window / 100:g} s at 100 Hz); "
                                          f"record longer, or give a shorter --window (positions then come from "
                                          f"windows shorter than it was tested on)")


def _start(traj: Trajectory) -> np.ndarray:
    if traj.p_gt is not None:
        finite = np.flatnonzero(np.isfinite(traj.p_gt).all(axis=1))
        if finite.size:
            return traj.p_gt[finite[0], :2]
    return np.zeros(2)


def summary_of(traj: Trajectory, out: PipelineOutput) -> dict[str, Any]:
    """Duration (s), distance walked (m, the length of the predicted path), final position (m) and
    heading (deg, the yaw of the final orientation)."""
    heading = float(np.degrees(yaw_of(out.q[-1:]))[0])
    row = {"name": traj.meta.name, "source": str(traj.meta.source), "duration_s": traj.duration,
           "samples": len(traj), "final_heading_deg": heading, "repairs": list(traj.repairs)}
    if out.pos is not None:
        row.update(distance_m=float(np.linalg.norm(np.diff(out.pos, axis=0), axis=1).sum()),
                   final_position_m=[float(v) for v in out.pos[-1]])
    return row


def summary_line(row: dict) -> str:
    """One line per recording: ``name: duration, distance, final position, heading``."""
    line = f"{row['name']}: {row['duration_s']:.1f} s"
    if "distance_m" in row:
        x, y = row["final_position_m"]
        line += f", {row['distance_m']:.1f} m walked, final position ({x:+.2f}, {y:+.2f}) m"
    return line + f", final heading {row['final_heading_deg']:+.0f}°"


def plot(traj: Trajectory, out: PipelineOutput, path: Path) -> Path:
    """The trajectory (world x-y, m) and the heading over time (deg), with the ground truth where known."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = traj.t - traj.t[0]
    fig, (ax_xy, ax_h) = plt.subplots(1, 2, figsize=(11, 4.5))
    if out.pos is not None:
        ax_xy.plot(out.pos[:, 0], out.pos[:, 1], label="predicted")
        ax_xy.plot(*out.pos[0], "go", label="start")
        ax_xy.plot(*out.pos[-1], "rs", label="end")
    else:
        ax_xy.text(0.5, 0.5, "orientation-only model", ha="center", transform=ax_xy.transAxes)
    if traj.p_gt is not None and out.pos is not None:
        ax_xy.plot(traj.p_gt[:, 0], traj.p_gt[:, 1], "k--", lw=1, label="ground truth")
    ax_xy.set(xlabel="x (m)", ylabel="y (m)", title="trajectory", aspect="equal")
    if out.pos is not None:
        ax_xy.legend(loc="best", fontsize=8)
    ax_h.plot(t, np.degrees(np.unwrap(yaw_of(out.q))), label="predicted")
    finite = np.zeros(len(traj), bool) if traj.q_gt is None else np.isfinite(traj.q_gt).all(axis=1)
    if finite.any():
        ax_h.plot(t[finite], np.degrees(np.unwrap(yaw_of(traj.q_gt[finite]))), "k--", lw=1, label="ground truth")
    ax_h.set(xlabel="time (s)", ylabel="heading of the phone's x axis (deg, unwrapped)", title="heading")
    ax_h.legend(loc="best", fontsize=8)
    fig.suptitle(traj.meta.name)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def predict(model: Model, trajectories: Sequence[Trajectory], out_dir: Path, calibration: str = "checkpoint",
            align: str = "none", figures: bool = True) -> dict[str, Any]:
    """Run ``model`` on every trajectory (checked first: :func:`check_recording`), write the prediction
    files, figures and ``summary.json`` under ``out_dir``, and score those with ground truth.

    Returns ``{"recordings": [summary rows], "metrics": score result or None}``.
    """
    out_dir = Path(out_dir)
    if not trajectories:
        raise DataError(out_dir, "no recordings to predict on")
    for traj in trajectories:
        check_recording(model, traj)
    rows = []
    for traj in trajectories:
        out = model.run(traj, _start(traj), choose_calibration(model, traj, calibration))
        write_prediction(prediction_path(out_dir / "predictions", traj.meta.name), traj.t, pos=out.pos, q=out.q,
                         cov=out.P)
        row = summary_of(traj, out)
        if figures:
            row["figure"] = str(plot(traj, out, out_dir / "figures" / f"{traj.meta.name}.png"))
        rows.append(row)
    (out_dir / "summary.json").write_text(json.dumps({"model": model.label, "recordings": rows}, indent=2) + "\n")
    truth = [t for t in trajectories if t.q_gt is not None and np.isfinite(t.q_gt).any()]
    metrics = None
    if truth:
        metrics = score(truth, out_dir / "predictions", align=align)
        write_report(metrics, out_dir)
    return {"recordings": rows, "metrics": metrics}


def validation_config(reader: dict, long_gap: Optional[str]) -> dict:
    """``reader`` with ``validation.long_gap`` set (None: unchanged)."""
    if long_gap is None:
        return reader
    validation = {**(reader.get("validation") or {}), "long_gap": long_gap}
    ValidationConfig(**validation)
    return {**reader, "validation": validation}
