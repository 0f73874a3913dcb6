"""An orientation table's columns: the runs grouped by building, their test and validation
trajectories, the checkpoints of rows with runs of their own, and the cells left-out runs leave unmeasured."""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import hydra
from omegaconf import DictConfig, OmegaConf

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.broad_reader import BROAD_ATTRIBUTION
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.evaluation.tables.spec import RUN_KINDS, TEST_SET_KEYS, at_checkpoint, checkpoint_kind
from idol_lightning.methods.orientation import OrientationMethod
from idol_lightning.methods.registry import ENSEMBLE_RUNS, RUNS_SEPARATOR
from idol_lightning.runs import (
    BROAD_LABEL, ORIENTNET, TrainedRun, data_trajectories, find_runs, run_label, run_trajectories,
)

log = logging.getLogger(__name__)


@dataclass
class Experiment:
    """One orientation-table column: its label, checkpoints by kind, test trajectories and the runs behind them."""

    label: str
    checkpoints: dict[str, str]
    trajectories: list[Trajectory]
    runs: list[TrainedRun]
    validation: list[Trajectory]  # held-out fit trajectories of the column's first run (EKF tuning), else its fit ones

    @property
    def dataset(self) -> str:
        return self.runs[0].dataset

    @property
    def run_label(self) -> str:
        """The label of the column's runs (``building1``): the column's own, or the column's without
        its test folder (``building1_known``, spec ``test_splits``)."""
        return self.runs[0].label


def column_order(label: str) -> tuple[bool, str]:
    return label == BROAD_LABEL, label  # buildings, then BROAD


def check_same_test_set(a: TrainedRun, b: TrainedRun) -> None:
    differ = [k for k in TEST_SET_KEYS
              if OmegaConf.to_container(a.cfg.data).get(k) != OmegaConf.to_container(b.cfg.data).get(k)]
    if differ:
        raise ConfigError(f"{a.folder} and {b.folder} are both {a.label} but test on different data "
                          f"(data.{', data.'.join(differ)} differ)")


def collect_experiments(runs: Sequence[TrainedRun], kinds: Sequence[str] = RUN_KINDS,
                        test_splits: Optional[Sequence[str]] = None) -> list[Experiment]:
    """Group runs into columns (sorted: buildings, then BROAD); the test set comes from the column's
    run of the first of ``kinds`` it has. Runs of one column must test on the same data.

    ``test_splits`` (the spec's, e.g. ``[known, unknown]``): one column per run label and test
    folder instead, ``<label>_<folder>``, each testing on that folder alone (the run's
    ``data.test_splits`` replaced), all of them tuned on the run's validation trajectories."""
    by_label: dict[str, list[TrainedRun]] = {}
    for run in runs:
        by_label.setdefault(run.label, []).append(run)
    experiments = []
    for label in sorted(by_label, key=column_order):
        group = sorted(by_label[label], key=lambda r: list(kinds).index(r.kind))
        for other in group[1:]:
            check_same_test_set(group[0], other)
        checkpoints = {r.kind: str(r.checkpoint) for r in group}
        if test_splits is None:
            trajectories, validation = run_trajectories(group[0])
            columns = [(label, trajectories)]
        else:
            columns, validation = [], []
            for split in test_splits:
                trajectories, validation = data_trajectories(group[0].folder, test_split_data(group[0], split))
                columns.append((f"{label}_{split}", trajectories))
        for column, trajectories in columns:
            log.info("%s: %d test and %d validation trajectories from %s", column, len(trajectories),
                     len(validation), group[0].folder)
            experiments.append(Experiment(column, dict(checkpoints), trajectories, group, validation))
    return experiments


def test_split_data(run: TrainedRun, split: str) -> DictConfig:
    """The data node of ``run`` testing on the folder ``split`` alone (``data.test_splits: [split]``)."""
    if "test_splits" not in run.cfg.data:
        raise ConfigError(f"{run.folder / 'config.yaml'}: its data config has no test_splits to replace "
                          f"by [{split}] (the table spec's test_splits)")
    data = run.cfg.data.copy()
    data.test_splits = [split]
    return data


def tuning_set(validation: Sequence[Trajectory], minutes: Optional[float]) -> list[Trajectory]:
    """The validation trajectories the EKF variants are tuned on: all of them, or (``minutes``, the
    spec's ``tuning_minutes``) the first ones in order until they hold ``minutes`` of data. The grid
    search costs time in proportion to the data (paper scale holds 1.2 h per building)."""
    if minutes is None:
        return list(validation)
    kept, seconds = [], 0.0
    for traj in validation:
        if seconds >= 60.0 * float(minutes):
            break
        kept.append(traj)
        seconds += float(traj.t[-1] - traj.t[0]) if len(traj.t) else 0.0
    return kept


def needed_run(node: Mapping[str, Any]) -> Optional[str]:
    """The run kind whose checkpoint an orientation method takes from its column (as
    :func:`~idol_lightning.methods.orientation.instantiate_methods` fills it in), or None."""
    if node.get("checkpoint") is not None:
        return None
    return checkpoint_kind(node) or (ORIENTNET if node.get("calibration") == "checkpoint" else None)


def is_learned(node: Mapping[str, Any]) -> bool:
    cls = hydra.utils.get_class(node["_target_"])
    return issubclass(cls, OrientationMethod) and cls.needs_checkpoint is not None


def left_out_cells(given: Mapping[str, Sequence[Path]], runs: Sequence[TrainedRun], notes: Sequence[str],
                   experiments: Sequence[Experiment], methods_cfg: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    """The cells that the runs :func:`find_runs` left out (failed trainings, runs without a checkpoint)
    leave unmeasured: ``"<column>: why"`` where a column has no run left, ``"<column>/<method>: why"``
    for each method that needed the left-out run's checkpoint. A left-out run whose column has
    another run of its kind fails nothing. Returns the failures and the ``notes`` they came from."""
    found = {r.folder for r in runs}
    columns: dict[str, list[Experiment]] = {}  # run label → its columns (several with the spec's test_splits)
    for e in experiments:
        columns.setdefault(e.run_label, []).append(e)
    whole: dict[str, list[str]] = {}
    failed, used = [], []
    for kind, folders in given.items():
        for folder in folders:
            for config in sorted(Path(folder).rglob("config.yaml")):
                run_dir = config.parent
                if run_dir in found or not (run_dir / "run_metadata.json").is_file():
                    continue
                note = next((n for n in notes if f"run {run_dir} " in n), f"{kind} run {run_dir} is left out.")
                label = run_label(OmegaConf.load(config).data)
                if label not in columns:
                    whole.setdefault(label, []).append(note)
                elif kind not in columns[label][0].checkpoints:
                    failed += [f"{e.label}/{m}: {note}" for e in columns[label] for m, node in methods_cfg.items()
                               if needed_run(node) == kind]
                else:
                    continue
                used.append(note)
    return [f"{label}: {' '.join(whole[label])}" for label in sorted(whole, key=column_order)] + failed, used


def table_notes(experiments: Sequence[Experiment], skipped_runs: Sequence[str]) -> list[str]:
    notes = [f"{e.label}: {len(e.trajectories)} test trajectories from {e.runs[0].cfg.data.root}"
             + (f" ({e.label[len(e.run_label) + 1:]}/ in place of the run's test_splits "
                f"{list(e.runs[0].cfg.data.test_splits)})" if e.label != e.run_label else "") + "; checkpoints "
             + "; ".join(f"{r.kind} {r.checkpoint}" for r in e.runs) + "." for e in experiments]
    if any(e.dataset == "broad" for e in experiments):
        notes.append("BROAD has no phone (API) orientation, so 'api' is skipped there. " + BROAD_ATTRIBUTION)
    return notes + list(skipped_runs)


def method_runs(experiments: Sequence[Experiment], methods_cfg: Mapping[str, Any], first_runs: Path,
                which: str) -> list[str]:
    """Give each column the checkpoints of the methods with runs of their own (``runs: NAME`` in
    their config: an ablation trained otherwise, e.g. without the magnetometer; ``ensemble_runs:
    [NAME, ...]``: an ensemble's further networks): the run of the
    column's label under the folder ``NAME`` beside ``first_runs`` (the table's first runs folder,
    e.g. ``outputs/table1/mini/orientnet_magnetometer_off`` beside ``outputs/table1/mini/orientnet``),
    as ``checkpoints["<kind>@NAME"]``. Returns ``"<column>/<method>: why"`` for each column such a
    method has no run in. A run found must test on its column's data."""
    failed = []
    users: dict[tuple[str, str], list[str]] = {}
    for method, node in methods_cfg.items():
        if "runs" in node:
            users.setdefault((str(node["runs"]), needed_run(node) or ORIENTNET), []).append(method)
        for runs_name in node.get(ENSEMBLE_RUNS) or []:  # an ensemble's further members
            users.setdefault((str(runs_name), ORIENTNET), []).append(method)
    for (runs_name, kind), methods in sorted(users.items()):
        folder = Path(first_runs).parent / runs_name
        by_label: dict[str, TrainedRun] = {}
        if folder.is_dir() and any(folder.rglob("run_metadata.json")):
            found, _ = find_runs([folder], kind)
            by_label = {r.label: r for r in at_checkpoint(found, which)}
        for experiment in experiments:
            run = by_label.get(experiment.run_label)
            if run is None:
                failed += [f"{experiment.label}/{m}: no {kind} run of {experiment.label} under {folder} "
                           f"(it takes runs: {runs_name})" for m in methods]
                continue
            check_same_test_set(experiment.runs[0], run)
            experiment.checkpoints[f"{kind}{RUNS_SEPARATOR}{runs_name}"] = str(run.checkpoint)
    return failed
