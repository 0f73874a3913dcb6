# A deep ensemble of OrientNets (beyond the paper): Table 1's OrientNet of each building and the same
# experiment trained again with seed=1 (runs in outputs/table1/PRESET/orientnet_seed1), their mean
# orientation with Σ = their own plus their disagreement, alone and through Table 1's EKF choice (the
# same variants and grid, chosen on the same validation trajectories), beside the single network and
# the API and VQF, same test files.
name: ablation_ensemble
title: "A deep ensemble of two OrientNets vs one: orientation error (rad)"
kind: orientation
runs: [orientnet]
columns: runs
methods: [api, vqf, orientnet, orientnet_ensemble, orientnet_ekf_chosen, orientnet_ekf_chosen_ensemble]
methods_config: methods/orientation.yaml
metrics: [orient_rmse]
checkpoint: best
pooled: false
diagnostics: false
cross_building: false
wandb: true
torch_threads: 1
