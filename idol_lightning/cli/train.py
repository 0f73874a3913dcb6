"""``idol-train`` / ``python train.py``: compose the config, train, test, print the headline numbers.

Single runs: a config or data error ends the run with its message and exit status 2; SIGTERM
(Lightning finishes the batch, ``last.ckpt`` is written) ends it with status 143, resumable with
``ckpt_path=last``.

Multiruns (``-m``, sweeps): a trial that raises is recorded as failed in its job folder
(``FAILED`` with the traceback, ``status.json``) and returns the worst objective (+inf when
minimising, -inf when maximising) so that the sweep goes on.

Every run writes ``status.json`` in its folder (:func:`idol_lightning.runs.write_status`):
``"running"`` while it fits (so that no table evaluates its checkpoints meanwhile; the epochs done and
the training time so far, :class:`~idol_lightning.callbacks.run_status.RunStatus`), then
``"completed"`` with its overrides, objective, best checkpoint (``checkpoint``), wall time of this
process ``wall_s`` (s) and ``training_s`` (s, the fit's time summed over every segment of a run that
was stopped and resumed), or ``"failed"`` (a single run that stopped on an error or SIGTERM after fitting
began, a trial that raised); ``make reproduce`` skips the runs that say completed.
With ``resume=true`` the run itself does so (a launcher's job per cell, docs/experiments.md) and
otherwise resumes its folder's ``last.ckpt`` when there is one.
"""
from __future__ import annotations

import logging
import math
import signal
import sys
import time
import traceback
from pathlib import Path
from typing import TYPE_CHECKING, Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, ListConfig, OmegaConf

from idol_lightning.cli import CONFIG_DIR
from idol_lightning.cli.console import find_user_error, print_run_summary, report_error
from idol_lightning.runs import COMPLETED, FAILED, RUNNING, read_status, register_resolvers, write_status

if TYPE_CHECKING:
    from idol_lightning.callbacks.run_status import RunStatus

log = logging.getLogger(__name__)
register_resolvers()  # ${idol.best_checkpoint:FOLDER} (runs.register_resolvers)


def _objective(cfg: DictConfig, metrics: dict[str, Any]) -> float | None:
    """The value a sweeper optimises: ``metrics[cfg.optimized_metric]`` (default ``val/orient_rmse``)."""
    value = metrics.get(cfg.get("optimized_metric") or "val/orient_rmse")
    return float(value) if value is not None else None


def _worst_objective() -> float:
    """+inf, or -inf when the sweeper maximises (Optuna's ``direction``; the first one of several)."""
    direction = HydraConfig.get().sweeper.get("direction", "minimize")
    if isinstance(direction, ListConfig):
        direction = direction[0] if len(direction) else "minimize"
    return -math.inf if str(direction).lower().startswith("max") else math.inf


def completed_status(job_dir: Path) -> dict[str, Any] | None:
    """``<job_dir>/status.json`` when it says completed, else None (absent, failed, running or unreadable)."""
    status = read_status(job_dir)
    return status if status is not None and status.get("status") == COMPLETED else None


def _mark_failed(job_dir: Path, error: str, overrides: list[str], started: float, status: RunStatus) -> None:
    """``status.json`` from ``running`` to ``failed`` (a single run stopped after fitting began), keeping
    its training time for a resumed segment to add to; a run stopped before it (a config error) leaves none."""
    if (read_status(job_dir) or {}).get("status") == RUNNING:
        write_status(job_dir, FAILED, error=error, overrides=overrides, wall_s=round(time.monotonic() - started, 1),
                     training_s=status.training_s)


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="train")
def main(cfg: DictConfig) -> float | None:
    from lightning.pytorch.utilities.exceptions import SIGTERMException

    from idol_lightning.callbacks.run_status import RunStatus
    from idol_lightning.pipeline import train
    from idol_lightning.utils.quiet import quiet_libraries
    from idol_lightning.utils.threads import set_torch_threads

    started = time.monotonic()
    set_torch_threads()
    quiet_libraries()
    hydra_cfg = HydraConfig.get()
    job_dir = Path(hydra_cfg.runtime.output_dir)
    overrides = OmegaConf.to_container(hydra_cfg.overrides.task, resolve=False)  # as typed, ${...} unresolved
    done = completed_status(job_dir) if cfg.get("resume", False) else None
    if done is not None:
        log.info("%s: completed already (status.json); resume=true skips it", job_dir)
        return done.get("objective")
    status = RunStatus(job_dir, overrides)
    try:
        metrics = train(cfg, callbacks=[status])
    except SIGTERMException:
        _mark_failed(job_dir, "stopped by SIGTERM", overrides, started, status)
        kept = [o for o in overrides if not o.startswith("ckpt_path=")]  # hydra.* are not task overrides
        log.warning("stopped by SIGTERM; continue with: python train.py %s ckpt_path=last hydra.run.dir=%s",
                    " ".join(kept), job_dir)
        sys.exit(128 + signal.SIGTERM)
    except Exception as err:
        if hydra_cfg.mode != RunMode.MULTIRUN:
            _mark_failed(job_dir, f"{type(err).__name__}: {err}", overrides, started, status)
            found = find_user_error(err)
            if found is not None:
                sys.exit(report_error(found))
            raise
        trace = traceback.format_exc()
        log.error("trial %s failed (%s: %s); the sweep goes on\n%s", hydra_cfg.job.num, type(err).__name__, err, trace)
        (job_dir / "FAILED").write_text(trace)
        write_status(job_dir, FAILED, error=f"{type(err).__name__}: {err}", overrides=overrides,
                     wall_s=round(time.monotonic() - started, 1), training_s=status.training_s)
        return _worst_objective()
    print_run_summary("training finished", metrics)
    objective = _objective(cfg, metrics)
    checkpoint = metrics.get("checkpoint")
    write_status(job_dir, COMPLETED, overrides=overrides, objective=objective,
                 checkpoint=checkpoint if isinstance(checkpoint, str) and checkpoint.endswith(".ckpt") else None,
                 wall_s=round(time.monotonic() - started, 1), training_s=status.training_s)
    return objective
