"""``idol-eval report``: REPORT.md from the tables of a reproduction (``make report``).

    idol-eval report [--preset mini] [--config conf/report.yaml] [--out outputs/report/mini/REPORT.md]
        [--wall-times FILE] [--cells FOLDER ...]
    python -m idol_lightning.cli.report ...   (the same, without the idol-eval entry point)

Exit status 0 when every table was made with every cell measured; 1 when a table is missing or has
failed cells (the report is written all the same, naming them); 2 for bad arguments or files.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

from idol_lightning.cli import CONFIG_DIR


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="idol-eval report", description=(
        "Write REPORT.md: every table of conf/report.yaml with our numbers beside the paper's, a verdict "
        "per finding of the paper, the figures and the provenance of the runs read."))
    parser.add_argument("--preset", default="mini", help="the preset whose outputs are read (default mini)")
    parser.add_argument("--config", type=Path, default=Path(CONFIG_DIR) / "report.yaml", help="report config")
    parser.add_argument("--out", type=Path, default=None,
                        help="REPORT.md path (default outputs/report/PRESET/REPORT.md)")
    parser.add_argument("--wall-times", type=Path, default=None,
                        help="the wall_times.jsonl make reproduce appends to ({target, seconds} per line)")
    parser.add_argument("--cells", nargs="*", type=Path, default=[],
                        help="the training cells' run folders (relative to the project root), listed with their "
                             "status, epochs and training time (make report passes every cell of make reproduce)")
    return parser


def read_wall_times(path: Path) -> dict[str, str]:
    """``{target: "12.3 min"}`` from make reproduce's JSON lines (the latest entry of each target)."""
    times: dict[str, float] = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            try:
                entry = json.loads(line)
                times[str(entry["target"])] = float(entry["seconds"])
            except (ValueError, KeyError, TypeError) as err:
                raise ValueError(f"{path}:{n}: not a {{target, seconds}} line ({err})") from err
    return {k: f"{v / 60:.1f} min" for k, v in times.items()}


def main(argv: Sequence[str] | None = None) -> int:
    from omegaconf import OmegaConf

    from idol_lightning.evaluation.reproduction_report import write_report
    from idol_lightning.paths import PROJECT_ROOT

    args = build_parser().parse_args(argv)
    out = args.out or PROJECT_ROOT / "outputs" / "report" / args.preset / "REPORT.md"
    try:
        if not args.config.is_file():
            raise FileNotFoundError(f"{args.config}: report config not found")
        config = OmegaConf.to_container(OmegaConf.load(args.config), resolve=True)
        wall = read_wall_times(args.wall_times) if args.wall_times and args.wall_times.is_file() else None
        result = write_report(config, args.preset, out, wall_times=wall, cells=args.cells)
    except (FileNotFoundError, ValueError, KeyError) as err:
        print(f"idol-eval report: {err}", file=sys.stderr)
        return 2
    print(f"wrote {result['path']}")
    for finding, verdict, _ in result["verdicts"]:
        print(f"  {finding}: {verdict}")
    if result["incomplete"]:
        print(f"idol-eval report: incomplete tables: {', '.join(result['incomplete'])}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
