"""``idol-predict``: a trained pipeline on your own recordings (:data:`PREDICT_HELP`; logic in
:mod:`idol_lightning.deploy.predict`)."""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from rich.console import Console

from idol_lightning.cli.console import print_headline, run_command

console = Console()

PREDICT_HELP = """\
Run a trained IDOL pipeline on recordings, with or without ground truth: for every recording a
prediction file (OUT/predictions/<name>.feather: orientation, covariance, position), a figure of
the trajectory and the heading (OUT/figures/<name>.png) and a one-line summary; recordings with
ground truth are also scored as `idol-eval score` scores (OUT/metrics.json). docs/own_recordings.md.

Inputs: an IDOL root or file (ground truth optional), a Sensor Logger export (zip or folder), a
CSV/feather table (columns: docs/own_recordings.md, or --mapping FILE), or a folder of those.

examples:
  idol-predict --run outputs/train/runs/<joint run> --input walk.zip --out outputs/predict/walk
  idol-predict --ckpt orientnet.ckpt position.ckpt --input data/sim-mini-seed0 --out outputs/predict/mini
  idol-predict --exported outputs/export/idol --input walk.csv --mapping mapping.json --out outputs/predict/walk
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="idol-predict", description=PREDICT_HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    model = parser.add_mutually_exclusive_group(required=True)
    model.add_argument("--run", type=Path, metavar="RUN", help="a training run folder: an OrientNet run "
                       "(orientation only), a joint run, or a position run with a learned orientation")
    model.add_argument("--ckpt", type=Path, nargs="+", metavar="CKPT",
                       help="an OrientNet checkpoint [and a position checkpoint], or one joint checkpoint")
    model.add_argument("--exported", type=Path, metavar="DIR", help="a folder written by idol-export")
    parser.add_argument("--input", type=Path, nargs="+", required=True, metavar="PATH", help="recordings")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="where the outputs go (created)")
    parser.add_argument("--format", choices=["auto", "sensor_logger", "table"], default="auto",
                        help="the recordings' format (default: told from the files)")
    parser.add_argument("--mapping", type=Path, metavar="FILE", help="a table's column mapping (JSON or YAML)")
    parser.add_argument("--platform", choices=["ios", "android"], help="Sensor Logger: the phone's platform "
                        "(default: from Metadata.csv)")
    parser.add_argument("--standardised", choices=["true", "false"],
                        help="Sensor Logger: whether 'Standardise Units & Frames' was on (default: Metadata.csv)")
    parser.add_argument("--calibration", default="checkpoint", metavar="HOW",
                        help="magnetometer calibration: checkpoint (as the checkpoint records it; default), "
                             "recording (fitted on each recording's own readings), or a key such as idol/building1")
    parser.add_argument("--window", type=int, metavar="N", help="position net window in samples (default: the "
                        "model's)")
    parser.add_argument("--q-scale", type=float, default=0.005, help="EKF process noise, rad² per step, for "
                        "pipelines built from separate checkpoints (default 0.005, the paper's)")
    parser.add_argument("--long-gap", choices=["error", "split"], help="gaps too long to repair: fail, or cut the "
                        "recording there (default: the run's reader setting; split for data=idol runs)")
    parser.add_argument("--align", choices=["none", "start", "start_yaw", "heading"], default="none",
                        help="alignment when scoring recordings with ground truth (as idol-eval score)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    return parser


def _main(argv: list[str] | None) -> int:
    from idol_lightning.data import importers
    from idol_lightning.deploy import predict as P

    args = build_parser().parse_args(argv)
    model = P.load_model(run=args.run, checkpoints=args.ckpt or (), exported=args.exported, window=args.window,
                         ekf={"q_scale": args.q_scale})
    mapping = importers.ColumnMapping.from_file(args.mapping) if args.mapping else None
    options = importers.SensorLoggerOptions(args.platform, None if args.standardised is None
                                            else args.standardised == "true")
    trajectories = P.read_inputs(args.input, P.validation_config(model.reader, args.long_gap), args.format,
                                 mapping, options)
    result = P.predict(model, trajectories, args.out, calibration=args.calibration, align=args.align,
                       figures=not args.no_figures)
    for row in result["recordings"]:
        console.print(P.summary_line(row), highlight=False, soft_wrap=True)
    if result["metrics"] is not None:
        print_headline(f"scored {result['metrics']['summary']['trajectories']} recordings with ground truth "
                       f"({args.out / 'metrics.json'})", result["metrics"]["summary"], console)
    console.print(f"predictions, figures and summary.json in {args.out}", highlight=False, soft_wrap=True)
    return 0


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(format="warning: %(message)s", level=logging.WARNING)
    sys.exit(run_command(_main, argv))


if __name__ == "__main__":
    main()
