"""``idol-train`` / ``python train.py``: compose the config, train, test, print the headline numbers.

Single runs: a config or data error ends the run with its message and exit status 2; SIGTERM
(Lightning finishes the batch, ``last.ckpt`` is written) ends it with status 143, resumable with
``ckpt_path=last``.

Multiruns (``-m``, sweeps): a trial that raises is recorded as failed in its job folder
(``FAILED`` with the traceback, ``status.json``) and returns the worst objective (+inf when
minimising, -inf when maximising) so that the sweep goes on.

Every finished run (single or trial) writes ``status.json`` in its folder: ``"completed"``, its
overrides, objective and wall time ``wall_s`` (s); ``make reproduce`` skips the runs that have one.
With ``resume=true`` the run itself does so (a launcher's job per cell, docs/experiments.md) and
otherwise resumes its folder's ``last.ckpt`` when there is one.
"""
from __future__ import annotations

import json
import logging
import math
import signal
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, ListConfig

from idol_lightning.cli import CONFIG_DIR
from idol_lightning.cli.console import find_user_error, print_run_summary, report_error

log = logging.getLogger(__name__)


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
    """``<job_dir>/status.json`` when it says completed, else None (absent, failed or unreadable)."""
    try:
        status = json.loads((job_dir / "status.json").read_text())
    except (OSError, ValueError):
        return None
    return status if isinstance(status, dict) and status.get("status") == "completed" else None


def write_status(job_dir: Path, status: str, **fields: Any) -> None:
    """Write ``<job_dir>/status.json`` (``{"status": ..., **fields}``; non-finite numbers as null)."""
    clean = {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in fields.items()}
    job_dir.mkdir(parents=True, exist_ok=True)
    (job_dir / "status.json").write_text(json.dumps({"status": status, **clean}, indent=2, default=str))


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="train")
def main(cfg: DictConfig) -> float | None:
    from lightning.pytorch.utilities.exceptions import SIGTERMException

    from idol_lightning.pipeline import train
    from idol_lightning.utils.quiet import quiet_libraries
    from idol_lightning.utils.threads import set_torch_threads

    started = time.monotonic()
    set_torch_threads()
    quiet_libraries()
    hydra_cfg = HydraConfig.get()
    job_dir = Path(hydra_cfg.runtime.output_dir)
    overrides = list(hydra_cfg.overrides.task)
    done = completed_status(job_dir) if cfg.get("resume", False) else None
    if done is not None:
        log.info("%s: completed already (status.json); resume=true skips it", job_dir)
        return done.get("objective")
    try:
        metrics = train(cfg)
    except SIGTERMException:
        kept = [o for o in overrides if not o.startswith("ckpt_path=")]  # hydra.* are not task overrides
        log.warning("stopped by SIGTERM; continue with: python train.py %s ckpt_path=last hydra.run.dir=%s",
                    " ".join(kept), job_dir)
        sys.exit(128 + signal.SIGTERM)
    except Exception as err:
        if hydra_cfg.mode != RunMode.MULTIRUN:
            found = find_user_error(err)
            if found is not None:
                sys.exit(report_error(found))
            raise
        trace = traceback.format_exc()
        log.error("trial %s failed (%s: %s); the sweep goes on\n%s", hydra_cfg.job.num, type(err).__name__, err, trace)
        (job_dir / "FAILED").write_text(trace)
        write_status(job_dir, "failed", error=f"{type(err).__name__}: {err}", overrides=overrides,
                     wall_s=round(time.monotonic() - started, 1))
        return _worst_objective()
    print_run_summary("training finished", metrics)
    objective = _objective(cfg, metrics)
    write_status(job_dir, "completed", overrides=overrides, objective=objective, wall_s=round(time.monotonic() - started, 1))
    return objective
