"""Train and evaluate from a composed Hydra config (what ``train.py`` and ``eval.py`` run)."""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Optional

import hydra
import lightning as L
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import WandbLogger
from omegaconf import DictConfig, OmegaConf

from idol_lightning.config_schema import validate_config
from idol_lightning.evaluation.report import evaluate_predictions
from idol_lightning.utils.instantiate import instantiate_collection
from idol_lightning.utils.run_metadata import write_run_metadata

log = logging.getLogger(__name__)


def resolve_ckpt_path(ckpt_path: Optional[str], output_dir: Path, log_dir: Path, task_name: str) -> Optional[str]:
    """Resolve ``ckpt_path``; ``"last"`` means this run folder's ``last.ckpt``, else the newest one
    of any earlier run of the same task under ``log_dir``."""
    if ckpt_path in (None, ""):
        return None
    if ckpt_path != "last":
        if not Path(ckpt_path).is_file():
            raise FileNotFoundError(f"checkpoint {ckpt_path} does not exist")
        return str(ckpt_path)
    own = output_dir / "checkpoints" / "last.ckpt"
    if own.is_file():
        return str(own)
    earlier = sorted((log_dir / task_name).glob("*/*/checkpoints/last.ckpt"), key=lambda p: p.stat().st_mtime)
    if not earlier:
        raise FileNotFoundError(f"ckpt_path=last: no last.ckpt in {own.parent} nor under {log_dir / task_name}")
    log.info("resuming from the newest earlier run: %s", earlier[-1])
    return str(earlier[-1])


def _build(cfg: DictConfig):
    datamodule: L.LightningDataModule = hydra.utils.instantiate(cfg.data)
    module: L.LightningModule = hydra.utils.instantiate(cfg.task)
    callbacks = instantiate_collection(cfg.get("callbacks"))
    loggers = instantiate_collection(cfg.get("logger"))
    trainer: L.Trainer = hydra.utils.instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False)
    return datamodule, module, trainer


def _log_config(trainer: L.Trainer, cfg: DictConfig, meta: dict) -> None:
    params = OmegaConf.to_container(cfg, resolve=True)
    params["run_metadata"] = meta
    for logger in trainer.loggers:
        logger.log_hyperparams(params)


def _evaluate(cfg: DictConfig, trainer: L.Trainer, module, datamodule, ckpt_path: Optional[str]) -> dict[str, Any]:
    """Test (writes prediction files), then score them and write tables and figures."""
    output_dir = Path(cfg.paths.output_dir)
    trainer.test(module, datamodule=datamodule, ckpt_path=ckpt_path)
    trainer.strategy.barrier("predictions written")  # every rank wrote its trajectories' files
    if not trainer.is_global_zero:
        return {"summary": {}, "table": [], "figures": {}}
    partial = bool(trainer.fast_dev_run) or trainer.limit_test_batches not in (1, 1.0)
    result = evaluate_predictions(datamodule.test_trajectories, output_dir / "predictions", output_dir,
                                  title=cfg.task_name, allow_missing=partial)
    for logger in trainer.loggers:
        if isinstance(logger, WandbLogger):
            logger.log_table("test/metrics", columns=list(result["table"][0].keys()) if result["table"] else [],
                             data=[list(r.values()) for r in result["table"]])
            for name, path in result["figures"].items():
                logger.log_image(f"test/{name}", images=[str(path)])
    return result


def train(cfg: DictConfig) -> dict[str, Any]:
    """Fit the configured task; test the best checkpoint; return the headline metrics.

    The config is checked first (:func:`validate_config`): unknown keys and wrong types fail here.
    """
    validate_config(cfg)
    L.seed_everything(cfg.seed, workers=True)
    output_dir = Path(cfg.paths.output_dir)
    datamodule, module, trainer = _build(cfg)
    if trainer.is_global_zero:  # DDP workers re-run this script: one process simulates and writes metadata
        datamodule.prepare_data()
        meta = write_run_metadata(cfg, output_dir, Path(cfg.data.root))
        _log_config(trainer, cfg, meta)
    ckpt_path = resolve_ckpt_path(cfg.get("ckpt_path"), output_dir, Path(cfg.paths.log_dir), cfg.task_name)
    metrics: dict[str, Any] = {}
    if cfg.get("train", True):
        trainer.fit(module, datamodule=datamodule, ckpt_path=ckpt_path)
        metrics.update({k: float(v) for k, v in trainer.callback_metrics.items()})
    if cfg.get("test", True):
        best = next((c.best_model_path for c in trainer.checkpoint_callbacks
                     if isinstance(c, ModelCheckpoint) and c.best_model_path), None)
        if not best:
            log.warning("no best checkpoint (fast_dev_run or no checkpoint callback): testing current weights")
        result = _evaluate(cfg, trainer, module, datamodule, best)
        metrics.update(result["summary"])
        metrics["best_checkpoint"] = best
    metrics["output_dir"] = str(output_dir)
    return metrics


def evaluate(cfg: DictConfig) -> dict[str, Any]:
    """Evaluate ``cfg.ckpt_path`` on the configured test trajectories."""
    validate_config(cfg)
    L.seed_everything(cfg.seed, workers=True)
    output_dir = Path(cfg.paths.output_dir)
    ckpt_path = resolve_ckpt_path(cfg.ckpt_path, output_dir, Path(cfg.paths.log_dir), "train")
    datamodule, module, trainer = _build(cfg)
    if trainer.is_global_zero:
        meta = write_run_metadata(cfg, output_dir, Path(cfg.data.root))
        meta["checkpoint"] = ckpt_path
        _log_config(trainer, cfg, meta)
    result = _evaluate(cfg, trainer, module, datamodule, ckpt_path)
    return {**result["summary"], "output_dir": str(output_dir), "checkpoint": ckpt_path}
