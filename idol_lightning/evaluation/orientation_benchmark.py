"""Orientation scores that pool over table columns, and the orientation figures of one column.

The orientation table (Table 1) is run by :mod:`idol_lightning.evaluation.tables` from its spec
(``conf/tables/table1.yaml``); what it is computed from lives here:

- :class:`MethodScores`: a method's ``Σ err²`` and step count per group (column), every scored
  error and its σ shares, so that rows pool over columns exactly: pooled numbers are over steps,
  as in the scorer (a group's RMSE is ``sqrt(Σ err² / steps)``), never means of per-column RMSEs;
- :func:`method_scores` (from a scorer result) and :func:`pooled_rows` (a table row per method from
  its per-column parts);
- :func:`orientation_figures`: the error CDF, the error over time on the example trajectory and,
  per method with a covariance, its σ against the error (paper Fig. 4, 5a, 5b).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping, Optional, Sequence

import numpy as np

from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.evaluation.figures import cdf_figure, error_over_time_figure, sigma_figure
from idol_lightning.evaluation.scorer import ALL
from idol_lightning.metrics.alignment import aligned_errors
from idol_lightning.methods.base import Method, MethodOutput
from idol_lightning.metrics import SIGMA_LEVELS, error_stats

# The alignment every method is also scored with (``<table>_heading_aligned``): one heading offset per
# trajectory, what the API and the classical filters need for their arbitrary reference heading.
COMMON_ALIGN = "heading"

SHARE_KEYS = tuple(f"within_{k:g}sigma" for k in SIGMA_LEVELS)
# The pooled columns of an orientation table (row key, heading), after one column per group.
POOLED_COLUMNS = [(ALL, "all"), ("mean", "mean"), ("median", "median")] + [
    (k, f"≤{lvl:g}σ") for k, lvl in zip(SHARE_KEYS, SIGMA_LEVELS)]


def building_group(meta: TrajectoryMeta) -> str:
    """``building<k>``, or the dataset name for data without buildings (BROAD)."""
    return f"building{meta.building}" if meta.building is not None else meta.dataset


@dataclass
class MethodScores:
    """What a method's row is computed from, poolable over groups and buildings."""

    sum_sq: dict[str, float] = field(default_factory=dict)  # group → Σ err² (rad²)
    steps: dict[str, int] = field(default_factory=dict)  # group → scored steps
    errors: np.ndarray = field(default_factory=lambda: np.zeros(0))  # every scored error (rad)
    within: Optional[np.ndarray] = None  # (3,) steps within 1/2/3 σ over all steps, if a σ is predicted

    def add(self, group: str, sum_sq: float, steps: int) -> None:
        self.sum_sq[group] = self.sum_sq.get(group, 0.0) + sum_sq
        self.steps[group] = self.steps.get(group, 0) + steps

    def row(self) -> dict[str, float]:
        """``{group: RMSE, "all": RMSE, "mean", "median", within_kσ shares}`` in rad / shares."""
        stats = error_stats(self.errors)
        out = {g: math.sqrt(self.sum_sq[g] / self.steps[g]) if self.steps[g] else math.nan for g in self.sum_sq}
        out.update({ALL: float(stats["rmse"]), "mean": float(stats["mean"]), "median": float(stats["median"])})
        if self.within is not None and len(self.errors):
            out.update(zip(SHARE_KEYS, (self.within / len(self.errors)).tolist()))
        return out


def method_scores(result: dict, trajectories: Sequence[Trajectory],
                  group_by: Callable[[TrajectoryMeta], str]) -> MethodScores:
    """A method's :class:`MethodScores` from the scorer's ``result`` on ``trajectories``, grouped by ``group_by``."""
    scores = MethodScores(errors=np.asarray(result["orientation_errors"][ALL]))
    for traj in trajectories:
        r = result["trajectories"][traj.meta.name]
        steps = int(r["orient_steps"])
        scores.add(group_by(traj.meta), (r["orient_rmse"] ** 2) * steps if steps else 0.0, steps)
    summary = result["summary"]
    if SHARE_KEYS[0] in summary:
        scores.within = np.array([summary[k] for k in SHARE_KEYS]) * summary["orient_steps"]
    return scores


def pooled_rows(pooled: Mapping[str, Sequence[tuple[str, MethodScores]]], labels: Sequence[str]) -> dict[str, dict]:
    """A table row per method from its ``(column label, scores)`` parts: the columns' RMSE, then
    the pooled columns (only over the same columns for every method: a method missing from one
    column gets no pooled numbers)."""
    rows = {}
    for name, parts in pooled.items():
        combined = MethodScores(errors=np.sort(np.concatenate([s.errors for _, s in parts])))
        for label, s in parts:
            combined.add(label, s.sum_sq[label], s.steps[label])
        if all(s.within is not None for _, s in parts):
            combined.within = np.sum([s.within for _, s in parts], axis=0)
        row = combined.row()
        if len(parts) < len(labels):
            row = {k: v for k, v in row.items() if k in labels}
        rows[name] = row
    return rows


def orientation_figures(out_dir: Path, scores: Mapping[str, MethodScores], traj: Trajectory,
                        outputs: Mapping[str, tuple[Method, MethodOutput]]) -> dict[str, Path]:
    """The error CDF of every method, the error over time on ``traj`` (``outputs``: each method's
    output on it) and a σ-against-error figure per method with a covariance, in ``out_dir``."""
    figures: dict[str, Path] = {}
    if not scores:
        return figures
    figures["cdf"] = cdf_figure({k: s.errors for k, s in scores.items()}, out_dir / "orientation_error_cdf.png")
    errors = {name: aligned_errors(traj, out.q, method.align) for name, (method, out) in outputs.items()}
    figures["error_over_time"] = error_over_time_figure(
        traj.t, errors, out_dir / "orientation_error_over_time.png",
        title=f"Orientation error over time: {traj.meta.name}")
    for name, (_, out) in outputs.items():
        if out.cov is not None:
            sigma = np.sqrt(np.trace(out.cov, axis1=1, axis2=2))
            figures[f"sigma_{name}"] = sigma_figure(traj.t, errors[name], sigma, out_dir / f"sigma_{name}.png",
                                                    title=f"{name}: predicted σ against error, {traj.meta.name}")
    return figures
