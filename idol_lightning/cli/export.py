"""``idol-export``: a trained pipeline as ONNX + JSON for a device app (:data:`EXPORT_HELP`; logic in
:mod:`idol_lightning.deploy.export`)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rich.console import Console

from idol_lightning.cli.console import run_command

console = Console()

EXPORT_HELP = """\
Write a folder a device app or another language can run: OrientNet and the position net as ONNX
(the streaming path's exporter), the EKF's settings and the magnetometer calibration as JSON, and
a README of the inputs, outputs and units. docs/own_recordings.md.

examples:
  idol-export --run outputs/train/runs/<joint run> --out outputs/export/idol
  idol-export --ckpt orientnet.ckpt position.ckpt --out outputs/export/idol
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="idol-export", description=EXPORT_HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    model = parser.add_mutually_exclusive_group(required=True)
    model.add_argument("--run", type=Path, metavar="RUN", help="a training run folder (as idol-predict --run)")
    model.add_argument("--ckpt", type=Path, nargs="+", metavar="CKPT",
                       help="an OrientNet checkpoint [and a position checkpoint], or one joint checkpoint")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="the export folder (created)")
    parser.add_argument("--window", type=int, metavar="N", help="position net window in samples (default: the "
                        "model's)")
    parser.add_argument("--q-scale", type=float, default=0.005, help="EKF process noise, rad² per step, for "
                        "pipelines built from separate checkpoints (default 0.005)")
    return parser


def _main(argv: list[str] | None) -> int:
    from idol_lightning.deploy.export import export_pipeline
    from idol_lightning.deploy.predict import load_model

    args = build_parser().parse_args(argv)
    model = load_model(run=args.run, checkpoints=args.ckpt or (), window=args.window,
                       ekf={"q_scale": args.q_scale})
    orientation = model.pipeline.orientation if model.pipeline is not None else model.orientation
    files = export_pipeline(orientation, args.out, model.pipeline, **model.ekf,
                            source={"model": model.label})
    for role, path in files.items():
        console.print(f"{role:12s} {path}", highlight=False, soft_wrap=True)
    return 0


def main(argv: list[str] | None = None) -> None:
    sys.exit(run_command(_main, argv))


if __name__ == "__main__":
    main()
