"""``idol-train`` / ``python train.py``: compose the config, train, test, print the headline numbers."""
from __future__ import annotations

import hydra
from omegaconf import DictConfig

from idol_lightning.cli import CONFIG_DIR
from idol_lightning.cli.console import print_headline


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="train")
def main(cfg: DictConfig) -> float | None:
    from idol_lightning.pipeline import train

    metrics = train(cfg)
    print_headline("training finished", metrics)
    # Returned for Hydra sweepers (Optuna minimises it).
    value = metrics.get(cfg.get("optimized_metric", "val/orient_rmse"))
    return float(value) if value is not None else None
