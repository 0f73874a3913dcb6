"""Phones: who records with which device (docs/data.md, "Phones").

``single`` (the default): one phone records the whole dataset, the error model of
:data:`~idol_lightning.data.simulator.sensors.PHONE_IMU` and the magnetometer of
:func:`~idol_lightning.data.simulator.sensors.make_phone_magnetometer`, exactly as before phones
could be chosen. ``per_subject``: each subject carries one phone *unit* of a *model* drawn from
:data:`PHONE_MODELS`. ``unseen``: the same, but the known subjects (building 1 ``train/`` and every
``known/`` folder) draw from :data:`SEEN_MODELS` and the unknown subjects from :data:`UNSEEN_MODELS`,
so that an ``unknown/`` test folder is also a test on devices never trained on. ``budget_android``:
each subject carries its own unit of :data:`BUDGET_ANDROID`, a phone of the LG Nexus 5's kind
(InvenSense MPU-6515 IMU, AKM AK8963 magnetometer): large gyro zero-rate offsets, an accelerometer
that clips at ±2 g, hundreds of µT of hard iron and a 50 Hz magnetometer resampled to 100 Hz.

A model gives error magnitudes (1σ per axis unless noted); a unit draws its own values from them:
a fixed gyro and accelerometer bias and scale-factor error, a hard-iron offset of random direction
and soft iron. Each recording then adds the model's per-recording errors (turn-on change of the
bias, bias random walk, white noise; :class:`~idol_lightning.data.simulator.sensors.ImuErrorModel`)
and the dataset's hard-iron drift. All sensor quantities are in the device frame. Units are drawn
from their own random stream (``SeedSequence([seed, 5, subject])``), so choosing phones changes no
other draw of the simulation: motion, buildings and noise sequences stay those of ``single``.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Optional

import numpy as np

from idol_lightning.config_schema import ConfigError
from idol_lightning.data.simulator.motion import RATE
from idol_lightning.data.simulator.sensors import (
    PHONE_IMU, ImuErrorModel, Magnetometer, imu_readings, make_phone_magnetometer, soft_iron_matrix,
)
from idol_lightning.data.simulator.subjects import N_SUBJECTS, UNKNOWN_SUBJECTS

PHONE_MODES = ("single", "per_subject", "unseen", "budget_android")
#: m/s², the LG Nexus 5 accelerometer's saturation (±2 g range: 19.55 m/s², 1.994 g, measured on the
#: Tyrex recordings' plateaus; docs/real_phones.md).
NEXUS5_ACC_CLIP = 19.55


@dataclass(frozen=True)
class PhoneModel:
    """Error magnitudes of one phone model (1σ per axis unless noted)."""

    name: str
    gyro_noise: float  # rad/s per sample (100 Hz)
    gyro_bias: float  # rad/s, a unit's fixed zero-rate offset
    gyro_turn_on: float  # rad/s, change of that offset at each power-on (each recording)
    gyro_bias_walk: float  # rad/s/√s
    gyro_scale: float  # relative scale-factor error of a unit
    acc_noise: float  # m/s² per sample
    acc_bias: float  # m/s², a unit's fixed offset
    acc_turn_on: float  # m/s², its change at each power-on
    acc_bias_walk: float  # m/s²/√s
    acc_scale: float  # relative scale-factor error of a unit
    mag_noise: float  # µT per sample
    hard_iron: float  # µT, typical |hard iron| of a unit (drawn uniformly in 0.5–1.5 × this)
    soft_iron_scale: float  # soft-iron diagonal 1 ± this (uniform)
    soft_iron_skew: float  # soft-iron off-diagonal ± this (uniform)
    acc_range: Optional[float] = None  # m/s², readings clip at ± this per axis (None: no clipping)
    mag_rate: float = RATE  # Hz, the magnetometer's own rate, linearly resampled to the 100 Hz grid

    @property
    def recording_errors(self) -> ImuErrorModel:
        """The IMU errors drawn afresh for each recording (turn-on change, walk, noise)."""
        return ImuErrorModel(gyro_noise=self.gyro_noise, gyro_bias=self.gyro_turn_on,
                             gyro_bias_walk=self.gyro_bias_walk, acc_noise=self.acc_noise,
                             acc_bias=self.acc_turn_on, acc_bias_walk=self.acc_bias_walk)


def _model(name: str, gyro: tuple[float, float, float, float, float], acc: tuple[float, float, float, float, float],
           mag: tuple[float, float, float, float]) -> PhoneModel:
    """``gyro``/``acc``: (noise, bias, turn-on, bias walk, scale); ``mag``: (noise, hard iron, scale, skew)."""
    return PhoneModel(name, *gyro, *acc, *mag)


# Fictional models spanning flagship to budget MEMS parts; aurora-8 resembles the single phone.
PHONE_MODELS: tuple[PhoneModel, ...] = (
    _model("aurora-8", (0.004, 0.010, 0.003, 2e-4, 0.003), (0.020, 0.05, 0.010, 1.0e-3, 0.003), (0.5, 300.0, 0.05, 0.02)),
    _model("aurora-11", (0.003, 0.008, 0.002, 1.5e-4, 0.002), (0.015, 0.04, 0.010, 8e-4, 0.002), (0.4, 250.0, 0.04, 0.015)),
    _model("nimbus-s", (0.005, 0.020, 0.005, 3e-4, 0.005), (0.025, 0.08, 0.020, 1.5e-3, 0.005), (0.6, 150.0, 0.06, 0.02)),
    _model("nimbus-a", (0.006, 0.030, 0.008, 4e-4, 0.008), (0.030, 0.10, 0.030, 2.0e-3, 0.008), (0.8, 100.0, 0.08, 0.03)),
    _model("terra-lite", (0.008, 0.040, 0.010, 5e-4, 0.010), (0.040, 0.15, 0.040, 3.0e-3, 0.010), (1.2, 60.0, 0.10, 0.04)),
    _model("vega-pro", (0.0025, 0.006, 0.002, 1e-4, 0.002), (0.012, 0.03, 0.008, 6e-4, 0.002), (0.3, 400.0, 0.03, 0.01)),
    _model("vega-x", (0.007, 0.035, 0.010, 5e-4, 0.008), (0.035, 0.12, 0.030, 2.5e-3, 0.008), (1.0, 200.0, 0.08, 0.03)),
    _model("orbit-go", (0.010, 0.050, 0.015, 8e-4, 0.012), (0.050, 0.20, 0.050, 4.0e-3, 0.012), (1.5, 80.0, 0.12, 0.05)),
)
#: ``unseen``: the known subjects' models, and the models only the unknown subjects carry.
SEEN_MODELS = PHONE_MODELS[:5]
UNSEEN_MODELS = PHONE_MODELS[5:]

#: ``budget_android``: a phone of the LG Nexus 5's kind. Sources (1σ per axis unless noted):
#: gyro (InvenSense MPU-6515, MPU-6500 family data sheet): initial zero-rate output tolerance ±5 °/s
#: (0.087 rad/s) taken as 2σ, 0.04 rad/s, which puts the Nexus 5's measured z offset of 0.07 rad/s
#: (Tyrex README, static recordings on four days) at 1.75σ; that offset changed by ≤ 0.003 rad/s
#: between days (turn-on); total RMS noise 0.1 °/s (0.002 rad/s); sensitivity tolerance ±3 % (2σ).
#: Accelerometer (same part): zero-g offset ±60 mg (x, y), ±80 mg (z) as 2σ, 0.3 m/s² (the README
#: measures axis errors of about 0.2 m/s²); noise 300 µg/√Hz over 50 Hz, 0.02 m/s²; sensitivity ±3 %
#: (2σ); range ±2 g as the Nexus 5 configures it, clipping at :data:`NEXUS5_ACC_CLIP`.
#: Magnetometer (AKM AK8963): 0.15 µT per LSB (16 bit) and 0.5 µT noise (the README's NoDist fit
#: residual, 1.8 µT RMS including the room's own non-uniformity, bounds it); hard iron |h| 200–600 µT
#: (0.5–1.5 × 400 µT, random direction: the Nexus 5's unit measures (60, −55…−74, 410) µT, |h| ≈ 420);
#: soft iron as the single phone's; sampled at 50 Hz (the Nexus 5's 49.6 Hz) and linearly resampled
#: to 100 Hz, as the Tyrex files were. Bias walks as the budget models above.
BUDGET_ANDROID = PhoneModel("mpu6515-ak8963", gyro_noise=0.002, gyro_bias=0.04, gyro_turn_on=0.003,
                            gyro_bias_walk=3e-4, gyro_scale=0.015, acc_noise=0.02, acc_bias=0.3, acc_turn_on=0.02,
                            acc_bias_walk=1.5e-3, acc_scale=0.015, mag_noise=0.5, hard_iron=400.0,
                            soft_iron_scale=0.05, soft_iron_skew=0.02, acc_range=NEXUS5_ACC_CLIP, mag_rate=50.0)


@dataclass(frozen=True)
class Phone:
    """One phone unit: its model's name, per-recording IMU errors, magnetometer and fixed unit errors
    (device frame): ``gyro_bias`` rad/s, ``acc_bias`` m/s², relative ``gyro_scale``/``acc_scale`` (3,)."""

    model: str
    recording_errors: ImuErrorModel
    magnetometer: Magnetometer
    gyro_bias: np.ndarray
    acc_bias: np.ndarray
    gyro_scale: np.ndarray
    acc_scale: np.ndarray
    acc_range: Optional[float] = None  # m/s², readings clip at ± this (None: no clipping)
    mag_rate: float = RATE  # Hz, the magnetometer's own rate before resampling to 100 Hz

    def imu_readings(self, specific_force: np.ndarray, omega: np.ndarray,
                     rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Noisy ``(acc m/s², gyr rad/s)`` ``(N, 3)`` of this unit from the true specific force and body rate."""
        acc, gyr = imu_readings(specific_force * (1.0 + self.acc_scale), omega * (1.0 + self.gyro_scale),
                                self.recording_errors, rng)
        acc = acc + self.acc_bias
        if self.acc_range is not None:
            acc = np.clip(acc, -self.acc_range, self.acc_range)
        return acc, gyr + self.gyro_bias

    def to_dict(self) -> dict:
        """JSON-ready description (``simulation.json``): the model's name and error magnitudes and the unit's
        own values (hard iron µT before each recording's drift, soft iron, biases, scale errors)."""
        return {"model": self.model, "recording_errors": asdict(self.recording_errors),
                "mag_noise_uT": self.magnetometer.noise, "hard_iron_uT": self.magnetometer.hard_iron.tolist(),
                "soft_iron": self.magnetometer.soft_iron.tolist(), "gyro_bias_rad_s": self.gyro_bias.tolist(),
                "acc_bias_m_s2": self.acc_bias.tolist(), "gyro_scale": self.gyro_scale.tolist(),
                "acc_scale": self.acc_scale.tolist(),
                **({} if self.acc_range is None else {"acc_range_m_s2": self.acc_range}),
                **({} if self.mag_rate == RATE else {"mag_rate_hz": self.mag_rate})}


def draw_phone(model: PhoneModel, rng: np.random.Generator) -> Phone:
    """A unit of ``model``: hard iron of random direction and magnitude 0.5–1.5 × the model's, soft iron,
    and normally distributed fixed biases and scale errors."""
    direction = rng.standard_normal(3)
    hard = model.hard_iron * rng.uniform(0.5, 1.5) * direction / np.linalg.norm(direction)
    magnetometer = Magnetometer(hard_iron=hard, soft_iron=soft_iron_matrix(rng, model.soft_iron_scale,
                                                                           model.soft_iron_skew),
                                noise=model.mag_noise)
    return Phone(model=model.name, recording_errors=model.recording_errors, magnetometer=magnetometer,
                 gyro_bias=model.gyro_bias * rng.standard_normal(3), acc_bias=model.acc_bias * rng.standard_normal(3),
                 gyro_scale=model.gyro_scale * rng.standard_normal(3), acc_scale=model.acc_scale * rng.standard_normal(3),
                 acc_range=model.acc_range, mag_rate=model.mag_rate)


def check_phone_mode(phones: str) -> str:
    """``phones`` if it is one of :data:`PHONE_MODES`; else a :class:`ConfigError` naming the choices."""
    if phones not in PHONE_MODES:
        raise ConfigError(f"phones={phones!r} (data.simulate.phones, idol-data simulate --phones) is not a phone "
                          f"mode; choose one of {', '.join(PHONE_MODES)}")
    return phones


def make_phones(seed: int, phones: str = "single") -> tuple[Phone, ...]:
    """The phone each of the ``N_SUBJECTS`` subjects records with (indexed by subject id) for ``phones``
    (:data:`PHONE_MODES`). ``single``: one unit shared by all, drawn from ``SeedSequence([seed, 4])`` as
    the simulator always did; otherwise subject ``s``'s model and unit come from ``SeedSequence([seed, 5, s])``."""
    if check_phone_mode(phones) == "single":
        single = Phone(model="single", recording_errors=PHONE_IMU,
                       magnetometer=make_phone_magnetometer(np.random.default_rng(np.random.SeedSequence([seed, 4]))),
                       gyro_bias=np.zeros(3), acc_bias=np.zeros(3), gyro_scale=np.zeros(3), acc_scale=np.zeros(3))
        return (single,) * N_SUBJECTS
    units = []
    for subject in range(N_SUBJECTS):
        rng = np.random.default_rng(np.random.SeedSequence([seed, 5, subject]))
        pool = {"per_subject": PHONE_MODELS, "budget_android": (BUDGET_ANDROID,)}.get(phones) or (
            UNSEEN_MODELS if subject in UNKNOWN_SUBJECTS else SEEN_MODELS)
        units.append(draw_phone(pool[int(rng.integers(len(pool)))], rng))
    return tuple(units)
