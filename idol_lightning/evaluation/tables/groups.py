"""A table's per-column groups (spec key ``groups``) and an orientation table's fitted-yaw score (``fitted_yaw``).

- ``groups: {NAME: PATTERN, ...}``: a trajectory is in the first group whose regular expression
  (``re.search``) matches its recording's name (the metadata ``source``, ``TrajectoryMeta.recording``;
  the file's path where there is none), e.g. ``{NoDist: _NoDist_, Dist: _Dist_}`` for the Tyrex
  recordings' magnetic conditions. Each column then gets, beside its RMSE over all steps, the RMSE
  over the steps of each group (pooled as the column's own: ``sqrt(Σ err² / steps)``, each method
  aligned as in the column). A position table (:func:`position_group_cells`) rescores each group's
  trajectories with every metric of the spec (ATE, T-RTE, D-RTE pooled over the group's steps, as
  the column pools over all of its own), e.g. the Tyrex trials' carrying modes.
- ``fitted_yaw: true``: each column also gets the orientation scored in the Tyrex benchmark
  README's convention (:func:`~idol_lightning.evaluation.scorer.score_fitted_yaw`: one yaw per
  file fitted on samples 500–1000, the angle RMSE over the whole file), the mean over files of all
  of them, of each group and (``pooled``) weighted by the files' samples, in rad.

Row keys (the CSV's columns): ``<column>/<group>``, ``<column>/fitted_yaw``,
``<column>/fitted_yaw_pooled``, ``<column>/<group>/fitted_yaw``; position tables ``<column>/<group>/<metric>``.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.evaluation.scorer import ALL, score, score_fitted_yaw
from idol_lightning.evaluation.tables.render import Column

FITTED_YAW = "fitted_yaw"


def recording_group(groups: Mapping[str, str]) -> Callable[[TrajectoryMeta], Optional[str]]:
    """The group of a trajectory: the first of ``groups`` whose pattern its recording's name matches, else None."""
    compiled = [(name, re.compile(pattern)) for name, pattern in groups.items()]

    def group(meta: TrajectoryMeta) -> Optional[str]:
        text = meta.recording if meta.recording is not None else str(meta.source)
        return next((name for name, pattern in compiled if pattern.search(text)), None)

    return group


def group_rmse(result: Mapping[str, Any], trajectories: Sequence[Trajectory],
               group: Callable[[TrajectoryMeta], Optional[str]], names: Sequence[str]) -> dict[str, float]:
    """``{group: RMSE}`` (rad) over the scored steps of each group's trajectories, from the scorer's
    per-trajectory ``orient_rmse`` and ``orient_steps`` in ``result`` (NaN for a group without steps)."""
    sums = {name: [0.0, 0] for name in names}
    for traj in trajectories:
        key = group(traj.meta)
        r = result["trajectories"][traj.meta.name]
        steps = int(r["orient_steps"])
        if key is not None and steps:
            sums[key][0] += float(r["orient_rmse"]) ** 2 * steps
            sums[key][1] += steps
    return {name: math.sqrt(s / n) if n else math.nan for name, (s, n) in sums.items()}


def column_cells(label: str, results: Mapping[str, Mapping[str, Any]], trajectories: Sequence[Trajectory],
                 spec: Mapping[str, Any]) -> tuple[dict[str, dict[str, float]], list[str]]:
    """The group and fitted-yaw cells (module doc) of column ``label`` for every method of
    ``results`` (method → the scorer's result on ``trajectories``, its ``settings.pred_dir`` the
    method's predictions). Returns ``({method: {row key: value}}, notes)``; a method whose
    fitted-yaw score cannot be computed (a file shorter than the fit span) gets none, with a note."""
    groups = spec.get("groups") or {}
    group = recording_group(groups) if groups else None
    cells: dict[str, dict[str, float]] = {m: {} for m in results}
    notes: list[str] = []
    if group is not None:
        notes.append(_group_note(label, groups, [group(t.meta) for t in trajectories]))
        for method, result in results.items():
            cells[method].update({f"{label}/{g}": v for g, v in group_rmse(result, trajectories, group, list(groups)).items()})
    if spec.get(FITTED_YAW):
        for method, result in results.items():
            try:
                scored = score_fitted_yaw(trajectories, Path(result["settings"]["pred_dir"]), group=group)
            except ValueError as err:
                notes.append(f"{label}/{method}: no fitted-yaw score ({err}).")
                continue
            by_group = scored["groups"]
            cells[method][f"{label}/{FITTED_YAW}"] = by_group[ALL]["mean"]
            cells[method][f"{label}/{FITTED_YAW}_pooled"] = by_group[ALL]["pooled"]
            for g in groups:
                cells[method][f"{label}/{g}/{FITTED_YAW}"] = by_group.get(g, {}).get("mean", math.nan)
    return cells, notes


def _group_note(label: str, groups: Mapping[str, str], members: Sequence[Optional[str]]) -> str:
    counts = ", ".join(f"{name} {list(members).count(name)}" for name in groups)
    outside = list(members).count(None)
    return (f"{label}: groups by recording name ({', '.join(f'{n}: {p!r}' for n, p in groups.items())}): "
            f"{counts} of {len(members)} files" + (f", {outside} in none" if outside else "") + ".")


def position_group_cells(label: str, results: Mapping[str, Mapping[str, Any]], trajectories: Sequence[Trajectory],
                         spec: Mapping[str, Any]) -> tuple[dict[str, dict[str, float]], list[str]]:
    """A position table's group cells of column ``label``: for every method of ``results`` (method →
    the scorer's result on ``trajectories``, its ``settings`` the predictions' folder and alignment)
    and every group of the spec, each of the spec's metrics over the group's trajectories alone,
    scored as the column was (NaN for a group without trajectories). Returns ``({method: {row key:
    value}}, notes)``."""
    groups = spec["groups"]
    group = recording_group(groups)
    members = [group(t.meta) for t in trajectories]
    subsets = {g: [t for t, m in zip(trajectories, members) if m == g] for g in groups}
    cells: dict[str, dict[str, float]] = {m: {} for m in results}
    for method, result in results.items():
        settings = result["settings"]
        for g, subset in subsets.items():
            summary = score(subset, Path(settings["pred_dir"]), align=settings["align"], window_s=settings["window_s"],
                            distance_m=settings["distance_m"])["summary"] if subset else {}
            for metric in spec["metrics"]:
                cells[method][f"{label}/{g}/{metric}"] = float(summary.get(metric, math.nan))
    return cells, [_group_note(label, groups, members)]


def extra_columns(label: str, spec: Mapping[str, Any]) -> list[Column]:
    """The rendered columns of :func:`column_cells` for column ``label``, after its own RMSE column."""
    groups = list(spec.get("groups") or {})
    columns = [Column(f"{label}/{g}", f"{label} {g}", label, paper=False) for g in groups]
    if spec.get(FITTED_YAW):
        columns += [Column(f"{label}/{FITTED_YAW}", f"{label} fitted yaw", label, paper=False),
                    Column(f"{label}/{FITTED_YAW}_pooled", f"{label} fitted yaw pooled", label, paper=False)]
        columns += [Column(f"{label}/{g}/{FITTED_YAW}", f"{label} {g} fitted yaw", label, paper=False) for g in groups]
    return columns


FITTED_YAW_NOTE = ("Fitted yaw: the Tyrex benchmark README's convention (Michel et al. 2018): per file one yaw "
                   "offset fitted on samples 500–1000 (5–10 s), the angle RMSE over the whole file; the mean over "
                   "files (pooled: weighted by the files' samples), rad.")
