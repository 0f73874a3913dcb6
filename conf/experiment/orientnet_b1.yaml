# @package _global_
# OrientNet on (simulated) building 1: fit on train/, test on known subjects.
#   python train.py +experiment=orientnet_b1
defaults:
  - override /building: b1
  - override /subjects: known
task_name: orientnet_b1
tags: [orientnet, building1]
trainer:
  max_epochs: 20
