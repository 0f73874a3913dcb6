"""``idol-data check``: what a downloaded (or converted) IDOL-layout root holds, and whether the
reader's assumptions hold on it, before training (docs/data.md, "Checking a download").

For every ``building{b}/{split}`` folder: files, hours and subjects; what the reader repaired (long
gaps split, repeated timestamps dropped, unknown columns ignored); the tilt of the ground-truth world
against gravity per file (median, max); the magnetometer-frame test (:func:`~idol_lightning.data.
frame_checks.magnetometer_frame`, on the magnetometer as read); the extrinsic fit (the rotation
between the rig's body rate from ``orient`` and ``iphoneGyro``, against the configured extrinsic,
IDOL's ``R_stencil_phone``, its transpose and the identity); ``iphoneOrient``'s heading offset from
the ground truth; and gravity along the world's up axis after the reader's accelerometer conversion.
It then lists the overrides it recommends (``data.reader....``) and the blocking problems: files the
reader rejects, an accelerometer sign or unit that does not give +9.81 m/s² up, an extrinsic that
does not fit while another does, and a magnetometer that does not turn with the phone while read as
body-frame. ``dataset="broad"`` runs the checks that apply to a BROAD folder (no API orientation, no
rig: the extrinsic candidate is the identity).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from idol_lightning.data import frame_checks as F
from idol_lightning.data import idol_layout as L
from idol_lightning.data.idol_reader import (
    IdolReaderConfig,
    check_subject_pools,
    discover,
    orthonormalize,
    read_idol_file,
    read_metadata,
    summarize_repairs,
    trajectory_meta,
)
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.validation import DataError
from idol_lightning.geometry import quat_conj, quat_mul

DATASETS = ("idol", "broad")
EXTRINSIC_TOLERANCE_DEG = 5.0  # a candidate extrinsic fits when the fitted rotation is this close
TRANSPOSE_MARGIN_DEG = 0.2  # Rᵀ is recommended over R only when it fits better by more than this
GRAVITY_TOLERANCE = 1.0  # m/s²: gravity up and |acc| must lie within this of 9.81
LEVEL_ADVICE_DEG = 1.0  # median tilt above which levelling is offered (never required)


@dataclass
class FileCheck:
    """One file's numbers (NaN where not measurable)."""

    name: str
    seconds: float
    pieces: int
    tilt_deg: float
    tilt_source: Optional[str]
    mag: F.MagFrameTest
    heading_deg: float
    heading_spread_deg: float
    gravity_up: float
    acc_norm: float


@dataclass
class GroupCheck:
    """One ``building{b}/{split}`` folder (or a BROAD folder)."""

    name: str
    building: Optional[int]
    files: int = 0
    subjects: set = field(default_factory=set)
    checks: list[FileCheck] = field(default_factory=list)
    repairs: list[str] = field(default_factory=list)  # one line per kind (summarize_repairs)
    truth_rates: list[np.ndarray] = field(default_factory=list, repr=False)
    gyro_rates: list[np.ndarray] = field(default_factory=list, repr=False)

    @property
    def hours(self) -> float:
        return sum(c.seconds for c in self.checks) / 3600.0

    def median(self, attribute: str) -> float:
        values = np.array([getattr(c, attribute) for c in self.checks], dtype=np.float64)
        return float(np.nanmedian(values)) if np.isfinite(values).any() else float("nan")

    def maximum(self, attribute: str) -> float:
        values = np.array([getattr(c, attribute) for c in self.checks], dtype=np.float64)
        return float(np.nanmax(values)) if np.isfinite(values).any() else float("nan")

    def mag_verdicts(self) -> dict[str, int]:
        counts = {"body": 0, "world": 0, "undecided": 0}
        for c in self.checks:
            counts[c.mag.verdict] += 1
        return counts

    def fit(self) -> Optional[F.RotationFit]:
        if not self.truth_rates:
            return None
        return F.body_rotation_fit(np.concatenate(self.truth_rates), np.concatenate(self.gyro_rates))


@dataclass
class CheckReport:
    """Everything :func:`check_root` found; ``problems`` are blocking, one line each."""

    root: Path
    dataset: str
    cfg: IdolReaderConfig
    groups: list[GroupCheck] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    recommendations: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    extrinsic: Optional[F.RotationFit] = None  # pooled over every folder
    candidates: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.problems


def _candidates(cfg: IdolReaderConfig, dataset: str) -> dict[str, np.ndarray]:
    """The extrinsics the fit is compared with; ``configured`` first."""
    from idol_lightning.geometry import to_rotmat

    configured = to_rotmat(cfg.extrinsic_quaternion()) if dataset == "idol" else np.eye(3)
    if dataset == "broad":
        return {"configured": configured}
    R = orthonormalize(L.R_STENCIL_PHONE)
    return {"configured": configured, "R (idol)": R, "R^T": R.T, "identity": np.eye(3)}


def _check_file(name: str, pieces: list[Trajectory], q_ext: np.ndarray, group: GroupCheck) -> FileCheck:
    """Numbers of one file read into ``pieces``; adds its rate pairs to ``group``."""
    q_gt = np.concatenate([p.q_gt for p in pieces])
    acc = np.concatenate([p.acc for p in pieces])
    tests = [F.magnetometer_frame(p.t, p.gyr, p.mag) for p in pieces]
    mag = max(tests, key=lambda m: m.turning_s)
    if all(p.q_api is not None for p in pieces):
        heading, spread = F.heading_offset_deg(np.concatenate([p.q_api for p in pieces]), q_gt)
    else:
        heading, spread = float("nan"), float("nan")
    for p in pieces:  # the truth body's rate: the rig's orientation, orient = q_gt ⊗ q_ext⁻¹
        q_body = quat_mul(p.q_gt, np.broadcast_to(quat_conj(q_ext), p.q_gt.shape).copy())
        truth, gyro = F.rate_pairs(p.t, q_body, p.gyr)
        group.truth_rates.append(truth)
        group.gyro_rates.append(gyro)
    up, norm = F.gravity_up(q_gt, acc)
    meta = pieces[0].meta
    if meta.world_tilt_deg is not None:
        tilt, source = meta.world_tilt_deg, meta.world_tilt_source
    else:  # BROAD: from the IMU's own specific force
        measured = F.world_tilt(q_gt, acc)
        tilt, source = (float("nan"), None) if measured is None else (measured.deg, "imu_acc")
    return FileCheck(name=name, seconds=float(sum(p.duration for p in pieces)), pieces=len(pieces),
                     tilt_deg=float(tilt), tilt_source=source, mag=mag, heading_deg=heading,
                     heading_spread_deg=spread, gravity_up=up, acc_norm=norm)


def _read_idol(report: CheckReport) -> None:
    cfg = report.cfg
    try:
        folders = discover(report.root)
    except DataError as err:
        report.problems.append(str(err))
        return
    q_ext = cfg.extrinsic_quaternion()
    pools = []
    for building, split, folder in folders:
        group = GroupCheck(f"building{building}/{split}", building)
        report.groups.append(group)
        try:
            metadata = read_metadata(folder)
            pools.append((building, split, folder, metadata))
        except DataError as err:
            report.problems.append(str(err))
            metadata = {}
        trajectories = []
        for path in sorted(folder.glob("*.feather")):
            group.files += 1
            try:
                meta = trajectory_meta(building, split, path, metadata.get(path.stem))
                pieces = read_idol_file(path, meta, cfg)
            except DataError as err:
                report.problems.append(str(err))
                continue
            trajectories += pieces
            if meta.subject is not None:
                group.subjects.add(meta.subject)
            group.checks.append(_check_file(meta.name, pieces, q_ext, group))
        group.repairs = summarize_repairs(trajectories)
    for building in sorted({p[0] for p in pools}):
        try:
            check_subject_pools(p for p in pools if p[0] == building)
        except DataError as err:
            report.problems.append(str(err))


def _read_broad(report: CheckReport) -> None:
    from idol_lightning.data.broad_reader import read_broad_file

    root = report.root
    files = sorted(root.glob("*.hdf5")) if root.is_dir() else []
    if not files:
        report.problems.append(str(DataError(root, "no BROAD trials (NN_name.hdf5) here" if root.is_dir()
                                             else "folder not found")))
        return
    group = GroupCheck(root.name, None)
    report.groups.append(group)
    for path in files:
        group.files += 1
        try:
            traj = read_broad_file(path)
        except DataError as err:
            report.problems.append(str(err))
            continue
        group.checks.append(_check_file(traj.meta.name, [traj], np.array([1.0, 0.0, 0.0, 0.0]), group))


def _judge(report: CheckReport) -> None:
    """Fill ``problems``, ``recommendations`` and ``notes`` from the numbers."""
    cfg, checks = report.cfg, [c for g in report.groups for c in g.checks]
    if not checks:
        return
    up = float(np.nanmedian([c.gravity_up for c in checks]))
    norm = float(np.nanmedian([c.acc_norm for c in checks]))
    g = L.STANDARD_GRAVITY
    if report.dataset == "idol" and abs(norm - g) > GRAVITY_TOLERANCE:
        report.problems.append(f"{report.root}: the accelerometer reads |acc| = {norm:.3g} m/s² (median) after the "
                               f"reader's conversion, not 9.81: its unit is wrong")
        if min(abs(norm * g - g), abs(norm / g - g)) < GRAVITY_TOLERANCE:  # g read as m/s² or the reverse
            report.recommendations.append(f"data.reader.acc_unit_g={str(not cfg.acc_unit_g).lower()}")
    elif abs(up - g) > GRAVITY_TOLERANCE and abs(up + g) < GRAVITY_TOLERANCE:
        report.problems.append(f"{report.root}: gravity reads {up:+.2f} m/s² up (median) after the reader's "
                               f"conversion, not +9.81: the accelerometer's sign is flipped")
        if report.dataset == "idol":
            report.recommendations.append(f"data.reader.acc_sign={-cfg.acc_sign:+g}")
    elif abs(up - g) > GRAVITY_TOLERANCE:
        report.notes.append(f"gravity reads {up:+.2f} m/s² up (median over files), {norm:.2f} m/s² in norm: the "
                            f"orientation or the accelerometer is off")

    rates = [(t, w) for grp in report.groups for t, w in zip(grp.truth_rates, grp.gyro_rates)]
    report.extrinsic = F.body_rotation_fit(np.concatenate([t for t, _ in rates]), np.concatenate([w for _, w in rates])) \
        if rates else None
    report.candidates = _candidates(cfg, report.dataset)
    fit = report.extrinsic
    if fit is None:
        report.notes.append("extrinsic: too little turning to fit the rig's body rate against the gyroscope")
    else:
        angles = {name: fit.angle_to(R) for name, R in report.candidates.items()}
        best = min((n for n in angles if n != "configured"), key=angles.get, default="configured")
        if angles["configured"] > EXTRINSIC_TOLERANCE_DEG:
            if angles[best] <= EXTRINSIC_TOLERANCE_DEG:
                report.problems.append(f"{report.root}: the configured extrinsic is {angles['configured']:.1f}° from "
                                       f"what the data fit; {best} fits ({angles[best]:.1f}°)")
                report.recommendations.append("data.reader.extrinsic=identity" if best == "identity" else
                                              "data.reader.extrinsic=idol" if best == "R (idol)" else
                                              f"data.reader.extrinsic='{np.round(report.candidates[best], 6).tolist()}'")
            else:
                report.problems.append(f"{report.root}: no extrinsic candidate fits (configured "
                                       f"{angles['configured']:.1f}°, best {best} {angles[best]:.1f}°)")
                report.recommendations.append(f"data.reader.extrinsic='{np.round(fit.R, 6).tolist()}' (the fit)")
        elif report.dataset == "idol" and "R^T" in angles and angles["R^T"] + TRANSPOSE_MARGIN_DEG < angles["R (idol)"] \
                and cfg.extrinsic == "idol":
            report.recommendations.append(f"data.reader.extrinsic='{np.round(report.candidates['R^T'], 6).tolist()}' "
                                          f"(R^T fits {angles['R^T']:.2f}° against R's {angles['R (idol)']:.2f}°; "
                                          f"optional)")

    for group in report.groups:
        votes = group.mag_verdicts()
        if votes["world"] > votes["body"] and votes["world"] >= votes["undecided"]:
            if cfg.mag_frame == "body":
                report.problems.append(f"{report.root}/{group.name}: the magnetometer does not turn with the phone "
                                       f"in {votes['world']} of {sum(votes.values())} files (world-frame readings) "
                                       f"but is read as body-frame")
                rec = "data.reader.mag_frame=world"
                if rec not in report.recommendations and report.dataset == "idol":
                    report.recommendations.append(rec)
        elif votes["undecided"] > votes["body"]:
            report.notes.append(f"{group.name}: the magnetometer-frame test is undecided in {votes['undecided']} of "
                                f"{sum(votes.values())} files (little turning, a disturbed field, or axes unlike "
                                f"the gyroscope's)")
    tilt = float(np.nanmedian([c.tilt_deg for c in checks])) if any(np.isfinite(c.tilt_deg) for c in checks) else 0.0
    if report.dataset == "idol" and tilt > LEVEL_ADVICE_DEG and not cfg.level_world:
        report.recommendations.append(f"data.reader.level_world=true (optional: the world is tilted {tilt:.1f}° on "
                                      f"median; the published frame is the paper's)")
    repaired = [g.name for g in report.groups if g.repairs]
    if repaired:
        report.notes.append(f"the reader repaired files in {len(repaired)} folders (the lines under the table); "
                            f"training with data=idol repairs them the same way (data.reader.validation)")


def check_root(root: Path, dataset: str = "idol", cfg: Optional[IdolReaderConfig] = None) -> CheckReport:
    """Read every file under ``root`` and judge it (module docstring); never raises :class:`DataError`."""
    if dataset not in DATASETS:
        raise ValueError(f"unknown dataset {dataset!r}; choose one of {DATASETS}")
    report = CheckReport(root=Path(root), dataset=dataset, cfg=cfg or IdolReaderConfig())
    if dataset == "broad":
        _read_broad(report)
    else:
        _read_idol(report)
    _judge(report)
    return report


def _f(x: float, digits: int = 1) -> str:
    return "–" if not np.isfinite(x) else f"{x:.{digits}f}"


def print_report(report: CheckReport, console: Optional[Console] = None) -> None:
    """The tables, then the recommended overrides and the blocking problems."""
    console = console or Console()
    if report.groups:
        _print_table(report, console)
    _print_lines(report, console)


def _print_table(report: CheckReport, console: Console) -> None:
    table = Table(title=f"{report.root} ({report.dataset})")
    for header in ("folder", "files", "hours", "subjects", "pieces", "tilt° med/max", "mag frame b/w/?",
                   "extrinsic fit°", "iphoneOrient heading°", "gravity up m/s²"):
        table.add_column(header, justify="left" if header == "folder" else "right")
    for g in report.groups:
        fit = g.fit()
        votes = g.mag_verdicts()
        table.add_row(
            g.name, str(g.files), f"{g.hours:.2f}", ",".join(map(str, sorted(g.subjects))) or "–",
            str(sum(c.pieces for c in g.checks)), f"{_f(g.median('tilt_deg'), 2)} / {_f(g.maximum('tilt_deg'), 2)}",
            f"{votes['body']}/{votes['world']}/{votes['undecided']}",
            "–" if fit is None else f"{fit.angle_to(report.candidates['configured']):.2f} (±{fit.residual_deg:.1f})",
            f"{_f(g.median('heading_deg'))} (±{_f(g.median('heading_spread_deg'))})", _f(g.median("gravity_up"), 2))
    console.print(table)
    console.print("tilt: of the ground-truth world against gravity, per file; mag frame: files whose magnetometer "
                  "(as read) turns with the phone (body) / stays constant (world) / undecided; extrinsic fit: angle "
                  "between the configured extrinsic and the rotation the folder's body rates fit (± rms residual); "
                  "heading: iphoneOrient's world against the ground truth's (± 95th percentile within a file)",
                  highlight=False, soft_wrap=True)
    for g in report.groups:
        for line in g.repairs:
            console.print(f"  {g.name}: {escape(line)}", highlight=False, soft_wrap=True)
    sources = sorted({c.tilt_source for g in report.groups for c in g.checks if c.tilt_source})
    if sources:
        console.print(f"tilt measured from: {', '.join(sources)}", highlight=False)
    mags = [c.mag for g in report.groups for c in g.checks if np.isfinite(c.mag.explained)]
    if mags:
        console.print(f"magnetometer test (median over files): explained {np.median([m.explained for m in mags]):.2f}, "
                      f"turning field {np.median([m.turning_field_uT for m in mags]):.1f} µT, change "
                      f"{np.median([m.change_uT_s for m in mags]):.1f} µT/s while turning", highlight=False)
    if report.extrinsic is not None:
        angles = ", ".join(f"{name} {report.extrinsic.angle_to(R):.2f}°" for name, R in report.candidates.items())
        console.print(f"extrinsic (all folders, {report.extrinsic.spans} spans of 0.1 s, residual "
                      f"{report.extrinsic.residual_deg:.2f}° rms): the fit is {angles} from the candidates",
                      highlight=False, soft_wrap=True)


def _print_lines(report: CheckReport, console: Console) -> None:
    for note in report.notes:
        console.print(f"note: {escape(note)}", highlight=False, soft_wrap=True)
    for rec in report.recommendations:
        console.print(f"recommended: {escape(rec)}", highlight=False, soft_wrap=True)
    for problem in report.problems:
        console.print(f"[red]problem:[/red] {escape(problem)}", highlight=False, soft_wrap=True)
    console.print("[green]usable[/green]" if report.ok else f"[red]{len(report.problems)} blocking problems[/red]")
