"""Methods from config: every method of ``conf/methods/*.yaml`` (orientation and position) is built here,
its checkpoint filled in from the runs a table or a source was given."""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import hydra

from idol_lightning.methods.base import Method
from idol_lightning.runs import BROSSARD, OPT_IN, ORIENTNET, POSITION

log = logging.getLogger(__name__)

RUNS_SEPARATOR = "@"  # checkpoint key of a method's own runs: <kind>@<runs> (instantiate_methods)
# A methods-config key: ``ensemble_runs: [NAME, ...]`` gives an ensemble row (EnsembleMeasurements) the OrientNet
# runs of its column under the folders NAME beside the table's OrientNet runs as its further members.
ENSEMBLE_RUNS = "ensemble_runs"

Checkpoints = Union[None, str, Path, Mapping[str, Union[str, Path]]]


def checkpoint_map(checkpoints: Checkpoints) -> dict[str, str]:
    """``{kind: path}``; a bare path is the OrientNet checkpoint. A key ``<kind>@<runs>`` is the
    checkpoint for the methods whose config says ``runs: <runs>`` (:func:`instantiate_methods`)."""
    if checkpoints is None:
        return {}
    if isinstance(checkpoints, (str, Path)):
        return {ORIENTNET: str(checkpoints)}
    unknown = sorted(k for k in checkpoints if k.split(RUNS_SEPARATOR)[0] not in (ORIENTNET, BROSSARD, POSITION))
    if unknown:
        raise ValueError(f"unknown checkpoint kinds {unknown}; use {ORIENTNET!r}, {BROSSARD!r} and {POSITION!r} "
                         f"(or KIND{RUNS_SEPARATOR}RUNS for a method's own runs)")
    return {k: str(v) for k, v in checkpoints.items() if v is not None}


def instantiate_methods(cfg: Mapping[str, Any], checkpoints: Checkpoints = None) -> list[Method]:
    """Methods from a ``methods`` config node ``{name: {_target_: ..., ...}}``, named by their keys.

    A missing or ``checkpoint: null`` entry is filled from ``checkpoints`` (a path: the OrientNet
    checkpoint; or ``{"orientnet": path, "brossard": path}``) for methods that use one. A method
    that needs one (learned methods, classical filters with ``calibration: checkpoint``) is skipped
    with a logged note when none is available; the classical filters' ``"auto"`` calibration falls
    back to the OrientNet checkpoint when it is given.

    A node with ``runs: NAME`` (an ablation row: OrientNet trained otherwise, e.g. without the
    magnetometer) takes its checkpoint from ``checkpoints["<kind>@NAME"]`` instead of ``<kind>``.
    A node with ``ensemble_runs: [NAME, ...]`` (an ensemble row, :class:`EnsembleMeasurements`) gets
    ``members`` from ``checkpoints["orientnet@NAME"]`` for each NAME, and is skipped without them.
    """
    available = checkpoint_map(checkpoints)
    methods: list[Method] = []
    for key, node in cfg.items():
        runs, ensemble = node.get("runs"), [str(n) for n in node.get(ENSEMBLE_RUNS) or []]
        node = {k: v for k, v in node.items() if k not in ("runs", OPT_IN, ENSEMBLE_RUNS)}
        if ensemble:
            missing = [f"{ORIENTNET}{RUNS_SEPARATOR}{n}" for n in ensemble
                       if f"{ORIENTNET}{RUNS_SEPARATOR}{n}" not in available]
            if missing:
                log.info("methods.%s skipped: no %s checkpoint given", key, ", ".join(missing))
                continue
            node["members"] = [available[f"{ORIENTNET}{RUNS_SEPARATOR}{n}"] for n in ensemble]
        if "_target_" not in node:
            raise ValueError(f"methods.{key}: no _target_ (expected a Method class, e.g. from idol_lightning.methods.orientation)")
        cls = hydra.utils.get_class(node["_target_"])
        if not (isinstance(cls, type) and issubclass(cls, Method)):
            raise ValueError(f"methods.{key}: {node['_target_']} is not a Method (idol_lightning.methods.base)")
        required = cls.needs_checkpoint or (ORIENTNET if node.get("calibration") == "checkpoint" else None)
        overrides: dict[str, Any] = {"name": str(key)}
        if node.get("checkpoint") is None:
            def entry(kind: Optional[str]) -> Optional[str]:
                return kind if kind is None or runs is None else f"{kind}{RUNS_SEPARATOR}{runs}"

            if required is not None and entry(required) not in available:
                log.info("methods.%s skipped: no %s checkpoint given", key, entry(required))
                continue
            kind = entry(required or cls.uses_checkpoint)
            if kind in available:
                overrides["checkpoint"] = available[kind]
        methods.append(hydra.utils.instantiate(node, **overrides, _convert_="all"))
    return methods
