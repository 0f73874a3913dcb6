"""Table specs: their kinds, keys and checks, and which trained run a method of a spec needs."""
from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import hydra
from omegaconf import OmegaConf

from idol_lightning.config_schema import ConfigError
from idol_lightning.paths import CONFIG_DIR
from idol_lightning.evaluation.scorer import ALL
from idol_lightning.runs import BROSSARD, ORIENTNET, TrainedRun


POSITION_TABLE, ORIENTATION_TABLE = "position", "orientation"  # the spec's kind
TABLE1_SPEC = CONFIG_DIR / "tables" / "table1.yaml"
DEFAULT_METHODS_CONFIG = {POSITION_TABLE: "methods/position.yaml", ORIENTATION_TABLE: "methods/orientation.yaml"}
DEFAULT_RUNS = "idol"  # the subfolder of the position runs a method's network comes from, unless its config says ``runs:``
METRIC_LABELS = {"ate": "ATE", "t_rte": "T-RTE", "d_rte": "D-RTE", "orient_rmse": "orient. RMSE (rad)"}
RUN_KINDS = (ORIENTNET, BROSSARD)  # the run kinds an orientation table's ``runs`` may name
# Data keys that decide which trajectories a run tests on: runs of one column must agree on them.
TEST_SET_KEYS = ("root", "dataset", "buildings", "fit_splits", "test_splits", "fit_trials", "test_trials",
                 "test_fraction", "reader")


def load_spec(path: Path) -> dict[str, Any]:
    """A table spec as a plain dict, checked for the keys its kind needs (module doc)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: table spec not found")
    spec = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    if not isinstance(spec, dict):
        raise ConfigError(f"{path}: a table spec is a mapping (name, title, columns, methods, metrics)")
    missing = [k for k in ("name", "title", "columns", "methods", "metrics") if k not in spec]
    if missing:
        raise ConfigError(f"{path}: table spec lacks {missing}")
    unknown = [m for m in spec["metrics"] if m not in METRIC_LABELS]
    if unknown:
        raise ConfigError(f"{path}: unknown metrics {unknown}; choose from {sorted(METRIC_LABELS)}")
    if spec.get("checkpoint", "best") not in ("best", "last"):
        raise ConfigError(f"{path}: checkpoint must be 'best' or 'last', got {spec['checkpoint']!r}")
    kind = spec.get("kind", POSITION_TABLE)
    if kind == POSITION_TABLE:
        for col in spec["columns"]:
            if not {"label", "building"} <= set(col):
                raise ConfigError(f"{path}: every column needs a label and a building, got {col}")
        if spec.get("groups") is not None:
            check_groups(spec["groups"], str(path))
    elif kind == ORIENTATION_TABLE:
        runs = spec.get("runs")
        if not runs or not isinstance(runs, list) or any(k not in RUN_KINDS for k in runs):
            raise ConfigError(f"{path}: an orientation table's runs is a list of {list(RUN_KINDS)}, got {runs!r}")
        if spec["columns"] != "runs":
            raise ConfigError(f"{path}: an orientation table's columns are 'runs' (one per building the runs "
                              f"trained in), got {spec['columns']!r}")
        if spec["metrics"] != ["orient_rmse"]:
            raise ConfigError(f"{path}: an orientation table's metrics are [orient_rmse], got {spec['metrics']}")
        if spec["methods"] != "all" and not isinstance(spec["methods"], list):
            raise ConfigError(f"{path}: methods is 'all' or a list of names, got {spec['methods']!r}")
        if spec.get("groups") is not None:
            check_groups(spec["groups"], str(path))
        if spec.get("test_splits") is not None:
            check_test_splits(spec["test_splits"], str(path))
        if not isinstance(spec.get("fitted_yaw", False), bool):
            raise ConfigError(f"{path}: fitted_yaw is true or false, got {spec['fitted_yaw']!r}")
    else:
        raise ConfigError(f"{path}: kind must be {POSITION_TABLE!r} or {ORIENTATION_TABLE!r}, got {kind!r}")
    return spec


def check_groups(groups: Any, where: str) -> None:
    """A spec's ``groups``: a mapping of group names to regular expressions; ``ConfigError`` naming ``where``."""
    if not isinstance(groups, Mapping) or not groups:
        raise ConfigError(f"{where}: groups is a mapping of group name to pattern, e.g. {{NoDist: _NoDist_}}, "
                          f"got {groups!r}")
    for name, pattern in groups.items():
        if not isinstance(name, str) or not name or "/" in name or name == ALL or not isinstance(pattern, str):
            raise ConfigError(f"{where}: groups: {name!r}: {pattern!r} is not a group name (no '/', not "
                              f"{ALL!r}) with a pattern")
        try:
            re.compile(pattern)
        except re.error as err:
            raise ConfigError(f"{where}: groups: {name}: bad pattern {pattern!r} ({err})") from None


def check_test_splits(splits: Any, where: str) -> None:
    """A spec's ``test_splits``: a non-empty list of folder names; ``ConfigError`` naming ``where``."""
    if not isinstance(splits, list) or not splits or not all(isinstance(s, str) and s and "/" not in s for s in splits):
        raise ConfigError(f"{where}: test_splits is a list of test folders, e.g. [known, unknown], got {splits!r}")


def methods_config_path(spec: Mapping[str, Any]) -> Path:
    """The methods config of ``spec``: its ``methods_config`` (under ``conf/``), else its kind's default."""
    return CONFIG_DIR / spec.get("methods_config", DEFAULT_METHODS_CONFIG[spec.get("kind", POSITION_TABLE)])


def checkpoint_kind(node: Mapping[str, Any]) -> Optional[str]:
    """The kind of trained run (``orientnet``, ``brossard``, ``position``) whose checkpoint the
    method of config ``node`` needs (its class's ``needs_checkpoint``), or None."""
    return getattr(hydra.utils.get_class(node["_target_"]), "needs_checkpoint", None)


def cls_needs_run(node: Mapping[str, Any]) -> bool:
    """Whether the method of config ``node`` needs a trained position checkpoint (``needs_checkpoint``)."""
    return checkpoint_kind(node) is not None


def at_checkpoint(runs: Sequence[TrainedRun], which: str) -> list[TrainedRun]:
    """``runs`` with the spec's ``checkpoint``: ``best`` (as found) or ``last`` (``checkpoints/last.ckpt``)."""
    if which not in ("best", "last"):
        raise ConfigError(f"checkpoint must be 'best' or 'last', got {which!r}")
    if which == "best":
        return list(runs)
    return [replace(r, checkpoint=r.folder / "checkpoints" / "last.ckpt") for r in runs]
