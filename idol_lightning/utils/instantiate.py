"""Build callbacks and loggers from their config groups (a mapping of name → ``_target_`` node)."""
from __future__ import annotations

import logging
from typing import Any

import hydra
from lightning.pytorch.callbacks import DeviceStatsMonitor, LearningRateMonitor
from omegaconf import DictConfig

log = logging.getLogger(__name__)

#: Lightning callbacks that raise ``MisconfigurationException`` on a trainer without a logger.
LOGGER_CALLBACKS = (LearningRateMonitor, DeviceStatsMonitor)


def instantiate_collection(cfg: DictConfig | None) -> list[Any]:
    """Instantiate every entry of a group such as ``callbacks`` or ``logger`` (empty → ``[]``)."""
    if not cfg:
        return []
    out = []
    for name, node in cfg.items():
        if isinstance(node, DictConfig) and "_target_" in node:
            out.append(hydra.utils.instantiate(node))
        elif node is not None:
            raise ValueError(f"config entry '{name}' has no _target_: {node}")
    return out


def without_logger_callbacks(callbacks: list[Any], loggers: list[Any]) -> list[Any]:
    """``callbacks`` as given when there is a logger; without those that need one (``LOGGER_CALLBACKS``)
    when there is none (``logger=none``), saying which were left out."""
    if loggers:
        return callbacks
    dropped = [c for c in callbacks if isinstance(c, LOGGER_CALLBACKS)]
    if dropped:
        log.info("no logger: running without %s (it logs to a logger)", ", ".join(type(c).__name__ for c in dropped))
    return [c for c in callbacks if not isinstance(c, LOGGER_CALLBACKS)]
