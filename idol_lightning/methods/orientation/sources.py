"""Orientation sources: the orientation that rotates the IMU into the world frame for a position model.

Every position method (IDOL's position net, PDR, the learned baselines) takes its world frame from
one of these, chosen by the Hydra group ``orientation`` (``conf/orientation/{ground_truth,api,learned}.yaml``):

- :class:`GroundTruthOrientation`: ``q_gt``, the rig's orientation (the upper bound of Table 4).
- :class:`ApiOrientation`: the phone's own estimate ``q_api``, which lives in its own reference
  frame (an arbitrary heading). It is brought into the ground truth's frame the way a deployed
  system could: one heading offset fitted on the first ``align_s`` seconds of the trajectory (the
  initial pose every method is given), never on the whole trajectory. ``align_s=null`` fits it on
  the whole trajectory instead: an oracle that Table 1 uses for scoring orientation, allowed here
  only as an explicitly named extra row (``api_oracle``), never as a method's input by default.
- :class:`LearnedOrientation`: OrientNet (+ an EKF variant) from an orientation checkpoint; absolute
  in the building's frame, so it needs no alignment. The variant is a method of
  ``conf/methods/orientation.yaml`` (``orientnet``, ``orientnet_ekf``, ``orientnet_ekf_tuned``,
  ``orientnet_ekf_bias``); tuned variants are tuned on held-out *training* trajectories by
  :meth:`OrientationSource.prepare` (never on test data).

A source is called on a :class:`~idol_lightning.data.trajectory.Trajectory` and returns
``q (N, 4)``, device → the ground truth's world frame (z up), scalar first.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.orientation_source import GroundTruthOrientation, OrientationSource  # noqa: F401 (re-exported)
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.data.validation import DataError
from idol_lightning.metrics import heading_offset

log = logging.getLogger(__name__)

# Learned orientations already computed in this process, shared by every LearnedOrientation (a table
# builds one per method row; Table 4 has four rows on the same OrientNet): the tuned method per
# (variant, checkpoint, its mtime, validation trajectories) and its output per trajectory.
_TUNED: dict[tuple, Any] = {}
_ORIENTATIONS: dict[tuple, np.ndarray] = {}


class ApiOrientation(OrientationSource):
    """The phone's orientation ``q_api``, rotated about the vertical by one heading offset.

    ``align_s`` (s): the offset is the circular mean of the heading difference to the ground truth
    over the first ``align_s`` seconds (the known initial pose); None fits it on the whole
    trajectory (an oracle, for an explicitly named extra row only).
    """

    def __init__(self, align_s: Optional[float] = 5.0, name: str = "api") -> None:
        if align_s is not None and not align_s > 0:
            raise ConfigError(f"orientation.align_s must be > 0 s or null, got {align_s}")
        self.align_s = None if align_s is None else float(align_s)
        self.name = name

    def unavailable(self, traj: Trajectory) -> Optional[str]:
        if traj.q_api is None:
            return "the trajectory has no API orientation (q_api)"
        if traj.q_gt is None:
            return "the initial heading needs the ground-truth orientation at the start (q_gt)"
        return None

    def orientation(self, traj: Trajectory) -> np.ndarray:
        from idol_lightning.geometry import from_yaw, quat_mul

        window = np.ones(len(traj), dtype=bool)
        if self.align_s is not None:
            window = traj.t <= traj.t[0] + self.align_s
        window &= np.isfinite(traj.q_gt).all(axis=1) & np.isfinite(traj.q_api).all(axis=1)
        if not window.any():
            raise DataError(traj.meta.source, f"no finite ground-truth and API orientation in the first "
                                              f"{self.align_s} s to fit the initial heading on")
        psi = float(heading_offset(traj.q_api, traj.q_gt, window))
        return quat_mul(np.broadcast_to(from_yaw(np.array(psi)), traj.q_api.shape).copy(), traj.q_api)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "align_s": self.align_s}


class LearnedOrientation(OrientationSource):
    """OrientNet + an EKF variant from an orientation checkpoint.

    ``checkpoint``: an OrientNet checkpoint (``<run>/checkpoints/epoch_*.ckpt``); None takes the best
    checkpoint of the run under ``runs_dir`` trained in the trajectory's building (what
    ``make table1`` trains), and fails with a message saying how to make one when there is none.
    ``variant``: the key of a method in ``conf/methods/orientation.yaml`` (``methods_config``).
    """

    def __init__(self, checkpoint: Optional[str] = None, variant: str = "orientnet_ekf_bias",
                 runs_dir: Optional[str] = None, methods_config: Optional[str] = None,
                 name: str = "learned") -> None:
        from idol_lightning.runs import DEFAULT_METHODS, load_methods_config

        self.checkpoint = None if checkpoint in (None, "") else str(checkpoint)
        if self.checkpoint is not None and not Path(self.checkpoint).is_file():
            raise ConfigError(f"orientation.checkpoint={self.checkpoint}: no such file")
        self.runs_dir = None if runs_dir is None else Path(runs_dir)
        self.methods_path = Path(methods_config) if methods_config else DEFAULT_METHODS
        methods = load_methods_config(self.methods_path)
        if variant not in methods or "orientnet" not in variant or "runs" in methods[variant]:
            choices = sorted(k for k, node in methods.items() if "orientnet" in k and "runs" not in node)
            raise ConfigError(f"orientation.variant={variant!r} is not an OrientNet method of {self.methods_path}; "
                             f"choose one of {choices}")
        self.variant, self.name = variant, name
        self._node = methods[variant]
        self._methods: dict[str, Any] = {}  # checkpoint path → the orientation method
        self._validation: Sequence[Trajectory] = ()
        self.needs_preparation = "tune" in self._node

    def checkpoint_for(self, traj: Trajectory) -> str:
        """The OrientNet checkpoint used for ``traj`` (given, or the building's Table-1 run)."""
        if self.checkpoint is not None:
            return self.checkpoint
        from idol_lightning.runs import ORIENTNET, best_checkpoint, find_runs

        how = (f"train one with `make table1 PRESET=<preset>` (or `python train.py +experiment=table1_orientnet "
               f"building=b{traj.meta.building}`) and pass orientation.checkpoint=<run>/checkpoints/<best>.ckpt")
        if self.runs_dir is None or not self.runs_dir.is_dir():
            raise ConfigError(f"orientation=learned: no orientation.checkpoint given and no Table-1 runs in "
                             f"{self.runs_dir}; {how}")
        runs, _ = find_runs([self.runs_dir], ORIENTNET)
        label = f"building{traj.meta.building}"
        matching = [r for r in runs if r.label == label]
        if not matching:
            raise ConfigError(f"orientation=learned: no OrientNet run of {label} under {self.runs_dir}; {how}")
        return str(best_checkpoint(matching[-1].folder))

    def _key(self, traj: Trajectory) -> tuple:
        """What decides this source's output for ``traj``'s building: the variant's config, the
        checkpoint (path and mtime) and, for tuned variants, the validation trajectories."""
        path = self.checkpoint_for(traj)
        validation = ()
        if "tune" in self._node:
            same = [t for t in self._validation if t.meta.building == traj.meta.building] or list(self._validation)
            validation = tuple((t.meta.source, len(t)) for t in same)
        return self.variant, repr(sorted(self._node.items())), path, Path(path).stat().st_mtime_ns, validation

    def _method(self, traj: Trajectory):
        from idol_lightning.methods.registry import instantiate_methods

        key = self._key(traj)
        path = key[2]
        if key not in _TUNED:
            (method,) = instantiate_methods({self.variant: self._node}, path)
            if method.needs_tuning:
                same = [t for t in self._validation if t.meta.building == traj.meta.building] or list(self._validation)
                if not same:
                    raise ValueError(f"orientation variant {self.variant!r} is tuned on held-out training "
                                     f"trajectories and none were given (prepare)")
                method.tune_on(same)
            log.info("learned orientation for building %s: %s from %s", traj.meta.building, self.variant, path)
            _TUNED[key] = method
        self._methods[path] = _TUNED[key]
        return _TUNED[key]

    def prepare(self, validation: Sequence[Trajectory]) -> None:
        self._validation = list(validation)
        self.needs_preparation = False

    def orientation(self, traj: Trajectory) -> np.ndarray:
        """The variant's output on ``traj``, computed once per process for the same inputs (module cache)."""
        key = (*self._key(traj), traj.meta.source, len(traj), float(traj.t[0]) if len(traj) else 0.0)
        if key not in _ORIENTATIONS:
            _ORIENTATIONS[key] = self._method(traj)(traj).q
        return _ORIENTATIONS[key].copy()

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "variant": self.variant, "checkpoint": self.checkpoint,
                "runs_dir": None if self.runs_dir is None else str(self.runs_dir),
                "tuning": {p: m.tuning for p, m in self._methods.items() if getattr(m, "tuning", None)}}
