"""The one entry point for every table: :func:`run_table` checks a spec's arguments and runs its kind."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Optional, Sequence, Union

from idol_lightning.config_schema import ConfigError
from idol_lightning.evaluation.tables.orientation import orientation_table
from idol_lightning.evaluation.tables.position import position_table
from idol_lightning.evaluation.tables.spec import ORIENTATION_TABLE, POSITION_TABLE, check_test_splits, methods_config_path
from idol_lightning.evaluation.tables.wandb_log import log_to_wandb
from idol_lightning.runs import load_methods_config
from idol_lightning.utils.threads import set_torch_threads


def run_table(spec: Mapping[str, Any], out_dir: Path, *, methods_cfg: Optional[Mapping[str, Any]] = None,
              methods_config: Optional[Path] = None, only: Optional[Sequence[str]] = None,
              position_runs: Optional[Path] = None, orientation_runs: Optional[Path] = None,
              orientnet_runs: Sequence[Path] = (), brossard_runs: Sequence[Path] = (),
              cross_building: Optional[bool] = None, oracle_sigma: Optional[bool] = None, wandb: bool = True,
              torch_threads: Optional[int] = None, test_splits: Optional[Sequence[str]] = None) -> dict[str, Any]:
    """Run the table ``spec`` (module doc) into ``out_dir``: the one entry point for every table.

    ``methods_cfg``: the methods node; default: loaded from ``methods_config`` (else the spec's,
    else its kind's), only the ``only`` methods when given. A position table takes
    ``position_runs`` (and ``orientation_runs`` for the learned orientation source), an
    orientation table ``orientnet_runs`` / ``brossard_runs``, ``cross_building`` and
    ``oracle_sigma`` (None: the spec's) and ``test_splits`` (one column per run and test folder, in
    place of the run's ``data.test_splits``; None: the spec's). ``wandb``: log to W&B where the spec says ``wandb: true``; ``torch_threads``: default
    the spec's, else ``IDOL_TORCH_THREADS`` (1: a table shares the cores with trainings under
    ``make -j``). Returns :func:`position_table`'s or :func:`orientation_table`'s result (``rows``,
    ``failed``, ``tables``, ``figures``, ``notes``) with ``markdown``: the tables to show, in order.
    """
    spec, out_dir = dict(spec), Path(out_dir)
    name, kind = spec["name"], spec.get("kind", POSITION_TABLE)
    if kind == ORIENTATION_TABLE and (position_runs is not None or orientation_runs is not None):
        raise ConfigError(f"table {name} is an orientation table: it takes the runs of {spec['runs']} "
                          f"(--orientnet-runs, --brossard-runs), not position runs")
    if kind == POSITION_TABLE and (orientnet_runs or brossard_runs or cross_building or oracle_sigma or test_splits):
        raise ConfigError(f"table {name} is a position table: it takes --position-runs (and --orientation-runs), "
                          f"not --orientnet-runs, --brossard-runs, --cross-building, --oracle-sigma or --test-splits")
    if kind == POSITION_TABLE and position_runs is None:
        raise ConfigError(f"table {name} is a position table: give its runs (--position-runs DIR)")
    if methods_cfg is None:
        methods_cfg = load_methods_config(Path(methods_config) if methods_config else methods_config_path(spec), only)
    if only:
        spec["methods"] = selected_rows(spec["methods"], methods_cfg, only)
    threads = torch_threads or spec.get("torch_threads")
    if threads:
        import torch

        torch.set_num_threads(int(threads))
    else:
        set_torch_threads()  # the commands' convention: IDOL_TORCH_THREADS, default 1 (idol_lightning.utils.threads)
    if oracle_sigma is not None:
        spec["oracle_sigma"] = bool(oracle_sigma)
    if test_splits is not None:
        check_test_splits(list(test_splits), "--test-splits")
        spec["test_splits"] = list(test_splits)
    if kind == ORIENTATION_TABLE:
        result = orientation_table(spec, methods_cfg, orientnet_runs, brossard_runs, out_dir, cross_building)
        config = {"orientnet_runs": [str(p) for p in orientnet_runs], "brossard_runs": [str(p) for p in brossard_runs],
                  "test_splits": spec.get("test_splits")}
    else:
        result = position_table(spec, methods_cfg, position_runs, out_dir, orientation_runs)
        config = {"position_runs": str(position_runs), "orientation_runs": str(orientation_runs)}
    shown = [result["tables"]] + ([result["cross_building"]["tables"]] if "cross_building" in result else [])
    result["markdown"] = [t["markdown"] for t in shown]
    if wandb and spec.get("wandb"):
        log_to_wandb(out_dir, [t["csv"] for t in shown], config=config, name=name)
    return result


def selected_rows(rows: Union[str, Sequence[str]], methods_cfg: Mapping[str, Any], only: Sequence[str]) -> list[str]:
    """The rows a table runs when ``only`` (``--methods``) names some: of a spec's list ``rows``, those
    named, in its order, then the named methods it does not list (opt-in rows such as
    ``orientnet_ekf_chosen_accel`` are run this way), in the order named; of ``rows = "all"``, the
    methods of ``methods_cfg`` named, opt-in ones included. A name the methods config lacks is refused
    before this, by :func:`~idol_lightning.runs.load_methods_config`."""
    if rows == "all":
        return [m for m in methods_cfg if m in only]
    return [m for m in rows if m in only] + [m for m in only if m not in rows]
