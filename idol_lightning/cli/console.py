"""Console output with rich, and the one-line error every command ends with on bad input."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping

from rich.console import Console
from rich.markup import escape
from rich.table import Table


def user_errors() -> tuple[type[BaseException], ...]:
    """The exceptions that mean bad input (a file, a folder, a config), not a bug: the commands
    print their message (which names the file or key) on one line and exit with status 2."""
    from idol_lightning.config_schema import ConfigError
    from idol_lightning.data.validation import DataError

    return (DataError, ConfigError, FileNotFoundError)


def find_user_error(err: BaseException) -> BaseException | None:
    """The :func:`user_errors` exception behind ``err``, or None: ``err`` itself, or what it was raised
    from (Hydra wraps an error raised while instantiating a config node, e.g. a bad
    ``orientation.checkpoint``, in its own exception)."""
    seen = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, user_errors()):
            return err
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return None


def report_error(err: BaseException, console: Console | None = None) -> int:
    """Print ``error: <message>`` to stderr (the message's first line carries the file and the
    problem; indented detail lines follow) and return the exit status 2."""
    (console or Console(stderr=True)).print(f"[red]error:[/red] {escape(str(err))}", highlight=False, soft_wrap=True)
    return 2


def run_command(func: Callable[..., int], *args: Any) -> int:
    """``func(*args)``, with :func:`user_errors` turned into :func:`report_error`'s message and status 2."""
    try:
        return func(*args)
    except Exception as err:
        found = find_user_error(err)
        if found is None:
            raise
        return report_error(found)


def print_run_summary(title: str, metrics: Mapping[str, Any], console: Console | None = None) -> None:
    """The closing lines of ``train.py`` / ``eval.py``: how good the run is on its test set.

    Orientation: RMSE, mean and median angle error (rad) of this run and, where ``metrics`` has
    them (``reference/*``, from ``evaluation.report``), of the phone's API and the best classical
    filter on the same files, and the σ calibration shares; position: ATE, T-RTE and D-RTE (m).
    Then the checkpoint scored (path, epoch) and the run folder, in full (long paths are not cut).
    """
    console = console or Console()
    console.rule(title)
    trajectories = metrics.get("test/trajectories")
    if "test/orient_rmse" in metrics:
        table = Table(title=f"test set, {_count(trajectories)}: orientation error (rad, over all steps)")
        for column in ("method", "RMSE (rad)", "mean (rad)", "median (rad)"):
            table.add_column(column, justify="left" if column == "method" else "right")
        from idol_lightning.evaluation.report import EKF_CHOICE

        model = metrics.get("model", "this run")
        network = "the network alone" if model == "OrientNet" else "this run's test predictions"
        rows = [(f"{model} (this run)", "test/", network)]
        if f"reference/{EKF_CHOICE}/orient_rmse" in metrics:
            rows.append((f"{model} + EKF", f"reference/{EKF_CHOICE}/",
                         "IDOL's orientation module: the EKF variant, Q and R chosen on the run's validation "
                         "trajectories (Table 1's row)"))
        if "reference/api/orient_rmse" in metrics:
            rows.append(("api (phone)", "reference/api/", "the phone's own orientation"))
        best = metrics.get("reference/best_classical")
        if best:
            rows.append((f"{best} (best classical filter)", f"reference/{best}/", "Madgwick or VQF, the better here"))
        for name, prefix, _ in rows:
            table.add_row(escape(name), *(_number(metrics.get(prefix + key)) for key in
                                          ("orient_rmse", "orient_mean", "orient_median")))
        console.print(table)
        for name, _, what in rows:
            console.print(f"{escape(name)}: {what}", soft_wrap=True, highlight=False)
        if len(rows) > 1:
            console.print("api and filters: one heading offset per trajectory removed (as in Table 1); the "
                          f"references' files are in {metrics.get('output_dir', '<run>')}/references", soft_wrap=True,
                          highlight=False)
        if "test/within_1sigma" in metrics:
            shares = ", ".join(f"{100 * metrics[f'test/within_{k}sigma']:.0f} % within {k}σ" for k in (1, 2, 3))
            console.print(f"σ calibration (σ = √tr P): {shares} of the steps", soft_wrap=True, highlight=False)
    if "test/ate" in metrics:
        table = Table(title=f"test set, {_count(trajectories)}: position error (m)")
        for column in ("method", "ATE (m)", "T-RTE (m, 1 min)", "D-RTE (m, 1 m path)"):
            table.add_column(column, justify="left" if column == "method" else "right")
        table.add_row(escape(f"{metrics.get('model', 'this run')} (this run)"),
                      *(_number(metrics.get(f"test/{key}")) for key in ("ate", "t_rte", "d_rte")))
        console.print(table)
    if "checkpoint" in metrics:
        epoch = metrics.get("checkpoint_epoch")
        console.print(f"checkpoint: {escape(str(metrics['checkpoint']))}"
                      + (f" (epoch {epoch})" if epoch is not None else ""), soft_wrap=True, highlight=False)
    if "output_dir" in metrics:
        console.print(f"run folder: {escape(str(metrics['output_dir']))}", soft_wrap=True, highlight=False)
        offline = sorted(Path(metrics["output_dir"]).glob("wandb/offline-run-*"))
        if offline:
            console.print(f"W&B run (offline), upload with: wandb sync {escape(str(offline[-1]))}", soft_wrap=True,
                          highlight=False)


def _count(trajectories: Any) -> str:
    return f"{trajectories} trajector{'y' if trajectories == 1 else 'ies'}"


def _number(value: Any) -> str:
    return "–" if value is None else f"{value:.4f}"


def print_headline(title: str, values: Mapping[str, Any], console: Console | None = None) -> None:
    """Print ``values`` as a two-column table (floats to 4 significant digits); long values (paths)
    wrap rather than being cut."""
    table = Table(title=title, show_header=False)
    table.add_column(no_wrap=True)
    table.add_column(overflow="fold")
    for key, value in values.items():
        if isinstance(value, float):
            value = f"{value:.4g}"
        table.add_row(str(key), escape(str(value)))
    (console or Console()).print(table)

