"""The cross-building table: each building's learned methods on every other building's test set."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

from idol_lightning.evaluation.tables.benchmark import run_orientation_benchmark
from idol_lightning.evaluation.tables.columns import Experiment, is_learned
from idol_lightning.evaluation.tables.render import write_cross_table


def cross_building(experiments: Sequence[Experiment], methods_cfg: Mapping[str, Any], table_rows: Mapping[str, Any],
                   out_dir: Path, tuned: Mapping[str, Sequence], notes: Sequence[str] = ()) -> dict[str, Any]:
    """Learned methods trained in one column's building, tested in every other building of the same dataset.

    ``table_rows``: :func:`benchmark_columns`'s ``rows`` (the diagonal and the reference rows come
    from it). Each off-diagonal pair is a benchmark run in ``out_dir/cross_building/<train>_on_<test>/``.
    ``tuned``: :func:`benchmark_columns`'s ``methods`` (each column's methods, already tuned on its
    validation trajectories), run as they are rather than tuned again. Returns ``{"rows": {row name: {test label: RMSE}}, "columns": [...], "tables": {...}}``.
    """
    learned = {k: v for k, v in methods_cfg.items() if is_learned(v)}
    columns = [e.label for e in experiments]
    cells: dict[tuple[str, str], dict[str, float]] = {}  # (method, training label) → {test label: RMSE}
    for train in experiments:
        methods = [m for m in tuned[train.label] if m.name in learned]
        for test in experiments:
            if test.dataset != train.dataset:
                continue
            if test is train:
                result_rows = {m.name: table_rows.get(m.name, {}) for m in methods}
            else:
                run = run_orientation_benchmark(test.trajectories, methods,
                                                out_dir / "cross_building" / f"{train.label}_on_{test.label}",
                                                group_by=lambda meta, label=test.label: label)
                result_rows = run["rows"]
            for m in methods:
                value = result_rows.get(m.name, {}).get(test.label)
                if value is not None:
                    cells.setdefault((m.name, train.label), {})[test.label] = value
    rows = {f"{name}, trained in {label}": cells[(name, label)]
            for name in learned for label in columns if (name, label) in cells}
    for name, row in table_rows.items():
        if name not in learned:
            rows[f"{name} (untrained, reference)"] = {k: v for k, v in row.items() if k in columns}
    all_notes = ["Rows: a learned method trained in one building (its own magnetometer calibration travels "
                 "with the checkpoint); columns: the test building. The diagonal is Table 1. Reference rows: "
                 "methods without training on each building's test set, exactly as in Table 1.", *notes]
    tables = write_cross_table(rows, columns, out_dir, all_notes)
    return {"rows": rows, "columns": columns, "tables": tables}
