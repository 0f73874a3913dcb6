"""Position tables (Tables 2–4): per column the position methods on a run's test trajectories, figures."""
from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from idol_lightning.evaluation.runner import run_methods, tune_methods
from idol_lightning.evaluation.tables.groups import position_group_cells
from idol_lightning.evaluation.tables.render import write_position_table
from idol_lightning.evaluation.tables.spec import DEFAULT_RUNS, at_checkpoint, cls_needs_run
from idol_lightning.evaluation.trajectory_figures import ate_cdf_figure, position_error_figure, trajectory_figure
from idol_lightning.methods.orientation.sources import LearnedOrientation
from idol_lightning.methods.registry import instantiate_methods
from idol_lightning.runs import POSITION, find_runs, run_trajectories

log = logging.getLogger(__name__)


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


def learned_runs(methods: Sequence, orientation_runs: Optional[Path]) -> None:
    """Point learned orientation sources without a checkpoint or runs folder at ``orientation_runs``."""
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
            learned_runs(methods, orientation_runs)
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
        if spec.get("groups"):  # each group of trajectories rescored (:mod:`.groups`)
            cells, group_notes = position_group_cells(label, {n: r.result for n, r in results.items()}, test, spec)
            notes += group_notes
            for name, values in cells.items():
                rows[name].update(values)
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
