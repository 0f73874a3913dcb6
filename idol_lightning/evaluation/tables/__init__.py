"""Every table from a spec: methods × data selections → predictions → scores → markdown and CSV.

A table is a YAML spec in ``conf/tables/``, run by :func:`run_table` (``idol-eval table --spec``;
``idol-eval table1`` is the same with ``conf/tables/table1.yaml``). Keys of every spec:

- ``name``: the files ``<name>.md`` / ``<name>.csv``; ``title``: the markdown's heading;
- ``kind``: ``position`` (Tables 2–4, the default) or ``orientation`` (Table 1);
- ``columns``: the data selections (per kind, below);
- ``methods``: the rows, names of the methods config's entries (``conf/methods/position.yaml``,
  ``conf/methods/orientation.yaml``; another with ``methods_config:``, a path under ``conf/``);
  an orientation table may say ``all`` (every method of its config, in its order, but rows with runs
  of their own and ``opt_in: true`` ones, which run when named: a spec's list, ``--methods``);
- ``metrics``: scorer keys (``ate``, ``t_rte``, ``d_rte`` in m; ``orient_rmse`` in rad);
- ``checkpoint``: ``best`` (a run's best validation epoch, the default: the checkpoint its
  ``status.json`` names, :func:`~idol_lightning.runs.best_checkpoint`) or ``last`` (its final epoch);
  a run whose ``status.json`` says ``running`` (train.py still fitting) is left out, never evaluated;
- ``paper``: the paper's numbers ``{method: {column label: [values in metric order]}}``, written
  in brackets beside ours in the markdown.

Position tables (``table2.yaml``: building 1, known vs unknown subjects; ``table3.yaml``: each
building trained and tested separately; ``table4.yaml``: the baselines on three orientations):

- ``columns``: a list of ``{label, building, split}``: the test trajectories of the position run
  trained in ``building`` (its own data config: the same split as in training), restricted to the
  folder ``split`` (``known``/``unknown``; null: all of the run's test files);
- a method with a network of its own gets the checkpoint of its model's run in the column's
  building, found under ``<position_runs>/<runs>/`` (``runs:`` in the method's config, default
  ``idol``; e.g. ``outputs/position/mini/ronin_resnet/``), and, for the learned orientation, the
  building's OrientNet runs. The column's test trajectories come from the first of the methods'
  runs (every model of a building trains on the same data config); ``orient_rmse`` is the
  orientation the method used, where its prediction files hold one;
- ``figure_methods`` (optional): the methods the trajectory and position-error figures draw (paper
  Fig. 6: ours, TLIO and the best RoNIN), each a name or ``{best_of: [names]}`` (the lowest ATE of
  them in the column); without it every method is drawn.

:func:`position_table` runs it: per column, every method through
:func:`~idol_lightning.evaluation.runner.run_methods` (prediction files and scores under
``out_dir/<column>/``), then ``<name>.md`` / ``<name>.csv`` and the figures (trajectories of the
figure methods on the column's first test trajectory over the floor plan, its position error over time,
the per-trajectory ATE CDF).

Orientation tables (``table1.yaml``):

- ``runs``: the kinds of training runs the learned methods take their checkpoints from, e.g.
  ``[orientnet, brossard]`` (``--orientnet-runs``, ``--brossard-runs``; sweep folders, run folders
  or folders of several, :func:`~idol_lightning.runs.find_runs`); the first is required;
- ``columns: runs``: one column per building the runs trained in (``building<k>``; a BROAD run is the
  column ``BROAD``), its test trajectories rebuilt from its run of the first kind it has (runs of
  one column must test on the same data), its validation trajectories tuning the EKF variants;
- a method whose config says ``runs: NAME`` (an ablation row, e.g. OrientNet without the
  magnetometer) takes the column's run under the folder ``NAME`` beside the first runs folder
  (:func:`method_runs`); ``methods: all`` leaves such rows out (their tables list them by name);
- ``only_columns`` (optional): the column labels to make, e.g. ``[building1]`` for an ablation
  trained in building 1 alone (the other runs found are not read);
- ``test_splits`` (optional, ``--test-splits``): one column per run and test folder,
  ``<label>_<folder>`` (e.g. ``building1_known``, ``building1_unknown``), each testing on that folder
  in place of the run's ``data.test_splits``, all tuned on the run's validation trajectories;
- ``groups`` (optional): ``{NAME: PATTERN}``, each column's RMSE also over the trajectories whose
  recording name matches each pattern (e.g. ``{NoDist: _NoDist_, Dist: _Dist_}``); ``fitted_yaw: true``:
  each column also scored in the Tyrex README's convention, one yaw per file fitted on samples
  500–1000, mean of the per-file RMSE (:mod:`.groups`; ``conf/tables/nexus5.yaml``);
- ``tuning_minutes`` (optional): the EKF variants are tuned on the first validation trajectories
  holding this many minutes (:func:`tuning_set`; all of them without it);
- ``pooled``: then the columns over every step of every column (``all``, mean, median, ≤kσ);
- ``heading_aligned: {title}``: also ``<name>_heading_aligned.md`` / ``.csv``, every method scored
  with one heading offset per trajectory (a check on each method's own alignment);
- ``diagnostics``: what OrientNet's error is made of (``orientnet_diagnostics.md`` / ``.json``);
  ``oracle_sigma``: with it the oracle-σ EKF (``--oracle-sigma``; default off, it costs an EKF grid per column);
- ``cross_building``: also ``cross_building.md`` / ``.csv``, each column's learned methods on the
  other columns' test sets (``--cross-building``);
- ``wandb``: the CSV tables and every figure to one W&B run in ``out_dir/wandb``;
  ``torch_threads``: torch's thread count while evaluating.

:func:`orientation_table` runs it: per column every method through
:func:`run_orientation_benchmark` (``out_dir/<column>/``: predictions, scores, that column's table
and figures), then the method × column table (:func:`benchmark_columns`), pooled over steps by
:mod:`~idol_lightning.evaluation.orientation_benchmark`.

Modules: :mod:`.spec` (keys and checks), :mod:`.dispatch` (:func:`run_table`), :mod:`.position`,
:mod:`.orientation` with :mod:`.columns`, :mod:`.benchmark`, :mod:`.groups` and :mod:`.cross_building`, :mod:`.render`
(markdown and CSV), :mod:`.wandb_log`.

Failures are the same for both kinds: a column or cell that cannot be computed (its run missing, a
failed training, an error while running) is ``"<column>: reason"`` or ``"<column>/<method>:
reason"`` in the result's ``failed``, shown as ``failed`` in the markdown (empty in the CSV) and
listed under it, never as a number; the command exits 1 naming each. Every table is written by
:func:`write_table`.
"""
from __future__ import annotations

from idol_lightning.evaluation.tables.benchmark import run_orientation_benchmark
from idol_lightning.evaluation.tables.columns import tuning_set
from idol_lightning.evaluation.tables.orientation import benchmark_columns, orientation_table
from idol_lightning.evaluation.tables.position import position_table
from idol_lightning.evaluation.tables.render import write_table
from idol_lightning.evaluation.tables.dispatch import run_table
from idol_lightning.evaluation.tables.spec import TABLE1_SPEC, load_spec
from idol_lightning.evaluation.tables.wandb_log import log_to_wandb

__all__ = ["TABLE1_SPEC", "benchmark_columns", "load_spec", "log_to_wandb", "orientation_table", "position_table",
           "run_orientation_benchmark", "run_table", "tuning_set", "write_table"]
