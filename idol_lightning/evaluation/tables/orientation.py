"""Orientation tables (Table 1 and its ablations): the runs' columns, every method per column, pooled."""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.evaluation.figures import cdf_figure
from idol_lightning.evaluation.orientation_benchmark import COMMON_ALIGN, pooled_rows
from idol_lightning.evaluation.orientnet_diagnostics import ORACLE, diagnose, oracle_sigma_ekf, write_diagnostics
from idol_lightning.evaluation.runner import tune_methods
from idol_lightning.evaluation.tables.benchmark import run_orientation_benchmark
from idol_lightning.evaluation.tables.columns import (
    collect_experiments, column_order, left_out_cells, method_runs, table_notes, tuning_set,
)
from idol_lightning.evaluation.tables.cross_building import cross_building
from idol_lightning.evaluation.tables.groups import FITTED_YAW, FITTED_YAW_NOTE, column_cells, extra_columns
from idol_lightning.evaluation.tables.render import write_orientation_table
from idol_lightning.evaluation.tables.spec import TABLE1_SPEC, at_checkpoint, load_spec
from idol_lightning.methods.orientation import OrientNetEkfChoiceMethod, orientnet_predictor
from idol_lightning.methods.registry import checkpoint_map, instantiate_methods
from idol_lightning.runs import BROSSARD, OPT_IN, ORIENTNET, find_runs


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
    experiments = collect_experiments(runs, kinds, spec.get("test_splits"))
    for experiment in experiments:
        experiment.validation = tuning_set(experiment.validation, spec.get("tuning_minutes"))
    failed, failed_notes = left_out_cells({k: given[k] for k in kinds}, found_runs, skipped, experiments, methods_cfg)
    if only is not None:
        kept = {*only, *(e.label for e in experiments)}  # with test_splits a column is <run label>_<folder>
        failed = [f for f in failed if re.split(r"[:/]", f, maxsplit=1)[0] in kept]
    failed += method_runs(experiments, methods_cfg, Path(given[kinds[0]][0]), spec.get("checkpoint", "best"))
    notes = table_notes(experiments, [n for n in skipped if n not in failed_notes])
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


def benchmark_columns(experiments: Sequence[tuple[str, Any, Sequence[Trajectory]]], methods_cfg: Mapping[str, Any],
                      out_dir: Path, notes: Sequence[str] = (),
                      validation: Optional[Mapping[str, Sequence[Trajectory]]] = None,
                      spec: Optional[Mapping[str, Any]] = None, failed: Sequence[str] = ()) -> dict[str, Any]:
    """The method × column orientation table: one benchmark per ``(column label, checkpoint(s), test trajectories)``.

    Methods come from ``methods_cfg`` (``conf/methods/orientation.yaml``) by
    :func:`~idol_lightning.methods.orientation.instantiate_methods` with that column's
    checkpoint(s). Each column's run goes to ``out_dir/<label>/``; the combined ``<name>.md`` /
    ``.csv`` of ``spec`` (default ``conf/tables/table1.yaml``: a column per building, then pooled
    over all of them) and the pooled error CDF to ``out_dir``. ``validation`` (label → held-out
    training trajectories) tunes the methods that need it (:func:`tune_methods`). Where a column's
    OrientNet methods run, what the network's error is made of goes to
    ``out_dir/orientnet_diagnostics.{md,json}`` (:mod:`~idol_lightning.evaluation.orientnet_diagnostics`),
    with the oracle-σ EKF where the spec says ``oracle_sigma`` and a tuned OrientNet + EKF choice
    (``OrientNetEkfChoiceMethod``) runs on the column's OrientNet checkpoint (the first such row;
    the oracle re-tuned on ``validation``).
    The spec's ``groups`` and ``fitted_yaw`` add their columns after each column's own
    (:mod:`~idol_lightning.evaluation.tables.groups`).
    ``failed``: failures found before (:func:`left_out_cells`), shown in their cells (a failed
    column is shown after the measured ones' order). Returns ``{"rows", "buildings": {label:
    run_orientation_benchmark result}, "tables", "figures", "tuning_notes", "diagnostics", "methods":
    {label: the column's methods, tuned}}``.
    """
    spec = load_spec(TABLE1_SPEC) if spec is None else spec
    name, title = spec["name"], spec["title"]
    if not experiments:
        raise ValueError(f"{name}: no experiments")
    labels = [label for label, _, _ in experiments]
    if len(set(labels)) != len(labels):
        raise ValueError(f"{name}: building labels must be unique, got {labels}")
    out_dir = Path(out_dir)
    runs, pooled, tuning_notes, diagnostics, column_methods = {}, {}, [], {}, {}
    extra_cells, extra_notes = {}, []  # the spec's groups and fitted-yaw cells (:mod:`.groups`)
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
        if spec.get("groups") or spec.get(FITTED_YAW):
            cells, cell_notes = column_cells(label, runs[label]["results"], trajectories, spec)
            for method, values in cells.items():
                extra_cells.setdefault(method, {}).update(values)
            extra_notes += cell_notes
    failed_keys = [f.split(": ", 1)[0] for f in failed]
    failed_columns = [k for k in failed_keys if "/" not in k and k not in labels]
    failed_methods = [m for m in methods_cfg if m not in pooled and any(k.endswith(f"/{m}") for k in failed_keys)]
    groups = sorted([*labels, *failed_columns], key=column_order)

    def with_failed(rows: dict[str, dict]) -> dict[str, dict]:
        return {**rows, **{m: {} for m in failed_methods}}

    rows = with_failed(pooled_rows(pooled, labels))
    for method, values in extra_cells.items():
        rows[method].update(values)
    common_rows = with_failed(pooled_rows({m: [(label, r["common_scores"][m]) for label, r in runs.items()
                                               if m in r["common_scores"]] for m in pooled}, labels))
    skipped = [f"{m} in {label}" for label, r in runs.items() for m in methods_cfg
               if m not in r["rows"] and f"{label}/{m}" not in failed_keys]
    all_notes = [f"One experiment per building (trained and tested in it): {', '.join(labels)}.",
                 *([f"Skipped: {', '.join(skipped)}."] if skipped else []), *tuning_notes, *notes, *extra_notes,
                 *([FITTED_YAW_NOTE] if spec.get(FITTED_YAW) else [])]
    pooled_columns = spec.get("pooled", True)
    tables = write_orientation_table(rows, groups, out_dir, all_notes, stem=name, title=title, failed=failed,
                                     paper=spec.get("paper"), pooled=pooled_columns,
                                     extra={g: extra_columns(g, spec) for g in groups})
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
