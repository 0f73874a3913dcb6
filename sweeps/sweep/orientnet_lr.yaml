# @package _global_
# Grid over OrientNet's learning rate and LSTM width: 3 x 2 trials, run one after another.
#   make sweep SWEEP=orientnet_lr        (= python train.py -m --config-dir sweeps +sweep=orientnet_lr)
# Each trial's folder is <log_dir>/orientnet_lr/multiruns/<time>/<n>; a trial that crashes writes
# FAILED and status.json there and the sweep goes on. Trials are compared on validation only
# (test: false); test the chosen configuration afterwards.
task_name: orientnet_lr
test: false
hydra:
  sweeper:
    params:
      task.optimizer.lr: 1e-3,5e-4,2e-4
      model.hidden_size: 64,100
