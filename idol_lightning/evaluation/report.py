"""After a test run: score the prediction files, write the tables and the figures of the run."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from idol_lightning.data.trajectory import Trajectory
from idol_lightning.evaluation.scorer import score, write_report


def evaluate_predictions(trajectories: Sequence[Trajectory], pred_dir: Path, out_dir: Path,
                         title: str, align: str = "none", allow_missing: bool = False) -> dict:
    """Score ``pred_dir`` against ``trajectories``; write ``metrics.json``, ``metrics.md`` and figures.

    Returns ``{"summary": headline metrics (the pooled "all" group), "table": one row per group,
    "figures": {name: png path}}``. ``allow_missing`` accepts trajectories without a prediction file
    (a test run limited to a few batches, e.g. ``fast_dev_run``).
    """
    from idol_lightning.evaluation.figures import cdf_figure

    result = score(trajectories, Path(pred_dir), align=align, allow_missing=allow_missing)
    write_report(result, Path(out_dir))
    table = [{"group": name, **values} for name, values in result["groups"].items()]
    figures = {}
    errors = result.get("orientation_errors", {})
    if errors:
        path = Path(out_dir) / "orientation_error_cdf.png"
        cdf_figure({title: errors.get("all", next(iter(errors.values())))}, path)
        figures["orientation_error_cdf"] = path
    return {"summary": {f"test/{k}": v for k, v in result["summary"].items()}, "table": table, "figures": figures}
