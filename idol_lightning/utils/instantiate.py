"""Build callbacks and loggers from their config groups (a mapping of name → ``_target_`` node)."""
from __future__ import annotations

from typing import Any

import hydra
from omegaconf import DictConfig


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
