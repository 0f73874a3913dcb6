# BROAD (Laidig et al. 2021, CC-BY-4.0): real IMU with optical ground-truth orientation.
# Trials are chosen by their two-digit prefix; train on some, test on the others.
defaults:
  - sim
  - _self_
root: ${paths.root_dir}/../shared/data/broad
dataset: broad
simulate: null
buildings: [null]
fit_splits: []
test_splits: []
fit_trials: ["02", "07", "10", "15", "24", "30", "32"]
test_trials: ["05", "09", "12", "18", "27", "31", "35"]
val_fraction: 0.15
