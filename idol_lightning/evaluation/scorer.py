"""Score prediction files of any method against ground-truth trajectories (docs/metrics.md).

Each trajectory is matched by ``traj.meta.name`` to ``pred_dir/<name>.feather`` (see
:mod:`idol_lightning.evaluation.predictions`), the prediction is brought onto the ground truth's
timestamps, and every metric that applies is computed: orientation RMSE / mean / median when the
file has orientations, the σ calibration shares when it also has ``sigma`` or covariances, and
ATE / T-RTE / D-RTE when it has positions. Steps are scored where the ground truth is finite, the
prediction covers the time and ``traj.mask`` (if any) is true. A trajectory whose scored span is
shorter than the T-RTE window gives one T-RTE term, its end-to-end displacement error scaled by
window / duration (RoNIN's convention, :func:`~idol_lightning.metrics.position.trte`).

Results are per trajectory and pooled per group (``building<k>/<split>``, plus ``all``): pooled
metrics take the RMSE over every error term of the group; ``*_traj_mean`` is the mean of the
per-trajectory values. All values are flat dicts of floats (m, rad, shares).
"""
from __future__ import annotations

import importlib
import json
import math
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np
import torch

from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.data.validation import DataError
from idol_lightning.evaluation.predictions import (
    SUFFIX,
    Prediction,
    prediction_path,
    read_prediction,
    resample_prediction,
)
from idol_lightning.metrics.alignment import ALIGN_MODES, align_to_truth, aligned_errors
from idol_lightning.metrics import (
    ATE,
    DRTE,
    SIGMA_LEVELS,
    TRTE,
    CovarianceCalibration,
    OrientationErrorStats,
    align_position,
    heading_offset,
)
from idol_lightning.metrics.orientation import FIT_YAW_SAMPLES, fitted_yaw_rmse, per_file_summary, tilt_errors

READERS = {"idol": ("idol_lightning.data.idol_reader", "read_idol_root"),
           "broad": ("idol_lightning.data.broad_reader", "read_broad_root")}
ALL = "all"
_CALIBRATION_KEYS = tuple(f"within_{k:g}sigma" for k in SIGMA_LEVELS)
_TRAJ_MEAN_KEYS = ("orient_rmse", "ate", "t_rte", "d_rte")


def group_of(meta: TrajectoryMeta) -> Optional[str]:
    """``building<k>/<split>``, ``building<k>`` or ``<split>``; None when the trajectory has neither."""
    parts = ([f"building{meta.building}"] if meta.building is not None else []) + ([meta.split] if meta.split else [])
    return "/".join(parts) or None


class _Scores:
    """The metrics of one trajectory or one pooled group."""

    def __init__(self, window_s: float, distance_m: float) -> None:
        # Scoring is local to one process (rank 0 under DDP): metrics must not sync across ranks.
        local = {"sync_on_compute": False}
        self.orientation = OrientationErrorStats(**local)
        self.calibration = CovarianceCalibration(**local)
        self.ate = ATE(**local)
        self.trte = TRTE(window_s=window_s, **local)
        self.drte = DRTE(distance_m=distance_m, **local)
        self.used: set[str] = set()

    def update_orientation(self, q_est: torch.Tensor, q_gt: torch.Tensor, mask: torch.Tensor,
                           sigma: Optional[torch.Tensor]) -> None:
        self.orientation.update(q_est, q_gt, mask)
        self.used.add("orientation")
        if sigma is not None:
            self.calibration.update(q_est, q_gt, mask=mask, sigma=sigma)
            self.used.add("calibration")

    def update_position(self, p_est: torch.Tensor, p_gt: torch.Tensor, mask: torch.Tensor, t: torch.Tensor) -> None:
        self.ate.update(p_est, p_gt, mask)
        self.trte.update(p_est, p_gt, mask, t=t)
        self.drte.update(p_est, p_gt, mask)
        self.used.add("position")

    def summary(self) -> dict[str, float]:
        out: dict[str, float] = {}
        if "orientation" in self.used:
            stats = self.orientation.compute()
            out.update(orient_rmse=float(stats["rmse"]), orient_mean=float(stats["mean"]),
                       orient_median=float(stats["median"]), orient_steps=int(stats["errors"].numel()))
        if "calibration" in self.used:
            out.update(zip(_CALIBRATION_KEYS, map(float, self.calibration.compute())))
        if "position" in self.used:
            out.update(ate=float(self.ate.compute()), t_rte=float(self.trte.compute()),
                       d_rte=float(self.drte.compute()), pos_steps=int(self.ate.count))
        return out

    def sorted_errors(self) -> np.ndarray:
        return self.orientation.compute()["errors"].numpy() if "orientation" in self.used else np.zeros(0)


def _t(x: np.ndarray) -> torch.Tensor:
    """A float64 (or bool) copy: trajectory arrays may be read-only views."""
    x = np.asarray(x)
    return torch.tensor(x, dtype=torch.bool if x.dtype == bool else torch.float64)


def _score_one(traj: Trajectory, pred: Prediction, align: str, targets: list[_Scores]) -> dict:
    """Update every ``_Scores`` in ``targets`` with this trajectory; return what applied."""
    pred, inside = resample_prediction(pred, traj.t)
    base = inside if traj.mask is None else inside & np.asarray(traj.mask, dtype=bool)
    info: dict = {"steps": len(traj), "coverage": float(inside.mean())}
    if pred.q is not None and traj.q_gt is not None:
        valid = base & np.isfinite(traj.q_gt).all(axis=1)
        q_est = align_to_truth(pred.q, traj.q_gt, valid, align)
        sigma = None if pred.sigma is None else _t(pred.sigma)
        for s in targets:
            s.update_orientation(_t(q_est), _t(traj.q_gt), _t(valid), sigma)
    if pred.pos is not None and traj.p_gt is not None:
        dims = min(pred.pos.shape[1], traj.p_gt.shape[1])
        p_gt = traj.p_gt[:, :dims]
        valid = base & np.isfinite(p_gt[:, :2]).all(axis=1)
        p_est = pred.pos[:, :dims]
        if align != "none" and valid.any():
            if align in ("start_yaw", "heading") and (pred.q is None or traj.q_gt is None):
                raise DataError(pred.source, f"align={align!r} needs orientations in the prediction "
                                 f"and the ground truth")
            offset = None
            if align == "heading":
                offset = heading_offset(pred.q, traj.q_gt, base & np.isfinite(traj.q_gt).all(axis=1))
            p_est = align_position(p_est, p_gt, pred.q, traj.q_gt, yaw=align == "start_yaw", at=int(np.argmax(valid)),
                                   yaw_offset=offset)
        # Masked rows may hold NaN; metrics skip them through the mask.
        for s in targets:
            s.update_position(_t(p_est), _t(p_gt), _t(valid), _t(traj.t))
    return info


def score(trajectories: Sequence[Trajectory], pred_dir: Path, align: str = "none", window_s: float = 60.0,
          distance_m: float = 1.0, allow_missing: bool = False) -> dict:
    """Score the predictions in ``pred_dir`` against ``trajectories``.

    Returns ``{"settings", "summary" (the "all" group), "groups": {group: {...}},
    "trajectories": {name: {...}}, "missing": [names without a file], "unmatched": [files
    without a trajectory], "orientation_errors": {group: sorted errors (rad) for the CDF}}``.
    Raises ``FileNotFoundError`` if a trajectory has no prediction file (unless
    ``allow_missing``) or none has.
    """
    if align not in ALIGN_MODES:
        raise ValueError(f"align must be one of {ALIGN_MODES}, got {align!r}")
    pred_dir = Path(pred_dir)
    if not pred_dir.is_dir():
        raise FileNotFoundError(f"{pred_dir}: prediction folder not found")
    names = [traj.meta.name for traj in trajectories]
    missing = [n for n in names if not prediction_path(pred_dir, n).is_file()]
    if missing and (not allow_missing or len(missing) == len(names)):
        raise FileNotFoundError(f"{pred_dir}: no prediction file for {len(missing)} of {len(names)} trajectories "
                                f"(e.g. {', '.join(n + SUFFIX for n in missing[:3])}; "
                                f"expected <pred_dir>/<trajectory name>{SUFFIX})")
    found = {p.relative_to(pred_dir).as_posix()[: -len(SUFFIX)] for p in pred_dir.rglob(f"*{SUFFIX}")}
    groups: dict[str, _Scores] = {ALL: _Scores(window_s, distance_m)}
    per_traj: dict[str, dict] = {}
    skip = set(missing)
    for traj in trajectories:
        name = traj.meta.name
        if name in skip:
            continue
        group = group_of(traj.meta)
        targets = [_Scores(window_s, distance_m), groups[ALL]]
        if group is not None:
            targets.append(groups.setdefault(group, _Scores(window_s, distance_m)))
        info = _score_one(traj, read_prediction(prediction_path(pred_dir, name)), align, targets)
        per_traj[name] = {"group": group, **info, **targets[0].summary()}
    group_results = {}
    for key in [ALL, *sorted(set(groups) - {ALL})]:
        scores = groups[key]
        members = [r for r in per_traj.values() if key == ALL or r["group"] == key]
        summary = {"trajectories": len(members), **scores.summary()}
        for metric in _TRAJ_MEAN_KEYS:
            values = [r[metric] for r in members if metric in r]
            if values:
                summary[f"{metric}_traj_mean"] = float(np.mean(values))
        group_results[key] = summary
    return {
        "settings": {"pred_dir": str(pred_dir), "align": align, "window_s": window_s, "distance_m": distance_m},
        "summary": group_results[ALL],
        "groups": group_results,
        "trajectories": per_traj,
        "missing": missing,
        "unmatched": sorted(found - set(names)),
        "orientation_errors": {key: s.sorted_errors() for key, s in groups.items() if "orientation" in s.used},
    }


def _predicted_orientation(traj: Trajectory, pred_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """``traj``'s predicted ``q (N, 4)`` from ``pred_dir``, resampled onto ``traj.t``, and the mask of
    the steps inside the prediction's time span; raises naming the file when it is missing or has
    no orientation."""
    path = prediction_path(pred_dir, traj.meta.name)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no prediction for {traj.meta.name}")
    pred, inside = resample_prediction(read_prediction(path), traj.t)
    if pred.q is None:
        raise ValueError(f"{path}: no orientation columns")
    return pred.q, inside


def score_fitted_yaw(trajectories: Sequence[Trajectory], pred_dir: Optional[Path] = None,
                     group: Optional[Callable[[TrajectoryMeta], Optional[str]]] = None,
                     fit: tuple[int, int] = FIT_YAW_SAMPLES) -> dict:
    """Orientation scored in the Tyrex benchmark README's convention (Michel et al. 2018): per file,
    one yaw offset fitted on samples ``fit`` (:func:`~idol_lightning.metrics.orientation.fitted_yaw_rmse`),
    the angle RMSE (rad) over the whole file; per group the mean of the per-file RMSE (``mean``)
    and the pooled RMSE weighted by the files' samples (``pooled``).

    ``pred_dir`` holds ``<name>.feather`` predictions (resampled onto the trajectory's timestamps);
    None scores the phone's own orientation (``traj.q_api``). ``group`` names a trajectory's group
    (e.g. ``"Dist"``/``"NoDist"``) beside ``all``. Returns ``{"files": {name: {"rmse", "samples",
    "group"}}, "groups": {group: {"files", "mean", "pooled"}}}``. Raises ``FileNotFoundError`` for a
    missing prediction and ``ValueError`` for a trajectory without the orientation to score.
    """
    files: dict[str, dict] = {}
    for traj in trajectories:
        if pred_dir is None:
            if traj.q_api is None:
                raise ValueError(f"{traj.meta.source}: no phone orientation (q_api) to score")
            q = traj.q_api
        else:
            q, _ = _predicted_orientation(traj, Path(pred_dir))
        if traj.q_gt is None:
            raise ValueError(f"{traj.meta.source}: no ground-truth orientation to score against")
        try:
            rmse = fitted_yaw_rmse(q, traj.q_gt, fit)
        except ValueError as err:
            raise ValueError(f"{traj.meta.source}: {err}") from None
        files[traj.meta.name] = {"rmse": rmse, "samples": len(traj),
                                 "group": None if group is None else group(traj.meta)}
    names = [ALL] + sorted({f["group"] for f in files.values() if f["group"] is not None})
    groups = {}
    for key in names:
        members = [f for f in files.values() if key == ALL or f["group"] == key]
        groups[key] = {"files": len(members), **per_file_summary([f["rmse"] for f in members],
                                                                 [f["samples"] for f in members])}
    return {"files": files, "groups": groups}


def score_tilt(trajectories: Sequence[Trajectory], pred_dir: Path,
               group: Optional[Callable[[TrajectoryMeta], Optional[str]]] = None) -> dict:
    """Tilt error (rad, :func:`~idol_lightning.metrics.orientation.tilt_errors`) of the predictions in
    ``pred_dir``: per file the median over its finite steps, per ``group`` (and ``all``) the median of
    those per-file medians. Returns ``{"files": {name: {"median", "group"}}, "groups": {group:
    {"files", "median"}}}``; the heading plays no part (neither world frame's north)."""
    files: dict[str, dict] = {}
    for traj in trajectories:
        q, inside = _predicted_orientation(traj, Path(pred_dir))
        e = tilt_errors(q, traj.q_gt)[inside]
        files[traj.meta.name] = {"median": float(np.nanmedian(e)),
                                 "group": None if group is None else group(traj.meta)}
    names = [ALL] + sorted({f["group"] for f in files.values() if f["group"] is not None})
    groups = {}
    for key in names:
        members = [f["median"] for f in files.values() if key == ALL or f["group"] == key]
        groups[key] = {"files": len(members), "median": float(np.median(members))}
    return {"files": files, "groups": groups}


def grouped_rmse(trajectories: Sequence[Trajectory], pred_dir: Path, align: str = "none",
                 group: Optional[Callable[[TrajectoryMeta], Optional[str]]] = None) -> dict[str, float]:
    """Orientation RMSE (rad) of the predictions in ``pred_dir``, pooled over the scored steps of
    ``all`` the trajectories and of each ``group`` (e.g. Dist / NoDist), each trajectory aligned by
    ``align`` as :func:`score` aligns it (:func:`aligned_errors`)."""
    errors: dict[str, list[np.ndarray]] = {ALL: []}
    for traj in trajectories:
        q, inside = _predicted_orientation(traj, Path(pred_dir))
        e = aligned_errors(traj, q, align)[inside]
        errors[ALL].append(e)
        key = None if group is None else group(traj.meta)
        if key is not None:
            errors.setdefault(key, []).append(e)
    out = {}
    for key, parts in errors.items():
        e = np.concatenate(parts)
        e = e[np.isfinite(e)]
        out[key] = float(np.sqrt(np.mean(e**2))) if len(e) else float("nan")
    return out


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


_COLUMNS = [("trajectories", "trajectories", "{:d}"), ("coverage", "coverage", "{:.3f}"),
            ("orient_rmse", "orient. RMSE (rad)", "{:.4f}"), ("orient_mean", "mean (rad)", "{:.4f}"),
            ("orient_median", "median (rad)", "{:.4f}"), ("within_1sigma", "≤1σ", "{:.3f}"),
            ("within_2sigma", "≤2σ", "{:.3f}"), ("within_3sigma", "≤3σ", "{:.3f}"), ("ate", "ATE (m)", "{:.3f}"),
            ("t_rte", "T-RTE (m)", "{:.3f}"), ("d_rte", "D-RTE (m)", "{:.3f}"),
            ("ate_traj_mean", "ATE traj. mean (m)", "{:.3f}")]


def _table(rows: dict[str, dict], first: str) -> list[str]:
    columns = [c for c in _COLUMNS if any(c[0] in r for r in rows.values())]
    lines = [f"| {first} | " + " | ".join(c[1] for c in columns) + " |",
             "|---|" + "---:|" * len(columns)]
    for key, row in rows.items():
        cells = []
        for name, _, fmt in columns:
            value = row.get(name)
            cells.append("–" if value is None or (isinstance(value, float) and not math.isfinite(value))
                         else fmt.format(value))
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    return lines


def write_report(result: dict, out_dir: Path) -> dict[str, Path]:
    """Write ``metrics.json``, ``metrics.md`` and (if any orientation) ``orientation_errors.npz`` to ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": out_dir / "metrics.json", "markdown": out_dir / "metrics.md"}
    plain = {k: v for k, v in result.items() if k != "orientation_errors"}
    paths["json"].write_text(json.dumps(_jsonable(plain), indent=2, allow_nan=False) + "\n")
    s = result["settings"]
    lines = ["# Metrics", "",
             f"Predictions: `{s['pred_dir']}`; alignment: {s['align']}; T-RTE window {s['window_s']:g} s "
             f"(a trajectory shorter than that: its end-to-end error × window / duration); "
             f"D-RTE distance {s['distance_m']:g} m. Pooled values are RMSE over all steps of a group.", "",
             "## Groups", "", *_table(result["groups"], "group"), "",
             "## Trajectories", "", *_table(result["trajectories"], "trajectory"), ""]
    if result["missing"]:
        lines += [f"Not scored (no prediction file): {', '.join(result['missing'])}", ""]
    paths["markdown"].write_text("\n".join(lines))
    if result["orientation_errors"]:
        paths["errors"] = out_dir / "orientation_errors.npz"
        arrays = {k.replace("/", "__"): v for k, v in result["orientation_errors"].items()}
        np.savez_compressed(paths["errors"], **arrays)
    return paths


def score_command(data_root: Path, pred_dir: Path, out_dir: Path, dataset: str = "idol", align: str = "none",
                  allow_missing: bool = False, reader: Optional[dict] = None) -> dict:
    """Read ``data_root`` with the dataset's reader, :func:`score` ``pred_dir`` and
    :func:`write_report` to ``out_dir``; returns the result of :func:`score`.

    ``reader``: the IDOL reader's options (:class:`~idol_lightning.data.idol_reader.IdolReaderConfig`
    fields, as ``data.reader`` in a run config), so that the ground truth is read the way training
    read it (e.g. ``{"extrinsic": "identity"}``); None: the defaults.
    """
    if dataset not in READERS:
        raise ValueError(f"unknown dataset {dataset!r}; choose one of {sorted(READERS)}")
    module, function = READERS[dataset]
    kwargs = {}
    if dataset == "idol":
        from idol_lightning.data.idol_reader import IdolReaderConfig

        from idol_lightning.config_schema import ConfigError

        try:
            kwargs["cfg"] = IdolReaderConfig(**(reader or {}))
        except (TypeError, ValueError) as err:  # an option it does not take, or a bad value
            raise ConfigError(f"reader options {reader}: {err}") from None
    elif reader:
        raise ValueError(f"reader options {sorted(reader)} apply to the IDOL reader only, not to {dataset}")
    trajectories = getattr(importlib.import_module(module), function)(Path(data_root), **kwargs)
    result = score(trajectories, pred_dir, align=align, allow_missing=allow_missing)
    write_report(result, out_dir)
    return result
