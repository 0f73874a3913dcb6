"""REPORT.md: every table of a reproduction beside the paper's numbers, a verdict per finding, provenance.

Reads what the table commands wrote (``<name>.csv``: a row per method, a column per cell such as
``known/ate``; their figures) and the table specs' ``paper`` blocks (``conf/tables/*.yaml``), as
listed in ``conf/report.yaml``:

- ``tables``: ``[{name, spec, dir}]``: the spec (for the title, the paper's numbers and the metric
  order) and the folder holding ``<name>.csv`` / ``<name>.md`` and the PNGs (``{preset}`` is
  replaced by the preset);
- ``findings``: ``[{id, claim, table, check: {...}, why?}]``: a statement of the paper, tested on
  our numbers by a ``check`` (:func:`check_finding`); ``why`` is shown beside a verdict other than
  "reproduced" (a diagnosis measured elsewhere, e.g. in the README), never instead of the numbers.

A cell that a table marks failed, or that is missing, is shown as such and makes every finding that
needs it "not measured"; it is never a number. The report ends with the provenance of the runs it
read (their commands, git commits and data fingerprints from ``run_metadata.json``), the package
versions and the git commit of the report itself.
"""
from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess
from dataclasses import dataclass, field
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from omegaconf import OmegaConf

from idol_lightning.paths import PROJECT_ROOT
from idol_lightning.runs import COMPLETED, STATUS_FILE, read_status

PACKAGES = ("torch", "lightning", "hydra-core", "omegaconf", "wandb", "torchmetrics", "numpy", "scipy", "vqf", "ahrs")
REPRODUCED, NOT_REPRODUCED, NOT_MEASURED = "reproduced", "not reproduced", "not measured"


@dataclass
class TableResult:
    """One table as measured: ``cells[method][cell] = value`` (None: missing or failed), the paper's
    numbers in the same keys, and where it came from."""

    name: str
    title: str
    methods: list[str]
    columns: list[str]
    cells: dict[str, dict[str, Optional[float]]]
    paper: dict[str, dict[str, float]]
    folder: Path
    failed: list[str] = field(default_factory=list)
    present: bool = True


def paper_cells(spec: Mapping[str, Any]) -> dict[str, dict[str, float]]:
    """The spec's ``paper`` block as ``{method: {"<column>/<metric>": value}}`` (position specs: a
    list of values in the spec's metric order per column) or ``{method: {"<column>": value}}`` (a
    single number per column)."""
    metrics = list(spec.get("metrics") or [])
    out: dict[str, dict[str, float]] = {}
    for method, columns in (spec.get("paper") or {}).items():
        for label, values in (columns or {}).items():
            if isinstance(values, (list, tuple)):
                for metric, value in zip(metrics, values):
                    out.setdefault(method, {})[f"{label}/{metric}"] = float(value)
            elif values is not None:
                out.setdefault(method, {})[str(label)] = float(values)
    return out


def read_table(name: str, spec_path: Path, folder: Path) -> TableResult:
    """The table ``name`` from ``folder/<name>.csv`` (and the failed cells its ``.md`` lists), with the
    spec's title and paper numbers; ``present=False`` when the table was not made."""
    if not Path(spec_path).is_file():
        raise FileNotFoundError(f"{spec_path}: table spec not found (named by the report config)")
    spec = OmegaConf.to_container(OmegaConf.load(spec_path), resolve=True)
    title = str(spec.get("title", name))
    paper = paper_cells(spec)
    path = Path(folder) / f"{name}.csv"
    listed = spec.get("methods")
    methods = [str(m) for m in listed] if isinstance(listed, list) else []  # "all": the CSV's rows
    if not path.is_file():
        return TableResult(name, title, methods, [], {}, paper, Path(folder), present=False)
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    columns = header[1:]
    cells = {r[0]: {c: (float(v) if v not in ("", None) and _finite(v) else None) for c, v in zip(columns, r[1:])}
             for r in body}
    for method, row in paper.items():  # a one-metric table's CSV names its columns by label alone
        for key in [k for k in row if k not in columns and k.split("/", 1)[0] in columns]:
            row[key.split("/", 1)[0]] = row.pop(key)
    failed = []
    md = path.with_suffix(".md")
    if md.is_file():
        failed = [line[len("- Failed: "):] for line in md.read_text().splitlines() if line.startswith("- Failed: ")]
    for failure in failed:  # "<column>: why" or "<column>/<method>: why": those cells are not numbers
        where = failure.split(": ", 1)[0]
        column, _, method = where.partition("/")
        for m, row in cells.items():
            if method and m != method:
                continue
            for c in row:
                if c.split("/", 1)[0] == column:
                    row[c] = None
    return TableResult(name, title, methods or list(cells), columns, cells, paper, Path(folder), failed)


def _finite(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def check_finding(check: Mapping[str, Any], table: TableResult) -> tuple[str, str]:
    """``(verdict, evidence)`` of one finding's ``check`` on ``table``:

    - ``{kind: best, row, among: [...], cells: [...]}``: ``row`` lowest of ``among`` in every cell;
    - ``{kind: worst, row, among, cells}``: highest;
    - ``{kind: rank, row, rank: k, among, cells}``: the k-th lowest (1 = best) in every cell;
    - ``{kind: less, row, than, cells}``: ``row`` below ``than`` in every cell (``than`` may be a list);
    - ``{kind: close, row, to, rel_tol, cells}``: ``|row − to| ≤ rel_tol · to`` in every cell.

    A cell missing for any method the check needs gives "not measured".
    """
    kind, row, cells = check["kind"], check["row"], list(check["cells"])
    others = list(check.get("among") or [])
    targets = check.get("than") if kind == "less" else check.get("to")
    needed = [row, *others, *([targets] if isinstance(targets, str) else list(targets or []))]
    missing = {m: [c for c in cells if table.cells.get(m, {}).get(c) is None] for m in dict.fromkeys(needed)}
    missing = {m: c for m, c in missing.items() if c}
    if missing:
        return NOT_MEASURED, "missing or failed: " + "; ".join(
            f"{m} ({'all cells' if len(c) == len(cells) else ', '.join(c)})" for m, c in missing.items())
    value = lambda m, c: table.cells[m][c]  # noqa: E731
    evidence, ok = [], True
    for c in cells:
        mine = value(row, c)
        if kind in ("best", "worst", "rank"):
            pool = sorted(dict.fromkeys([row, *others]), key=lambda m: value(m, c))
            rank = pool.index(row) + 1
            want = {"best": 1, "worst": len(pool), "rank": int(check.get("rank", 1))}[kind]
            ok &= rank == want
            leader = pool[want - 1] if want != rank else None
            evidence.append(f"{c}: {row} {mine:.2f} ranks {rank}/{len(pool)}"
                            + (f" ({leader} {value(leader, c):.2f})" if leader else ""))
        elif kind == "less":
            for other in [targets] if isinstance(targets, str) else targets:
                ok &= mine < value(other, c)
                evidence.append(f"{c}: {row} {mine:.2f} vs {other} {value(other, c):.2f}")
        elif kind == "close":
            ref, tol = value(targets, c), float(check.get("rel_tol", 0.2))
            ok &= abs(mine - ref) <= tol * abs(ref)
            evidence.append(f"{c}: {row} {mine:.2f} vs {targets} {ref:.2f} (within {tol:.0%}: "
                            f"{'yes' if abs(mine - ref) <= tol * abs(ref) else 'no'})")
        else:
            raise ValueError(f"unknown finding check kind {kind!r}; use best, worst, rank, less or close")
    return (REPRODUCED if ok else NOT_REPRODUCED), "; ".join(evidence)


def _cell_text(ours: Optional[float], paper: Optional[float], failed: bool, missing: bool) -> str:
    if ours is None:
        text = "failed" if failed else "missing" if missing else "–"
    else:
        text = f"{ours:.2f}"
    if paper is not None:
        text += f" ({paper:.2f}" + (f", ×{ours / paper:.2f})" if ours is not None and paper else ")")
    return text


def table_markdown(table: TableResult) -> list[str]:
    """The table with each cell as ``ours (paper, ×ratio)``."""
    if not table.present:
        return [f"### {table.title}", "", f"Not made: no `{table.name}.csv` in `{table.folder}`.", ""]
    failed_columns = {f.split(": ", 1)[0] for f in table.failed}
    lines = [f"### {table.title}", "",
             "Ours (the paper's, ×ratio ours/paper). A failed cell is marked, never a number.", "",
             "| method | " + " | ".join(table.columns) + " |", "|---|" + "---:|" * len(table.columns)]
    for method in table.methods:
        row = table.cells.get(method, {})
        texts = []
        for c in table.columns:
            column = c.split("/", 1)[0]
            failed = column in failed_columns or f"{column}/{method}" in failed_columns
            texts.append(_cell_text(row.get(c), table.paper.get(method, {}).get(c), failed, method not in table.cells))
        lines.append(f"| {method} | " + " | ".join(texts) + " |")
    lines += [""] + [f"- Failed: {f}" for f in table.failed] + ([""] if table.failed else [])
    return lines


def run_provenance(folders: Sequence[Path]) -> list[dict[str, Any]]:
    """``run_metadata.json`` of every run under ``folders`` (folder, command, git commit, data fingerprint)."""
    runs = []
    for folder in folders:
        for meta in sorted(Path(folder).rglob("run_metadata.json")):
            info = json.loads(meta.read_text())
            status = meta.parent / "status.json"
            wall = json.loads(status.read_text()).get("wall_s") if status.is_file() else None
            runs.append({"folder": str(meta.parent), "command": " ".join(info.get("command") or []), "wall_s": wall,
                         "git_commit": info.get("git_commit"), "data_fingerprint": info.get("data_fingerprint"),
                         "created": info.get("created")})
    return runs


def cell_progress(folders: Sequence[Path]) -> list[dict[str, Any]]:
    """Every training cell of the reproduction as its ``status.json`` says (:mod:`idol_lightning.runs`):
    ``{"folder", "status", "epoch", "max_epochs", "training_s", "error", "updated"}``, status ``not started``
    where the folder has none; ``updated``: when ``status.json`` was last written (UTC), which tells a
    ``running`` cell that is training (written every epoch) from one that was stopped without notice. ``training_s`` is the fit's time summed over the segments of a cell
    that was stopped and resumed (``wall_s`` for runs written before it was recorded)."""
    cells = []
    for folder in folders:
        status = read_status(Path(folder)) or {}
        seconds = status.get("training_s", status.get("wall_s"))
        path = Path(folder) / STATUS_FILE
        updated = (datetime.fromtimestamp(path.stat().st_mtime, timezone.utc).strftime("%Y-%m-%d %H:%M")
                   if status and path.is_file() else None)
        cells.append({"folder": Path(folder), "status": status.get("status", "not started"),
                      "epoch": status.get("epoch"), "max_epochs": status.get("max_epochs"),
                      "training_s": float(seconds) if isinstance(seconds, (int, float)) else None,
                      "error": status.get("error"), "updated": updated})
    return cells


def cells_markdown(cells: Sequence[Mapping[str, Any]], root: Path) -> list[str]:
    """The cost table of the cells: status, epochs, training time, the error of a failed one, and totals."""
    done = [c for c in cells if c["status"] == COMPLETED]
    total = sum(c["training_s"] or 0.0 for c in cells)
    lines = ["## Training cells", "",
             f"{len(done)} of {len(cells)} cells completed; training time so far {total / 3600:.2f} h "
             "(the wall time of fitting, summed over cells whatever ran side by side; one torch thread per cell, "
             "and on a shared machine it includes time spent waiting for a core).", "",
             "| cell | status | epochs | training time (min) | status written (UTC) | note |",
             "|---|---|---:|---:|---|---|"]
    for c in cells:
        folder = Path(c["folder"])
        shown = folder.relative_to(root) if folder.is_relative_to(root) else folder
        epochs = "–" if c["epoch"] is None else f"{c['epoch']}" + (f" / {c['max_epochs']}" if c["max_epochs"] else "")
        minutes = "–" if c["training_s"] is None else f"{c['training_s'] / 60:.1f}"
        note = str(c["error"] or "").replace("|", "/").replace("\n", " ")[:160]
        lines.append(f"| `{shown}` | {c['status']} | {epochs} | {minutes} | {c['updated'] or '–'} | {note} |")
    return lines + [""]


def package_versions() -> dict[str, str]:
    out = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def git_commit(root: Path = PROJECT_ROOT) -> str:
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                                check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
        return commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write_report(config: Mapping[str, Any], preset: str, out: Path, root: Path = PROJECT_ROOT,
                 wall_times: Optional[Mapping[str, str]] = None, cells: Sequence[Path] = ()) -> dict[str, Any]:
    """Write ``out`` (e.g. REPORT.md) and its figures (``<out folder>/<out stem, lower case>_figures/``) from
    ``config`` (``conf/report.yaml``) for ``preset``; paths in the config and ``cells`` (the training
    cells' folders, listed with their status and training time) are relative to ``root``.

    Returns ``{"path", "tables": {name: TableResult}, "verdicts": [(id, verdict, evidence)],
    "incomplete": [names of tables not made, with failed cells or missing rows]}``.
    """
    out = Path(out)
    figures_dir = out.parent / f"{out.stem.lower()}_figures"
    if figures_dir.exists():
        shutil.rmtree(figures_dir)
    tables: dict[str, TableResult] = {}
    for entry in config["tables"]:
        folder = root / str(entry["dir"]).format(preset=preset)
        tables[entry["name"]] = read_table(entry["name"], root / entry["spec"], folder)
    lines = [f"# {config.get('title', 'Reproduction report')} (`{preset}`)", "",
             "Made by `make report` from the tables that `make reproduce` wrote; regenerate it, never edit it.", ""]
    lines += [str(config.get("preamble", "")).strip(), ""] if config.get("preamble") else []
    verdicts = []
    lines += ["## Findings of the paper", "", "| finding | claim | verdict | evidence |", "|---|---|---|---|"]
    for finding in config.get("findings") or []:
        table = tables[finding["table"]]
        verdict, evidence = check_finding(finding["check"], table) if table.present else (
            NOT_MEASURED, f"{table.name} was not made")
        verdicts.append((finding["id"], verdict, evidence))
        why = f" — {finding['why']}" if finding.get("why") and verdict != REPRODUCED else ""
        lines.append(f"| {finding['id']} | {finding['claim']} | **{verdict}**{why} | {evidence} |")
    lines += ["", "## Tables", ""]
    for table in tables.values():
        lines += table_markdown(table)
        if table.present:
            pngs = sorted(table.folder.glob("*.png"))
            for png in pngs:
                target = figures_dir / table.name / png.name
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(png, target)
                lines.append(f"![{table.name} {png.stem}]({target.relative_to(out.parent).as_posix()})")
            lines += [""] if pngs else []
    if cells:
        lines += cells_markdown(cell_progress([root / c for c in cells]), root)
    if wall_times:
        lines += ["## Wall time per target", "", "| target | wall time |", "|---|---:|"]
        lines += [f"| {k} | {v} |" for k, v in wall_times.items()] + [""]
    runs = run_provenance([root / str(f).format(preset=preset) for f in config.get("runs", [])
                           if (root / str(f).format(preset=preset)).is_dir()])
    lines += ["## Provenance", "", f"- Report made at git commit `{git_commit(root)}`.",
              "- Packages: " + ", ".join(f"{k} {v}" for k, v in package_versions().items()) + ".",
              f"- Runs read ({len(runs)}); data fingerprints: "
              + ", ".join(sorted({str(r['data_fingerprint']) for r in runs})) + ".", "",
              "| run | wall time (min) | git commit | command |", "|---|---:|---|---|"]
    for r in runs:
        folder = Path(r["folder"])
        shown = folder.relative_to(root) if folder.is_relative_to(root) else folder
        wall = "–" if r["wall_s"] is None else f"{r['wall_s'] / 60:.1f}"
        lines.append(f"| `{shown}` | {wall} | `{r['git_commit']}` | `{r['command']}` |")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    incomplete = [n for n, t in tables.items() if not t.present or t.failed or set(t.methods) - set(t.cells)]
    return {"path": out, "tables": tables, "verdicts": verdicts, "incomplete": incomplete}
