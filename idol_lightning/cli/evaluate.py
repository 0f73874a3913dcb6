"""``idol-eval``: evaluate a checkpoint (Hydra config), or ``idol-eval score`` any method's predictions.

    idol-eval ckpt_path=outputs/train/runs/<run>/checkpoints/last.ckpt [data=... building=...]
    idol-eval score --data DIR --pred DIR [--out DIR] [--dataset idol|broad] [--align start] [--allow-missing]
    idol-eval table1 --orientnet-runs DIR [--brossard-runs DIR] --out DIR [--cross-building]
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

from idol_lightning.cli import CONFIG_DIR
from idol_lightning.cli.console import print_headline

log = logging.getLogger(__name__)


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="eval")
def _evaluate_checkpoint(cfg: DictConfig) -> None:
    from idol_lightning.config_schema import ConfigError
    from idol_lightning.data.validation import DataError
    from idol_lightning.pipeline import evaluate

    try:
        metrics = evaluate(cfg)
    except (ConfigError, DataError, FileNotFoundError) as err:  # a message, not a traceback
        log.error("%s", err)
        sys.exit(2)
    print_headline("evaluation finished", metrics)


def score_main(argv: list[str]) -> int:
    """Score prediction files of any method against a dataset root."""
    parser = argparse.ArgumentParser(prog="idol-eval score", description=__doc__)
    parser.add_argument("--data", required=True, type=Path, help="dataset root (IDOL layout or BROAD folder)")
    parser.add_argument("--pred", required=True, type=Path, help="folder of <trajectory name>.feather predictions")
    parser.add_argument("--out", type=Path, default=None, help="where metrics.json / metrics.md go (default: --pred)")
    parser.add_argument("--dataset", choices=["idol", "broad"], default="idol")
    parser.add_argument("--align", choices=["none", "start", "start_yaw", "heading"], default="none",
                        help="align estimates in another frame: once at the first scored step (start, start_yaw) or by "
                             "one heading offset per trajectory (heading)")
    parser.add_argument("--allow-missing", action="store_true",
                        help="score only the trajectories that have a prediction file")
    args = parser.parse_args(argv)
    from idol_lightning.evaluation.scorer import score_command

    result = score_command(args.data, args.pred, args.out or args.pred, dataset=args.dataset,
                           align=args.align, allow_missing=args.allow_missing)
    print_headline("scored", result.get("summary", result))
    return 0


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "score":
        sys.exit(score_main(sys.argv[2:]))
    if len(sys.argv) > 1 and sys.argv[1] == "table1":
        from idol_lightning.cli.table1 import table1_main

        sys.exit(table1_main(sys.argv[2:]))
    _evaluate_checkpoint()
