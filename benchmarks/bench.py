"""Speed benchmarks against the performance targets of docs/benchmarks.md (``make bench``).

Simulates a preset into a temporary folder, reads it back, and times on that data: the simulator,
the reader, OrientNet over a padded batch (on 1 and on ``--threads`` torch threads; the faster is
used for the rest), the orientation EKF (fast path, and the differentiable reference path for
comparison), OrientNet + EKF batched and one trajectory at a time, streaming OrientNet + EKF at
batch 1 on one thread in 1 s chunks, the streaming full pipeline (OrientNet + EKF + position net,
``PipelineStream``) likewise (networks in ONNX Runtime, the streams' default, and once in torch for
comparison), the learned position baselines' inference (IONet, RoNIN-LSTM / TCN / ResNet, TLIO's
network) and TLIO's filter per IMU sample, the scorer, and every position model's training step
through Lightning against a bare-torch loop of the same work and the one-thread GEMM roofline, with
the paper-scale training cost that follows (:mod:`training_throughput`). The sections after the
reader use the first ``--seconds`` of up to 64 trajectories. The networks are untrained ones of the
paper's size (weights do not change their speed). Every row prints what was measured, the target
and whether it is met; nothing is asserted.

Usage: ``python benchmarks/bench.py [--preset mini] [--seed 0] [--threads 2] [--seconds 120]
[--train-repeats 3] [--only training]``
"""
from __future__ import annotations

import argparse
import functools
import os
import platform
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import lightning as L
import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from idol_lightning.calibration.magnetometer import MagCalibration
from idol_lightning.data.idol_reader import read_idol_root
from idol_lightning.data.features import world_frame_inputs
from idol_lightning.data.simulator import simulate_dataset
from idol_lightning.data.trajectory import Trajectory
from idol_lightning.evaluation.predictions import prediction_path, write_prediction
from idol_lightning.evaluation.scorer import score
from idol_lightning.filters import GyroBiasEKF, OrientationEKF
from idol_lightning.inference import OrientationPredictor, PipelinePredictor, PositionPredictor
from idol_lightning.models.orientnet import OrientNet
from idol_lightning.models.position_net import PositionNet
from idol_lightning.modules.orientation_module import OrientationModule
from idol_lightning.modules.position_module import PositionModule
from idol_lightning.onnx_inference import BACKENDS

RATE_HZ = 100.0
# The targets and their reasons: docs/benchmarks.md.
SIMULATOR_TARGET = 20 * 3600 / 120.0  # s of data per s: 20 h in under 2 minutes
OFFLINE_TARGET = 20_000.0  # s of data per s, batched offline evaluation on 2 cores
STREAMING_TARGET_MS = 3.0  # ms per 1 s of data, batch 1, one thread
TRAINING_OVERHEAD_TARGET_PCT = 20.0  # % step time of Lightning's loop over a bare-torch one
ROOFLINE_TARGET_PCT = 50.0  # % of the one-thread GEMM rate a training step's FLOPs should run at
GEMM_TEXT = "2048 × 2048 float32"
PAPER_STREAMING_MS = 65.0  # ms per 1 s of data, the paper's forward time (Threadripper 1920X)
BATCH = 64  # trajectories per batch (the paper's batch size)
STREAM_WINDOWS = (2000, 100)  # position-net test windows streamed: the curriculum's end, the short drop-back
REFERENCE_STEPS = 100  # steps timed on the EKF's slow reference path


@dataclass
class Row:
    section: str
    workload: str
    value: float
    unit: str
    target: Optional[float] = None
    higher_is_better: bool = True
    target_note: str = ""
    cpu_share: Optional[float] = None  # process CPU time / wall time: below the threads used = CPU was shared

    @property
    def met(self) -> Optional[bool]:
        if self.target is None:
            return None
        return self.value >= self.target if self.higher_is_better else self.value <= self.target


def timed(fn: Callable, repeat: int = 1):
    """``(result of the last call, wall time in s, process CPU time in s)`` of the fastest of ``repeat`` calls."""
    best, out = (float("inf"), 0.0), None
    for _ in range(repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, (time.perf_counter() - wall, time.process_time() - cpu))
    return out, *best


def n_threads_text(n: int) -> str:
    return f"{n} thread{'s' * (n != 1)}"


def seconds_of_data(trajectories: list[Trajectory]) -> float:
    return sum(len(t) for t in trajectories) / RATE_HZ


def make_predictor(trajectories: list[Trajectory]) -> OrientationPredictor:
    """An untrained paper-size OrientNet; its magnetometer "calibration" only centres and scales the
    raw field (the values do not change the speed)."""
    torch.manual_seed(0)
    module = OrientationModule(net=OrientNet(), optimizer=None)
    mag = np.concatenate([t.mag for t in trajectories])
    offset = np.nanmean(mag, axis=0)
    radius = float(np.nanmean(np.linalg.norm(mag - offset, axis=1)))
    return OrientationPredictor(module, {"all": MagCalibration(offset, np.eye(3) / radius, radius)})


def bench_simulator(root: Path, preset: str, seed: int) -> Row:
    summary, wall, cpu = timed(lambda: simulate_dataset(root, preset=preset, seed=seed))
    rate = summary["total_hours"] * 3600 / wall
    return Row("simulator", f"preset {preset}: {summary['total_hours']:.2f} h of data in {wall:.1f} s "
               f"(20 h: {20 * 3600 / rate:.0f} s)", rate, "s of data / s", SIMULATOR_TARGET,
               target_note="20 h in < 2 min", cpu_share=cpu / wall)


def bench_reader(root: Path) -> tuple[list[Trajectory], Row]:
    trajectories, wall, cpu = timed(lambda: read_idol_root(root))
    data = seconds_of_data(trajectories)
    return trajectories, Row("reader", f"{len(trajectories)} files, {data / 3600:.2f} h in {wall:.1f} s",
                             data / wall, "s of data / s", target_note="OrientNet's rate", cpu_share=cpu / wall)


def bench_offline(predictor: OrientationPredictor, batch: list[Trajectory], threads: int):
    """OrientNet over one padded batch on 1 and on ``threads`` torch threads, then on the faster of
    the two (on a busy machine, per-step thread synchronisation of the LSTM can cost more than the
    second thread gains) the EKF and OrientNet + EKF. Returns the rows, the OrientNet + EKF outputs
    and the thread count used."""
    data = seconds_of_data(batch)
    where = f"{len(batch)} trajectories, {data / 3600:.2f} h"
    inputs = [predictor.inputs(t) for t in batch]
    timings = {}
    for n_threads in sorted({1, threads}):
        torch.set_num_threads(n_threads)
        (q_net, cov_net, _), wall, cpu = timed(lambda: predictor.network(inputs))
        timings[n_threads] = wall, cpu
    best = min(timings, key=lambda n: timings[n][0])
    rows = [Row("OrientNet batched", f"{where}, {n_threads_text(n)}"
                + (" (the faster: used below)" if n == best and len(timings) > 1 else ""),
                data / wall, "s of data / s", OFFLINE_TARGET, cpu_share=cpu / wall)
            for n, (wall, cpu) in timings.items()]

    # The EKF alone on the network's outputs (padded steps masked): the fast path.
    B, N = q_net.shape[:2]
    gyr = torch.zeros(B, N, 3, dtype=torch.float64)
    dt = torch.zeros(B, N, dtype=torch.float64)
    used = torch.zeros(B, N, dtype=torch.bool)
    for b, traj in enumerate(batch):
        gyr[b, :len(traj)] = torch.from_numpy(traj.gyr)
        dt[b, :len(traj)] = torch.from_numpy(np.diff(traj.t, prepend=traj.t[0]))
        used[b, :len(traj)] = True
    ekf = OrientationEKF()
    with torch.no_grad():
        _, wall, cpu = timed(lambda: ekf(gyr, dt, q_net, cov_net, update_mask=used), repeat=2)
    rows.append(Row("EKF batched, fast path", f"batch {B}, {N} steps, {1e6 * wall / N:.0f} µs per step",
                    data / wall, "s of data / s", OFFLINE_TARGET, cpu_share=cpu / wall))

    # The EKF with a gyro-bias state (numpy, evaluation only) on the same batch.
    bias_ekf = GyroBiasEKF()
    _, wall, cpu = timed(lambda: bias_ekf(gyr.numpy(), dt.numpy(), q_net.double().numpy(), cov_net.double().numpy(),
                                          update_mask=used.numpy()))
    rows.append(Row("EKF with gyro-bias state, batched", f"batch {B}, {N} steps, {1e6 * wall / N:.0f} µs per step",
                    data / wall, "s of data / s", target_note="beyond the paper, no target", cpu_share=cpu / wall))

    # The differentiable reference path (training uses it) on the first steps, one torch thread
    # (its best: each of its ~100 torch calls per step is tiny).
    torch.set_num_threads(1)
    k = REFERENCE_STEPS
    args = (gyr[:, :k], dt[:, :k], q_net[:, :k], cov_net[:, :k], None, None, used[:, :k])
    _, wall, cpu = timed(lambda: ekf._forward_reference(*args), repeat=2)
    rows.append(Row("EKF batched, reference path", f"batch {B}, {k} steps, {1e6 * wall / k:.0f} µs per step, 1 thread",
                    B * k / RATE_HZ / wall, "s of data / s", target_note="for comparison", cpu_share=cpu / wall))
    torch.set_num_threads(best)
    outputs, wall, cpu = timed(lambda: predictor.orientnet_ekf_many(batch))
    rows.append(Row("OrientNet + EKF batched", f"orientnet_ekf_many, {where}, {n_threads_text(best)}", data / wall,
                    "s of data / s", OFFLINE_TARGET, cpu_share=cpu / wall))
    few = batch[:3]
    _, wall, cpu = timed(lambda: [predictor.orientnet_ekf(t) for t in few])
    rows.append(Row("OrientNet + EKF one at a time", f"orientnet_ekf, {len(few)} trajectories, {n_threads_text(best)}",
                    seconds_of_data(few) / wall, "s of data / s", target_note="for comparison", cpu_share=cpu / wall))
    return rows, outputs, best


def bench_streaming(predictor: OrientationPredictor, traj: Trajectory, seconds: float) -> list[Row]:
    """OrientNet + EKF on 1 s chunks of one recording, batch 1, one thread (``OrientationStream``)."""
    torch.set_num_threads(1)
    chunk = int(RATE_HZ)
    n = min(len(traj), int(seconds * RATE_HZ)) // chunk * chunk
    chunks = [traj.slice(start, start + chunk) for start in range(0, n, chunk)]

    def per_chunk_ms(step: Callable) -> tuple[np.ndarray, np.ndarray]:
        wall, cpu = [], []
        for piece in chunks:
            w, c = time.perf_counter(), time.thread_time()
            step(piece)
            wall.append(time.perf_counter() - w)
            cpu.append(time.thread_time() - c)
        return 1e3 * np.array(wall[1:]), 1e3 * np.array(cpu[1:])  # the first chunk warms up

    wall, cpu = per_chunk_ms(predictor.stream().push)
    state = [None]

    def network_only(piece: Trajectory) -> None:
        _, _, state[0] = predictor.onnx()(predictor.inputs(piece), state[0])

    net_wall, net_cpu = per_chunk_ms(network_only)
    where = f"batch 1, 1 thread, {len(wall)} chunks of {chunk} samples"
    unit = "ms per 1 s of data"
    return [
        Row("streaming OrientNet + EKF", f"{where}: mean", float(wall.mean()), unit, STREAMING_TARGET_MS,
            higher_is_better=False, cpu_share=cpu.sum() / wall.sum()),
        Row("streaming OrientNet + EKF", f"{where}: 95th percentile", float(np.percentile(wall, 95)), unit),
        Row("streaming OrientNet + EKF", f"{where}: mean CPU time (≈ wall on an idle core)", float(cpu.mean()), unit,
            STREAMING_TARGET_MS, higher_is_better=False),
        Row("  of which OrientNet", f"{where}: mean", float(net_wall.mean()), unit,
            cpu_share=net_cpu.sum() / net_wall.sum()),
    ]


def bench_streaming_pipeline(predictor: OrientationPredictor, traj: Trajectory, seconds: float) -> list[Row]:
    """The full pipeline (``PipelineStream``: OrientNet + EKF + paper-size position net) on 1 s
    chunks of one recording, batch 1, one thread, for each of ``STREAM_WINDOWS``. The per-second
    cost includes the final ``flush``; positions are computed in bursts when a window completes."""
    torch.set_num_threads(1)
    chunk = int(RATE_HZ)
    n = min(len(traj), int(seconds * RATE_HZ)) // chunk * chunk
    chunks = [traj.slice(start, start + chunk) for start in range(0, n, chunk)]
    torch.manual_seed(0)
    rows = []
    for window, backend in [(w, BACKENDS[0]) for w in STREAM_WINDOWS] + [(STREAM_WINDOWS[0], "torch")]:
        position = PositionPredictor(PositionModule(net=PositionNet(), test_window=window))
        pipeline = PipelinePredictor(predictor, position)
        warm = pipeline.stream(backend=backend)
        for piece in chunks[:3]:
            warm.push(piece)
        warm.flush()
        stream = pipeline.stream(backend=backend)
        wall, cpu = [], []
        for step in [functools.partial(stream.push, piece) for piece in chunks] + [stream.flush]:
            w, c = time.perf_counter(), time.thread_time()
            step()
            wall.append(time.perf_counter() - w)
            cpu.append(time.thread_time() - c)
        data = n / RATE_HZ
        where = f"{backend}, window {window} samples, batch 1, 1 thread, {len(chunks)} chunks of {chunk} samples"
        unit = "ms per 1 s of data"
        rows += [
            Row("streaming full pipeline", f"{where}: mean", 1e3 * sum(wall) / data, unit, STREAMING_TARGET_MS,
                higher_is_better=False, target_note=f"paper: {PAPER_STREAMING_MS:.0f} ms",
                cpu_share=sum(cpu) / sum(wall)),
            Row("streaming full pipeline", f"{where}: mean CPU time (≈ wall on an idle core)", 1e3 * sum(cpu) / data,
                unit, STREAMING_TARGET_MS, higher_is_better=False),
            Row("streaming full pipeline", f"{where}: slowest chunk (it completes a window)", 1e3 * max(wall), "ms"),
        ]
    return rows


def baseline_modules() -> dict[str, L.LightningModule]:
    """Untrained learned position baselines of their papers' sizes (the configs' defaults)."""
    from idol_lightning.models.ionet import IONet
    from idol_lightning.models.ronin import RoninLSTM, RoninResNet, RoninTCN
    from idol_lightning.models.tlio_net import TlioNet
    from idol_lightning.modules.ionet_module import IonetModule
    from idol_lightning.modules.ronin_module import RoninModule
    from idol_lightning.modules.tlio_module import TlioModule

    # window steps at test as their experiments (conf/experiment/ronin_*.yaml)
    return {"RoNIN-ResNet": RoninModule(net=RoninResNet()), "RoNIN-LSTM": RoninModule(net=RoninLSTM(), window_step=50),
            "RoNIN-TCN": RoninModule(net=RoninTCN(), window_step=50), "IONet": IonetModule(net=IONet()),
            "TLIO network": TlioModule(net=TlioNet())}


def bench_position_baselines(traj: Trajectory, seconds: float) -> list[Row]:
    """Each learned position baseline over the first ``seconds`` of one recording, offline (its
    whole-trajectory inference, ``trajectory_positions``), one thread, in ms per 1 s of data; and
    TLIO's stochastic-cloning EKF per IMU sample (its network's displacements every 10 samples)."""
    from idol_lightning.filters.tlio_ekf import TlioFilter
    from idol_lightning.methods.position.tlio import tlio_trajectory

    torch.set_num_threads(1)
    torch.manual_seed(0)
    part = traj.slice(0, min(len(traj), int(seconds * RATE_HZ)))
    data = len(part) / RATE_HZ
    q = part.q_gt
    x = torch.from_numpy(world_frame_inputs(part, q))
    dt = torch.from_numpy(np.diff(part.t, prepend=part.t[0]).astype(np.float32))
    rows = []
    modules = baseline_modules()
    for name, module in modules.items():
        module.eval()
        with torch.no_grad():
            module.trajectory_positions(x[:400], dt[:400], torch.zeros(2))  # warm-up
            _, wall, _ = timed(lambda: module.trajectory_positions(x, dt, torch.zeros(2)))
        rows.append(Row("position baseline inference", f"{name}, {data:.0f} s offline, 1 thread", 1e3 * wall / data,
                        "ms per 1 s of data", higher_is_better=False))
    with torch.no_grad():
        _, wall, _ = timed(lambda: tlio_trajectory(modules["TLIO network"], TlioFilter(), part, q, step=10))
    rows.append(Row("TLIO network + SC-EKF", f"{data:.0f} s, updates every 10 samples, 1 thread",
                    1e6 * wall / len(part), "µs per IMU sample", higher_is_better=False))
    return rows


def bench_training(root: Path, repeats: int) -> list[Row]:
    """Every position model's training step against a bare-torch loop of the same work and the CPU
    roofline (:mod:`training_throughput`), one thread; then the paper-scale training cost."""
    from training_throughput import measure_all, paper_training_s

    with tempfile.TemporaryDirectory(prefix="idol-bench-train-") as out:
        gemm, results = measure_all(root, Path(out), repeats=repeats, log=lambda _: None)
    return training_rows(gemm, results, paper_training_s(results))


def training_rows(gemm: float, results, paper: dict[str, float]) -> list[Row]:
    """The rows of :func:`bench_training` (the GEMM rate, per model the Lightning / bare-torch ratio,
    the % of the roofline of each loop, and the paper-scale cost)."""
    from training_throughput import PAPER_HOURS_PER_BUILDING, spread

    rows = [Row("training roofline", f"torch.matmul {GEMM_TEXT}, 1 thread, the best of 5 (before and after)",
                gemm / 1e9, "GFLOP/s", target_note="the roofline below")]
    for r in results:
        where = (f"{r.case.name}: window {r.window}, batch {r.batch}, {r.steps} steps × {len(r.bare)} repeats, "
                 f"1 thread, {r.flops_per_step / 1e9:.2f} GFLOP per step" + (f" ({r.note})" if r.note else ""))
        rows += [
            Row("training throughput", f"{where}: bare torch {spread(r.bare)} samples/s, Lightning "
                f"{spread(r.lightning)} (medians of the repeats: ratio)", r.ratio, "Lightning / bare torch",
                1.0 / (1.0 + TRAINING_OVERHEAD_TARGET_PCT / 100.0), target_note="overhead ≤ 20 %"),
            Row("training roofline", f"{r.case.name}: Lightning {r.rate('lightning'):,.0f} samples/s "
                f"(bare torch {r.roofline_pct(gemm, 'bare'):.0f} %)", r.roofline_pct(gemm), "% of GEMM rate",
                ROOFLINE_TARGET_PCT),
        ]
    for name, seconds in paper.items():
        rows.append(Row("paper-scale training", f"{name}: {PAPER_HOURS_PER_BUILDING:g} h of fit data per building, "
                        f"the experiment's epochs and stride, Lightning's rate", seconds / 3600, "h per building"))
    return rows


def bench_scorer(trajectories: list[Trajectory], outputs: list[tuple[np.ndarray, np.ndarray]], pred_dir: Path,
                 threads: int) -> Row:
    torch.set_num_threads(threads)
    for traj, (q, P) in zip(trajectories, outputs):
        write_prediction(prediction_path(pred_dir, traj.meta.name), traj.t, q=q, cov=P)
    _, wall, cpu = timed(lambda: score(trajectories, pred_dir))
    data = seconds_of_data(trajectories)
    return Row("scorer", f"{len(trajectories)} orientation + covariance predictions, {data / 3600:.2f} h, "
               f"{n_threads_text(threads)}", data / wall, "s of data / s", OFFLINE_TARGET, cpu_share=cpu / wall)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = f", load average {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else ""
    malloc = " ".join(f"{k}={os.environ[k]}" for k in ("MALLOC_MMAP_MAX_", "MALLOC_TRIM_THRESHOLD_") if k in os.environ)
    return (f"{cpu}, {os.cpu_count()} CPUs{load}; torch {torch.__version__}, numpy {np.__version__}; "
            f"glibc malloc: {malloc or 'defaults'}")


def print_table(rows: list[Row], console: Console) -> None:
    table = Table(title="idol-lightning benchmarks (docs/benchmarks.md)")
    for name, justify in (("section", "left"), ("workload", "left"), ("measured", "right"), ("unit", "left"),
                          ("target", "right"), ("met", "center"), ("CPU / wall", "right")):
        table.add_column(name, justify=justify)
    for row in rows:
        target = "" if row.target is None else ("≥ " if row.higher_is_better else "≤ ") + f"{row.target:,.4g}"
        target = " ".join(part for part in (target, row.target_note and f"({row.target_note})") if part)
        met = {None: "", True: "[green]yes[/green]", False: "[red]no[/red]"}[row.met]
        share = "" if row.cpu_share is None else f"{row.cpu_share:.2f}"
        table.add_row(row.section, row.workload, f"{row.value:,.4g}", row.unit, target, met, share)
    console.print(table)
    console.print("CPU / wall: process CPU time over wall time; below the threads used, other processes "
                  "had the CPU part of the time and the wall-clock numbers are pessimistic.")


def other_sections(root: Path, args: argparse.Namespace) -> list[Row]:
    """The sections after the simulator but for training (reader, OrientNet and EKF, streaming,
    position baselines' inference, scorer), on the simulated ``root``."""
    console = Console()
    with console.status("reading"):
        trajectories, reader = bench_reader(root)
    predictor = make_predictor(trajectories)
    batch = [t.slice(0, int(args.seconds * RATE_HZ)) for t in trajectories[:BATCH]]
    with console.status("OrientNet and EKF, batched"):
        offline, outputs, threads_used = bench_offline(predictor, batch, args.threads)
    reader.target = max(r.value for r in offline if r.section == "OrientNet batched")
    with console.status("streaming"):
        streaming = bench_streaming(predictor, max(trajectories, key=len), args.seconds)
    with console.status("streaming full pipeline"):
        pipeline = bench_streaming_pipeline(predictor, max(trajectories, key=len), args.seconds)
    with console.status("position baselines"):
        baselines = bench_position_baselines(max(trajectories, key=len), args.seconds)
    with tempfile.TemporaryDirectory(prefix="idol-bench-pred-") as tmp, console.status("scoring"):
        scorer = bench_scorer(batch, outputs, Path(tmp) / "predictions", threads_used)
    return [reader, *offline, *streaming, *pipeline, *baselines, scorer]


def main(argv: Optional[list[str]] = None) -> list[Row]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="mini", help="simulator preset to time and to run the rest on")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2, help="torch threads for the batched sections")
    parser.add_argument("--seconds", type=float, default=120.0,
                        help="s of each trajectory (up to %d of them) used after the reader" % BATCH)
    parser.add_argument("--train-repeats", type=int, default=3,
                        help="alternations of the bare-torch and Lightning training loops per model")
    parser.add_argument("--only", choices=("training",), default=None, help="run one section only")
    args = parser.parse_args(argv)
    console = Console()
    if not console.is_terminal:  # e.g. piped to a file: do not wrap the table at 80 columns
        console = Console(width=200)
    console.print(machine())
    if hasattr(os, "getloadavg") and os.getloadavg()[0] > (os.cpu_count() or 1) - 0.5:
        console.print("[yellow]the machine is busy with other work: timings will be slower than on an idle "
                      "one[/yellow]")
    threads = torch.get_num_threads()
    try:
        with tempfile.TemporaryDirectory(prefix="idol-bench-") as tmp:
            root = Path(tmp) / f"sim-{args.preset}"
            with console.status("simulating"):
                simulator = bench_simulator(root, args.preset, args.seed)
            if args.only == "training":
                with console.status("position-model training"):
                    rows = [simulator, *bench_training(root, args.train_repeats)]
            else:
                rows = [simulator, *other_sections(root, args), *bench_training(root, args.train_repeats)]
    finally:
        torch.set_num_threads(threads)
    print_table(rows, console)
    return rows


if __name__ == "__main__":
    main()
