"""Finished training runs as library code: find them under folders, tell their kind and table
column, pick their checkpoint and rebuild their test trajectories; load a methods config.

Used by Table 1 (``idol-eval table1``), the position tables and the learned orientation source of
the position methods. A run folder is what ``train.py`` writes: ``config.yaml`` (resolved) with
``run_metadata.json`` beside it, checkpoints in ``checkpoints/``, and ``status.json``
(:func:`write_status`): ``running`` from the start of fitting, with the epochs done and the training
time so far (:mod:`idol_lightning.callbacks.run_status`), ``completed`` with the best checkpoint's path or ``failed`` at the end (:mod:`idol_lightning.cli.train`).
"""
from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import hydra
from omegaconf import DictConfig, ListConfig, OmegaConf

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.paths import CONFIG_DIR

log = logging.getLogger(__name__)

# A methods-config key: ``opt_in: true`` leaves the method out of a table's ``methods: all`` (name it to run it).
OPT_IN = "opt_in"

# Checkpoint kinds: the kind of run a method needs (methods.orientation re-exports them).
ORIENTNET, BROSSARD, POSITION = "orientnet", "brossard", "position"
DEFAULT_METHODS = CONFIG_DIR / "methods" / "orientation.yaml"
BROAD_LABEL = "BROAD"
STATUS_FILE = "status.json"
RUNNING, COMPLETED, FAILED = "running", "completed", "failed"  # status.json's status


class RunNotFinished(ConfigError):
    """A run folder whose ``status.json`` says it has not finished (still training, stopped or failed)."""


def write_status(job_dir: Path, status: str, **fields: Any) -> None:
    """Write ``<job_dir>/status.json`` (``{"status": ..., **fields}``; non-finite numbers as null)."""
    clean = {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in fields.items()}
    job_dir = Path(job_dir)
    job_dir.mkdir(parents=True, exist_ok=True)
    (job_dir / STATUS_FILE).write_text(json.dumps({"status": status, **clean}, indent=2, default=str))


def read_status(job_dir: Path) -> Optional[dict[str, Any]]:
    """``<job_dir>/status.json`` as a dict, or None where it is absent or unreadable."""
    try:
        status = json.loads((Path(job_dir) / STATUS_FILE).read_text())
    except (OSError, ValueError):
        return None
    return status if isinstance(status, dict) else None


def carried_training_s(job_dir: Path) -> float:
    """Training seconds of the earlier segments of the run in ``job_dir`` that stopped before completing
    (``status.json`` says ``running``: killed, or ``failed``: stopped), to add to a segment that resumes
    its checkpoint; 0 for a completed run, a folder without status, or one that never recorded any."""
    status = read_status(job_dir) or {}
    if status.get("status") not in (RUNNING, FAILED):
        return 0.0
    value = status.get("training_s", status.get("wall_s"))
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else 0.0


@dataclass(frozen=True)
class TrainedRun:
    """One finished training run: its folder, resolved config, checkpoint kind, table column and checkpoint."""

    folder: Path
    cfg: DictConfig
    kind: str  # ORIENTNET | BROSSARD | POSITION
    label: str  # table column: "building<k>", "BROAD"
    checkpoint: Path

    @property
    def dataset(self) -> str:
        return str(self.cfg.data.dataset)


# Classes whose module moved (one home for every method: methods/orientation, methods/position). A run
# folder or checkpoint written before names them by the old path; :func:`upgrade_targets` renames them.
MOVED_TARGETS = {
    "idol_lightning.orientation_sources.": "idol_lightning.methods.orientation.sources.",
    "idol_lightning.evaluation.orientation_methods.": "idol_lightning.methods.orientation.",
    "idol_lightning.methods.tlio.": "idol_lightning.methods.position.tlio.",
    "idol_lightning.methods.joint.": "idol_lightning.methods.position.joint.",
}


def upgrade_targets(cfg: Any) -> Any:
    """``cfg`` (a DictConfig or plain container, changed in place and returned) with every ``_target_``
    under a moved module (:data:`MOVED_TARGETS`) renamed to its current one."""
    nodes = [cfg]
    while nodes:
        node = nodes.pop()
        items = node.items() if isinstance(node, (Mapping, DictConfig)) else enumerate(node) \
            if isinstance(node, (list, ListConfig)) else ()
        for key, value in list(items):
            if key == "_target_" and isinstance(value, str):
                old = next((o for o in MOVED_TARGETS if value.startswith(o)), None)
                if old is not None:
                    node[key] = MOVED_TARGETS[old] + value[len(old):]
            elif isinstance(value, (Mapping, DictConfig, list, ListConfig)):
                nodes.append(value)
    return cfg


def run_label(data_cfg: Mapping[str, Any]) -> str:
    """The table column of a run's data: ``BROAD`` for BROAD, ``building<k>`` (``building1+2`` for several)."""
    if data_cfg.get("dataset") == "broad":
        return BROAD_LABEL
    buildings = [b for b in data_cfg.get("buildings") or [] if b is not None]
    if not buildings:
        return str(data_cfg.get("dataset")).upper()
    return "building" + "+".join(str(b) for b in buildings)


def best_checkpoint(folder: Path) -> Path:
    """The run's best checkpoint: the one its ``status.json`` names (``completed``, ``checkpoint``:
    ModelCheckpoint's ``best_model_path``, looked up in the folder's own ``checkpoints/`` so that a
    moved run folder still works), else its newest ``checkpoints/epoch_*.ckpt``, else ``last.ckpt``.

    A run whose ``status.json`` says anything but ``completed`` (``running``: still training and
    writing checkpoints, or killed while it did; ``failed``) raises :class:`RunNotFinished`. A run
    without ``status.json`` (written by hand, or before runs wrote one) is taken as finished; with
    ``save_top_k: 1`` (conf/callbacks/default.yaml) each new ``epoch_*`` file is the best so far, so
    the newest is the best; files left by an earlier run in the same folder are older.
    """
    folder = Path(folder)
    ckpt_dir = folder / "checkpoints"
    status = read_status(folder)
    if status is not None and status.get("status") != COMPLETED:
        state = status.get("status")
        hint = ("still training, or its process was killed: wait for it, or resume it with ckpt_path=last"
                if state == RUNNING else "its training did not finish")
        raise RunNotFinished(f"{folder}: not finished ({folder / STATUS_FILE} says {state!r}: {hint})")
    named = (status or {}).get("checkpoint")
    if isinstance(named, str) and named.endswith(".ckpt") and (ckpt_dir / Path(named).name).is_file():
        return ckpt_dir / Path(named).name
    epochs = sorted(ckpt_dir.glob("epoch_*.ckpt"), key=lambda p: p.stat().st_mtime)
    if epochs:
        return epochs[-1]
    if (ckpt_dir / "last.ckpt").is_file():
        return ckpt_dir / "last.ckpt"
    raise FileNotFoundError(f"{folder}: no checkpoint (no checkpoints/epoch_*.ckpt nor checkpoints/last.ckpt)")


BEST_CHECKPOINT_RESOLVER = "idol.best_checkpoint"


def register_resolvers() -> None:
    """Register ``${idol.best_checkpoint:FOLDER}`` with OmegaConf (idempotent): the run folder's best
    checkpoint (:func:`best_checkpoint`, the one the tables take), looked up when the config is resolved,
    so a command can name a run that has not finished training when it is written (make's joint cells:
    ``task.orientation_checkpoint='${idol.best_checkpoint:outputs/table1/mini/orientnet/b1}'``). A
    relative FOLDER is taken from the working directory. Registered by ``train.py``."""
    if not OmegaConf.has_resolver(BEST_CHECKPOINT_RESOLVER):
        OmegaConf.register_new_resolver(BEST_CHECKPOINT_RESOLVER, lambda folder: str(best_checkpoint(Path(folder))))


def task_kind(folder: Path, cfg: DictConfig) -> str:
    """The checkpoint kind a run trained (``ORIENTNET``, ``BROSSARD`` or ``POSITION``), from its
    ``task._target_``; a ``ConfigError`` naming ``folder/config.yaml`` for any other task."""
    from idol_lightning.modules.gyro_denoising_module import GyroDenoisingModule
    from idol_lightning.modules.orientation_module import OrientationModule
    from idol_lightning.modules.position_base import PositionTaskModule

    target = OmegaConf.select(cfg, "task._target_")
    cls = hydra.utils.get_class(target) if target else None
    if isinstance(cls, type) and issubclass(cls, OrientationModule):
        return ORIENTNET
    if isinstance(cls, type) and issubclass(cls, GyroDenoisingModule):
        return BROSSARD
    if isinstance(cls, type) and issubclass(cls, PositionTaskModule):
        return POSITION
    raise ConfigError(f"{folder / 'config.yaml'}: task._target_ {target!r} is none of OrientNet's OrientationModule, "
                     f"Brossard's GyroDenoisingModule and the position modules (modules.position_base)")


def find_runs(folders: Sequence[Path], kind: str) -> tuple[list[TrainedRun], list[str]]:
    """Every run folder under ``folders`` that trained a ``kind`` model, and notes on the runs left out.

    A run that failed (``FAILED`` in its folder, written by train.py in multiruns), has not
    finished (:func:`best_checkpoint`: ``status.json`` says ``running``) or has no checkpoint yet
    is left out with a note; a run of the other kind, or two runs for one column,
    raise ``ValueError``.
    """
    runs, notes = [], []
    for folder in folders:
        folder = Path(folder)
        if not folder.is_dir():
            raise FileNotFoundError(f"{folder}: no such run folder")
        found = sorted(p.parent for p in folder.rglob("config.yaml") if (p.parent / "run_metadata.json").is_file())
        if not found:
            raise FileNotFoundError(f"{folder}: no run folder (config.yaml with run_metadata.json) below it")
        for run_dir in found:
            if (run_dir / "FAILED").is_file():
                notes.append(f"{kind} run {run_dir} failed (see its FAILED file) and is left out.")
                continue
            cfg = upgrade_targets(OmegaConf.load(run_dir / "config.yaml"))
            if task_kind(run_dir, cfg) != kind:
                raise ConfigError(f"{run_dir}: given as a {kind} run but it trained {task_kind(run_dir, cfg)}")
            try:
                checkpoint = best_checkpoint(run_dir)
            except (FileNotFoundError, RunNotFinished) as err:
                notes.append(f"{kind} run {run_dir} is left out: {err}.")
                continue
            runs.append(TrainedRun(run_dir, cfg, kind, run_label(cfg.data), checkpoint))
    labels = [r.label for r in runs]
    repeated = sorted({label for label in labels if labels.count(label) > 1})
    if repeated:
        dirs = [str(r.folder) for r in runs if r.label in repeated]
        raise ConfigError(f"several {kind} runs for {repeated}: {dirs}; give one run per building")
    for note in notes:
        log.warning("%s", note)
    return runs, notes


def run_trajectories(run: TrainedRun) -> tuple[list[Trajectory], list[Trajectory]]:
    """The test and validation trajectories of ``run``: its data module rebuilt from ``config.yaml``.

    Validation trajectories are the held-out part of its fit split (what tunes the EKF, never the
    test set); a run without a validation part gives its fit trajectories instead.
    """
    return data_trajectories(run.folder, run.cfg.data)


def data_trajectories(folder: Path, data_cfg: DictConfig) -> tuple[list[Trajectory], list[Trajectory]]:
    """:func:`run_trajectories` from the ``data`` node of the run in ``folder`` (its resolved
    ``config.yaml``), e.g. with reader options changed; errors name ``folder/config.yaml``."""
    try:
        datamodule = hydra.utils.instantiate(data_cfg)
        datamodule.setup("test")
    except (OSError, ValueError, KeyError) as err:
        raise ConfigError(f"{Path(folder) / 'config.yaml'}: cannot rebuild its test data ({err})") from err
    if not datamodule.test_trajectories:
        raise ConfigError(f"{Path(folder) / 'config.yaml'}: its data config selects no test trajectory")
    return list(datamodule.test_trajectories), list(datamodule.val_trajectories or datamodule.fit_trajectories)


def load_methods_config(path: Path = DEFAULT_METHODS, only: Optional[Sequence[str]] = None) -> dict[str, Any]:
    """The methods node (``conf/methods/orientation.yaml``) as a plain dict, optionally only the ``only`` methods."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: methods config not found")
    cfg = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    if not isinstance(cfg, dict) or not cfg:
        raise ConfigError(f"{path}: expected a mapping of method name to config")
    if only:
        unknown = sorted(set(only) - set(cfg))
        if unknown:
            raise ConfigError(f"{path}: no methods {unknown}; it has {sorted(cfg)}")
        cfg = {k: v for k, v in cfg.items() if k in only}
    return cfg
