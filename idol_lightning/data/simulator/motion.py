"""True device motion: a person walking the corridors of a building with the rig in hand.

A recording is, in order: standing still, a sync jostle (a second of shaking), standing still,
optionally the magnetometer calibration rotations (the device turned about all axes, drawing a
figure eight), walking along the corridor graph with pauses, turn-arounds and re-grips, standing
still, a final jostle and standing still. Everything is built from smooth signals (Gaussian
low-pass, sinusoids with smooth envelopes), so the position is C∞ and the specific force obtained
by double differentiation is physical. Frames: the building frame (z up, floor at z = 0); ``q``
maps the device (phone) frame to it.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

import numpy as np

from idol_lightning.data.idol_layout import STANDARD_GRAVITY
from idol_lightning.data.simulator.buildings import Building
from idol_lightning.data.simulator.carrying import STOW_SIGMA_S, Carry, blend, carried_pose
from idol_lightning.data.simulator.noise import band_noise, gaussian_smooth, smooth_noise
from idol_lightning.data.simulator.subjects import Subject
from idol_lightning.geometry.quaternion import (
    from_rotvec, from_yaw, normalize, quat_conj, quat_log, quat_mul, quat_rotate,
)

RATE = 100.0  # Hz
DT = 1.0 / RATE  # s
JOSTLE_S = 1.2  # s, length of a sync jostle
MIN_WALK_S = 5.0  # s, shortest walking phase a recording may have


@dataclass
class Motion:
    """True kinematics of the device at ``RATE``; vectors in the building frame unless noted."""

    t: np.ndarray  # (N,) s since the start
    p: np.ndarray  # (N, 3) m, device position
    q: np.ndarray  # (N, 4) device → building frame
    acc: np.ndarray  # (N, 3) m/s², acceleration
    specific_force: np.ndarray  # (N, 3) m/s², device frame
    omega: np.ndarray  # (N, 3) rad/s, body rate, device frame
    calibration: Optional[tuple[float, float]]  # s since the start, span of the calibration rotations
    walking: tuple[float, float]  # s since the start, span of the walking phase


def device_kinematics(p: np.ndarray, q: np.ndarray, dt: float = DT) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Acceleration (world), specific force and body rate (device frame) of sampled motion.

    ``a_k = (p_{k+1} − 2 p_k + p_{k−1}) / dt²``; ``f = Rᵀ (a + [0, 0, g])`` so a still device reads
    +g on its up axis; ``ω_k = 2 log(q_{k−1}⁻¹ ⊗ q_{k+1}) / (2 dt)`` (central, device frame). End
    samples repeat their neighbours. Returns ``(acc, specific_force, omega)``.
    """
    if len(p) < 3:
        raise ValueError(f"need at least 3 samples to differentiate motion, got {len(p)}")
    acc = np.empty_like(p)
    acc[1:-1] = (p[2:] - 2.0 * p[1:-1] + p[:-2]) / dt**2
    acc[0], acc[-1] = acc[1], acc[-2]
    gravity_reaction = np.array([0.0, 0.0, STANDARD_GRAVITY])
    specific_force = quat_rotate(quat_conj(q), acc + gravity_reaction)
    omega = np.empty_like(p)
    omega[1:-1] = 2.0 * quat_log(quat_mul(quat_conj(q[:-2]), q[2:])) / (2.0 * dt)
    omega[0], omega[-1] = omega[1], omega[-2]
    return acc, specific_force, omega


def corridor_walk(building: Building, distance: float, turn_rate: float,
                  rng: np.random.Generator) -> np.ndarray:
    """Vertices ``(K, 2)`` (m) of a random walk along the corridors at least ``distance`` m long.

    At each crossing the walker takes a random corridor other than the one they came from (turning
    back only at dead ends); with probability ``turn_rate`` per corridor they turn around midway.
    """
    nodes, edges = building.nodes, building.edges
    neighbours = [np.concatenate([edges[edges[:, 0] == i, 1], edges[edges[:, 1] == i, 0]]) for i in range(len(nodes))]
    e = rng.integers(len(edges))
    src, dst = (edges[e, 0], edges[e, 1]) if rng.random() < 0.5 else (edges[e, 1], edges[e, 0])
    here = nodes[src] + rng.uniform(0.1, 0.9) * (nodes[dst] - nodes[src])
    points, length = [here], 0.0
    while length < distance:
        if rng.random() < turn_rate:
            nxt = here + rng.uniform(0.2, 0.9) * (nodes[dst] - here)
            src, dst = dst, src
        else:
            nxt = nodes[dst]
            options = neighbours[dst][neighbours[dst] != src]
            src, dst = dst, (rng.choice(options) if len(options) else src)
        length += float(np.linalg.norm(nxt - here))
        points.append(nxt)
        here = nxt
    return np.array(points)


def _segment_headings(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Continuous (unwrapped) heading (rad) of each polyline segment; U-turns go left or right at random."""
    d = np.diff(points, axis=0)
    raw = np.arctan2(d[:, 1], d[:, 0])
    turn = (np.diff(raw) + np.pi) % (2.0 * np.pi) - np.pi
    u_turn = np.abs(np.abs(turn) - np.pi) < 1e-6
    turn[u_turn] = np.pi * rng.choice([-1.0, 1.0], size=int(u_turn.sum()))
    return raw[0] + np.concatenate([[0.0], np.cumsum(turn)])


def _window(n: int, start: int, stop: int, sigma: float) -> np.ndarray:
    """Smoothed indicator of samples ``[start, stop)`` (0 → 1 → 0 over about ±2σ)."""
    box = np.zeros(n)
    box[max(start, 0):max(stop, 0)] = 1.0
    return gaussian_smooth(box, sigma)


def _jostle(t: np.ndarray, centre: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Rotation vector (rad) and displacement (m) of a sync jostle centred at ``centre`` s."""
    phase = np.clip((t - centre) / JOSTLE_S + 0.5, 0.0, 1.0)
    window = np.sin(np.pi * phase) ** 2
    freq = rng.uniform(3.0, 6.0, 3)
    offset = rng.uniform(0.0, 2 * np.pi, 3)
    wave = np.sin(2 * np.pi * freq * (t[:, None] - centre) + offset)
    return window[:, None] * rng.uniform(0.1, 0.25, 3) * wave, window[:, None] * rng.uniform(0.005, 0.02, 3) * wave


def _calibration(t: np.ndarray, span: tuple[float, float], rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Rotation vector (rad) and displacement (m) of the calibration rotations in ``span`` s.

    The device turns about all three axes with incommensurate frequencies (amplitudes above 2 rad,
    so every direction of the field is seen) while drawing a figure eight.
    """
    window = _window(len(t), int(span[0] * RATE) + 80, int(span[1] * RATE) - 80, 0.4 * RATE)
    tau = t - span[0]
    freq = rng.uniform(0.12, 0.3, 3)
    amp = rng.uniform(1.8, 2.6, 3)
    rot = window[:, None] * amp * np.sin(2 * np.pi * freq * tau[:, None] + rng.uniform(0, 2 * np.pi, 3))
    w8 = 2 * np.pi * rng.uniform(0.2, 0.3)
    disp = window[:, None] * np.column_stack([0.15 * np.sin(w8 * tau), 0.08 * np.sin(2 * w8 * tau), 0.05 * np.sin(w8 * tau)])
    return rot, disp


def _hold_offsets(n: int, walk: tuple[int, int], subject: Subject, rng: np.random.Generator) -> np.ndarray:
    """Yaw (rad) of the device relative to the walking direction: a grip, changed now and then."""
    offsets = np.array(subject.offsets)
    weights = np.array(subject.offset_weights)
    current = rng.choice(len(offsets), p=weights)
    step = np.zeros(n)
    step[0] = offsets[current]
    n_regrips = rng.poisson(subject.regrip_rate * (walk[1] - walk[0]) / RATE)
    for k in np.sort(rng.integers(walk[0], walk[1], n_regrips)):
        others = np.flatnonzero(np.arange(len(offsets)) != current)
        new = rng.choice(others, p=weights[others] / weights[others].sum())
        delta = (offsets[new] - offsets[current] + np.pi) % (2 * np.pi) - np.pi
        step[k] += delta
        current = new
    return gaussian_smooth(np.cumsum(step), 0.4 * RATE)


def simulate_motion(building: Building, subject: Subject, duration: float, rng: np.random.Generator,
                    calibration_s: float = 0.0, carry: Optional[Carry] = None) -> Motion:
    """Simulate ``duration`` s of one recording by ``subject`` in ``building``.

    ``calibration_s > 0`` adds calibration rotations of that length after the first jostle. ``carry``
    (:mod:`~idol_lightning.data.simulator.carrying`): None holds the phone screen-up in front (texting,
    the motion simulated before carrying modes could be chosen); a :class:`Carry` moves it into that
    pose for the walk (running also replaces the subject's gait) and draws nothing more from ``rng``.
    """
    if carry is not None and carry.gait:
        subject = dataclasses.replace(subject, **carry.gait)
    n = int(round(duration * RATE))
    t = np.arange(n) * DT
    # Timeline (s): still, jostle, still, [calibration, still], walking, still, jostle, still.
    jostle_start = rng.uniform(1.5, 3.0) + 0.5 * JOSTLE_S
    cursor = jostle_start + 0.5 * JOSTLE_S + rng.uniform(1.0, 2.0)
    calibration = None
    if calibration_s > 0:
        calibration = (cursor, cursor + calibration_s)
        cursor += calibration_s + 1.0
    jostle_end = duration - rng.uniform(1.5, 3.0) - 0.5 * JOSTLE_S
    walk_span = (cursor, jostle_end - 0.5 * JOSTLE_S - rng.uniform(1.0, 2.0))
    if walk_span[1] - walk_span[0] < MIN_WALK_S:
        raise ValueError(f"duration {duration:.1f} s leaves {walk_span[1] - walk_span[0]:.1f} s of walking; "
                         f"need at least {MIN_WALK_S} s (calibration {calibration_s} s)")
    walk = (int(walk_span[0] * RATE), int(walk_span[1] * RATE))

    # Walking speed: the subject's pace, slowly varying, zero outside the walk and during pauses.
    moving = np.zeros(n)
    moving[walk[0] + 100:walk[1] - 100] = 1.0
    for _ in range(rng.poisson(subject.pause_rate * (walk[1] - walk[0]) / RATE)):
        start = rng.integers(walk[0], walk[1])
        moving[start:start + int(rng.uniform(2.0, 8.0) * RATE)] = 0.0
    moving = gaussian_smooth(moving, 0.35 * RATE)
    pace = np.exp(subject.speed_variation * smooth_noise(rng, n, 6.0 * RATE)[:, 0] - 0.5 * subject.speed_variation**2)
    speed = subject.speed * pace * moving
    arc = np.cumsum(speed) * DT
    envelope = moving * np.sqrt(pace)
    gait_phase = 2 * np.pi * np.cumsum(subject.step_frequency * np.sqrt(pace)) * DT + rng.uniform(0, 2 * np.pi)

    # The body follows the corridor polyline; corners are rounded by smoothing in time.
    points = corridor_walk(building, arc[-1] + 1.0, subject.turn_rate, rng)
    vertex_arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    raw_xy = np.column_stack([np.interp(arc, vertex_arc, points[:, i]) for i in range(2)])
    segment = np.clip(np.searchsorted(vertex_arc, arc, side="right") - 1, 0, len(points) - 2)
    sigma_turn = building.turn_sigma * RATE
    body_xy = gaussian_smooth(raw_xy, sigma_turn)
    heading = gaussian_smooth(_segment_headings(points, rng)[segment], sigma_turn)
    forward = np.column_stack([np.cos(heading), np.sin(heading)])
    left = np.column_stack([-np.sin(heading), np.cos(heading)])

    lateral = 0.5 * np.tanh(0.8 * smooth_noise(rng, n, 8.0 * RATE)[:, 0])
    surge = subject.surge / (2 * np.pi * subject.step_frequency) * envelope * np.sin(gait_phase)
    sway = subject.sway * envelope * np.sin(0.5 * gait_phase)
    xy = body_xy + (lateral + sway)[:, None] * left + (subject.hold_distance + surge)[:, None] * forward
    z = subject.hold_height + 0.03 * smooth_noise(rng, n, 5.0 * RATE)[:, 0] + subject.bounce * envelope * np.cos(gait_phase)
    p = np.column_stack([xy, z])
    p_hold = p.copy()

    # Orientation: heading + grip offset, hand tilt, gait wobble, then jostles, calibration, tremor.
    phases = rng.uniform(0, 2 * np.pi, 3)
    wander = subject.tilt_wander * smooth_noise(rng, n, 4.0 * RATE, 3)
    yaw = heading + _hold_offsets(n, walk, subject, rng) + 0.5 * wander[:, 2] \
        + subject.wobble * envelope * np.sin(0.5 * gait_phase + phases[0])
    pitch = subject.hold_pitch + wander[:, 0] + 0.5 * subject.wobble * envelope * np.sin(gait_phase + phases[1])
    roll = wander[:, 1] + subject.wobble * envelope * np.sin(0.5 * gait_phase + phases[2])
    rotvec = subject.shake * band_noise(rng, n, 0.05 * RATE, 0.5 * RATE, 3)
    p += 0.0003 * band_noise(rng, n, 0.05 * RATE, 0.5 * RATE, 3)
    for centre in (jostle_start, jostle_end):
        rot, disp = _jostle(t, centre, rng)
        rotvec += rot
        p += disp
    if calibration is not None:
        rot, disp = _calibration(t, calibration, rng)
        rotvec += rot
        p += disp
    zeros = np.zeros(n)
    q = quat_mul(quat_mul(from_yaw(yaw), from_rotvec(np.column_stack([zeros, pitch, zeros]))),
                 quat_mul(from_rotvec(np.column_stack([roll, zeros, zeros])), from_rotvec(rotvec)))
    q = normalize(q)
    if carry is not None:  # the same walk, tremor and jostles; the phone carried during the walk
        trunk = body_xy + (lateral + sway)[:, None] * left + surge[:, None] * forward
        p_carry, q_carry = carried_pose(carry, trunk, heading, gait_phase, envelope, subject.bounce)
        small = np.column_stack([wander[:, 1], wander[:, 0], 0.5 * wander[:, 2]]) + rotvec
        stowed = _window(n, walk[0], walk[1], STOW_SIGMA_S * RATE)
        p = p + stowed[:, None] * (p_carry - p_hold)
        q = normalize(blend(q, quat_mul(q_carry, from_rotvec(small)), stowed))
    acc, specific_force, omega = device_kinematics(p, q)
    return Motion(t=t, p=p, q=q, acc=acc, specific_force=specific_force, omega=omega,
                  calibration=calibration, walking=walk_span)
