"""``idol-eval table``: any table (Table 1, Tables 2–4) from its spec (``conf/tables/*.yaml``).

    idol-eval table --spec conf/tables/table1.yaml --orientnet-runs DIR [DIR ...] [--brossard-runs DIR ...]
        --out DIR [--cross-building]
    idol-eval table --spec conf/tables/table2.yaml --position-runs DIR [--orientation-runs DIR] --out DIR
    python -m idol_lightning.cli.tables ...   (the same, without the idol-eval entry point)

The spec format and what each table writes: :mod:`idol_lightning.evaluation.tables`, whose
:func:`~idol_lightning.evaluation.tables.run_table` this parses for, calls and reports
(``idol-eval table1`` is this command with Table 1's spec, :mod:`idol_lightning.cli.table1`).
Exit status 0 when every cell was measured; 1 when a cell failed (each named on stderr); 2 for
bad arguments or files.
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Optional, Sequence

TABLE_HELP = """\
Run a table spec (conf/tables/*.yaml): every method of its rows on the test trajectories of each
column, then write <name>.md / <name>.csv and the figures to --out.

Orientation tables (conf/tables/table1.yaml, kind: orientation) take the training runs of their
learned methods (--orientnet-runs, --brossard-runs: sweep or run folders), one column per building
they trained in; idol-eval table1 --help says more. Position tables (table2.yaml ... table4.yaml)
take --position-runs: one subfolder of runs per position model, and --orientation-runs for the
learned orientation.

A cell that cannot be computed is written as failed, named on stderr, and the exit status is 1.

examples:
  idol-eval table --spec conf/tables/table1.yaml --orientnet-runs outputs/table1/mini/orientnet \\
      --brossard-runs outputs/table1/mini/brossard --out outputs/table1/mini --cross-building
  idol-eval table --spec conf/tables/table2.yaml --position-runs outputs/position/mini \\
      --orientation-runs outputs/table1/mini/orientnet --out outputs/position/mini/table2
"""


def build_parser(prog: str = "idol-eval table", description: str = TABLE_HELP,
                 spec: Optional[Path] = None) -> argparse.ArgumentParser:
    """The table command's parser; with ``spec`` (an alias such as ``idol-eval table1``) the spec is
    fixed, its runs required and the position options left out."""
    parser = argparse.ArgumentParser(prog=prog, description=description,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    if spec is None:
        parser.add_argument("--spec", type=Path, required=True, metavar="FILE", help="table spec, e.g. conf/tables/table2.yaml")
    else:
        parser.set_defaults(spec=Path(spec))
    orientation = parser.add_argument_group("orientation tables") if spec is None else parser
    orientation.add_argument("--orientnet-runs", nargs="+", type=Path, default=[], metavar="DIR",
                             required=spec is not None,
                             help="OrientNet sweep / run folders (train.py +experiment=table1_orientnet)")
    orientation.add_argument("--brossard-runs", nargs="+", type=Path, default=[], metavar="DIR",
                             help="Brossard sweep / run folders (train.py +experiment=table1_brossard)")
    orientation.add_argument("--cross-building", action="store_true",
                             help="also test each building's learned methods in the other buildings")
    orientation.add_argument("--test-splits", nargs="+", default=None, metavar="FOLDER",
                             help="one column per run and test folder (e.g. known unknown), each testing on that "
                                  "folder in place of the run's data.test_splits (default: the spec's test_splits, "
                                  "else the run's own)")
    orientation.add_argument("--oracle-sigma", action="store_true",
                             help="the OrientNet diagnostics also run the chosen EKF with its covariance replaced by "
                                  "the true error (an upper bound on what better uncertainty could give)")
    if spec is None:
        position = parser.add_argument_group("position tables")
        position.add_argument("--position-runs", type=Path, default=None, metavar="DIR",
                              help="folder with one subfolder of runs per position model (idol/, ronin_resnet/, "
                                   "tlio/, ...: the 'runs' key of each method; e.g. outputs/position/mini)")
        position.add_argument("--orientation-runs", type=Path, default=None, metavar="DIR",
                              help="Table-1 OrientNet runs for the learned orientation "
                                   "(e.g. outputs/table1/mini/orientnet)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="where <name>.md / .csv and the figures go")
    parser.add_argument("--methods", default=None, metavar="NAME,NAME",
                        help="comma-separated rows, e.g. api,vqf,orientnet (default: the spec's); a method of the methods "
                             "config that the spec does not list (an opt-in row) is added")
    parser.add_argument("--methods-config", type=Path, default=None, metavar="FILE",
                        help="the methods YAML (default: the spec's methods_config, conf/methods/orientation.yaml "
                             "for orientation tables, conf/methods/position.yaml for position tables)")
    parser.add_argument("--no-wandb", action="store_true", help="do not log the tables and figures to W&B")
    parser.add_argument("--torch-threads", type=int, default=None, metavar="N",
                        help="torch threads while evaluating (default: the spec's torch_threads, else $IDOL_TORCH_THREADS, "
                             "else 1: batch-1 LSTM steps are too small to share)")
    return parser


def main(argv: Sequence[str] | None = None, prog: str = "idol-eval table", description: str = TABLE_HELP,
         spec: Optional[Path] = None) -> int:
    """Parse, run the spec's table, print its markdown; the exit status (module doc)."""
    from idol_lightning.cli.console import find_user_error, report_error

    parser = build_parser(prog, description, spec)
    args = parser.parse_args(argv)
    if args.torch_threads is not None and args.torch_threads < 1:
        parser.error(f"--torch-threads must be >= 1, got {args.torch_threads}")
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s][%(name)s][%(levelname)s] - %(message)s")
    from idol_lightning.evaluation.tables import load_spec, run_table

    only = [m.strip() for m in args.methods.split(",") if m.strip()] if args.methods else None
    try:
        table = load_spec(args.spec)
        result = run_table(table, args.out, methods_config=args.methods_config, only=only,
                           position_runs=getattr(args, "position_runs", None),
                           orientation_runs=getattr(args, "orientation_runs", None),
                           orientnet_runs=args.orientnet_runs, brossard_runs=args.brossard_runs,
                           cross_building=args.cross_building or None, oracle_sigma=args.oracle_sigma or None,
                           wandb=not args.no_wandb,
                           torch_threads=args.torch_threads, test_splits=args.test_splits)
    except Exception as err:  # bad input: one line and status 2, not a traceback
        found = find_user_error(err) or (err if isinstance(err, ValueError) else None)
        if found is None:
            raise
        return report_error(found)
    for markdown in result["markdown"]:
        print(markdown.read_text())
    who = prog if prog.endswith(table["name"]) else f"{prog} {table['name']}"
    for failure in result["failed"]:
        print(f"{who}: FAILED cell {failure}", file=sys.stderr)
    return 1 if result["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
