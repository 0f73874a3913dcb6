"""``idol-data``: simulate an IDOL-layout dataset, validate a root, or draw the simulator's realism figures.

    idol-data simulate --preset tiny|mini|paper --out DIR [--seed N]
    idol-data validate DIR [--dataset idol|broad]
    idol-data realism --root DIR --out DIR
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rich.console import Console

console = Console()


def _simulate(args: argparse.Namespace) -> int:
    from idol_lightning.data.simulator import simulate_dataset

    summary = simulate_dataset(args.out, preset=args.preset, seed=args.seed)
    console.print(summary)
    return 0


def _validate(args: argparse.Namespace) -> int:
    from idol_lightning.data.dataset_summary import print_summary, summarize_root

    summary = summarize_root(args.root, dataset=args.dataset)
    print_summary(summary, console=console)
    return 1 if summary.errors else 0


def _realism(args: argparse.Namespace) -> int:
    from idol_lightning.data.simulator import realism_report

    numbers = realism_report(args.root, args.out, building=1)  # measures every building
    for building in (2, 3):  # the per-building figures
        numbers["figures"] += realism_report(args.root, args.out, building=building)["figures"]
    numbers["figures"] = sorted(set(map(str, numbers["figures"])))
    (args.out / "realism.json").write_text(json.dumps(numbers, indent=2))
    console.print(numbers)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="idol-data", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="write a simulated dataset in the IDOL layout")
    sim.add_argument("--preset", choices=["tiny", "mini", "paper"], default="mini")
    sim.add_argument("--out", type=Path, required=True)
    sim.add_argument("--seed", type=int, default=0)
    sim.set_defaults(func=_simulate)
    val = sub.add_parser("validate", help="read every trajectory of a root and report problems")
    val.add_argument("root", type=Path)
    val.add_argument("--dataset", choices=["idol", "broad"], default="idol")
    val.set_defaults(func=_validate)
    rea = sub.add_parser("realism", help="floor plans, magnetic distortion and API error of a simulated root")
    rea.add_argument("--root", type=Path, required=True)
    rea.add_argument("--out", type=Path, required=True)
    rea.set_defaults(func=_realism)
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    sys.exit(args.func(args))
