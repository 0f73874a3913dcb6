"""Rendering a table: markdown and CSV with failed cells, the paper's numbers and notes."""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

from idol_lightning.evaluation.orientation_benchmark import POOLED_COLUMNS, SHARE_KEYS
from idol_lightning.evaluation.tables.spec import METRIC_LABELS


POSITION_PREAMBLE = ("Metres; RMSE with the L2 norm inside the mean. In brackets: the paper's number for the same "
                     "cell (real IDOL data, where this table may run on the simulator).")
ORIENTATION_PREAMBLE = ("RMSE per group and over all steps, mean and median angle error; ≤kσ: share of steps within "
                        "k predicted σ = √tr P.")


@dataclass(frozen=True)
class Column:
    """A column of a rendered table: the rows' ``key`` (the CSV header), its markdown ``heading``,
    the data column ``label`` it belongs to (failed cells, the paper's numbers; None for others),
    the index of its metric in the paper's values, the markdown's decimals, and whether it pools
    over the data columns (failed wherever one of the row's cells failed), and whether the paper's
    value of its data column is shown in it (``paper``: False for a column that splits or rescores
    its data column, e.g. its groups)."""

    key: str
    heading: str
    label: Optional[str] = None
    metric: int = 0
    digits: int = 4
    pooled: bool = False
    paper: bool = True


def write_table(out_dir: Path, stem: str, title: str, columns: Sequence[Column],
                rows: Mapping[str, Mapping[str, float]], *, preamble: Optional[str] = None,
                failed: Sequence[str] = (), notes: Sequence[str] = (), paper: Optional[Mapping[str, Any]] = None,
                bullets: bool = False, row_heading: str = "method", csv_row_heading: str = "method",
                csv_value: Callable[[float], str] = repr) -> dict[str, Path]:
    """``<stem>.md`` and ``<stem>.csv``: one line per row of ``rows`` (in its order), one cell per column.

    Markdown: ``–`` where a row has no finite value, ``failed`` where the cell's data column or
    ``<column>/<row>`` is in ``failed`` (:func:`run_table`'s failure format) and in a pooled column
    of such a row, the paper's value in brackets where ``paper`` has one; under the table, a
    ``Failed:`` line per failure, then the ``notes`` (as ``- `` bullets with ``bullets``). CSV:
    ``csv_value`` of every finite value, empty cells where none or failed.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    failed_keys = {f.split(": ", 1)[0] for f in failed}
    labels = [c.label for c in columns if c.label is not None]
    paper = paper or {}

    def is_failed(row: str, col: Column) -> bool:
        within = [col.label] if col.label is not None else labels if col.pooled else []
        return any(label in failed_keys or f"{label}/{row}" in failed_keys for label in within)

    def value(row: str, col: Column) -> Optional[float]:
        v = rows[row].get(col.key)
        return None if v is None or not math.isfinite(v) or is_failed(row, col) else v

    def cell(row: str, col: Column) -> str:
        if is_failed(row, col):
            return "failed"
        v = value(row, col)
        text = "–" if v is None else f"{v:.{col.digits}f}"
        ref = paper.get(row, {}).get(col.label) if col.label is not None and col.paper else None
        if ref is not None and col.metric < len(ref):
            text += f" ({ref[col.metric]:.2f})"
        return text

    md = [f"# {title}", "", *([preamble, ""] if preamble else []),
          f"| {row_heading} | " + " | ".join(c.heading for c in columns) + " |",
          "|---|" + "---:|" * len(columns)]
    md += [f"| {row} | " + " | ".join(cell(row, c) for c in columns) + " |" for row in rows]
    dash = "- " if bullets else ""
    tail = [f"{dash}Failed: {f}" for f in failed] + [f"{dash}{n}" for n in notes]
    md += ["", *tail] if tail else []
    paths = {"markdown": out_dir / f"{stem}.md", "csv": out_dir / f"{stem}.csv"}
    paths["markdown"].write_text("\n".join(md) + "\n")
    with paths["csv"].open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow([csv_row_heading, *(c.key for c in columns)])
        for row in rows:
            writer.writerow([row, *("" if (v := value(row, c)) is None else csv_value(v) for c in columns)])
    return paths


def write_position_table(spec: Mapping[str, Any], rows: Mapping[str, Mapping[str, float]], failed: Sequence[str],
                         notes: Sequence[str], out_dir: Path) -> dict[str, Path]:
    """``<name>.md`` (ours, with the paper's value in brackets where it has one) and ``<name>.csv``:
    a row per method of the spec, a column per data column and metric (m, 2 decimals; CSV 4), each data
    column followed by its groups' (spec ``groups``: :func:`~.groups.position_group_cells`)."""
    groups = list(spec.get("groups") or {})
    columns = [col for c in spec["columns"] for col in
               [Column(f"{c['label']}/{m}", f"{c['label']} {METRIC_LABELS[m]}", c["label"], k, digits=2)
                for k, m in enumerate(spec["metrics"])]
               + [Column(f"{c['label']}/{g}/{m}", f"{c['label']} {g} {METRIC_LABELS[m]}", c["label"], k, digits=2,
                         paper=False) for g in groups for k, m in enumerate(spec["metrics"])]]
    return write_table(out_dir, spec["name"], spec["title"], columns, {m: rows.get(m, {}) for m in spec["methods"]},
                       preamble=POSITION_PREAMBLE, failed=failed, notes=notes, paper=spec.get("paper"),
                       bullets=True, csv_value=lambda v: f"{v:.4f}")


def write_orientation_table(rows: Mapping[str, Mapping[str, float]], groups: Sequence[str], out_dir: Path,
                            notes: Sequence[str] = (), stem: str = "table1",
                            title: str = "Table 1: orientation error (rad)", failed: Sequence[str] = (),
                            paper: Optional[Mapping[str, Any]] = None, pooled: bool = True,
                            extra: Optional[Mapping[str, Sequence[Column]]] = None) -> dict[str, Path]:
    """``<stem>.md`` / ``.csv`` of an orientation table: RMSE (rad) per group, each followed by its
    ``extra`` columns (group label → columns, e.g. :func:`~.groups.extra_columns`), then
    (``pooled``) the pooled columns; share columns only if a row has them. The CSV keeps full precision."""
    columns = [c for g in groups for c in [Column(g, g, g), *(extra or {}).get(g, ())]]
    if pooled:
        columns += [Column(k, heading, digits=3 if k in SHARE_KEYS else 4, pooled=True) for k, heading in POOLED_COLUMNS
                    if k not in SHARE_KEYS or any(k in r for r in rows.values())]
    return write_table(out_dir, stem, title, columns, rows, preamble=ORIENTATION_PREAMBLE, failed=failed,
                       notes=notes, paper=paper)


def write_cross_table(rows: Mapping[str, Mapping[str, float]], columns: Sequence[str], out_dir: Path,
                      notes: Sequence[str] = ()) -> dict[str, Path]:
    """``cross_building.md`` / ``.csv``: orientation RMSE (rad) per row and test column; ``–`` / empty where none."""
    return write_table(out_dir, "cross_building", "Cross-building generalisation: orientation RMSE (rad)",
                       [Column(c, c) for c in columns], rows, notes=notes, row_heading="trained in → tested in",
                       csv_row_heading="row")
