"""One orientation-table column: every method run, written, scored and tabulated on its test trajectories."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Optional, Sequence

from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.evaluation.orientation_benchmark import COMMON_ALIGN, building_group, method_scores, orientation_figures
from idol_lightning.evaluation.runner import run_methods
from idol_lightning.evaluation.scorer import score
from idol_lightning.evaluation.tables.render import write_orientation_table


def run_orientation_benchmark(trajectories: Sequence[Trajectory], methods: Sequence, out_dir: Path,
                              group_by: Callable[[TrajectoryMeta], str] = building_group,
                              example: Optional[str] = None, notes: Sequence[str] = (), stem: str = "table1",
                              title: str = "Table 1: orientation error (rad)") -> dict[str, Any]:
    """Run, write, score and tabulate every orientation method on ``trajectories``; draw the figures.

    One column of an orientation table: each method through
    :func:`~idol_lightning.evaluation.runner.run_methods` (``out_dir/predictions/<method>/``, the
    scorer with each method's own ``align``), then ``<stem>.md`` / ``.csv`` (rows: methods;
    columns: RMSE per group, over all steps, mean and median error, the 1/2/3-σ shares where a
    covariance is predicted) and the figures. ``group_by`` names a trajectory's group (default: its
    building); ``example`` the trajectory drawn over time (default: the first); ``notes`` lines
    appended to the markdown (e.g. a dataset's attribution). A method that cannot run on every
    trajectory (e.g. ``api`` without ``q_api``) is skipped with a logged note. Returns ``{"rows":
    {method: row}, "groups": [...], "scores": {method: MethodScores}, "results": {method: scorer
    result}, "seconds": {method: s}, "skipped": {method: reason}, "tables": {"markdown", "csv":
    path}, "figures": {name: path}, "common_scores": {method: MethodScores}}``; ``common_scores``
    score every method with the same ``COMMON_ALIGN`` (a fairness check on the per-method
    alignment of the main table).
    """
    if not trajectories:
        raise ValueError("run_orientation_benchmark: no trajectories")
    missing_gt = [t.meta.name for t in trajectories if t.q_gt is None]
    if missing_gt:
        raise ValueError(f"run_orientation_benchmark: no ground-truth orientation in {missing_gt[:3]}")
    out_dir = Path(out_dir)
    names = [t.meta.name for t in trajectories]
    example = names[0] if example is None else example
    if example not in names:
        raise ValueError(f"run_orientation_benchmark: example trajectory {example!r} is not among {names[:5]}...")
    example_traj = trajectories[names.index(example)]

    runs, skipped = run_methods(trajectories, methods, out_dir, example=example_traj)
    rows, scores, common_scores, results, seconds, example_out = {}, {}, {}, {}, {}, {}
    for name, run in runs.items():
        results[name], seconds[name] = run.result, run.seconds
        example_out[name] = (run.method, run.example)
        scores[name] = method_scores(run.result, trajectories, group_by)
        common = run.result if run.method.align == COMMON_ALIGN else score(trajectories, run.pred_dir,
                                                                           align=COMMON_ALIGN)
        common_scores[name] = method_scores(common, trajectories, group_by)
        rows[name] = scores[name].row()
    groups = sorted({group_by(t.meta) for t in trajectories})
    aligns = ", ".join(f"{m.name}: {m.align}" for m in methods if m.name in rows)
    all_notes = [f"Alignment to the ground truth ({aligns}): 'heading' rotates the estimate about the vertical "
                 f"by one heading offset per trajectory (the circular mean over its steps), 'start' aligns once "
                 f"by the initial orientation, 'none' scores the output as it is.",
                 *(f"Skipped: {k} ({v})." for k, v in skipped.items()), *notes]
    tables = write_orientation_table(rows, groups, out_dir, all_notes, stem=stem, title=title)
    figures = orientation_figures(out_dir, scores, example_traj, example_out)
    return {"rows": rows, "groups": groups, "scores": scores, "results": results, "seconds": seconds,
            "skipped": skipped, "tables": tables, "figures": figures, "common_scores": common_scores}
