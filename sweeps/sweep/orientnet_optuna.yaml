# @package _global_
# Optuna (TPE) search over OrientNet's learning rate, LSTM width and burn-in, minimising the
# validation orientation RMSE that train.py returns. Offline: the study lives in memory and its
# best parameters are written to <sweep dir>/optimization_results.yaml.
#   make sweep SWEEP=orientnet_optuna    (= python train.py -m --config-dir sweeps +sweep=orientnet_optuna)
# Persist or share a study with hydra.sweeper.storage=sqlite:///optuna.db. A crashing trial returns
# +inf (recorded as failed in its folder), so the search goes on.
defaults:
  - override /hydra/sweeper: optuna
task_name: orientnet_optuna
test: false
optimized_metric: val/orient_rmse
hydra:
  sweeper:
    direction: minimize
    study_name: orientnet_optuna
    storage: null
    n_trials: 12
    n_jobs: 1
    sampler:
      seed: ${seed}
      n_startup_trials: 4
    params:
      task.optimizer.lr: tag(log, interval(1e-4, 3e-3))
      model.hidden_size: choice(32, 64, 100)
      task.burn_in: choice(25, 50, 100)
