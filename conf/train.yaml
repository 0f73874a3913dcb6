# Entry config of train.py. Compose with groups, e.g.
#   python train.py +experiment=orientnet_b1
#   python train.py data=idol data.root=/path/to/idol building=b2 subjects=unknown
#   python train.py -m model.net.hidden_size=64,100 (multirun)
defaults:
  - _self_
  - paths: default
  - data: sim
  - building: b1
  - subjects: known
  - orientation: null   # position tasks: ground_truth | api | learned (conf/orientation/)
  - model: orientnet
  - task: orientation
  - callbacks: default
  - logger: default
  - trainer: cpu
  - hydra: default

task_name: train
tags: []
seed: 42
train: true
test: true           # evaluate the best checkpoint on the test trajectories after training
ckpt_path: null      # a checkpoint to resume from; "last" resumes from this run folder's last.ckpt
resume: false        # true: a run folder whose status.json says completed is skipped, else its last.ckpt (if
                     # any) is resumed: the rule of make's cells and of one-job-per-cell launchers (docs/experiments.md)
