"""Training throughput of every position model (``make bench``): Lightning against bare torch and the roofline.

Each case composes its experiment's config (``conf/experiment/<name>.yaml``: the network, task,
window, stride and batch; IDOL's position net at both ends of its curriculum, 100 and 2000 samples,
with the curriculum's batch bound) on the bench's simulated data and times its training step two
ways that differ only in Lightning:

- **bare torch**: ``for batch in loader: opt.zero_grad(); module.training_loss(batch).backward(); opt.step()``
- **Lightning**: ``Trainer.fit`` with the project's trainer config (``conf/trainer/cpu.yaml``:
  ``deterministic``, precision, its plugin) and the module's ``training_step`` (the same
  ``training_loss`` plus its logging), no validation, checkpointing or progress bar.

Both start from the same weights and optimiser (``configure_optimizers``), read a fresh
``train_dataloader()`` of the same datamodule seeded alike (the same windows in the same order, the
same augmentation draws), run on one torch thread with the same deterministic-algorithms setting,
skip the same ``warmup`` steps and time the same steps, wall clock between the ends of consecutive
steps (fetching the next batch included in both). The two loops alternate, ``repeats`` times,
Lightning first every other time, so that neither always gets the warmer allocator.

FLOPs per step: ``torch.utils.flop_counter.FlopCounterMode`` over one forward and backward, except
for ``nn.LSTM``, whose CPU kernel the counter does not see: its forward is counted as
``2·B·T·4H·(I + H)`` per layer and direction and its backward as twice that (the standard GEMM
count), replacing what the counter saw of it. The roofline is the GEMM rate measured in the same run
(a large ``torch.matmul``, one thread): ``% of roofline = FLOPs per step / step time / GEMM rate``.
"""
from __future__ import annotations

import copy
import logging
import math
import statistics
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional, Sequence

import hydra
import lightning as L
import numpy as np
import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

RATE_HZ = 100.0
PAPER_HOURS_PER_BUILDING = 6.0  # h of fit data per building at paper scale (the paper's ≈ 6 h per building)
TARGET_SAMPLES = 250_000  # samples of data per timed loop (steps = this / (batch · window), at least MIN_STEPS)
MIN_STEPS = 3
GEMM_SIZE = 2048


@dataclass(frozen=True)
class Case:
    """One position model's training step: its experiment and the overrides that pick the workload."""

    name: str
    experiment: str
    overrides: tuple[str, ...] = ()
    epochs_note: str = ""


# The models of Tables 2–4 as their experiments train them; IDOL's curriculum at its two ends
# (conf/callbacks/position.yaml: batch = min(64, 25600 // window)).
CASES: tuple[Case, ...] = (
    Case("IDOL position net, window 100", "idol_position", ("data.window=100", "data.batch_size=64")),
    Case("IDOL position net, window 2000", "idol_position", ("data.window=2000", "data.batch_size=12")),
    Case("IONet", "ionet"),
    Case("RoNIN-LSTM", "ronin_lstm"),
    Case("RoNIN-TCN", "ronin_tcn"),
    Case("RoNIN-ResNet", "ronin_resnet"),
    Case("TLIO network", "tlio_position"),
)


@dataclass
class Throughput:
    """What one case measured; rates in samples of data (IMU samples in the training windows) per s."""

    case: Case
    window: int
    batch: int
    stride: int
    epochs: int
    steps: int
    flops_per_step: float
    windows_by_epoch: Optional[list[int]] = None  # the curriculum's window per epoch (samples), if any
    bare: list[float] = field(default_factory=list)  # samples / s, median step of each repeat
    lightning: list[float] = field(default_factory=list)
    note: str = ""

    @property
    def samples_per_step(self) -> int:
        return self.window * self.batch

    def rate(self, which: str) -> float:
        return statistics.median(getattr(self, which))

    @property
    def ratio(self) -> float:
        return self.rate("lightning") / self.rate("bare")

    def roofline_pct(self, gemm_flops: float, which: str = "lightning") -> float:
        return 100.0 * self.flops_per_step * self.rate(which) / self.samples_per_step / gemm_flops

    def paper_epoch_s(self, which: str = "lightning") -> float:
        """s per epoch on ``PAPER_HOURS_PER_BUILDING`` h of fit data: its windows every ``stride``
        samples, each ``window`` samples, at the measured rate."""
        samples = PAPER_HOURS_PER_BUILDING * 3600 * RATE_HZ
        return samples / self.stride * self.window / self.rate(which)


def gemm_rate(size: int = GEMM_SIZE, repeat: int = 5) -> float:
    """FLOP/s of a ``size × size`` float32 ``torch.matmul`` on the current threads (the best of ``repeat``)."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    a @ b
    best = min(_wall(lambda: a @ b) for _ in range(repeat))
    return 2.0 * size ** 3 / best


def _wall(fn: Callable) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def lstm_forward_flops(lstm: nn.LSTM, batch: int, steps: int) -> float:
    """Multiply-add FLOPs (2 per MAC) of ``lstm``'s gate GEMMs over ``batch × steps``."""
    directions = 2 if lstm.bidirectional else 1
    total = 0.0
    for layer in range(lstm.num_layers):
        inputs = lstm.input_size if layer == 0 else lstm.hidden_size * directions
        total += directions * 2.0 * batch * steps * 4 * lstm.hidden_size * (inputs + lstm.hidden_size)
    return total


def step_flops(loss_fn: Callable[[dict], torch.Tensor], module: nn.Module, batch: dict) -> float:
    """FLOPs of one forward and backward of ``loss_fn(batch)`` (module docstring: LSTMs counted analytically)."""
    shapes: list[tuple[nn.LSTM, torch.Size]] = []
    hooks = [m.register_forward_hook(lambda m, args, out: shapes.append((m, args[0].shape)))
             for m in module.modules() if isinstance(m, nn.LSTM)]
    try:
        with FlopCounterMode(display=False) as counter:
            loss_fn(batch).backward()
    finally:
        for hook in hooks:
            hook.remove()
    module.zero_grad(set_to_none=True)
    total = float(counter.get_total_flops())
    for lstm, shape in shapes:
        b, t = (shape[0], shape[1]) if lstm.batch_first else (shape[1], shape[0])
        probe = copy.deepcopy(lstm)
        with FlopCounterMode(display=False) as seen:  # what the counter saw of this LSTM alone
            out, _ = probe(torch.randn(*shape))
            out.sum().backward()
        total += 3.0 * lstm_forward_flops(lstm, b, t) - float(seen.get_total_flops())
    return total


class StepMarks(L.Callback):
    """Wall clock at the end of every training batch (after the optimiser step)."""

    def __init__(self) -> None:
        self.marks: list[float] = []
        self.threads: set[int] = set()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        self.marks.append(time.perf_counter())
        self.threads.add(torch.get_num_threads())


def _median_rate(marks: Sequence[float], warmup: int, samples_per_step: int) -> float:
    """Samples / s of the median timed step: steps ``warmup + 1 …`` (differences of step ends)."""
    steps = np.diff(np.asarray(marks[warmup:]))
    return samples_per_step / float(np.median(steps))


def compose_case(case: Case, root: Path, output_dir: Path, extra: Sequence[str] = ()):
    """The case's experiment config on the dataset ``root`` (building 1, all subjects, as make's cells)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import open_dict

    from idol_lightning.paths import CONFIG_DIR

    overrides = [f"+experiment={case.experiment}", "building=b1", "subjects=all", f"data.root={root}",
                 "logger=none", "task.scheduler=null", *case.overrides, *extra]  # schedulers step per epoch: none timed
    with initialize_config_dir(version_base="1.3", config_dir=str(CONFIG_DIR)):
        cfg = compose(config_name="train", overrides=overrides, return_hydra_config=True)
        with open_dict(cfg):
            cfg.hydra.runtime.output_dir = str(output_dir)
            cfg.hydra.job.num = 0
        HydraConfig.instance().set_config(cfg)
        with open_dict(cfg):
            del cfg["hydra"]
    return cfg


def bare_torch_loop(module: L.LightningModule, loader, steps: int) -> list[float]:
    """The training loop without Lightning; the step-end marks (wall clock, s)."""
    optimizer = module.configure_optimizers()
    optimizer = optimizer["optimizer"] if isinstance(optimizer, dict) else optimizer
    module.train()
    marks = []
    for _, batch in zip(range(steps), loader):
        optimizer.zero_grad(set_to_none=True)
        module.training_loss(batch).backward()
        optimizer.step()
        marks.append(time.perf_counter())
    return marks


def lightning_loop(module: L.LightningModule, datamodule, trainer_cfg, steps: int) -> tuple[list[float], set[int]]:
    """``Trainer.fit`` for ``steps`` batches with the project's trainer config; the step-end marks."""
    timer = StepMarks()
    trainer = hydra.utils.instantiate(trainer_cfg, max_epochs=1, min_epochs=1, limit_train_batches=steps,
                                      limit_val_batches=0, num_sanity_val_steps=0, logger=False,
                                      enable_checkpointing=False, enable_progress_bar=False,
                                      enable_model_summary=False, callbacks=[timer])
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*does not have many workers.*")
        warnings.filterwarnings("ignore", message=".*LeafSpec.*")
        trainer.fit(module, datamodule=datamodule)
    return timer.marks, timer.threads


def measure_case(case: Case, root: Path, output_dir: Path, warmup: int = 2, repeats: int = 3,
                 steps: Optional[int] = None, extra: Sequence[str] = ()) -> Throughput:
    """Bare torch against Lightning for one case (module docstring), one torch thread."""
    cfg = compose_case(case, root, output_dir, extra)
    torch.set_num_threads(1)
    datamodule = hydra.utils.instantiate(cfg.data)
    datamodule.setup("fit")
    window, batch, stride = int(cfg.data.window), int(cfg.data.batch_size), int(cfg.data.stride)
    if steps is None:
        steps = max(MIN_STEPS, math.ceil(TARGET_SAMPLES / (window * batch)))
    note = ""
    available = len(datamodule.train_dataloader())
    if available < warmup + steps + 1:  # too few windows on a small preset: denser windows, same step
        dense = max(1, stride * available // (warmup + steps + 2))
        datamodule.train_set.stride = dense
        datamodule.train_set.set_window(window)
        note = f"windows every {dense} samples here (the experiment: {stride}) to have {warmup + steps} batches"
    torch.manual_seed(0)
    initial = hydra.utils.instantiate(cfg.task)
    deterministic = bool(cfg.trainer.get("deterministic", False))
    curriculum = (cfg.get("callbacks") or {}).get("curriculum")
    epochs = int(cfg.trainer.max_epochs)
    schedule = None if curriculum is None else hydra.utils.instantiate(curriculum)
    result = Throughput(case, window, batch, stride, epochs, steps,
                        step_flops(initial.training_loss, initial, next(iter(datamodule.train_dataloader()))),
                        windows_by_epoch=None if schedule is None else [schedule.schedule(e) for e in range(epochs)],
                        note=note)
    threads_seen: set[int] = set()
    for rep in range(repeats):
        for which in (("bare", "lightning") if rep % 2 == 0 else ("lightning", "bare")):
            module = copy.deepcopy(initial)
            torch.set_num_threads(1)
            torch.use_deterministic_algorithms(deterministic)
            torch.manual_seed(1000 + rep)  # the loader's order and the augmentation draws
            if which == "bare":
                marks = bare_torch_loop(module, datamodule.train_dataloader(), warmup + steps)
                threads_seen.add(torch.get_num_threads())
            else:
                marks, threads = lightning_loop(module, datamodule, cfg.trainer, warmup + steps)
                threads_seen |= threads
            getattr(result, which).append(_median_rate(marks, warmup - 1, result.samples_per_step))
    torch.use_deterministic_algorithms(False)
    if threads_seen != {1}:
        raise RuntimeError(f"{case.name}: the loops ran on {sorted(threads_seen)} torch threads, not 1")
    return result


def paper_training_s(results: Sequence[Throughput]) -> dict[str, float]:
    """Training seconds per building at paper scale (``PAPER_HOURS_PER_BUILDING``) for each model at
    its experiment's epochs, Lightning's rate. A model with a curriculum measured at both of its ends
    (IDOL: 100 → 2000 samples, windows every ``stride``) costs each epoch at its window, the
    per-sample time interpolated linearly in the window between the two measured ends."""
    out: dict[str, float] = {}
    by_experiment: dict[str, list[Throughput]] = {}
    for r in results:
        by_experiment.setdefault(r.case.experiment, []).append(r)
    for experiment, rs in by_experiment.items():
        if rs[0].windows_by_epoch is None or len(rs) < 2:
            out.update({r.case.name: r.epochs * r.paper_epoch_s() for r in rs})
            continue
        short, long_ = min(rs, key=lambda r: r.window), max(rs, key=lambda r: r.window)
        cost = {r.window: 1.0 / r.rate("lightning") for r in (short, long_)}
        total = 0.0
        for w in long_.windows_by_epoch:
            frac = (w - short.window) / (long_.window - short.window)
            per_sample = cost[short.window] + frac * (cost[long_.window] - cost[short.window])
            total += PAPER_HOURS_PER_BUILDING * 3600 * RATE_HZ / long_.stride * w * per_sample
        out[f"{experiment} ({len(long_.windows_by_epoch)} epochs, curriculum {short.window} → {long_.window})"] = total
    return out


def spread(values: Sequence[float]) -> str:
    return f"{min(values):,.0f}–{max(values):,.0f}" if len(values) > 1 else f"{values[0]:,.0f}"


def measure_all(root: Path, output_dir: Path, cases: Sequence[Case] = CASES, log: Callable[[str], None] = print,
                **kwargs) -> tuple[float, list[Throughput]]:
    """The GEMM rate (FLOP/s, one thread, measured before and after the cases: the higher) and every case."""
    logging.getLogger("lightning.pytorch").setLevel(logging.WARNING)
    torch.set_num_threads(1)
    gemm = gemm_rate()
    results = []
    for case in cases:
        log(f"training throughput: {case.name}")
        results.append(measure_case(case, root, output_dir, **kwargs))
    return max(gemm, gemm_rate()), results
