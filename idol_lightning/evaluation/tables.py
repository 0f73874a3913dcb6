"""Every table from a spec: methods × data selections → predictions → scores → markdown and CSV.

A table is a YAML spec in ``conf/tables/``, run by :func:`run_table` (``idol-eval table --spec``;
``idol-eval table1`` is the same with ``conf/tables/table1.yaml``). Keys of every spec:

- ``name``: the files ``<name>.md`` / ``<name>.csv``; ``title``: the markdown's heading;
- ``kind``: ``position`` (Tables 2–4, the default) or ``orientation`` (Table 1);
- ``columns``: the data selections (per kind, below);
- ``methods``: the rows, names of the methods config's entries (``conf/methods/position.yaml``,
  ``conf/methods/orientation.yaml``; another with ``methods_config:``, a path under ``conf/``);
  an orientation table may say ``all`` (every method of its config, in its order, but rows with runs
  of their own and ``opt_in: true`` ones, which run when named: a spec's list, ``--methods``);
- ``metrics``: scorer keys (``ate``, ``t_rte``, ``d_rte`` in m; ``orient_rmse`` in rad);
- ``checkpoint``: ``best`` (a run's best validation epoch, the default) or ``last`` (its final epoch);
- ``paper``: the paper's numbers ``{method: {column label: [values in metric order]}}``, written
  in brackets beside ours in the markdown.

Position tables (``table2.yaml``: building 1, known vs unknown subjects; ``table3.yaml``: each
building trained and tested separately; ``table4.yaml``: the baselines on three orientations):

- ``columns``: a list of ``{label, building, split}``: the test trajectories of the position run
  trained in ``building`` (its own data config: the same split as in training), restricted to the
  folder ``split`` (``known``/``unknown``; null: all of the run's test files);
- a method with a network of its own gets the checkpoint of its model's run in the column's
  building, found under ``<position_runs>/<runs>/`` (``runs:`` in the method's config, default
  ``idol``; e.g. ``outputs/position/mini/ronin_resnet/``), and, for the learned orientation, the
  building's OrientNet runs. The column's test trajectories come from the first of the methods'
  runs (every model of a building trains on the same data config); ``orient_rmse`` is the
  orientation the method used, where its prediction files hold one;
- ``figure_methods`` (optional): the methods the trajectory and position-error figures draw (paper
  Fig. 6: ours, TLIO and the best RoNIN), each a name or ``{best_of: [names]}`` (the lowest ATE of
  them in the column); without it every method is drawn.

:func:`position_table` runs it: per column, every method through
:func:`~idol_lightning.evaluation.runner.run_methods` (prediction files and scores under
``out_dir/<column>/``), then ``<name>.md`` / ``<name>.csv`` and the figures (trajectories of the
figure methods on the column's first test trajectory over the floor plan, its position error over time,
the per-trajectory ATE CDF).

Orientation tables (``table1.yaml``):

- ``runs``: the kinds of training runs the learned methods take their checkpoints from, e.g.
  ``[orientnet, brossard]`` (``--orientnet-runs``, ``--brossard-runs``; sweep folders, run folders
  or folders of several, :func:`~idol_lightning.evaluation.runs.find_runs`); the first is required;
- ``columns: runs``: one column per building the runs trained in (``building<k>``; a BROAD run is the
  column ``BROAD``), its test trajectories rebuilt from its run of the first kind it has (runs of
  one column must test on the same data), its validation trajectories tuning the EKF variants;
- a method whose config says ``runs: NAME`` (an ablation row, e.g. OrientNet without the
  magnetometer) takes the column's run under the folder ``NAME`` beside the first runs folder
  (:func:`method_runs`); ``methods: all`` leaves such rows out (their tables list them by name);
- ``only_columns`` (optional): the column labels to make, e.g. ``[building1]`` for an ablation
  trained in building 1 alone (the other runs found are not read);
- ``tuning_minutes`` (optional): the EKF variants are tuned on the first validation trajectories
  holding this many minutes (:func:`tuning_set`; all of them without it);
- ``pooled``: then the columns over every step of every column (``all``, mean, median, ≤kσ);
- ``heading_aligned: {title}``: also ``<name>_heading_aligned.md`` / ``.csv``, every method scored
  with one heading offset per trajectory (a check on each method's own alignment);
- ``diagnostics``: what OrientNet's error is made of (``orientnet_diagnostics.md`` / ``.json``);
  ``oracle_sigma``: with it the oracle-σ EKF (``--oracle-sigma``; default off, it costs an EKF grid per column);
- ``cross_building``: also ``cross_building.md`` / ``.csv``, each column's learned methods on the
  other columns' test sets (``--cross-building``);
- ``wandb``: the CSV tables and every figure to one W&B run in ``out_dir/wandb``;
  ``torch_threads``: torch's thread count while evaluating.

:func:`orientation_table` runs it: per column every method through
:func:`run_orientation_benchmark` (``out_dir/<column>/``: predictions, scores, that column's table
and figures), then the method × column table (:func:`benchmark_columns`), pooled over steps by
:mod:`~idol_lightning.evaluation.orientation_benchmark`.

Failures are the same for both kinds: a column or cell that cannot be computed (its run missing, a
failed training, an error while running) is ``"<column>: reason"`` or ``"<column>/<method>:
reason"`` in the result's ``failed``, shown as ``failed`` in the markdown (empty in the CSV) and
listed under it, never as a number; the command exits 1 naming each. Every table is written by
:func:`write_table`.
"""
from __future__ import annotations

import csv
import logging
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np
from omegaconf import OmegaConf

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.trajectory import Trajectory, TrajectoryMeta
from idol_lightning.evaluation.figures import cdf_figure
from idol_lightning.evaluation.orientation_benchmark import (
    COMMON_ALIGN,
    POOLED_COLUMNS,
    SHARE_KEYS,
    building_group,
    method_scores,
    orientation_figures,
    pooled_rows,
)
from idol_lightning.evaluation.runner import run_methods, tune_methods
from idol_lightning.evaluation.runs import (
    BROAD_LABEL,
    BROSSARD,
    OPT_IN,
    ORIENTNET,
    POSITION,
    TrainedRun,
    find_runs,
    load_methods_config,
    run_label,
    run_trajectories,
)
from idol_lightning.evaluation.scorer import score
from idol_lightning.evaluation.trajectory_figures import ate_cdf_figure, position_error_figure, trajectory_figure
from idol_lightning.paths import CONFIG_DIR
from idol_lightning.utils.threads import set_torch_threads

log = logging.getLogger(__name__)

POSITION_TABLE, ORIENTATION_TABLE = "position", "orientation"  # the spec's kind
TABLE1_SPEC = CONFIG_DIR / "tables" / "table1.yaml"
DEFAULT_METHODS_CONFIG = {POSITION_TABLE: "methods/position.yaml", ORIENTATION_TABLE: "methods/orientation.yaml"}
DEFAULT_RUNS = "idol"  # the subfolder of the position runs a method's network comes from, unless its config says ``runs:``
METRIC_LABELS = {"ate": "ATE", "t_rte": "T-RTE", "d_rte": "D-RTE", "orient_rmse": "orient. RMSE (rad)"}
RUN_KINDS = (ORIENTNET, BROSSARD)  # the run kinds an orientation table's ``runs`` may name
# Data keys that decide which trajectories a run tests on: runs of one column must agree on them.
TEST_SET_KEYS = ("root", "dataset", "buildings", "fit_splits", "test_splits", "fit_trials", "test_trials",
                 "test_fraction", "reader")
POSITION_PREAMBLE = ("Metres; RMSE with the L2 norm inside the mean. In brackets: the paper's number for the same "
                     "cell (real IDOL data, where this table may run on the simulator).")
ORIENTATION_PREAMBLE = ("RMSE per group and over all steps, mean and median angle error; ≤kσ: share of steps within "
                        "k predicted σ = √tr P.")


# ------------------------------------------------------------------------------------------- specs


def load_spec(path: Path) -> dict[str, Any]:
    """A table spec as a plain dict, checked for the keys its kind needs (module doc)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: table spec not found")
    spec = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    if not isinstance(spec, dict):
        raise ConfigError(f"{path}: a table spec is a mapping (name, title, columns, methods, metrics)")
    missing = [k for k in ("name", "title", "columns", "methods", "metrics") if k not in spec]
    if missing:
        raise ConfigError(f"{path}: table spec lacks {missing}")
    unknown = [m for m in spec["metrics"] if m not in METRIC_LABELS]
    if unknown:
        raise ConfigError(f"{path}: unknown metrics {unknown}; choose from {sorted(METRIC_LABELS)}")
    if spec.get("checkpoint", "best") not in ("best", "last"):
        raise ConfigError(f"{path}: checkpoint must be 'best' or 'last', got {spec['checkpoint']!r}")
    kind = spec.get("kind", POSITION_TABLE)
    if kind == POSITION_TABLE:
        for col in spec["columns"]:
            if not {"label", "building"} <= set(col):
                raise ConfigError(f"{path}: every column needs a label and a building, got {col}")
    elif kind == ORIENTATION_TABLE:
        runs = spec.get("runs")
        if not runs or not isinstance(runs, list) or any(k not in RUN_KINDS for k in runs):
            raise ConfigError(f"{path}: an orientation table's runs is a list of {list(RUN_KINDS)}, got {runs!r}")
        if spec["columns"] != "runs":
            raise ConfigError(f"{path}: an orientation table's columns are 'runs' (one per building the runs "
                              f"trained in), got {spec['columns']!r}")
        if spec["metrics"] != ["orient_rmse"]:
            raise ConfigError(f"{path}: an orientation table's metrics are [orient_rmse], got {spec['metrics']}")
        if spec["methods"] != "all" and not isinstance(spec["methods"], list):
            raise ConfigError(f"{path}: methods is 'all' or a list of names, got {spec['methods']!r}")
    else:
        raise ConfigError(f"{path}: kind must be {POSITION_TABLE!r} or {ORIENTATION_TABLE!r}, got {kind!r}")
    return spec


def methods_config_path(spec: Mapping[str, Any]) -> Path:
    """The methods config of ``spec``: its ``methods_config`` (under ``conf/``), else its kind's default."""
    return CONFIG_DIR / spec.get("methods_config", DEFAULT_METHODS_CONFIG[spec.get("kind", POSITION_TABLE)])


def run_table(spec: Mapping[str, Any], out_dir: Path, *, methods_cfg: Optional[Mapping[str, Any]] = None,
              methods_config: Optional[Path] = None, only: Optional[Sequence[str]] = None,
              position_runs: Optional[Path] = None, orientation_runs: Optional[Path] = None,
              orientnet_runs: Sequence[Path] = (), brossard_runs: Sequence[Path] = (),
              cross_building: Optional[bool] = None, oracle_sigma: Optional[bool] = None, wandb: bool = True,
              torch_threads: Optional[int] = None) -> dict[str, Any]:
    """Run the table ``spec`` (module doc) into ``out_dir``: the one entry point for every table.

    ``methods_cfg``: the methods node; default: loaded from ``methods_config`` (else the spec's,
    else its kind's), only the ``only`` methods when given. A position table takes
    ``position_runs`` (and ``orientation_runs`` for the learned orientation source), an
    orientation table ``orientnet_runs`` / ``brossard_runs``, ``cross_building`` and
    ``oracle_sigma`` (None: the spec's). ``wandb``: log to W&B where the spec says ``wandb: true``; ``torch_threads``: default
    the spec's, else ``IDOL_TORCH_THREADS`` (1: a table shares the cores with trainings under
    ``make -j``). Returns :func:`position_table`'s or :func:`orientation_table`'s result (``rows``,
    ``failed``, ``tables``, ``figures``, ``notes``) with ``markdown``: the tables to show, in order.
    """
    spec, out_dir = dict(spec), Path(out_dir)
    name, kind = spec["name"], spec.get("kind", POSITION_TABLE)
    if kind == ORIENTATION_TABLE and (position_runs is not None or orientation_runs is not None):
        raise ConfigError(f"table {name} is an orientation table: it takes the runs of {spec['runs']} "
                          f"(--orientnet-runs, --brossard-runs), not position runs")
    if kind == POSITION_TABLE and (orientnet_runs or brossard_runs or cross_building or oracle_sigma):
        raise ConfigError(f"table {name} is a position table: it takes --position-runs (and --orientation-runs), "
                          f"not --orientnet-runs, --brossard-runs, --cross-building or --oracle-sigma")
    if kind == POSITION_TABLE and position_runs is None:
        raise ConfigError(f"table {name} is a position table: give its runs (--position-runs DIR)")
    if methods_cfg is None:
        methods_cfg = load_methods_config(Path(methods_config) if methods_config else methods_config_path(spec), only)
    if only and isinstance(spec["methods"], list):
        spec["methods"] = [m for m in spec["methods"] if m in only]
    elif only and spec["methods"] == "all":  # the rows named, opt-in ones included
        spec["methods"] = [m for m in methods_cfg if m in only]
    threads = torch_threads or spec.get("torch_threads")
    if threads:
        import torch

        torch.set_num_threads(int(threads))
    else:
        set_torch_threads()  # the commands' convention: IDOL_TORCH_THREADS, default 1 (idol_lightning.utils.threads)
    if oracle_sigma is not None:
        spec["oracle_sigma"] = bool(oracle_sigma)
    if kind == ORIENTATION_TABLE:
        result = orientation_table(spec, methods_cfg, orientnet_runs, brossard_runs, out_dir, cross_building)
        config = {"orientnet_runs": [str(p) for p in orientnet_runs], "brossard_runs": [str(p) for p in brossard_runs]}
    else:
        result = position_table(spec, methods_cfg, position_runs, out_dir, orientation_runs)
        config = {"position_runs": str(position_runs), "orientation_runs": str(orientation_runs)}
    shown = [result["tables"]] + ([result["cross_building"]["tables"]] if "cross_building" in result else [])
    result["markdown"] = [t["markdown"] for t in shown]
    if wandb and spec.get("wandb"):
        log_to_wandb(out_dir, [t["csv"] for t in shown], config=config, name=name)
    return result


# --------------------------------------------------------------------------------------- rendering


@dataclass(frozen=True)
class Column:
    """A column of a rendered table: the rows' ``key`` (the CSV header), its markdown ``heading``,
    the data column ``label`` it belongs to (failed cells, the paper's numbers; None for others),
    the index of its metric in the paper's values, the markdown's decimals, and whether it pools
    over the data columns (failed wherever one of the row's cells failed)."""

    key: str
    heading: str
    label: Optional[str] = None
    metric: int = 0
    digits: int = 4
    pooled: bool = False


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
        ref = paper.get(row, {}).get(col.label) if col.label is not None else None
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


def figure_methods(entries: Optional[Sequence[Any]], ate: Mapping[str, float]) -> Optional[list[str]]:
    """The methods a position table's trajectory figures draw (spec key ``figure_methods``; None: all):
    each entry a method name or ``{best_of: [names]}``, the one of them with the lowest ATE in the
    column (``ate``: ``{method: ATE}`` of the methods that ran; methods that did not run are left out;
    when none of them ran, None: every method)."""
    if entries is None:
        return None
    chosen = []
    for entry in entries:
        if isinstance(entry, Mapping):
            pool = [m for m in entry.get("best_of", []) if math.isfinite(ate.get(m, math.nan))]
            if pool:
                chosen.append(min(pool, key=lambda m: ate[m]))
        elif entry in ate:
            chosen.append(str(entry))
    return chosen or None  # none of them ran: draw every method rather than nothing


def write_position_table(spec: Mapping[str, Any], rows: Mapping[str, Mapping[str, float]], failed: Sequence[str],
                         notes: Sequence[str], out_dir: Path) -> dict[str, Path]:
    """``<name>.md`` (ours, with the paper's value in brackets where it has one) and ``<name>.csv``:
    a row per method of the spec, a column per data column and metric (m, 2 decimals; CSV 4)."""
    columns = [Column(f"{c['label']}/{m}", f"{c['label']} {METRIC_LABELS[m]}", c["label"], k, digits=2)
               for c in spec["columns"] for k, m in enumerate(spec["metrics"])]
    return write_table(out_dir, spec["name"], spec["title"], columns, {m: rows.get(m, {}) for m in spec["methods"]},
                       preamble=POSITION_PREAMBLE, failed=failed, notes=notes, paper=spec.get("paper"),
                       bullets=True, csv_value=lambda v: f"{v:.4f}")


def write_orientation_table(rows: Mapping[str, Mapping[str, float]], groups: Sequence[str], out_dir: Path,
                            notes: Sequence[str] = (), stem: str = "table1",
                            title: str = "Table 1: orientation error (rad)", failed: Sequence[str] = (),
                            paper: Optional[Mapping[str, Any]] = None, pooled: bool = True) -> dict[str, Path]:
    """``<stem>.md`` / ``.csv`` of an orientation table: RMSE (rad) per group, then (``pooled``) the
    pooled columns; share columns only if a row has them. The CSV keeps full precision."""
    columns = [Column(g, g, g) for g in groups]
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


# ---------------------------------------------------------------------------------- position tables


def checkpoint_kind(node: Mapping[str, Any]) -> Optional[str]:
    """The kind of trained run (``orientnet``, ``brossard``, ``position``) whose checkpoint the
    method of config ``node`` needs (its class's ``needs_checkpoint``), or None."""
    import hydra

    return getattr(hydra.utils.get_class(node["_target_"]), "needs_checkpoint", None)


def cls_needs_run(node: Mapping[str, Any]) -> bool:
    """Whether the method of config ``node`` needs a trained position checkpoint (``needs_checkpoint``)."""
    return checkpoint_kind(node) is not None


def at_checkpoint(runs: Sequence[TrainedRun], which: str) -> list[TrainedRun]:
    """``runs`` with the spec's ``checkpoint``: ``best`` (as found) or ``last`` (``checkpoints/last.ckpt``)."""
    if which not in ("best", "last"):
        raise ConfigError(f"checkpoint must be 'best' or 'last', got {which!r}")
    if which == "best":
        return list(runs)
    return [replace(r, checkpoint=r.folder / "checkpoints" / "last.ckpt") for r in runs]


def _learned_runs(methods: Sequence, orientation_runs: Optional[Path]) -> None:
    """Point learned orientation sources without a checkpoint or runs folder at ``orientation_runs``."""
    from idol_lightning.orientation_sources import LearnedOrientation

    for method in methods:
        source = getattr(method, "orientation", None)
        if isinstance(source, LearnedOrientation) and source.checkpoint is None and orientation_runs is not None:
            source.runs_dir = Path(orientation_runs)


def position_table(spec: Mapping[str, Any], methods_cfg: Mapping[str, Any], position_runs: Path,
                   out_dir: Path, orientation_runs: Optional[Path] = None) -> dict[str, Any]:
    """Run the position table ``spec`` (module doc) with the position runs under ``position_runs/<runs>/``.

    Returns ``{"rows": {method: {"<column>/<metric>": value}}, "failed": [column: reason],
    "tables": {"markdown", "csv"}, "figures": {name: path}, "notes": [...]}``; a failure is
    ``"<column>: reason"`` (the whole column) or ``"<column>/<method>: reason"`` (one cell group).
    """
    from idol_lightning.evaluation.orientation_methods import instantiate_methods

    out_dir = Path(out_dir)
    which = spec.get("checkpoint", "best")
    if which not in ("best", "last"):
        raise ValueError(f"table {spec['name']}: checkpoint must be 'best' or 'last', got {which!r}")
    unknown = sorted(set(spec["methods"]) - set(methods_cfg))
    if unknown:
        raise ValueError(f"table {spec['name']}: methods {unknown} are not in the position methods config "
                         f"({sorted(methods_cfg)})")
    cfg = {k: dict(methods_cfg[k]) for k in spec["methods"]}
    family = {k: str(node.pop("runs", DEFAULT_RUNS)) for k, node in cfg.items()}
    notes: list[str] = []
    by_family: dict[str, dict[str, Any]] = {}
    for name in dict.fromkeys(family.values()):
        folder = Path(position_runs) / name
        if not folder.is_dir():
            by_family[name] = {}
            continue
        runs, found_notes = find_runs([folder], POSITION)
        notes += found_notes
        by_family[name] = {r.label: r for r in at_checkpoint(runs, which)}
    rows: dict[str, dict[str, float]] = {m: {} for m in spec["methods"]}
    failed: list[str] = []
    figures: dict[str, Path] = {}
    data_cache: dict[Path, tuple[list, list]] = {}
    for col in spec["columns"]:
        label, building, split = col["label"], f"building{col['building']}", col.get("split")
        column_runs = {m: by_family[family[m]].get(building) for m in spec["methods"]}
        for m, run in column_runs.items():
            if run is None and cls_needs_run(cfg[m]):
                failed.append(f"{label}/{m}: no {family[m]} run trained in {building} under "
                              f"{Path(position_runs) / family[m]}")
        data_run = next((r for r in column_runs.values() if r is not None), None)
        if data_run is None:
            failed.append(f"{label}: no position run trained in {building} under {position_runs}")
            continue
        try:
            if data_run.folder not in data_cache:
                data_cache[data_run.folder] = run_trajectories(data_run)
            test, validation = data_cache[data_run.folder]
            test = [t for t in test if split is None or t.meta.split == split]
            if not test:
                raise ValueError(f"the run's test set has no trajectory in the folder {split!r}")
            methods = []
            for m in spec["methods"]:
                run = column_runs[m] or data_run  # methods without a network of their own (PDR) take any run's data
                if run is column_runs[m] or not cls_needs_run(cfg[m]):
                    methods += instantiate_methods({m: cfg[m]}, {POSITION: str(run.checkpoint)})
            _learned_runs(methods, orientation_runs)
            methods, tuned = tune_methods(methods, validation, label)
            notes += tuned
            example = test[0]
        except Exception as err:  # a failed column is reported, never silently dropped
            log.error("table %s, column %s failed: %s", spec["name"], label, err)
            failed.append(f"{label}: {type(err).__name__}: {err}")
            continue
        results, skipped = {}, {}
        for method in methods:
            try:
                done, skip = run_methods(test, [method], out_dir / label, example=example)
            except Exception as err:  # one method's failure leaves the others' cells measured
                log.error("table %s, %s / %s failed: %s", spec["name"], label, method.name, err)
                failed.append(f"{label}/{method.name}: {type(err).__name__}: {err}")
                continue
            results.update(done)
            skipped.update(skip)
        notes += [f"{label}: {name} skipped ({why})." for name, why in skipped.items()]
        notes.append(f"{label}: {len(test)} test trajectories of {data_run.folder}; checkpoints "
                     + ", ".join(f"{m} {r.checkpoint}" for m, r in column_runs.items() if r is not None) + ".")
        for name, mrun in results.items():
            tuning = getattr(getattr(mrun.method, "orientation", None), "describe", dict)().get("tuning")
            for path, info in (tuning or {}).items():
                variant = f"variant {info['variant']}, " if "variant" in info else ""
                notes.append(f"{label}: {name}'s orientation ({path}) tuned on held-out training trajectories "
                             f"{', '.join(info['trajectories'])}: {variant}q_scale {info['q_scale']:g}, "
                             f"r_scale {info['r_scale']:g} (their RMSE {info['rmse']:.3f} rad).")
        for name, mrun in results.items():
            summary = mrun.result["summary"]
            for metric in spec["metrics"]:
                rows[name][f"{label}/{metric}"] = float(summary.get(metric, math.nan))
        shown = figure_methods(spec.get("figure_methods"), {n: rows[n].get(f"{label}/ate", math.nan) for n in results})
        positions = {name: r.example.pos for name, r in results.items() if r.example is not None
                     and (shown is None or name in shown)}
        if positions:
            figures[f"{label}_trajectories"] = trajectory_figure(
                example, positions, out_dir / f"{label}_trajectories.png",
                title=f"{spec['name']}, {label}: {example.meta.name} (same initial pose)")
            figures[f"{label}_position_error"] = position_error_figure(
                example, positions, out_dir / f"{label}_position_error.png")
        per_traj = {name: np.array([v["ate"] for v in r.result["trajectories"].values() if "ate" in v])
                    for name, r in results.items()}
        figures[f"{label}_ate_cdf"] = ate_cdf_figure(per_traj, out_dir / f"{label}_ate_cdf.png",
                                                     title=f"{spec['name']}, {label}: ATE per test trajectory")
    tables = write_position_table(spec, rows, failed, notes, out_dir)
    return {"rows": rows, "failed": failed, "tables": tables, "figures": figures, "notes": notes}


# ------------------------------------------------------------------------------- orientation tables


@dataclass
class Experiment:
    """One orientation-table column: its label, checkpoints by kind, test trajectories and the runs behind them."""

    label: str
    checkpoints: dict[str, str]
    trajectories: list[Trajectory]
    runs: list[TrainedRun]
    validation: list[Trajectory]  # held-out fit trajectories of the column's first run (EKF tuning), else its fit ones

    @property
    def dataset(self) -> str:
        return self.runs[0].dataset


def _column_order(label: str) -> tuple[bool, str]:
    return label == BROAD_LABEL, label  # buildings, then BROAD


def _check_same_test_set(a: TrainedRun, b: TrainedRun) -> None:
    differ = [k for k in TEST_SET_KEYS
              if OmegaConf.to_container(a.cfg.data).get(k) != OmegaConf.to_container(b.cfg.data).get(k)]
    if differ:
        raise ConfigError(f"{a.folder} and {b.folder} are both {a.label} but test on different data "
                          f"(data.{', data.'.join(differ)} differ)")


def collect_experiments(runs: Sequence[TrainedRun], kinds: Sequence[str] = RUN_KINDS) -> list[Experiment]:
    """Group runs into columns (sorted: buildings, then BROAD); the test set comes from the column's
    run of the first of ``kinds`` it has. Runs of one column must test on the same data."""
    by_label: dict[str, list[TrainedRun]] = {}
    for run in runs:
        by_label.setdefault(run.label, []).append(run)
    experiments = []
    for label in sorted(by_label, key=_column_order):
        group = sorted(by_label[label], key=lambda r: list(kinds).index(r.kind))
        for other in group[1:]:
            _check_same_test_set(group[0], other)
        trajectories, validation = run_trajectories(group[0])
        log.info("%s: %d test and %d validation trajectories from %s", label, len(trajectories), len(validation),
                 group[0].folder)
        experiments.append(Experiment(label, {r.kind: str(r.checkpoint) for r in group}, trajectories, group,
                                      validation))
    return experiments


def tuning_set(validation: Sequence[Trajectory], minutes: Optional[float]) -> list[Trajectory]:
    """The validation trajectories the EKF variants are tuned on: all of them, or (``minutes``, the
    spec's ``tuning_minutes``) the first ones in order until they hold ``minutes`` of data. The grid
    search costs time in proportion to the data (paper scale holds 1.2 h per building)."""
    if minutes is None:
        return list(validation)
    kept, seconds = [], 0.0
    for traj in validation:
        if seconds >= 60.0 * float(minutes):
            break
        kept.append(traj)
        seconds += float(traj.t[-1] - traj.t[0]) if len(traj.t) else 0.0
    return kept


def _needed_run(node: Mapping[str, Any]) -> Optional[str]:
    """The run kind whose checkpoint an orientation method takes from its column (as
    :func:`~idol_lightning.evaluation.orientation_methods.instantiate_methods` fills it in), or None."""
    if node.get("checkpoint") is not None:
        return None
    return checkpoint_kind(node) or (ORIENTNET if node.get("calibration") == "checkpoint" else None)


def _is_learned(node: Mapping[str, Any]) -> bool:
    import hydra

    from idol_lightning.evaluation.orientation_methods import OrientationMethod

    cls = hydra.utils.get_class(node["_target_"])
    return issubclass(cls, OrientationMethod) and cls.needs_checkpoint is not None


def left_out_cells(given: Mapping[str, Sequence[Path]], runs: Sequence[TrainedRun], notes: Sequence[str],
                   experiments: Sequence[Experiment], methods_cfg: Mapping[str, Any]) -> tuple[list[str], list[str]]:
    """The cells that the runs :func:`find_runs` left out (failed trainings, runs without a checkpoint)
    leave unmeasured: ``"<column>: why"`` where a column has no run left, ``"<column>/<method>: why"``
    for each method that needed the left-out run's checkpoint. A left-out run whose column has
    another run of its kind fails nothing. Returns the failures and the ``notes`` they came from."""
    found = {r.folder for r in runs}
    columns = {e.label: e for e in experiments}
    whole: dict[str, list[str]] = {}
    failed, used = [], []
    for kind, folders in given.items():
        for folder in folders:
            for config in sorted(Path(folder).rglob("config.yaml")):
                run_dir = config.parent
                if run_dir in found or not (run_dir / "run_metadata.json").is_file():
                    continue
                note = next((n for n in notes if f"run {run_dir} " in n), f"{kind} run {run_dir} is left out.")
                label = run_label(OmegaConf.load(config).data)
                if label not in columns:
                    whole.setdefault(label, []).append(note)
                elif kind not in columns[label].checkpoints:
                    failed += [f"{label}/{m}: {note}" for m, node in methods_cfg.items() if _needed_run(node) == kind]
                else:
                    continue
                used.append(note)
    return [f"{label}: {' '.join(whole[label])}" for label in sorted(whole, key=_column_order)] + failed, used


def _notes(experiments: Sequence[Experiment], skipped_runs: Sequence[str]) -> list[str]:
    from idol_lightning.data.broad_reader import BROAD_ATTRIBUTION

    notes = [f"{e.label}: {len(e.trajectories)} test trajectories from {e.runs[0].cfg.data.root}; checkpoints "
             + "; ".join(f"{r.kind} {r.checkpoint}" for r in e.runs) + "." for e in experiments]
    if any(e.dataset == "broad" for e in experiments):
        notes.append("BROAD has no phone (API) orientation, so 'api' is skipped there. " + BROAD_ATTRIBUTION)
    return notes + list(skipped_runs)


def method_runs(experiments: Sequence[Experiment], methods_cfg: Mapping[str, Any], first_runs: Path,
                which: str) -> list[str]:
    """Give each column the checkpoints of the methods with runs of their own (``runs: NAME`` in
    their config: an ablation trained otherwise, e.g. without the magnetometer; ``ensemble_runs:
    [NAME, ...]``: an ensemble's further networks): the run of the
    column's label under the folder ``NAME`` beside ``first_runs`` (the table's first runs folder,
    e.g. ``outputs/table1/mini/orientnet_magnetometer_off`` beside ``outputs/table1/mini/orientnet``),
    as ``checkpoints["<kind>@NAME"]``. Returns ``"<column>/<method>: why"`` for each column such a
    method has no run in. A run found must test on its column's data."""
    from idol_lightning.evaluation.orientation_methods import ENSEMBLE_RUNS, RUNS_SEPARATOR

    failed = []
    users: dict[tuple[str, str], list[str]] = {}
    for method, node in methods_cfg.items():
        if "runs" in node:
            users.setdefault((str(node["runs"]), _needed_run(node) or ORIENTNET), []).append(method)
        for runs_name in node.get(ENSEMBLE_RUNS) or []:  # an ensemble's further members
            users.setdefault((str(runs_name), ORIENTNET), []).append(method)
    for (runs_name, kind), methods in sorted(users.items()):
        folder = Path(first_runs).parent / runs_name
        by_label: dict[str, TrainedRun] = {}
        if folder.is_dir() and any(folder.rglob("run_metadata.json")):
            found, _ = find_runs([folder], kind)
            by_label = {r.label: r for r in at_checkpoint(found, which)}
        for experiment in experiments:
            run = by_label.get(experiment.label)
            if run is None:
                failed += [f"{experiment.label}/{m}: no {kind} run of {experiment.label} under {folder} "
                           f"(it takes runs: {runs_name})" for m in methods]
                continue
            _check_same_test_set(experiment.runs[0], run)
            experiment.checkpoints[f"{kind}{RUNS_SEPARATOR}{runs_name}"] = str(run.checkpoint)
    return failed


def orientation_table(spec: Mapping[str, Any], methods_cfg: Mapping[str, Any], orientnet_runs: Sequence[Path],
                      brossard_runs: Sequence[Path], out_dir: Path, cross: Optional[bool] = None) -> dict[str, Any]:
    """Run the orientation table ``spec`` (module doc): find the runs, rebuild their test sets, run
    :func:`benchmark_columns` (and :func:`cross_building` if ``cross``, None: the spec's ``cross_building``).

    Returns :func:`benchmark_columns`'s result with ``"experiments"`` (the columns), ``"left_out"``
    (notes on the runs left out), ``"failed"`` and, with ``cross``, ``"cross_building"`` added.
    """
    name = spec["name"]
    given = {ORIENTNET: list(orientnet_runs or []), BROSSARD: list(brossard_runs or [])}
    kinds = list(spec["runs"])
    extra = [k for k, folders in given.items() if folders and k not in kinds]
    if extra:
        raise ConfigError(f"table {name} takes runs of {kinds}, not {extra}")
    if not given[kinds[0]]:
        raise ConfigError(f"table {name}: give its {kinds[0]} runs (--{kinds[0]}-runs DIR)")
    if spec["methods"] != "all":
        unknown = sorted(set(spec["methods"]) - set(methods_cfg))
        if unknown:
            raise ConfigError(f"table {name}: methods {unknown} are not in the methods config ({sorted(methods_cfg)})")
        methods_cfg = {k: methods_cfg[k] for k in spec["methods"]}
    else:  # rows with runs of their own (ablations) and opt-in rows are listed by name (a spec, --methods)
        methods_cfg = {k: node for k, node in methods_cfg.items() if "runs" not in node and not node.get(OPT_IN)}
    runs, skipped = [], []
    for kind in kinds:
        if given[kind]:
            found, notes = find_runs(given[kind], kind)
            runs, skipped = runs + at_checkpoint(found, spec.get("checkpoint", "best")), skipped + notes
    found_runs, only = runs, spec.get("only_columns")
    if only is not None:  # e.g. an ablation trained in building 1 alone
        runs = [r for r in runs if r.label in only]
    if not runs:
        raise ConfigError(f"{name}: every run was left out: " + " ".join(skipped))
    experiments = collect_experiments(runs, kinds)
    for experiment in experiments:
        experiment.validation = tuning_set(experiment.validation, spec.get("tuning_minutes"))
    failed, failed_notes = left_out_cells({k: given[k] for k in kinds}, found_runs, skipped, experiments, methods_cfg)
    if only is not None:
        failed = [f for f in failed if re.split(r"[:/]", f, maxsplit=1)[0] in only]
    failed += method_runs(experiments, methods_cfg, Path(given[kinds[0]][0]), spec.get("checkpoint", "best"))
    notes = _notes(experiments, [n for n in skipped if n not in failed_notes])
    out_dir = Path(out_dir)
    result = benchmark_columns([(e.label, e.checkpoints, e.trajectories) for e in experiments], methods_cfg, out_dir,
                               notes, validation={e.label: e.validation for e in experiments}, spec=spec,
                               failed=failed)
    result.update(experiments=experiments, left_out=skipped, failed=failed,
                  notes=[*result["tuning_notes"], *notes])
    if spec.get("cross_building", False) if cross is None else cross:
        result["cross_building"] = cross_building(experiments, methods_cfg, result["rows"], out_dir,
                                                  result["methods"], notes)
    return result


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


def benchmark_columns(experiments: Sequence[tuple[str, Any, Sequence[Trajectory]]], methods_cfg: Mapping[str, Any],
                      out_dir: Path, notes: Sequence[str] = (),
                      validation: Optional[Mapping[str, Sequence[Trajectory]]] = None,
                      spec: Optional[Mapping[str, Any]] = None, failed: Sequence[str] = ()) -> dict[str, Any]:
    """The method × column orientation table: one benchmark per ``(column label, checkpoint(s), test trajectories)``.

    Methods come from ``methods_cfg`` (``conf/methods/orientation.yaml``) by
    :func:`~idol_lightning.evaluation.orientation_methods.instantiate_methods` with that column's
    checkpoint(s). Each column's run goes to ``out_dir/<label>/``; the combined ``<name>.md`` /
    ``.csv`` of ``spec`` (default ``conf/tables/table1.yaml``: a column per building, then pooled
    over all of them) and the pooled error CDF to ``out_dir``. ``validation`` (label → held-out
    training trajectories) tunes the methods that need it (:func:`tune_methods`). Where a column's
    OrientNet methods run, what the network's error is made of goes to
    ``out_dir/orientnet_diagnostics.{md,json}`` (:mod:`~idol_lightning.evaluation.orientnet_diagnostics`),
    with the oracle-σ EKF where the spec says ``oracle_sigma`` and a tuned OrientNet + EKF choice
    (``OrientNetEkfChoiceMethod``) runs on the column's OrientNet checkpoint (the first such row;
    the oracle re-tuned on ``validation``).
    ``failed``: failures found before (:func:`left_out_cells`), shown in their cells (a failed
    column is shown after the measured ones' order). Returns ``{"rows", "buildings": {label:
    run_orientation_benchmark result}, "tables", "figures", "tuning_notes", "diagnostics", "methods":
    {label: the column's methods, tuned}}``.
    """
    from idol_lightning.evaluation.orientation_methods import (OrientNetEkfChoiceMethod, checkpoint_map,
                                                               instantiate_methods, orientnet_predictor)
    from idol_lightning.evaluation.orientnet_diagnostics import ORACLE, diagnose, oracle_sigma_ekf, write_diagnostics

    spec = load_spec(TABLE1_SPEC) if spec is None else spec
    name, title = spec["name"], spec["title"]
    if not experiments:
        raise ValueError(f"{name}: no experiments")
    labels = [label for label, _, _ in experiments]
    if len(set(labels)) != len(labels):
        raise ValueError(f"{name}: building labels must be unique, got {labels}")
    out_dir = Path(out_dir)
    runs, pooled, tuning_notes, diagnostics, column_methods = {}, {}, [], {}, {}
    for label, checkpoints, trajectories in experiments:
        methods, tuned = tune_methods(instantiate_methods(methods_cfg, checkpoints),
                                      (validation or {}).get(label), label, out_dir / label)
        column_methods[label] = methods
        orientnet = checkpoint_map(checkpoints).get(ORIENTNET)
        runs_orientnet = any(m.needs_checkpoint == ORIENTNET for m in methods)
        if spec.get("diagnostics", True) and orientnet and runs_orientnet and any(t.q_gt is not None
                                                                                  for t in trajectories):
            diagnostics[label] = diagnose(orientnet_predictor(orientnet), trajectories)
            chosen = next((m for m in methods if isinstance(m, OrientNetEkfChoiceMethod) and m.tuning is not None
                           and m.checkpoint == orientnet), None) if spec.get("oracle_sigma", False) else None
            if chosen is not None:
                diagnostics[label][ORACLE] = oracle_sigma_ekf(chosen, trajectories, (validation or {}).get(label, ()))
        tuning_notes += tuned
        runs[label] = run_orientation_benchmark(trajectories, methods, out_dir / label,
                                                group_by=lambda meta, label=label: label, notes=[*tuned, *notes],
                                                stem=name, title=title)
        for method, s in runs[label]["scores"].items():
            pooled.setdefault(method, []).append((label, s))
    failed_keys = [f.split(": ", 1)[0] for f in failed]
    failed_columns = [k for k in failed_keys if "/" not in k and k not in labels]
    failed_methods = [m for m in methods_cfg if m not in pooled and any(k.endswith(f"/{m}") for k in failed_keys)]
    groups = sorted([*labels, *failed_columns], key=_column_order)

    def with_failed(rows: dict[str, dict]) -> dict[str, dict]:
        return {**rows, **{m: {} for m in failed_methods}}

    rows = with_failed(pooled_rows(pooled, labels))
    common_rows = with_failed(pooled_rows({m: [(label, r["common_scores"][m]) for label, r in runs.items()
                                               if m in r["common_scores"]] for m in pooled}, labels))
    skipped = [f"{m} in {label}" for label, r in runs.items() for m in methods_cfg
               if m not in r["rows"] and f"{label}/{m}" not in failed_keys]
    all_notes = [f"One experiment per building (trained and tested in it): {', '.join(labels)}.",
                 *([f"Skipped: {', '.join(skipped)}."] if skipped else []), *tuning_notes, *notes]
    pooled_columns = spec.get("pooled", True)
    tables = write_orientation_table(rows, groups, out_dir, all_notes, stem=name, title=title, failed=failed,
                                     paper=spec.get("paper"), pooled=pooled_columns)
    aligned = spec.get("heading_aligned")
    if aligned:
        aligned_title = aligned.get("title") if isinstance(aligned, Mapping) else None
        common = write_orientation_table(
            common_rows, groups, out_dir, stem=f"{name}_heading_aligned", failed=failed, pooled=pooled_columns,
            title=aligned_title or f"{title}, every method aligned by heading", notes=[
                f"Every method scored with the same alignment ({COMMON_ALIGN}: one heading offset per trajectory "
                f"removed), a check on {name}.md, where each method has its own (OrientNet and its EKFs none: they "
                f"estimate the heading in the building's frame)."])
        tables.update({f"heading_aligned_{k}": v for k, v in common.items()})
    pooled_errors = {m: np.concatenate([s.errors for _, s in parts]) for m, parts in pooled.items()
                     if len(parts) == len(labels)}
    figures = {"cdf": cdf_figure(pooled_errors, out_dir / "orientation_error_cdf.png",
                                 title="Orientation error CDF, all buildings")} if pooled_errors else {}
    if diagnostics:
        tables.update({f"diagnostics_{k}": v for k, v in write_diagnostics(diagnostics, out_dir).items()})
    return {"rows": rows, "buildings": runs, "tables": tables, "figures": figures, "tuning_notes": tuning_notes,
            "diagnostics": diagnostics, "methods": column_methods}


def cross_building(experiments: Sequence[Experiment], methods_cfg: Mapping[str, Any], table_rows: Mapping[str, Any],
                   out_dir: Path, tuned: Mapping[str, Sequence], notes: Sequence[str] = ()) -> dict[str, Any]:
    """Learned methods trained in one column's building, tested in every other building of the same dataset.

    ``table_rows``: :func:`benchmark_columns`'s ``rows`` (the diagonal and the reference rows come
    from it). Each off-diagonal pair is a benchmark run in ``out_dir/cross_building/<train>_on_<test>/``.
    ``tuned``: :func:`benchmark_columns`'s ``methods`` (each column's methods, already tuned on its
    validation trajectories), run as they are rather than tuned again. Returns ``{"rows": {row name: {test label: RMSE}}, "columns": [...], "tables": {...}}``.
    """
    learned = {k: v for k, v in methods_cfg.items() if _is_learned(v)}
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


# ------------------------------------------------------------------------------------------- W&B


def _number(text: str) -> Any:
    """A CSV cell as a float where it is one (an empty cell is None), else the text."""
    if text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return text


def log_to_wandb(out_dir: Path, tables: Sequence[Path], config: Optional[Mapping[str, Any]] = None,
                 name: str = "table1") -> Optional[Path]:
    """Log CSV ``tables`` (W&B tables named by file stem) and every PNG under ``out_dir`` (images,
    keyed by their path) to one W&B run ``<name>-<out_dir name>`` in ``out_dir/wandb``; offline
    unless ``WANDB_MODE`` is set.

    Returns the run's folder, or None when W&B is disabled.
    """
    import os

    import wandb

    mode = os.environ.get("WANDB_MODE", "offline")
    if mode == "disabled":
        return None
    out_dir = Path(out_dir)
    (out_dir / "wandb").mkdir(parents=True, exist_ok=True)
    run = wandb.init(project="idol-lightning", job_type=name, name=f"{name}-{out_dir.name}", dir=str(out_dir),
                     mode=mode, config=dict(config or {}))
    try:
        payload: dict[str, Any] = {}
        for path in tables:
            with Path(path).open(newline="") as f:
                rows = list(csv.reader(f))
            payload[Path(path).stem] = wandb.Table(columns=rows[0], data=[[_number(v) for v in r] for r in rows[1:]])
        for png in sorted(out_dir.rglob("*.png")):
            if "wandb" not in png.relative_to(out_dir).parts:
                payload["figures/" + png.relative_to(out_dir).with_suffix("").as_posix()] = wandb.Image(str(png))
        run.log(payload)
        return Path(run.dir).parent
    finally:
        run.finish()
