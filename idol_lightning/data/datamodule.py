"""LightningDataModule for the orientation task on IDOL-layout roots (real or simulated) and BROAD.

Selection: ``buildings`` and the ``fit_splits``/``test_splits`` folders (the ``building`` and
``subjects`` config groups set them). When a split is used both to fit and to test (buildings 2
and 3 have no ``train/`` folder), its *recordings* are divided deterministically by name: every
``round(1 / test_fraction)``-th goes to test (at least one of two or more). Validation recordings are
taken the same way from the fit set. Files that are pieces of one recording (metadata ``source``, the
pieces a reader split a file into; without ``source``, files of one subject where one starts within
:data:`CONTIGUOUS_S` of the other's end, never files that merely start at the same time) always land
on the same side, so validation is not optimistic. ``setup`` logs the validation set's size (files,
minutes) and warns below :data:`MIN_VALIDATION_MIN`. An
empty validation or test split stops the run in ``setup``, naming the split and what to change
(``val_fraction=0`` asks for no validation split: the first fit trajectory is validated then).
The magnetometer calibration (ellipsoid fit) is fitted once per building on the
fit trajectories (their calibration segments where the metadata marks them, else all their
samples), applied to every trajectory of that building, and saved in the checkpoint through
``state_dict`` so that inference on new files uses the same calibration. With
``calibration="recording"`` each trajectory is calibrated from its own readings instead
(:class:`~idol_lightning.calibration.per_recording.RecordingCalibrator`, options
``recording_calibration``): right when the recordings come from different phones; the checkpoint
then records the mode and its options, so that inference calibrates each new file itself.
``augmentation`` (default off) turns and time-warps the training windows, and those only
(:mod:`~idol_lightning.data.orientation_augmentation`).
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Literal, Optional, Sequence

import lightning as L
import numpy as np
from omegaconf import DictConfig, ListConfig, OmegaConf
from torch.utils.data import DataLoader

from idol_lightning.calibration.magnetometer import MagCalibration, fit_calibration
from idol_lightning.calibration.per_recording import RecordingCalibrator
from idol_lightning.config_schema import ConfigError
from idol_lightning.data.features import orientation_inputs, valid_orientation_mask
from idol_lightning.data.orientation_augmentation import (
    AugmentationConfig,
    AugmentationSampler,
    AugmentedWindowDataset,
    SiteField,
    fill_truth_gaps,
)
from idol_lightning.data.stateful_windows import StatefulWindowDataset, StatefulWindowSampler
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.validation import DataError
from idol_lightning.data.windows import TrajectoryDataset, WindowDataset, collate_single

log = logging.getLogger(__name__)


def _plain(value: Any) -> Any:
    """OmegaConf containers → plain lists and dicts; anything else unchanged."""
    return OmegaConf.to_container(value, resolve=True) if isinstance(value, (DictConfig, ListConfig)) else value


#: ``calibration`` values: one fit per building on the fit recordings' calibration segments where any
#: has one (``auto``) or on all their samples (``all``); each recording from its own readings
#: (``recording``); raw readings / 50 µT (``none``).
CALIBRATION_MODES = ("auto", "all", "recording", "none")
#: s; files of one subject whose recordings follow each other within this are pieces of one recording.
CONTIGUOUS_S = 1.0
#: min; a validation set shorter than this gets a warning (the EKF and checkpoints are chosen on it).
MIN_VALIDATION_MIN = 5.0


def _follows(a: Trajectory, b: Trajectory) -> bool:
    """True when ``b`` starts within :data:`CONTIGUOUS_S` of ``a``'s end and after ``a``'s start
    (equal starts are not contiguity: many datasets start every file at t = 0)."""
    return abs(b.t[0] - a.t[-1]) < CONTIGUOUS_S and b.t[0] - a.t[0] >= CONTIGUOUS_S


def _same_recording(a: Trajectory, b: Trajectory) -> bool:
    """Whether ``a`` and ``b`` are pieces of one recording: one file split by the reader; where the
    metadata gives ``source`` (for either), that alone; else files of one subject where one
    follows the other (:func:`_follows`)."""
    if a.meta.source == b.meta.source:
        return True
    if a.meta.recording is not None or b.meta.recording is not None:
        return a.meta.recording == b.meta.recording
    return a.meta.subject is not None and a.meta.subject == b.meta.subject and (_follows(a, b) or _follows(b, a))


def _recordings(trajectories: list[Trajectory]) -> list[list[Trajectory]]:
    """Group ``trajectories`` into recordings (see the module docstring), sorted by first name."""
    parent = list(range(len(trajectories)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, a in enumerate(trajectories):
        for j in range(i):
            b = trajectories[j]
            if a.meta.building == b.meta.building and _same_recording(a, b):
                parent[find(i)] = find(j)
    groups: dict[int, list[Trajectory]] = {}
    for i, traj in enumerate(trajectories):
        groups.setdefault(find(i), []).append(traj)
    return sorted((sorted(g, key=lambda t: t.meta.name) for g in groups.values()), key=lambda g: g[0].meta.name)


def _every_kth(items: list[Trajectory], fraction: float) -> tuple[list[Trajectory], list[Trajectory]]:
    """Split ``items`` by recording into (rest, every k-th recording) with ``k = round(1 / fraction)``;
    at least one recording is picked from two or more; deterministic."""
    recordings = _recordings(items)
    if fraction <= 0 or len(recordings) < 2:
        return list(items), []
    k = max(2, int(round(1.0 / fraction)))
    chosen = {i for i in range(len(recordings)) if i % k == k - 1} or {len(recordings) - 1}
    picked = [t for i, group in enumerate(recordings) if i in chosen for t in group]
    rest = [t for i, group in enumerate(recordings) if i not in chosen for t in group]
    return rest, picked


class OrientationDataModule(L.LightningDataModule):
    """Windows of ``[a, ω, B̃] → q_gt`` for training; whole trajectories for validation and test.

    ``sampling`` chooses the training windows: ``random`` (windows of ``window`` samples every
    ``stride``, shuffled), or ``stateful`` (non-overlapping windows that each batch row takes in
    trajectory order, with a ``reset`` flag per row, for truncated back-propagation through time with
    the LSTM state carried between batches: :mod:`~idol_lightning.data.stateful_windows`; ``stride``
    unused). ``seed`` fixes the stateful order per epoch (the random order is
    :class:`~idol_lightning.utils.resumable_sampler.DeterministicResume`'s, from the same run seed).

    ``augmentation`` (``{yaw: bool, time_warp: [s_min, s_max] | null}``, None: off) augments the
    training windows (random sampling only): each turned about the vertical with the building and/or
    played at a random speed, drawn from ``(seed, epoch, window)``
    (:mod:`~idol_lightning.data.orientation_augmentation`); validation and test are never augmented.
    """

    def __init__(
        self,
        root: Optional[str],
        dataset: str = "idol",
        buildings: Sequence[Optional[int]] = (1,),
        fit_splits: Sequence[str] = ("train",),
        test_splits: Sequence[str] = ("known",),
        fit_trials: Optional[Sequence[str]] = None,
        test_trials: Optional[Sequence[str]] = None,
        test_fraction: float = 0.3,
        val_fraction: float = 0.2,
        window: int = 400,
        stride: int = 200,
        batch_size: int = 64,
        num_workers: int = 0,
        pin_memory: bool = False,
        sampling: Literal["random", "stateful"] = "random",
        seed: int = 0,
        simulate: Optional[dict] = None,
        reader: Optional[dict] = None,
        calibration: Literal["auto", "all", "recording", "none"] = "auto",
        recording_calibration: Optional[dict] = None,
        augmentation: Optional[dict] = None,
    ) -> None:
        super().__init__()
        if root is None:
            raise ValueError("data.root is not set: pass data.root=/path/to/idol (the IDOL dataset, Zenodo "
                             "record 4484093) or create one with `idol-data simulate --preset mini --out DIR`")
        if sampling not in ("random", "stateful"):
            raise ValueError(f"data.sampling must be 'random' or 'stateful', got {sampling!r}")
        if calibration not in (*CALIBRATION_MODES, "checkpoint"):  # checkpoint: JointDataModule's
            raise ConfigError(f"data.calibration={calibration!r}: choose one of {', '.join(CALIBRATION_MODES)}")
        recording_calibration = _plain(recording_calibration)
        augmentation = _plain(augmentation)
        self._augmentation = AugmentationConfig.from_dict(augmentation)
        if self._augmentation.enabled and sampling != "random":
            raise ConfigError(f"data.augmentation needs data.sampling=random (got {sampling!r}: the stateful "
                              f"order carries the LSTM state between consecutive windows, which a per-window "
                              f"turn or speed would break)")
        self._recording = RecordingCalibrator.from_dict(recording_calibration)
        self._recording_calibrations: dict[str, MagCalibration] = {}  # calibration=recording's, by trajectory name
        # Plain containers only, so checkpoints load with torch's weights_only (Hydra passes OmegaConf ones).
        buildings, fit_splits, test_splits = _plain(buildings), _plain(fit_splits), _plain(test_splits)
        fit_trials, test_trials, simulate, reader = _plain(fit_trials), _plain(test_trials), _plain(simulate), _plain(reader)
        self.save_hyperparameters(logger=False)
        self.root = Path(root)
        self.calibrations: dict[str, MagCalibration] = {}
        self.fit_trajectories: list[Trajectory] = []
        self.val_trajectories: list[Trajectory] = []
        self.test_trajectories: list[Trajectory] = []
        self._train_set: Optional[WindowDataset] = None
        self._train_batch_size: Optional[int] = None  # set_train_window's; None: hparams.batch_size
        self.site_field: Optional[SiteField] = None  # augmentation's γ and e, estimated on the fit trajectories
        self._train_truths: Optional[list[np.ndarray]] = None  # augmentation's truth per fit trajectory, gaps filled
        self._loaded = False

    # ----------------------------------------------------------------------------- loading
    def prepare_data(self) -> None:
        """Simulate the dataset when ``simulate`` is configured and the root does not exist yet (once, also
        when several trainings start together on a fresh root: :func:`simulate_if_absent`)."""
        sim = self.hparams.simulate
        if sim and not (self.root.exists() and any(self.root.iterdir())):
            from idol_lightning.data.simulator import simulate_if_absent

            phones, field, api = sim.get("phones", "single"), sim.get("field", "dipoles"), sim.get("api", "vqf")
            site, north, carry = sim.get("site", "default"), sim.get("north", "random"), sim.get("carry", "texting")
            log.info("simulating preset %s (seed %s, phones %s, field %s, api %s, site %s, north %s, carry %s) into %s",
                     sim["preset"], sim.get("seed", 0), phones, field, api, site, north, carry, self.root)
            simulate_if_absent(self.root, preset=sim["preset"], seed=int(sim.get("seed", 0)), phones=phones,
                               field=field, api=api, site=site, north=north, carry=carry)

    def _read(self, splits: Sequence[str], trials: Optional[Sequence[str]]) -> list[Trajectory]:
        if self.hparams.dataset == "broad":
            from idol_lightning.data.broad_reader import read_broad_root

            return read_broad_root(self.root, trials=list(trials) if trials else None)
        from idol_lightning.data.idol_reader import IdolReaderConfig, read_idol_root

        cfg = IdolReaderConfig(**(self.hparams.reader or {}))
        return read_idol_root(self.root, buildings=list(self.hparams.buildings), splits=list(splits), cfg=cfg)

    def setup(self, stage: Optional[str] = None) -> None:
        if self._loaded:
            return
        hp = self.hparams
        fit_pool = self._read(hp.fit_splits, hp.fit_trials)
        test_pool = self._read(hp.test_splits, hp.test_trials)
        fit_names = {t.meta.name for t in fit_pool}
        shared = [t for t in test_pool if t.meta.name in fit_names]
        fit_only = [t for t in fit_pool if t.meta.name not in {s.meta.name for s in shared}]
        shared_fit, shared_test = _every_kth(shared, hp.test_fraction)
        self.test_trajectories = [t for t in test_pool if t.meta.name not in fit_names] + shared_test
        fit, self.val_trajectories = _every_kth(fit_only + shared_fit, hp.val_fraction)
        self.fit_trajectories = fit
        self._check_splits(fit_pool, test_pool)
        self._log_validation_size()
        self._loaded = True
        if stage in ("fit", "validate", None):
            self._train_set = WindowDataset(self._arrays(fit), window=hp.window, stride=hp.stride)
            log.info("fit %d, val %d, test %d trajectories; %d training windows", len(fit),
                     len(self.val_trajectories), len(self.test_trajectories), len(self._train_set))

    def _log_validation_size(self) -> None:
        """Log the validation set's files, recordings and minutes; warn below :data:`MIN_VALIDATION_MIN`."""
        val = self.val_trajectories
        if not val:
            return
        minutes = sum(float(t.t[-1] - t.t[0]) for t in val) / 60.0
        message = (f"validation set: {len(val)} files, {len(_recordings(val))} recordings, "
                   f"{minutes:.1f} min")
        if minutes < MIN_VALIDATION_MIN:
            log.warning("%s: below %.0f min, so checkpoint and EKF choices rest on little data "
                        "(raise data.val_fraction or add recordings)", message, MIN_VALIDATION_MIN)
        else:
            log.info(message)

    def _check_splits(self, fit_pool: list[Trajectory], test_pool: list[Trajectory]) -> None:
        """Raise :class:`DataError` naming the empty split (fit, validation, test) and what to change."""
        hp = self.hparams
        where = (f"trials {list(hp.fit_trials or [])} / {list(hp.test_trials or [])}" if hp.dataset == "broad"
                 else f"buildings {list(hp.buildings)}, fit folders {list(hp.fit_splits)}, "
                      f"test folders {list(hp.test_splits)}")
        more = "add recordings, or simulate a larger preset (data.simulate.preset=mini)"
        counts = (f"{len(_recordings(fit_pool))} fit and {len(_recordings(test_pool))} test recordings "
                  f"({where})")
        if not self.fit_trajectories:
            raise DataError(self.root, f"the fit split is empty: {counts}; {more}")
        if hp.val_fraction > 0 and not self.val_trajectories:
            raise DataError(self.root, f"the validation split is empty: {counts}; validation takes every "
                                       f"{max(2, round(1 / hp.val_fraction))}th fit recording "
                                       f"(data.val_fraction={hp.val_fraction}) and needs at least 2 of them; "
                                       f"{more}, or set data.val_fraction=0 to validate on a fit recording")
        if not self.test_trajectories:
            raise DataError(self.root, f"the test split is empty: {counts}; a folder used to fit and to test "
                                       f"gives a share of its recordings to test (data.test_fraction="
                                       f"{hp.test_fraction}) and needs at least 2; {more}, or test on another "
                                       f"folder (subjects=unknown)")

    # ---------------------------------------------------------------------- calibration
    @staticmethod
    def _calibration_key(traj: Trajectory) -> str:
        return f"{traj.meta.dataset}/building{traj.meta.building}"

    def _fit_calibrations(self, trajectories: list[Trajectory]) -> dict[str, MagCalibration]:
        """One ellipsoid fit per building: on the calibration segments of its fit trajectories
        when any has one (``calibration=auto``), else on all their samples."""
        if self.hparams.calibration == "none":
            return {}
        groups: dict[str, list[Trajectory]] = {}
        for traj in trajectories:
            groups.setdefault(self._calibration_key(traj), []).append(traj)
        out = {}
        for key, group in groups.items():
            marked = [t for t in group if t.meta.calibration is not None]
            parts = []
            if marked and self.hparams.calibration == "auto":
                for traj in marked:
                    t0, t1 = traj.meta.calibration
                    parts.append(traj.mag[(traj.t >= t0) & (traj.t <= t1)])
            else:
                parts = [traj.mag for traj in group]
            samples = np.concatenate(parts)
            try:
                out[key], kind = fit_calibration(samples[np.isfinite(samples).all(axis=1)])
            except ValueError as err:
                raise DataError(self.root, f"magnetometer calibration of {key} from its fit recordings: {err}; "
                                           f"set data.calibration=none to use the raw readings") from None
            source = "calibration segments" if marked and self.hparams.calibration == "auto" else "all samples"
            if kind == "ellipsoid":
                log.info("magnetometer calibration %s: ellipsoid from %d samples (%s)", key, len(samples), source)
            else:
                log.warning("magnetometer calibration %s from %d samples (%s): %s", key, len(samples), source, kind)
        return out

    def _recording_calibration(self, traj: Trajectory) -> MagCalibration:
        """``calibration=recording``: ``traj``'s calibration from its own readings (fitted once per trajectory)."""
        name = traj.meta.name
        if name not in self._recording_calibrations:
            self._recording_calibrations[name], how = self._recording.fit(traj)
            log.info("magnetometer calibration %s: %s", name, how)
        return self._recording_calibrations[name]

    def calibrate(self, traj: Trajectory) -> np.ndarray:
        """Calibrated magnetometer of ``traj`` (unit sphere), with the calibration of its building, or
        (``calibration=recording``) its own.

        Building calibrations come from a checkpoint (``load_state_dict``) or are fitted on the fit
        trajectories at first use.
        """
        if self.hparams.calibration == "none":
            return traj.mag / 50.0
        if self.hparams.calibration == "recording":
            return np.asarray(self._recording_calibration(traj).apply(traj.mag))
        if not self.calibrations:
            self.calibrations = self._fit_calibrations(self.fit_trajectories)
        key = self._calibration_key(traj)
        if key not in self.calibrations:
            raise KeyError(f"{traj.meta.source}: no magnetometer calibration for {key}; "
                           f"calibrations exist for {sorted(self.calibrations)}")
        return np.asarray(self.calibrations[key].apply(traj.mag))

    def state_dict(self) -> dict[str, Any]:
        """The building calibrations; with ``calibration=recording`` also ``"recording"``, the
        :class:`RecordingCalibrator` options inference calibrates each new file with."""
        state: dict[str, Any] = {"calibrations": {k: c.to_dict() for k, c in self.calibrations.items()}}
        if self.hparams.calibration == "recording":
            state["recording"] = self._recording.to_dict()
        return state

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.calibrations = {k: MagCalibration.from_dict(v) for k, v in state_dict["calibrations"].items()}

    # ------------------------------------------------------------------------- datasets
    def _arrays(self, trajectories: list[Trajectory]) -> dict[str, list[np.ndarray]]:
        xs, qs, masks, dts = [], [], [], []
        for traj in trajectories:
            valid = valid_orientation_mask(traj)
            x = orientation_inputs(traj, self.calibrate(traj))
            valid &= np.isfinite(x).all(axis=1)
            q = np.where(valid[:, None], traj.q_gt, np.array([1.0, 0.0, 0.0, 0.0])).astype(np.float32)
            xs.append(np.nan_to_num(x))
            qs.append(q)
            masks.append(valid)
            dts.append(np.diff(traj.t, prepend=traj.t[0]).astype(np.float32))  # s, dt[k] = t_k − t_{k−1}
        return {"x": xs, "q": qs, "mask": masks, "dt": dts}

    def _whole(self, trajectories: list[Trajectory]) -> TrajectoryDataset:
        return TrajectoryDataset([t.meta.name for t in trajectories], [t.t for t in trajectories],
                                 self._arrays(trajectories))

    @property
    def train_set(self) -> WindowDataset:
        if self._train_set is None:
            raise RuntimeError("call setup() first")
        return self._train_set

    def set_train_window(self, window: int, batch_size: Optional[int] = None) -> None:
        """Serve training windows of ``window`` samples in batches of ``batch_size`` (None: the configured
        ``batch_size``) from the next ``train_dataloader()`` on; the arrays are re-indexed, not copied.

        Raises ``ValueError`` (the window unchanged) when no fit trajectory is ``window`` samples long.
        """
        previous = self.train_set.window
        self.train_set.set_window(window)
        if len(self.train_set) == 0:
            self.train_set.set_window(previous)
            raise ValueError(f"training window of {window} samples: no fit trajectory is that long "
                             f"(the longest has {int(self.train_set.lengths.max(initial=0))} samples)")
        self._train_batch_size = batch_size

    def train_dataloader(self) -> DataLoader:
        hp = self.hparams
        batch_size = hp.batch_size if self._train_batch_size is None else self._train_batch_size
        if hp.sampling == "stateful":
            return self._stateful_loader(batch_size)
        if self._augmentation.enabled:
            return self._augmented_loader(batch_size)
        return DataLoader(self.train_set, batch_size=batch_size, shuffle=True, drop_last=False,
                          num_workers=hp.num_workers, pin_memory=hp.pin_memory,
                          persistent_workers=hp.num_workers > 0)

    def _stateful_loader(self, batch_size: int) -> DataLoader:
        """``sampling=stateful``: consecutive non-overlapping windows per batch row, with ``reset``
        (:mod:`~idol_lightning.data.stateful_windows`); one process only."""
        hp = self.hparams
        if self.trainer is not None and self.trainer.world_size > 1:
            raise ValueError(f"data.sampling=stateful runs in one process, not {self.trainer.world_size} "
                             f"(use trainer=cpu or gpu, or data.sampling=random)")
        windows = self.train_set
        sampler = StatefulWindowSampler(windows.lengths, windows.window, batch_size, seed=hp.seed)
        log.info("stateful training: %d rows × %d batches of %d-sample windows (a row follows up to %d samples)",
                 sampler.rows, sampler.steps, windows.window, sampler.steps * windows.window)
        return DataLoader(StatefulWindowDataset(windows), batch_size=sampler.rows, sampler=sampler, drop_last=False,
                          num_workers=hp.num_workers, pin_memory=hp.pin_memory,
                          persistent_workers=hp.num_workers > 0)

    def _augmented_loader(self, batch_size: int) -> DataLoader:
        """``augmentation``: the training windows augmented, in :class:`AugmentationSampler`'s order (the
        ``(seed, epoch)`` order of the plain loader under DeterministicResume, each index tagged with
        its epoch)."""
        hp = self.hparams
        if self._train_truths is None:
            self._train_truths = [fill_truth_gaps(t.q_gt, t.gyr, t.t) for t in self.fit_trajectories]
            self.site_field = SiteField.estimate(self.train_set.arrays["x"], [t.q_gt for t in self.fit_trajectories])
            log.info("orientation augmentation (yaw %s, time warp %s) on %d fit trajectories; site estimated from "
                     "them: %s", self._augmentation.yaw, self._augmentation.time_warp, len(self.fit_trajectories),
                     self.site_field.describe())
        dataset = AugmentedWindowDataset(self.train_set, self._train_truths, self.site_field, self._augmentation,
                                         seed=hp.seed)
        return DataLoader(dataset, batch_size=batch_size, sampler=AugmentationSampler(len(dataset), hp.seed),
                          drop_last=False, num_workers=hp.num_workers, pin_memory=hp.pin_memory,
                          persistent_workers=hp.num_workers > 0)

    def _whole_loader(self, trajectories: list[Trajectory]) -> DataLoader:
        return DataLoader(self._whole(trajectories), batch_size=1, shuffle=False, collate_fn=collate_single,
                          num_workers=0)

    def val_dataloader(self) -> DataLoader:
        return self._whole_loader(self.val_trajectories or self.fit_trajectories[:1])

    def test_dataloader(self) -> DataLoader:
        return self._whole_loader(self.test_trajectories)
