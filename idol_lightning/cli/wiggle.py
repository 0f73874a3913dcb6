"""The sideways oscillation of predicted paths at the stride frequency against the ground truth's.

    python -m idol_lightning.cli.wiggle --data data/sim-mini-seed0 --building 1 --splits known unknown \\
        --pred idol=outputs/position/mini/idol/b1/predictions [--pred NAME=DIR ...] [--names building1/train/4]
    python -m idol_lightning.cli.wiggle --data data/sim-mini-seed0 --building 1 --splits train \
        --names building1/train/4 --ckpt idol=outputs/position/mini/idol/b1/checkpoints/last.ckpt \
        [--orientation api] [--test-window 2000] --out outputs/wiggle/val

``--ckpt NAME=CKPT`` runs a position checkpoint on the trajectories first (the IMU rotated by the
``--orientation`` source), writes its predictions to ``OUT/NAME/`` and prints their ATE / T-RTE /
D-RTE per group (m). Then it prints a markdown table (cm): per trajectory and method, the band amplitude of the path's lateral
offset from its own smoothed course in the stride band and in the step band, and of the lateral and
forward position error (:mod:`idol_lightning.evaluation.wiggle`), then the pooled rows. Exit status
2 for bad arguments or files.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m idol_lightning.cli.wiggle", description=(
        "Band amplitudes (cm) of the sideways oscillation of ground-truth and predicted paths at the "
        "stride and step frequencies."))
    parser.add_argument("--data", type=Path, required=True, help="dataset root (IDOL layout)")
    parser.add_argument("--building", type=int, action="append", required=True, help="building number (repeatable)")
    parser.add_argument("--splits", nargs="+", default=["known", "unknown"], help="folders (default known unknown)")
    parser.add_argument("--pred", action="append", default=[], metavar="NAME=DIR",
                        help="a method's prediction folder (repeatable)")
    parser.add_argument("--names", nargs="+", default=None, help="only these trajectories (e.g. building1/train/4)")
    parser.add_argument("--ckpt", action="append", default=[], metavar="NAME=CKPT",
                        help="a position checkpoint to run first (repeatable; needs --out)")
    parser.add_argument("--orientation", choices=["ground_truth", "api"], default="ground_truth",
                        help="the orientation source for --ckpt (default ground_truth)")
    parser.add_argument("--test-window", type=int, default=None, help="chained window for --ckpt (default the checkpoint's)")
    parser.add_argument("--out", type=Path, default=None, help="where --ckpt predictions go (OUT/NAME/)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from idol_lightning.data.idol_reader import read_idol_root
    from idol_lightning.data.validation import DataError
    from idol_lightning.evaluation.wiggle import predict_folder, wiggle_markdown, wiggle_table

    args = build_parser().parse_args(argv)
    try:
        pred_dirs, checkpoints = {}, {}
        for option, item in [("--pred", i) for i in args.pred] + [("--ckpt", i) for i in args.ckpt]:
            name, sep, path = item.partition("=")
            if not sep or not name or not path:
                raise ValueError(f"{option} {item!r}: expected NAME=PATH")
            if option == "--pred" and not Path(path).is_dir():
                raise FileNotFoundError(f"{path}: prediction folder not found")
            if option == "--ckpt" and not Path(path).is_file():
                raise FileNotFoundError(f"{path}: checkpoint not found")
            (pred_dirs if option == "--pred" else checkpoints)[name] = Path(path)
        if checkpoints and args.out is None:
            raise ValueError("--ckpt needs --out (where its predictions go)")
        trajectories = read_idol_root(args.data, buildings=args.building, splits=args.splits)
        if args.names:
            unknown = sorted(set(args.names) - {t.meta.name for t in trajectories})
            if unknown:
                raise ValueError(f"{args.data}: no trajectory named {', '.join(unknown)}")
            trajectories = [t for t in trajectories if t.meta.name in set(args.names)]
        if not trajectories:
            raise ValueError(f"{args.data}: no trajectory in buildings {args.building}, splits {args.splits}")
        for name, checkpoint in checkpoints.items():
            result = predict_folder(checkpoint, trajectories, args.out / name, args.orientation, args.test_window)
            for group, v in result["groups"].items():
                print(f"{name} {group}: ATE {v['ate']:.2f} m, T-RTE {v['t_rte']:.2f} m, D-RTE {v['d_rte']:.3f} m")
            pred_dirs[name] = args.out / name
        table = wiggle_table(trajectories, pred_dirs)
    except (FileNotFoundError, ValueError, DataError) as err:
        print(f"wiggle: {err}", file=sys.stderr)
        return 2
    print(wiggle_markdown(table), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
