"""``idol-eval``: evaluate a checkpoint, score any method's prediction files, build a table from
its spec (Table 1, Tables 2-4). :data:`EVAL_HELP` is what ``idol-eval --help`` prints; each
subcommand has its own ``--help``.
"""
from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from idol_lightning.cli import CONFIG_DIR
from idol_lightning.cli.console import find_user_error, print_headline, print_run_summary, report_error, run_command

log = logging.getLogger(__name__)

EVAL_HELP = """\
usage: idol-eval ckpt_path=CKPT [key=value ...]
       idol-eval score (--data DIR --pred DIR | --run RUN) [options]
       idol-eval table --spec conf/tables/table1.yaml --orientnet-runs DIR [--brossard-runs DIR] --out DIR
       idol-eval table --spec conf/tables/table2.yaml --position-runs DIR [--orientation-runs DIR] --out DIR
       idol-eval table1 --orientnet-runs DIR [--brossard-runs DIR] --out DIR [--cross-building]
       idol-eval report [--preset mini] [--out FILE]

Evaluate trained models and compare methods on the same test trajectories.

commands:
  ckpt_path=CKPT   evaluate one checkpoint on the test set of the run that wrote it (the same as
                   python eval.py): the run's data, model and task come from the checkpoint (else
                   its run folder's config.yaml); key=value overrides win. Writes predictions/,
                   metrics.json, metrics.md and the error CDF to outputs/eval/runs/<date>/.
                   The config groups and keys: idol-eval --cfg job (Hydra's own flags: --hydra-help)
  score            score prediction files of any method against a dataset root or a run's test set
                   (orientation RMSE in rad, sigma calibration, ATE / T-RTE / D-RTE in m)
  table            any table from its spec (conf/tables/*.yaml): Table 1 from the folders of
                   OrientNet (and Brossard) training runs, Tables 2-4 from the position runs
  table1           Table 1: every orientation method of conf/methods/orientation.yaml x building
                   (idol-eval table --spec conf/tables/table1.yaml, the same options)
  report           REPORT.md: every table of conf/report.yaml beside the paper's numbers, a verdict
                   per finding of the paper, figures and provenance (what make report runs)

idol-eval <command> --help describes each command's options.
"""

SCORE_HELP = """\
Score prediction files of any method against the ground truth of a dataset root, the way training
scores its own (orientation RMSE in rad, σ calibration, ATE / T-RTE / D-RTE in m for positions).

Prediction files: one feather file per trajectory, PRED/<trajectory name>.feather, e.g.
PRED/building1/known/0.feather (BROAD: PRED/<trial stem>.feather). Columns, float64:
  timestamp                          s, the trajectory's clock, strictly increasing (required)
  orientW orientX orientY orientZ    device -> world quaternion, scalar first (orientation methods)
  posX posY [posZ]                   m, world frame (position methods); at least one of the two
  sigma                              rad, predicted sqrt(trace P) (optional)
  cov00 cov01 cov02 cov11 cov12 cov22   rad^2, upper triangle of the orientation covariance P (optional)
The format and the metrics are described in docs/metrics.md.

Read the data as the run that made the predictions read it: --run RUN alone scores
RUN/predictions against the run's test set (its data rebuilt from RUN/config.yaml: root, splits,
reader options); with --data, every trajectory of that root is read with RUN's dataset and reader
options. --reader KEY=VALUE sets one reader option (e.g. --reader extrinsic=identity for a phone
that is not on IDOL's rig).
"""


@hydra.main(version_base="1.3", config_path=CONFIG_DIR, config_name="eval")
def _evaluate_checkpoint(cfg: DictConfig) -> None:
    from hydra import compose
    from hydra.core.hydra_config import HydraConfig

    from idol_lightning.pipeline import evaluate
    from idol_lightning.utils.quiet import quiet_libraries
    from idol_lightning.utils.threads import set_torch_threads

    set_torch_threads()
    quiet_libraries()
    # eval.yaml without the user's overrides
    defaults = compose(config_name=HydraConfig.get().job.config_name, return_hydra_config=True)
    try:
        metrics = evaluate(cfg, defaults)
    except Exception as err:  # bad input: a message, not a traceback
        found = find_user_error(err)
        if found is None:
            raise
        sys.exit(report_error(found))
    print_run_summary("evaluation finished", metrics)


def build_score_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="idol-eval score", description=SCORE_HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=None,
                        help="dataset root (IDOL layout, or a BROAD folder); default: the --run's data.root")
    parser.add_argument("--pred", type=Path, default=None,
                        help="folder of <trajectory name>.feather predictions; default: RUN/predictions")
    parser.add_argument("--run", type=Path, default=None,
                        help="a run folder (with config.yaml): score against its test set, or with --data read "
                             "that root with the run's dataset and data.reader options")
    parser.add_argument("--reader", action="append", default=[], metavar="KEY=VALUE",
                        help="an IDOL reader option (data.reader.KEY), e.g. extrinsic=identity, "
                             "trim_jostle_s=1.0; repeatable; wins over --run's")
    parser.add_argument("--out", type=Path, default=None,
                        help="where metrics.json / metrics.md go (default: the --pred folder)")
    parser.add_argument("--dataset", choices=["idol", "broad"], default=None,
                        help="the reader: idol (default) or broad; default with --run: the run's")
    parser.add_argument("--align", choices=["none", "start", "start_yaw", "heading"], default="none",
                        help="for estimates in another frame: align once at the first scored step (start, "
                             "start_yaw) or by one heading offset per trajectory (heading); default none")
    parser.add_argument("--allow-missing", action="store_true",
                        help="score only the trajectories that have a prediction file (default: all must)")
    return parser


def score_main(argv: list[str]) -> int:
    """``idol-eval score ...``: score prediction files of any method against a dataset root, or a
    run's predictions against the run's own test set."""
    from idol_lightning.runs import data_trajectories
    from idol_lightning.evaluation.scorer import score, score_command, write_report

    parser = build_score_parser()
    args = parser.parse_args(argv)
    for item in args.reader:
        if "=" not in item:
            parser.error(f"--reader {item!r}: expected KEY=VALUE, e.g. extrinsic=identity")
    overrides = OmegaConf.to_container(OmegaConf.from_dotlist(args.reader))
    data, dataset, reader, run_data = args.data, args.dataset, {}, None
    if args.run is not None:
        run_yaml = args.run / "config.yaml"
        if not run_yaml.is_file():
            raise FileNotFoundError(f"{run_yaml}: not found; --run takes a run folder (outputs/train/runs/<run>)")
        run_data = OmegaConf.load(run_yaml).data
        data = data or Path(run_data.root)
        dataset = dataset or run_data.get("dataset", "idol")
        reader = OmegaConf.to_container(run_data.get("reader") or {}, resolve=True)
    if data is None:
        parser.error("give --data (a dataset root) or --run (a run folder whose data.root is used)")
    pred = args.pred or (args.run / "predictions" if args.run is not None else None)
    if pred is None:
        parser.error("give --pred (a folder of prediction files) or --run (whose predictions/ is used)")
    out = args.out or pred
    if args.data is None and run_data is not None and "_target_" in run_data:  # the run's test set
        for key, value in overrides.items():
            OmegaConf.update(run_data, f"reader.{key}", value, force_add=True)
        trajectories, _ = data_trajectories(args.run, run_data)
        result = score(trajectories, pred, align=args.align, allow_missing=args.allow_missing)
        write_report(result, out)
        print_headline(f"scored {pred} against the test set of {args.run} ({len(trajectories)} trajectories)",
                       result["summary"])
        return 0
    reader.update(overrides)
    result = score_command(data, pred, out, dataset=dataset or "idol", align=args.align,
                           allow_missing=args.allow_missing, reader=reader)
    print_headline(f"scored {pred} against {data}", result.get("summary", result))
    return 0


def main() -> None:
    """The ``idol-eval`` entry point: dispatch to a subcommand, else evaluate a checkpoint (Hydra)."""
    command = sys.argv[1] if len(sys.argv) > 1 else None
    if command == "score":
        sys.exit(run_command(score_main, sys.argv[2:]))
    if command == "table":  # every table from its spec; table1: the same with Table 1's spec
        from idol_lightning.cli.tables import main as table_main

        sys.exit(table_main(sys.argv[2:]))
    if command == "table1":
        from idol_lightning.cli.table1 import table1_main

        sys.exit(table1_main(sys.argv[2:]))
    if command == "report":
        from idol_lightning.cli.report import main as report_main

        sys.exit(report_main(sys.argv[2:]))
    if command in (None, "-h", "--help"):
        print(EVAL_HELP, end="")
        sys.exit(0 if command else 2)
    _evaluate_checkpoint()


if __name__ == "__main__":
    main()
