# Table 1 (paper): orientation error (rad) of every orientation method in every building, the learned
# methods trained in the building they are tested in. Run by idol_lightning.evaluation.tables.run_table:
#   idol-eval table --spec conf/tables/table1.yaml --orientnet-runs DIR [--brossard-runs DIR] --out DIR [--cross-building]
#   idol-eval table1 --orientnet-runs DIR [--brossard-runs DIR] --out DIR [--cross-building]   (the same)
name: table1
title: "Table 1: orientation error (rad)"
kind: orientation        # position tables (table2-4) are kind: position, the default
# The training runs whose checkpoints the learned methods take, one run per building of each kind
# (--orientnet-runs, --brossard-runs). The first kind is required; a column's test trajectories are
# rebuilt from its run of the first kind it has (runs of one column must test on the same data).
runs: [orientnet, brossard]
# One column per building the runs trained in (building<k>; a BROAD run is the column BROAD).
columns: runs
# Rows: every method of the methods config (--methods NAME,NAME picks some), in its order.
methods: all
methods_config: methods/orientation.yaml   # under conf/; --methods-config FILE for another
metrics: [orient_rmse]   # each column's RMSE over its steps (rad)
# The EKF variants are tuned on every held-out training trajectory (null; N: the first ones holding N min).
# mini: one 4-min trajectory per building; paper scale: 7 (1.2 h) in building 1, 2 in buildings 2 and 3. A
# 20-min cap (2 of building 1's 7) chose a worse filter there (README, "Table 1 at paper scale").
tuning_minutes: null
checkpoint: best         # each run's best validation epoch (named in its status.json, else its newest epoch_*.ckpt), or last
pooled: true             # then the columns over every step of every column: all, mean, median, ≤kσ
heading_aligned:         # also <name>_heading_aligned.md / .csv: every method aligned by heading
  title: "Table 1, every method aligned by heading: orientation error (rad)"
diagnostics: true        # what OrientNet's error is made of: orientnet_diagnostics.md / .json
oracle_sigma: false      # --oracle-sigma: the diagnostics also run the chosen EKF with Σ from the true error
                         # (one more OrientNet pass and the EKF grid per column: minutes on mini)
cross_building: false    # --cross-building: each column's learned methods on the other columns' test sets
wandb: true              # the tables and figures to one W&B run in <out>/wandb (--no-wandb: off)
# torch threads while evaluating (--torch-threads N): batch-1 LSTM steps are too small to share; on a
# loaded 2-core machine 2 threads took 40x longer.
torch_threads: 1
# The paper's numbers {method: {column: [RMSE]}} (real IDOL recordings, iPhone 8), written in brackets
# beside ours as in Tables 2-4. The paper's "OrientNet+EKF (ours)" (its filter, Q chosen "based on
# experimentation with our training data") is shown beside orientnet_ekf_chosen, Table 1's OrientNet + EKF
# (the filter and its numbers chosen on validation data), and beside orientnet_ekf, the paper's filter at
# the paper's Q; the other EKF rows are ablations without a paper number.
paper:
  api: {building1: [0.39], building2: [0.37], building3: [0.40]}            # iOS CoreMotion
  muse: {building1: [0.21], building2: [0.25], building3: [0.45]}
  brossard: {building1: [0.23], building2: [0.30], building3: [0.47]}
  orientnet: {building1: [0.21], building2: [0.44], building3: [0.49]}
  orientnet_ekf: {building1: [0.08], building2: [0.10], building3: [0.14]}
  orientnet_ekf_chosen: {building1: [0.08], building2: [0.10], building3: [0.14]}
