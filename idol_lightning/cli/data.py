"""``idol-data``: simulate an IDOL-layout dataset, validate or check a root, or draw the simulator's
realism figures (:data:`DATA_HELP` is the command's ``--help``)."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rich.console import Console
from rich.table import Table

from idol_lightning.cli.console import run_command

console = Console()

DATA_HELP = """\
Datasets in the IDOL layout (docs/data.md): write a simulated one, validate a root before training
on it, check a download's frames and units, or draw the simulator's realism figures.

examples:
  idol-data simulate --preset mini --out data/sim-mini-seed0 --seed 0
  idol-data simulate --preset mini --out data/sim-mini-seed0-phones_unseen --phones unseen
  idol-data simulate --preset mini --out data/sim-mini-seed0-api_realistic --api realistic
  idol-data validate data/sim-mini-seed0
  idol-data validate data/broad --dataset broad
  idol-data check /path/to/idol
  idol-data check /path/to/tyrex_nexus5 --reader extrinsic=identity
  idol-data realism --root data/sim-mini-seed0 --out docs/figures
  idol-data api-stats --root data/sim-mini-seed0 --root data/sim-mini-seed0-api_realistic --tyrex /path/to/tyrex_nexus5
  idol-data import walk.zip --out data/my-walks --building 1 --split known
"""


def _simulate(args: argparse.Namespace) -> int:
    from idol_lightning.data.simulator import simulate_dataset

    summary = simulate_dataset(args.out, preset=args.preset, seed=args.seed, phones=args.phones, field=args.field,
                               api=args.api, site=args.site, north=args.north, carry=args.carry)
    table = Table(title=f"simulated preset {summary['preset']} (seed {summary['seed']}, phones {summary['phones']}, "
                        f"field {summary['field']}, api {summary['api']}) "
                        f"into {summary['out_dir']}")
    table.add_column("building")
    table.add_column("split")
    table.add_column("hours", justify="right")
    for building, splits in summary["hours"].items():
        for split, hours in splits.items():
            table.add_row(building, split, f"{hours:.2f}")
    console.print(table)
    console.print(f"{summary['files']} files, {summary['total_hours']:.2f} h, written in {summary['seconds']:.1f} s; "
                  f"check them with `idol-data validate {summary['out_dir']}`", highlight=False)
    return 0


def _validate(args: argparse.Namespace) -> int:
    from idol_lightning.data.dataset_summary import print_summary, summarize_root

    summary = summarize_root(args.root, dataset=args.dataset)
    print_summary(summary, console=console)
    return 1 if summary.errors else 0


def _api_stats(args: argparse.Namespace) -> int:
    from idol_lightning.data.simulator.api_statistics import (
        CLASSES, pieces_as_dicts, simulated_pieces, summarize, tyrex_pieces,
    )

    rows = {}
    for root in args.root:
        rows[f"{root.name} ({args.piece_s:.0f} s pieces)"] = simulated_pieces(root, args.piece_s)
    if args.tyrex:
        rows[f"{args.tyrex.name} (files)"] = tyrex_pieces(args.tyrex)
    table = Table(title="phone API orientation RMSE (rad), mean [median] over pieces; yaw fitted on 5–10 s / on all")
    for column in ("source", "class", "pieces", "hours", "RMSE yaw 5–10 s", "RMSE yaw all", "tilt RMSE (deg)"):
        table.add_column(column, justify="left" if column in ("source", "class") else "right")
    report = {}
    for name, pieces in rows.items():
        summary = report[name] = summarize(pieces)
        for kind in CLASSES:
            r = summary[kind]
            table.add_row(name, kind, str(r["pieces"]), f"{r['hours']:.2f}",
                          f"{r['rmse_yaw5s_mean']:.3f} [{r['rmse_yaw5s_median']:.3f}]",
                          f"{r['rmse_yawall_mean']:.3f} [{r['rmse_yawall_median']:.3f}]",
                          f"{r['tilt_rmse_deg_mean']:.2f} [{r['tilt_rmse_deg_median']:.2f}]")
    console.print(table)
    if args.out:
        args.out.write_text(json.dumps({name: {"summary": report[name], "pieces": pieces_as_dicts(pieces)}
                                        for name, pieces in rows.items()}, indent=1) + "\n")
        console.print(f"wrote {args.out}", highlight=False)
    return 0


def _reader_overrides(pairs: list[str]) -> dict:
    """``KEY=VALUE`` pairs (YAML values; ``validation.long_gap=error`` nests) → reader options."""
    import yaml

    options: dict = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"--reader takes KEY=VALUE (e.g. extrinsic=identity), got {pair!r}")
        *parents, leaf = key.removeprefix("data.reader.").split(".")
        target = options
        for parent in parents:
            target = target.setdefault(parent, {})
        target[leaf] = yaml.safe_load(value)
    return options


def _check(args: argparse.Namespace) -> int:
    from idol_lightning.data.download_check import check_root, print_report
    from idol_lightning.data.idol_reader import IdolReaderConfig

    try:
        cfg = IdolReaderConfig(**_reader_overrides(args.reader))
    except (TypeError, ValueError) as err:
        console.print(f"[red]bad --reader option:[/red] {err}", highlight=False)
        return 2
    report = check_root(args.root, dataset=args.dataset, cfg=cfg)
    print_report(report, console=console)
    return 0 if report.ok else 2


def _realism(args: argparse.Namespace) -> int:
    from idol_lightning.data.simulator import realism_report

    numbers = realism_report(args.root, args.out, building=1)  # measures every building
    for building in (2, 3):  # the per-building figures
        numbers["figures"] += realism_report(args.root, args.out, building=building)["figures"]
    if args.field_models:
        from idol_lightning.data.simulator.figures import magnetic_field_models_report

        seed = int(json.loads((args.root / "simulation.json").read_text())["seed"])  # realism_report read it already
        numbers["field_models"] = magnetic_field_models_report(args.out, seed=seed)
        numbers["figures"] += numbers["field_models"]["figures"]
    numbers["figures"] = sorted(set(map(str, numbers["figures"])))
    (args.out / "realism.json").write_text(json.dumps(numbers, indent=2))
    console.print(numbers)
    return 0


def _import(args: argparse.Namespace) -> int:
    from idol_lightning.data.importers import ColumnMapping, SensorLoggerOptions
    from idol_lightning.data.importers.idol_writer import import_recordings

    options = SensorLoggerOptions(args.platform, None if args.standardised is None else args.standardised == "true")
    mapping = ColumnMapping.from_file(args.mapping) if args.mapping else None
    for path, traj, missing in import_recordings(args.sources, args.out, args.building, args.split, args.subject,
                                                 fmt=args.format, mapping=mapping, options=options):
        console.print(f"{path}: {traj.duration:.1f} s at 100 Hz"
                      + (f"; no {', '.join(missing)} (written as NaN)" if missing else ""), highlight=False)
        if "ground-truth orientation" in missing:
            console.print("  usable by idol-predict, not for training (no ground truth)", highlight=False)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="idol-data", description=DATA_HELP,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="write a simulated dataset in the IDOL layout",
                         description="Write a simulated dataset in the IDOL layout (building{1,2,3}/{train,known,"
                                     "unknown}/<n>.feather + metadata.json; docs/data.md), byte-identical for "
                                     "the same preset, seed and phones.")
    sim.add_argument("--preset", choices=["tiny", "mini", "paper"], default="mini",
                     help="size: tiny (12 files of 40-60 s, written in seconds; tests), mini (about 3 h, ~10 s), "
                          "paper (about 20 h like IDOL, ~1 min); default mini")
    sim.add_argument("--out", type=Path, required=True, metavar="DIR", help="the dataset root to write (created)")
    sim.add_argument("--seed", type=int, default=0, metavar="N",
                     help="random seed of buildings, subjects and sensors (default 0)")
    sim.add_argument("--phones", default="single", metavar="{single,per_subject,unseen}",
                     help="single: one phone records everything (default); per_subject: each subject carries "
                          "its own phone unit of a model drawn from 8 models; unseen: as per_subject, but the "
                          "unknown subjects' phones are of models no known subject carries; budget_android: each "
                          "subject its own unit of an LG Nexus 5-like phone (docs/data.md)")
    sim.add_argument("--field", default="dipoles", metavar="{dipoles,structural}",
                     help="the buildings' magnetic field: dipoles (steel dipoles in the walls; default) or "
                          "structural (rebar slabs, columns, beams and DC conduits from physics; docs/data.md)")
    sim.add_argument("--api", default="vqf", metavar="{vqf,realistic}",
                     help="the phone's own orientation (iphoneOrient*): vqf (causal VQF, near-exact hard iron; "
                          "default) or realistic (an Android-like OS hard-iron estimate and fusion that accepts "
                          "disturbed fields, as poor as real phones; docs/data.md)")
    sim.add_argument("--site", default="default", metavar="{default,tyrex_room}",
                     help="the range of the buildings' Earth field: default (48-52 uT, inclination 58-64 deg) or "
                          "tyrex_room (40-45 uT, 55-61 deg: the Tyrex Nexus 5 recordings' room; docs/data.md)")
    sim.add_argument("--north", default="random", metavar="{random,enu}",
                     help="where magnetic north lies: random (a random heading per building; default) or enu "
                          "(along +y of the world frame, as in the Tyrex and Android worlds; docs/data.md)")
    sim.add_argument("--carry", default="texting", metavar="{texting,mixed,...}",
                     help="how the phone is carried while walking: texting (screen up in front; default), mixed "
                          "(each recording one of the Tyrex motions), or one of phoning, ar, swinging, "
                          "front_pocket, back_pocket, running_hand, running_pocket for all (docs/data.md)")
    sim.set_defaults(func=_simulate)
    val = sub.add_parser("validate", help="read every trajectory of a root and report problems",
                         description="Read every trajectory of a dataset root as training would (columns, "
                                     "dtypes, timestamps, gaps, quaternions, metadata.json, the magnetometer "
                                     "calibration fit) and list every problem. Exit status 0 when there is "
                                     "none, 1 when there is one, 2 when the root cannot be read.")
    val.add_argument("root", type=Path, help="the dataset root (IDOL layout, or a BROAD folder with --dataset broad)")
    val.add_argument("--dataset", choices=["idol", "broad"], default="idol", help="the layout (default idol)")
    val.set_defaults(func=_validate)
    chk = sub.add_parser("check", help="check a download's frames and units before training on it",
                         description="Read every file of a root as data=idol would and report, per building/"
                                     "split: files, hours, subjects, gaps split, the ground-truth world's tilt, "
                                     "the magnetometer's frame, the extrinsic fit (R vs R^T), iphoneOrient's "
                                     "heading offset and gravity after the accelerometer conversion; then the "
                                     "data.reader overrides it recommends (docs/data.md). Exit status 0 when the "
                                     "data are usable, 2 with one line per blocking problem.")
    chk.add_argument("root", type=Path, help="the dataset root (IDOL layout, or a BROAD folder with --dataset broad)")
    chk.add_argument("--dataset", choices=["idol", "broad"], default="idol", help="the layout (default idol)")
    chk.add_argument("--reader", action="append", default=[], metavar="KEY=VALUE",
                     help="a data.reader option to check with, e.g. extrinsic=identity, mag_frame=world, "
                          "validation.long_gap=error (repeatable)")
    chk.set_defaults(func=_check)
    imp = sub.add_parser("import", help="phone recordings (Sensor Logger, CSV/feather tables) into the IDOL layout",
                         description="Read phone recordings (a Sensor Logger zip or folder, a CSV/feather table "
                                     "with a column mapping; docs/own_recordings.md), resample them to 100 Hz, "
                                     "check them as the IDOL reader does and write them to OUT/building<b>/<split>/.")
    imp.add_argument("sources", type=Path, nargs="+", help="recordings")
    imp.add_argument("--out", type=Path, required=True, metavar="ROOT", help="the IDOL root to write into")
    imp.add_argument("--format", choices=["auto", "sensor_logger", "table"], default="auto")
    imp.add_argument("--mapping", type=Path, metavar="FILE", help="a table's column mapping (JSON or YAML)")
    imp.add_argument("--platform", choices=["ios", "android"], help="Sensor Logger: default from Metadata.csv")
    imp.add_argument("--standardised", choices=["true", "false"], help="Sensor Logger: default from Metadata.csv")
    imp.add_argument("--building", type=int, choices=[1, 2, 3], default=1, help="default 1")
    imp.add_argument("--split", choices=["train", "known", "unknown"], default="known", help="default known")
    imp.add_argument("--subject", type=int, default=0, help="metadata subjectID (default 0)")
    imp.set_defaults(func=_import)
    rea = sub.add_parser("realism", help="floor plans, magnetic distortion and API error of a simulated root",
                         description="Draw the simulator's realism figures and write realism.json (the "
                                     "README's simulator numbers).")
    rea.add_argument("--root", type=Path, required=True, metavar="DIR", help="a simulated dataset root")
    rea.add_argument("--out", type=Path, required=True, metavar="DIR", help="where the figures and realism.json go")
    rea.add_argument("--field-models", action="store_true",
                     help="also compare the building field models (dipoles, structural) with published indoor "
                          "surveys: magnetic_field_models.png and .json (about 30 s)")
    rea.set_defaults(func=_realism)
    api = sub.add_parser("api-stats", help="the phone API's error statistics against a real phone's (docs/results.md)",
                         description="Score iphoneOrient* of simulated roots in pieces, as the Tyrex Nexus 5 "
                                     "reference numbers are scored (yaw fitted on 5-10 s, RMSE per piece), split "
                                     "by the field distortion along the path (NoDist < 5 µT RMS, Dist >= 14 µT), "
                                     "beside a Tyrex-layout root's own files (Dist/NoDist trials).")
    api.add_argument("--root", type=Path, action="append", default=[], metavar="DIR",
                     help="a simulated dataset root (repeatable)")
    api.add_argument("--tyrex", type=Path, default=None, metavar="DIR",
                     help="a Tyrex-layout root (e.g. /path/to/tyrex_nexus5) whose iphoneOrient* is a real phone's")
    api.add_argument("--piece-s", type=float, default=60.0, metavar="S", help="piece length in s (default 60)")
    api.add_argument("--out", type=Path, default=None, metavar="FILE", help="also write the numbers as JSON")
    api.set_defaults(func=_api_stats)
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    sys.exit(run_command(args.func, args))


if __name__ == "__main__":
    main()
