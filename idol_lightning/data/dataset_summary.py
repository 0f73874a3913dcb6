"""``idol-data validate``: read a whole data root, collect what is there and every problem.

Unlike the ``read_*_root`` functions, which stop at the first bad file, :func:`summarize_root`
reads everything and lists one error per bad file or folder. ``dataset="idol"`` reads the IDOL
layout (one group per ``building{b}/{split}/`` folder), ``"broad"`` a folder of BROAD trials.
"""
from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from idol_lightning.data.broad_reader import read_broad_file
from idol_lightning.data.clipping import detect_clipping
from idol_lightning.data.idol_reader import (
    IdolReaderConfig,
    check_subject_pools,
    discover,
    read_idol_file,
    read_metadata,
    trajectory_meta,
)
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.validation import DataError

DATASETS = ("idol", "broad")
CALIBRATION_STRIDE = 10  # samples: the calibration check fits on every 10th sample (0.1 s at 100 Hz)
MAX_REPAIRS_SHOWN = 20


@dataclass
class GroupSummary:
    """One folder: ``building{b}/{split}`` for IDOL, the trial folder for BROAD."""

    name: str
    folder: Path
    files: int = 0
    trajectories: int = 0  # more than files where the policy split recordings
    subjects: set[int] = field(default_factory=set)
    seconds: float = 0.0
    rates: list[float] = field(default_factory=list)  # Hz, one per trajectory
    repairs: int = 0
    errors: int = 0
    # Magnetometer samples (µT, every CALIBRATION_STRIDE-th) that training's calibration fit would use.
    mag: list[np.ndarray] = field(default_factory=list, repr=False)

    @property
    def hours(self) -> float:
        return self.seconds / 3600.0


@dataclass
class Summary:
    """What a root holds, the repairs made while reading it, and every error found."""

    root: Path
    dataset: str = "idol"
    groups: list[GroupSummary] = field(default_factory=list)
    repairs: list[tuple[str, str]] = field(default_factory=list)  # (trajectory name, note)
    errors: list[str] = field(default_factory=list)  # DataError messages (each starts with a path)
    warnings: list[str] = field(default_factory=list)  # usable, but not as intended (e.g. a sphere calibration)
    # (file, clipped samples, samples, description) per trajectory with accelerometer saturation
    clipping: list[tuple[str, int, int, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.errors

    def add(self, group: GroupSummary, trajectories: list[Trajectory]) -> None:
        """Count one file's trajectories into ``group``."""
        for tr in trajectories:
            group.trajectories += 1
            group.seconds += len(tr) / tr.rate
            group.rates.append(tr.rate)
            group.repairs += len(tr.repairs)
            if tr.meta.subject is not None:
                group.subjects.add(tr.meta.subject)
            if tr.meta.calibration is not None:  # training fits on the marked segments where there are any
                group.mag.append(tr.mag[(tr.t >= tr.meta.calibration[0]) & (tr.t <= tr.meta.calibration[1])])
            else:
                group.mag.append(tr.mag[::CALIBRATION_STRIDE])
            self.repairs += [(tr.meta.name, note) for note in tr.repairs]
            clipped = detect_clipping(tr.acc)
            if clipped.count:
                self.clipping.append((str(tr.meta.source), clipped.count, len(tr), clipped.describe()))

    def fail(self, group: Optional[GroupSummary], err: DataError) -> None:
        self.errors.append(str(err))
        if group is not None:
            group.errors += 1


def summarize_root(root: Path, dataset: str = "idol", cfg: Optional[IdolReaderConfig] = None,
                   allowed_subjects: Collection[int] | None = None) -> Summary:
    """Read every trajectory under ``root``; never raises :class:`DataError`, collects them.

    ``cfg`` and ``allowed_subjects`` apply to ``dataset="idol"``.
    """
    if dataset not in DATASETS:
        raise ValueError(f"unknown dataset {dataset!r}; choose one of {DATASETS}")
    summary = Summary(root=Path(root), dataset=dataset)
    if dataset == "broad":
        _summarize_broad(summary)
    else:
        _summarize_idol(summary, cfg, allowed_subjects)
    _check_calibration(summary)
    return summary


def _check_calibration(summary: Summary) -> None:
    """Fit the magnetometer calibration training would fit on each folder (the ellipsoid, else the
    hard-iron sphere): no fit is an error, the sphere a warning."""
    from idol_lightning.calibration.magnetometer import MIN_SAMPLES, fit_calibration

    for group in summary.groups:
        if not group.mag:
            continue
        samples = np.concatenate(group.mag)
        samples = samples[np.isfinite(samples).all(axis=1)]
        if len(samples) < MIN_SAMPLES:  # too short to be a recording; the other checks say so
            continue
        try:
            _, kind = fit_calibration(samples)
        except ValueError as err:
            summary.fail(group, DataError(group.folder, f"magnetometer calibration: {err} (training with "
                                                        f"data.calibration=auto would stop; data.calibration=none "
                                                        f"uses the raw readings)"))
            continue
        if kind != "ellipsoid":
            summary.warnings.append(f"{group.folder}: magnetometer calibration falls back to a {kind}")


def _summarize_idol(summary: Summary, cfg: Optional[IdolReaderConfig], allowed_subjects: Collection[int] | None) -> None:
    try:
        folders = discover(summary.root)
    except DataError as err:
        summary.fail(None, err)
        return
    pools = []
    for building, split, folder in folders:
        group = GroupSummary(f"building{building}/{split}", folder)
        summary.groups.append(group)
        try:
            metadata = read_metadata(folder, allowed_subjects)
            pools.append((building, split, folder, metadata))
        except DataError as err:  # still check each file, without subject or calibration
            summary.fail(group, err)
            metadata = {}
        for path in sorted(folder.glob("*.feather")):
            group.files += 1
            try:
                meta = trajectory_meta(building, split, path, metadata.get(path.stem))
                summary.add(group, read_idol_file(path, meta, cfg))
            except DataError as err:
                summary.fail(group, err)
    for building in sorted({p[0] for p in pools}):
        try:
            check_subject_pools(p for p in pools if p[0] == building)
        except DataError as err:
            summary.fail(None, err)


def _summarize_broad(summary: Summary) -> None:
    root = summary.root
    files = sorted(root.glob("*.hdf5")) if root.is_dir() else []
    if not files:
        summary.fail(None, DataError(root, "no BROAD trials (NN_name.hdf5) here" if root.is_dir() else "folder not found"))
        return
    group = GroupSummary(root.name, root)
    summary.groups.append(group)
    for path in files:
        group.files += 1
        try:
            summary.add(group, [read_broad_file(path)])
        except DataError as err:
            summary.fail(group, err)


def print_summary(summary: Summary, console: Optional[Console] = None) -> None:
    """Print the per-folder table, the repairs (first few) and all errors."""
    console = console or Console()
    table = Table(title=f"{summary.dataset.upper()} data in {summary.root}")
    for header in ("folder", "files", "traj", "subjects", "hours", "Hz", "repairs", "errors"):
        table.add_column(header, justify="left" if header in ("folder", "subjects") else "right",
                         no_wrap=header != "subjects")
    for g in summary.groups:
        low, high = (min(g.rates), max(g.rates)) if g.rates else (0.0, 0.0)
        rates = "-" if not g.rates else f"{low:.1f}" if high - low < 0.05 else f"{low:.1f}-{high:.1f}"
        subjects = ",".join(str(s) for s in sorted(g.subjects)) or "-"
        table.add_row(escape(g.name), str(g.files), str(g.trajectories), subjects, f"{g.hours:.3f}", rates,
                      str(g.repairs), f"[red]{g.errors}[/red]" if g.errors else "0")
    if summary.groups:
        console.print(table)
    if summary.repairs:
        console.print(f"[yellow]{len(summary.repairs)} repairs:[/yellow]")
        for name, note in summary.repairs[:MAX_REPAIRS_SHOWN]:
            console.print(f"  {name}: {note}", markup=False, highlight=False)
        if len(summary.repairs) > MAX_REPAIRS_SHOWN:
            console.print(f"  ... and {len(summary.repairs) - MAX_REPAIRS_SHOWN} more")
    if summary.clipping:
        console.print(f"[yellow]accelerometer clipping:[/yellow] {sum(c[1] for c in summary.clipping)} samples in "
                      f"{len(summary.clipping)} file{'s' if len(summary.clipping) != 1 else ''} (saturation "
                      f"plateaus; docs/data.md):", highlight=False)
        for source, _, _, description in summary.clipping:
            console.print(f"  {source}: {description}", markup=False, highlight=False, soft_wrap=True)
    for warning in summary.warnings:
        console.print(f"[yellow]warning:[/yellow] {escape(warning)}", highlight=False, soft_wrap=True)
    for error in summary.errors:
        console.print(f"[red]error:[/red] {escape(error)}", highlight=False, soft_wrap=True)
    console.print("[green]OK[/green]" if summary.ok else f"[red]{len(summary.errors)} errors[/red]")
