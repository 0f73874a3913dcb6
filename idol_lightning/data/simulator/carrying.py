"""How the phone is carried while walking (``data.simulate.carry``): the real trials' carrying modes.

The simulator's subjects hold the phone screen-up in front (``texting``, :mod:`.motion`: the files
written before carrying modes could be chosen). The Tyrex Nexus 5 trials (docs/real_phones.md) also
carry it at the ear, in AR pose, in a trouser pocket, swinging in the hand and running. A carrying
mode other than ``texting`` gives, during the walk, a pose built from the body's frame and a limb
swinging at stride frequency; before and after the walk (the still phases, jostles and calibration
rotations) the phone is in the hand as for texting, and it is moved between the two smoothly (the
weight ``_window`` of the walk, σ 0.4 s: taking the phone to the ear or into the pocket).

Frames. The body frame at time t: ``f`` forward (the walking heading ψ in the building frame), ``l``
to the body's left, ``u`` up (building z). The device (phone) frame is Android's: x to the right of
the screen, y along the long axis towards the top, z out of the screen. A pose is the device axes
``[x, y, z]`` written in the building frame (the columns of R, device → building), with
``x = y × z``. A limb at angle θ about the body's left axis (positive: swung forward) has its axis
``a(θ) = sin θ f − cos θ u`` (from the joint down the limb) and its front ``n(θ) = cos θ f + sin θ u``.

Parameters (drawn per recording, uniform in the ranges below), from published gait figures where
there are any, else assumed (marked). Walking thigh: the thigh segment's sagittal angle swings
about +5° by ±15–20° at stride frequency (Winter, *Biomechanics and Motor Control of Human
Movement*, 4th ed. 2009, the thigh angle of normal gait: ≈ +25° at heel strike to ≈ −12° at
toe-off). Running thigh: ±25–35° about +10° (Novacheck, "The biomechanics of running", *Gait &
Posture* 7 (1998) 77–95: hip flexion–extension ≈ 60–70° when running). Arm swing: the arm is a
pendulum about the shoulder at stride frequency (Collins, Adamczyk & Kuo, "Dynamic arm swinging in
human walking", *Proc. R. Soc. B* 276 (2009) 3679–3688: about 30–40° peak to peak at the shoulder
in normal walking); a hand that swings a phone swings more, ±25–45° (assumed, the upper half of
the brief's ±30–50°). Running gait: 2.6–3.0 steps/s (156–180 per minute; Heiderscheit et al.,
*Med. Sci. Sports Exerc.* 43 (2011) 296–302, self-selected 170 ± 10 per minute), 0.7–1.0 m per step
(≈ 1.8–3 m/s, a jog in a room), vertical oscillation of the body ±3–5 cm (6–10 cm peak to peak;
Cavanagh & Lafortune, *J. Biomech.* 13 (1980) 397–406, and Lee & Farley, *J. Biomech.* 31 (1998)
1013–1018), speed oscillation 0.2–0.35 m/s per step (assumed). Heights: head 1.50–1.70 m, AR phone
1.25–1.50 m, shoulder 1.35–1.50 m, hip joint 0.85–0.95 m, arm (shoulder to hand) 0.60–0.70 m
(anthropometric proportions of a 1.65–1.85 m adult, Winter's segment lengths: hip 0.53 H,
shoulder 0.82 H, arm to the grip 0.35 H). Pocket offsets, the phone's lean at the ear (20–45°) and
in AR pose (0–30°) and its roll in the pocket (±25°) are assumed.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

import numpy as np

from idol_lightning.config_schema import ConfigError
from idol_lightning.geometry.quaternion import from_rotmat, from_rotvec, quat_conj, quat_exp, quat_log, quat_mul

#: One carrying mode per Tyrex motion class (its README's table), ``texting`` the simulator's own.
POSES = ("texting", "phoning", "ar", "swinging", "front_pocket", "back_pocket", "running_hand", "running_pocket")
#: ``data.simulate.carry``: one pose for every recording, or ``mixed`` (each recording draws one of
#: :data:`POSES` with equal odds, as the Tyrex trials have one trial per motion and subject).
CARRY_MODES = ("texting", "mixed") + POSES[1:]
STOW_SIGMA_S = 0.4  # s, how smoothly the phone moves between the hand and the carrying pose


def check_carry(carry: str) -> str:
    """``carry`` if it is one of :data:`CARRY_MODES`; else a :class:`ConfigError` naming the choices."""
    if carry not in CARRY_MODES:
        raise ConfigError(f"carry={carry!r} (data.simulate.carry, idol-data simulate --carry) is not a carrying "
                          f"mode; choose one of {', '.join(CARRY_MODES)}")
    return carry


@dataclass(frozen=True)
class Carry:
    """One recording's carrying pose and its drawn parameters (angles rad, lengths m, rates Hz)."""

    pose: str  # one of POSES other than texting
    side: float  # +1 left (ear, leg, hand), −1 right
    height: float  # m, head / AR phone / shoulder / hip joint height above the floor
    length: float  # m, limb length from the joint to the phone (pocket: down the thigh; arm: to the hand)
    lean: float  # rad, phoning: top leaning back from vertical; ar: top leaning forward
    mean_angle: float  # rad, mean forward angle of the limb while walking
    amplitude: float  # rad, the limb's swing at stride frequency
    phase: float  # rad, phase of the swing against the gait
    top_up: bool  # pocket/hand: the phone's top points up (along −a) or down/forward
    screen_out: bool  # pocket/hand: the screen faces away from the body (else towards it)
    roll: float  # rad, turn of the phone about its long axis
    gait: Optional[dict] = None  # running: the Subject fields replaced (step_frequency, stride, bounce, surge)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def draw_carry(carry: str, rng: np.random.Generator) -> Optional[Carry]:
    """The pose of one recording under ``carry`` (:data:`CARRY_MODES`), or None for texting (the
    simulator's own hold). ``rng`` is the recording's carrying stream, used by nothing else."""
    pose = str(rng.choice(POSES)) if check_carry(carry) == "mixed" else carry
    if pose == "texting":
        return None
    u = rng.uniform
    deg = np.deg2rad
    running = pose.startswith("running")
    gait = None
    if running:
        gait = {"step_frequency": float(u(2.6, 3.0)), "stride": float(u(0.7, 1.0)),
                "bounce": float(u(0.03, 0.05)), "surge": float(u(0.2, 0.35))}
    side = float(rng.choice([-1.0, 1.0]))
    common = {"pose": pose, "side": side, "phase": float(u(0, 2 * np.pi)), "top_up": bool(rng.random() < 0.5),
              "screen_out": bool(rng.random() < 0.5), "gait": gait}
    if pose == "phoning":
        return Carry(height=u(1.50, 1.70), length=0.0, lean=deg(u(20, 45)), mean_angle=0.0, amplitude=0.0,
                     roll=0.0, **common)
    if pose == "ar":
        return Carry(height=u(1.25, 1.50), length=u(0.30, 0.45), lean=deg(u(0, 30)), mean_angle=0.0,
                     amplitude=0.0, roll=0.0, **common)
    if pose in ("front_pocket", "back_pocket", "running_pocket"):
        back = pose == "back_pocket"
        amplitude = deg(u(25, 35)) if running else deg(u(6, 12)) if back else deg(u(15, 20))
        mean = deg(u(8, 12)) if running else deg(u(3, 7))
        return Carry(height=u(0.85, 0.95), length=u(0.0, 0.10) if back else u(0.12, 0.22), lean=0.0,
                     mean_angle=mean, amplitude=amplitude, roll=deg(u(-25, 25)), **common)
    # swinging, running_hand: the arm about the shoulder (running: elbow bent, forearm forward)
    amplitude = deg(u(20, 35)) if running else deg(u(25, 45))
    return Carry(height=u(1.35, 1.50), length=u(0.60, 0.70), lean=0.0, mean_angle=0.0, amplitude=amplitude,
                 roll=deg(u(-20, 20)), **common)


def _pose_matrix(y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(N, 3, 3)`` (device → building) of device axes ``y``, ``z`` ``(N, 3)``."""
    y = y / np.linalg.norm(y, axis=1, keepdims=True)
    z = z - np.sum(z * y, axis=1, keepdims=True) * y
    z = z / np.linalg.norm(z, axis=1, keepdims=True)
    return np.stack([np.cross(y, z), y, z], axis=2)


def carried_pose(carry: Carry, body_xy: np.ndarray, heading: np.ndarray, gait_phase: np.ndarray,
                 envelope: np.ndarray, bounce: float) -> tuple[np.ndarray, np.ndarray]:
    """Position ``(N, 3)`` (m) and orientation ``(N, 4)`` (device → building) of the carried phone.

    ``body_xy (N, 2)`` m: the body's vertical axis on the floor; ``heading (N,)`` rad: ψ, the body's
    forward direction; ``gait_phase (N,)`` rad: the step phase (stride phase = half of it);
    ``envelope (N,)``: 0 standing, 1 walking (scales the swing and bounce); ``bounce`` m: the body's
    vertical oscillation per step. Frames as in the module docstring.
    """
    n = len(heading)
    f = np.column_stack([np.cos(heading), np.sin(heading), np.zeros(n)])
    l = np.column_stack([-np.sin(heading), np.cos(heading), np.zeros(n)])
    up = np.tile([0.0, 0.0, 1.0], (n, 1))
    c = carry
    body = np.column_stack([body_xy, np.full(n, c.height) + bounce * envelope * np.cos(gait_phase)])
    theta = envelope * (c.mean_angle + c.amplitude * np.sin(0.5 * gait_phase + c.phase))
    a = np.sin(theta)[:, None] * f - np.cos(theta)[:, None] * up
    front = np.cos(theta)[:, None] * f + np.sin(theta)[:, None] * up
    if c.pose == "phoning":  # at the ear, the screen towards the head, the top leaning back
        p = body + c.side * 0.08 * l + 0.03 * f
        r = _pose_matrix(np.cos(c.lean) * up - np.sin(c.lean) * f, -c.side * l)
    elif c.pose == "ar":  # held up in front, the screen towards the eyes, the top leaning forward
        p = body + c.length * f
        r = _pose_matrix(np.cos(c.lean) * up + np.sin(c.lean) * f, np.sin(c.lean) * up - np.cos(c.lean) * f)
    elif c.pose.endswith("pocket"):  # on the thigh (front) or the buttock (back), pitching with the thigh
        depth = -0.10 if c.pose == "back_pocket" else 0.08
        p = body + c.side * 0.09 * l + c.length * a + depth * front
        screen = front if (c.screen_out != (c.pose == "back_pocket")) else -front
        r = _pose_matrix(-a if c.top_up else a, screen)
    else:  # swinging (straight arm) or running_hand (upper arm swinging, forearm forward)
        shoulder = body + c.side * 0.20 * l
        if c.pose == "swinging":
            p = shoulder + c.length * a
            long_axis = front if c.top_up else a
        else:
            p = shoulder + 0.5 * c.length * a + 0.45 * c.length * front
            long_axis = -a if c.top_up else front
        r = _pose_matrix(long_axis, (c.side if c.screen_out else -c.side) * l)
    q = from_rotmat(r)
    if c.roll:
        q = quat_mul(q, from_rotvec(np.column_stack([np.zeros(n), np.full(n, c.roll), np.zeros(n)])))
    return p, q


def blend(q_from: np.ndarray, q_to: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Per-sample geodesic interpolation from ``q_from`` to ``q_to`` ``(N, 4)`` by ``weight (N,)`` in [0, 1]."""
    rel = quat_log(quat_mul(quat_conj(q_from), q_to))
    return quat_mul(q_from, quat_exp(weight[:, None] * rel))
