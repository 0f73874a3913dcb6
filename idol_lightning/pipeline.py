"""Train and evaluate from a composed Hydra config (what ``train.py`` and ``eval.py`` run)."""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Optional, Sequence

import hydra
import lightning as L
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import WandbLogger
from omegaconf import DictConfig, OmegaConf, open_dict

from idol_lightning.callbacks.prediction_writer import PredictionWriter
from idol_lightning.callbacks.run_config import CHECKPOINT_KEY, RunConfigInCheckpoint, restorable_groups
from idol_lightning.config_schema import RUN_KEYS, ConfigError, validate_config
from idol_lightning.evaluation.report import evaluate_predictions, reference_summary, run_references
from idol_lightning.runs import ORIENTNET, upgrade_targets
from idol_lightning.utils.instantiate import instantiate_collection, without_logger_callbacks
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


def resumed_ckpt_path(cfg: DictConfig, output_dir: Path) -> Optional[str]:
    """The checkpoint ``train`` starts from: ``ckpt_path`` when set (:func:`resolve_ckpt_path`), else
    with ``resume=true`` this run folder's ``checkpoints/last.ckpt`` when there is one (an interrupted
    cell goes on), else None (from scratch)."""
    if cfg.get("ckpt_path") not in (None, "") or not cfg.get("resume", False):
        return resolve_ckpt_path(cfg.get("ckpt_path"), output_dir, Path(cfg.paths.log_dir), cfg.task_name)
    own = output_dir / "checkpoints" / "last.ckpt"
    if own.is_file():
        log.info("resume=true: continuing from %s", own)
        return str(own)
    return None


def _with_prediction_writer(callbacks: list[L.Callback], output_dir: Path) -> list[L.Callback]:
    """``callbacks`` with a :class:`PredictionWriter` to ``<output_dir>/predictions`` when they have none
    (``callbacks=none``): the test stage scores the files it writes (:func:`_evaluate`)."""
    if any(isinstance(c, PredictionWriter) for c in callbacks):
        return callbacks
    log.info("no prediction writer among the callbacks: adding one (the test stage scores its files)")
    return [*callbacks, PredictionWriter(str(output_dir / "predictions"))]


def _build(cfg: DictConfig, extra_callbacks: Sequence[L.Callback] = ()):
    datamodule: L.LightningDataModule = hydra.utils.instantiate(cfg.data)
    module: L.LightningModule = hydra.utils.instantiate(cfg.task)
    loggers = instantiate_collection(cfg.get("logger"))
    callbacks = without_logger_callbacks(instantiate_collection(cfg.get("callbacks")) + list(extra_callbacks), loggers)
    callbacks = _with_prediction_writer(callbacks, Path(cfg.paths.output_dir))
    trainer: L.Trainer = hydra.utils.instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False)
    return datamodule, module, trainer


def _log_config(trainer: L.Trainer, cfg: DictConfig, meta: dict) -> None:
    params = OmegaConf.to_container(cfg, resolve=True)
    params["run_metadata"] = meta
    for logger in trainer.loggers:
        logger.log_hyperparams(params)


def _evaluate(cfg: DictConfig, trainer: L.Trainer, module, datamodule, ckpt_path: Optional[str]) -> dict[str, Any]:
    """Test (writes prediction files), then score them and write tables and figures.

    An orientation model (OrientNet, Brossard's gyro denoiser) tested on every test file is put
    beside the API and the classical filters on the same files, an OrientNet also beside itself with
    the EKF chosen on the run's validation trajectories (``report.run_references``;
    ``reference/*`` keys of the summary, their curves in the CDF); a partial test (``fast_dev_run``,
    ``limit_test_batches``) is not.
    """
    from idol_lightning.modules.gyro_denoising_module import GyroDenoisingModule
    from idol_lightning.modules.orientation_module import OrientationModule

    output_dir = Path(cfg.paths.output_dir)
    trainer.test(module, datamodule=datamodule, ckpt_path=ckpt_path)
    trainer.strategy.barrier("predictions written")  # every rank wrote its trajectories' files
    if not trainer.is_global_zero:
        return {"summary": {}, "table": [], "figures": {}}
    partial = bool(trainer.fast_dev_run) or trainer.limit_test_batches not in (1, 1.0)
    references: dict[str, dict] = {}
    if isinstance(module, (OrientationModule, GyroDenoisingModule)) and not partial:
        # the model's magnetometer calibration for the filters, as in Table 1 (none without one)
        orientnet = ckpt_path if isinstance(module, OrientationModule) and ckpt_path else None
        checkpoints = {ORIENTNET: orientnet} if orientnet and cfg.data.get("calibration") != "none" else None
        references, _ = run_references(datamodule.test_trajectories, output_dir, checkpoints, orientnet=orientnet,
                                       validation=datamodule.val_trajectories or ())
    label = str(cfg.model.get("_target_", cfg.task_name)).rsplit(".", 1)[-1]
    result = evaluate_predictions(datamodule.test_trajectories, output_dir / "predictions", output_dir,
                                  label=label, allow_missing=partial, references=references)
    result["summary"].update(reference_summary(references), model=label)
    for logger in trainer.loggers:
        if isinstance(logger, WandbLogger):
            logger.log_table("test/metrics", columns=list(result["table"][0].keys()) if result["table"] else [],
                             data=[list(r.values()) for r in result["table"]])
            for name, path in result["figures"].items():
                logger.log_image(f"test/{name}", images=[str(path)])
    return result


def _finish_wandb(trainer: L.Trainer) -> None:
    """End this run's W&B run, so that the next job of a multirun starts its own (in its own folder)."""
    if any(isinstance(logger, WandbLogger) for logger in trainer.loggers):
        import wandb

        wandb.finish()


def checkpoint_info(path: str) -> dict[str, Any]:
    """``{"epoch", "global_step", "run_config"}`` of a checkpoint (``run_config`` None when it has none)."""
    from idol_lightning.utils.atomic_checkpoint import AtomicCheckpointIO

    ckpt = AtomicCheckpointIO().load_checkpoint(path)
    return {"epoch": ckpt.get("epoch"), "global_step": ckpt.get("global_step"),
            "run_config": ckpt.get(CHECKPOINT_KEY)}


def _run_config_callback(cfg: DictConfig) -> RunConfigInCheckpoint:
    return RunConfigInCheckpoint(restorable_groups(OmegaConf.to_container(cfg, resolve=True)))


def train(cfg: DictConfig, callbacks: Sequence[L.Callback] = ()) -> dict[str, Any]:
    """Fit the configured task; test the best checkpoint; return the headline metrics.

    The config is checked first (:func:`validate_config`): unknown keys and wrong types fail here;
    then the data are read and split, so an empty split stops the run before any training.
    ``callbacks`` join the configured ones (train.py's :class:`~idol_lightning.callbacks.run_status.RunStatus`
    marks its run folder running from the start of fitting: :mod:`idol_lightning.cli.train`).
    """
    validate_config(cfg)
    L.seed_everything(cfg.seed, workers=True)
    output_dir = Path(cfg.paths.output_dir)
    datamodule, module, trainer = _build(cfg, [_run_config_callback(cfg), *callbacks])
    try:
        if trainer.is_global_zero:  # DDP workers re-run this script: one process simulates and writes metadata
            datamodule.prepare_data()
            meta = write_run_metadata(cfg, output_dir, Path(cfg.data.root))
            _log_config(trainer, cfg, meta)
        datamodule.setup("fit")  # reads and splits the data: a bad or empty split fails here
        ckpt_path = resumed_ckpt_path(cfg, output_dir)
        metrics: dict[str, Any] = {}
        if cfg.get("train", True):
            trainer.fit(module, datamodule=datamodule, ckpt_path=ckpt_path)
            metrics.update({k: float(v) for k, v in trainer.callback_metrics.items()})
        if cfg.get("test", True):
            best = next((c.best_model_path for c in trainer.checkpoint_callbacks
                         if isinstance(c, ModelCheckpoint) and c.best_model_path), None)
            if best:
                metrics["checkpoint"] = best
                metrics["checkpoint_epoch"] = checkpoint_info(best)["epoch"]
            else:
                log.info("no best checkpoint kept (save_top_k: 0, as position runs, fast_dev_run, or no checkpoint "
                         "callback): testing the final weights")
                metrics["checkpoint"] = "final weights"
            result = _evaluate(cfg, trainer, module, datamodule, best)
            metrics.update(result["summary"])
        metrics["output_dir"] = str(output_dir)
        return metrics
    finally:
        _finish_wandb(trainer)


def _changed_leaves(value: Any, default: Any, key: str = "") -> dict[str, Any]:
    """``{dotted key: value}`` of the leaves of ``value`` that differ from ``default`` (lists are leaves)."""
    if isinstance(value, dict) and isinstance(default, dict):
        out: dict[str, Any] = {}
        for name, child in value.items():
            out.update(_changed_leaves(child, default.get(name, _MISSING), f"{key}.{name}" if key else name))
        return out
    return {} if value == default else {key: value}


_MISSING = object()


def restore_run_config(cfg: DictConfig, saved: dict[str, Any], defaults: DictConfig) -> DictConfig:
    """``cfg`` with its groups (``data``, ``model``, ``task``, ...) taken from the evaluated run's
    ``saved`` config, except the keys the user changed on the command line (where ``cfg`` differs
    from the command's own ``defaults``), which win."""
    restored = cfg.copy()
    for group, saved_node in restorable_groups(saved).items():
        node = OmegaConf.create(saved_node)
        ours = OmegaConf.to_container(cfg[group], resolve=True) if group in cfg else {}
        theirs = OmegaConf.to_container(defaults[group], resolve=True) if group in defaults else {}
        changes = _changed_leaves(ours, theirs)
        for key, value in changes.items():
            OmegaConf.update(node, key, value, force_add=True)
        with open_dict(restored):
            restored[group] = node
        if changes:
            log.info("%s: the run's config with %s from the command line", group, ", ".join(sorted(changes)))
    return restored


def saved_run_config(ckpt_path: str, info: dict[str, Any]) -> Optional[dict[str, Any]]:
    """The evaluated run's config groups: from the checkpoint, else from the ``config.yaml`` of its
    run folder (``<run>/checkpoints/<file>.ckpt``, written resolved); None when neither has them."""
    if info["run_config"]:
        return upgrade_targets(info["run_config"])
    run_yaml = Path(ckpt_path).resolve().parent.parent / "config.yaml"
    if run_yaml.is_file():
        return upgrade_targets(restorable_groups(OmegaConf.to_container(OmegaConf.load(run_yaml), resolve=False)))
    return None


def evaluate(cfg: DictConfig, defaults: DictConfig) -> dict[str, Any]:
    """Evaluate ``cfg.ckpt_path`` on the evaluated run's test trajectories.

    ``defaults`` is ``eval.yaml`` composed without the user's overrides (with its ``hydra`` node):
    a top-level key that is neither in it nor one of its config groups is an option this command
    does not use (an error); a key of a restored group where ``cfg`` differs from it is the user's
    change to the run's saved config.
    """
    groups = {name for name in defaults.hydra.runtime.choices if "/" not in name}
    unused = sorted(set(cfg) - set(defaults) - groups - RUN_KEYS)
    if unused:
        raise ConfigError(f"{', '.join(unused)}: not used by eval.py (it evaluates one checkpoint; "
                          f"Table 1's methods run with `idol-eval table1`)")
    output_dir = Path(cfg.paths.output_dir)
    ckpt_path = resolve_ckpt_path(cfg.ckpt_path, output_dir, Path(cfg.paths.log_dir), "train")
    info = checkpoint_info(ckpt_path)
    saved = saved_run_config(ckpt_path, info)
    if saved is None:
        log.warning("%s carries no run config and has no config.yaml beside its run folder: evaluating with "
                    "this command's data, model and task", ckpt_path)
    else:
        cfg = restore_run_config(cfg, saved, defaults)
    validate_config(cfg)
    L.seed_everything(cfg.seed, workers=True)
    log.info("scoring %s (epoch %s, step %s) on %s", ckpt_path, info["epoch"], info["global_step"], cfg.data.root)
    datamodule, module, trainer = _build(cfg)
    try:
        if trainer.is_global_zero:
            meta = write_run_metadata(cfg, output_dir, Path(cfg.data.root))
            meta["checkpoint"] = ckpt_path
            _log_config(trainer, cfg, meta)
        datamodule.setup("test")
        result = _evaluate(cfg, trainer, module, datamodule, ckpt_path)
    finally:
        _finish_wandb(trainer)
    return {**result["summary"], "checkpoint": ckpt_path, "checkpoint_epoch": info["epoch"],
            "output_dir": str(output_dir)}
