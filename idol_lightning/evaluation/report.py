"""After a test run: score the prediction files, write the tables and the figures of the run.

Orientation runs are also put beside references on the same test files (:func:`run_references`):
IDOL's orientation module as Table 1 runs it (the run's OrientNet + the EKF variant and ``Q``/``R``
chosen on the run's validation trajectories, :data:`EKF_CHOICE`), the phone's API orientation and
the classical filters Madgwick and VQF, with the settings of ``conf/methods/orientation.yaml`` (each
with its own alignment, as in Table 1). The filters take seconds, the EKF choice about 40 s per
4 min of validation data.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.evaluation.runner import run_methods, tune_methods
from idol_lightning.evaluation.scorer import score, write_report
from idol_lightning.methods.registry import instantiate_methods
from idol_lightning.runs import ORIENTNET, load_methods_config

log = logging.getLogger(__name__)

API = "api"
CLASSICAL_FILTERS = ("madgwick", "vqf")  # the best of them is the "best classical filter"
EKF_CHOICE = "orientnet_ekf_chosen"  # Table 1's OrientNet + EKF row: the filter chosen on validation trajectories
REFERENCE_DIR = "references"  # <run>/references/{predictions,scores}/<method>


def run_references(trajectories: Sequence[Trajectory], out_dir: Path,
                   checkpoints: Optional[Mapping[str, str]] = None, orientnet: Optional[str] = None,
                   validation: Sequence[Trajectory] = ()) -> tuple[dict[str, dict], dict[str, str]]:
    """Run :data:`API`, :data:`CLASSICAL_FILTERS` and, given the run's OrientNet checkpoint
    ``orientnet``, :data:`EKF_CHOICE` tuned on ``validation`` (the run's held-out training
    trajectories, never its test set) on ``trajectories`` through
    :func:`~idol_lightning.evaluation.runner.run_methods`, writing under ``out_dir/references``
    (the EKF choice's record in ``references/tuning.json``).

    ``checkpoints`` (``{"orientnet": path}``, a checkpoint with a magnetometer calibration): the
    filters' ``auto`` calibration falls back to the OrientNet checkpoint's, as in Table 1. Returns
    ``({method: scorer result}, {skipped method: reason})``: the API is skipped where the files
    have no API orientation (BROAD), a filter where no calibration can be fitted (a warning), the
    EKF choice without validation trajectories; a reference never stops the run it is compared with.
    """
    out_dir = Path(out_dir) / REFERENCE_DIR
    methods = instantiate_methods(load_methods_config(only=[API, *CLASSICAL_FILTERS]), checkpoints)
    if orientnet is not None:
        methods += instantiate_methods(load_methods_config(only=[EKF_CHOICE]), {ORIENTNET: orientnet})
    results: dict[str, dict] = {}
    skipped: dict[str, str] = {}
    for method in methods:
        try:
            ready, notes = tune_methods([method], validation, "validation", out_dir if method.needs_tuning else None)
            if not ready:
                skipped[method.name] = " ".join(notes)
                continue
            runs, not_run = run_methods(trajectories, ready, out_dir)
        except ValueError as err:  # e.g. magnetometer samples that fit no ellipsoid
            log.warning("reference %s left out: %s", method.name, str(err).splitlines()[0])
            skipped[method.name] = str(err).splitlines()[0]
            continue
        results.update({name: run.result for name, run in runs.items()})
        skipped.update(not_run)
    return results, skipped


def reference_summary(references: Mapping[str, dict]) -> dict[str, float | str]:
    """Flat headline keys for :func:`run_references`' results: ``reference/api/orient_rmse`` (rad),
    ``reference/<filter>/orient_rmse`` for each filter and ``reference/best_classical`` (the
    filter with the lowest pooled RMSE)."""
    out: dict[str, float | str] = {}
    for name, result in references.items():
        for key in ("orient_rmse", "orient_mean", "orient_median"):
            if key in result["summary"]:
                out[f"reference/{name}/{key}"] = result["summary"][key]
    filters = [n for n in CLASSICAL_FILTERS if f"reference/{n}/orient_rmse" in out]
    if filters:
        out["reference/best_classical"] = min(filters, key=lambda n: out[f"reference/{n}/orient_rmse"])
    return out


def evaluate_predictions(trajectories: Sequence[Trajectory], pred_dir: Path, out_dir: Path,
                         label: str, align: str = "none", allow_missing: bool = False,
                         references: Optional[Mapping[str, dict]] = None) -> dict:
    """Score ``pred_dir`` against ``trajectories``; write ``metrics.json``, ``metrics.md`` and figures.

    Returns ``{"summary": headline metrics (the pooled "all" group), "table": one row per group,
    "figures": {name: png path}}``. ``allow_missing`` accepts trajectories without a prediction file
    (a test run limited to a few batches, e.g. ``fast_dev_run``). The orientation error CDF draws
    this run's errors as ``"<label>, test set"`` and beside them, from ``references``
    (:func:`run_references`), the API's and the best classical filter's on the same files.
    """
    from idol_lightning.evaluation.figures import cdf_figure

    result = score(trajectories, Path(pred_dir), align=align, allow_missing=allow_missing)
    write_report(result, Path(out_dir))
    table = [{"group": name, **values} for name, values in result["groups"].items()]
    figures = {}
    errors = result.get("orientation_errors", {})
    if errors:
        references = references or {}
        curves = {f"{label}, test set": errors.get("all", next(iter(errors.values())))}
        if API in references:
            curves["api (phone)"] = _pooled_errors(references[API])
        best = reference_summary(references).get("reference/best_classical")
        if best:
            curves[f"{best} (best classical filter)"] = _pooled_errors(references[best])
        n = result["summary"]["trajectories"]
        path = Path(out_dir) / "orientation_error_cdf.png"
        cdf_figure(curves, path, title=f"Orientation error CDF, test set ({n} trajector{'y' if n == 1 else 'ies'})")
        figures["orientation_error_cdf"] = path
    return {"summary": {f"test/{k}": v for k, v in result["summary"].items()}, "table": table, "figures": figures}


def _pooled_errors(result: dict) -> np.ndarray:
    errors = result["orientation_errors"]
    return errors.get("all", next(iter(errors.values())))
