# @package _global_
# OrientNet on real BROAD recordings (Laidig et al. 2021, CC-BY-4.0): fit on some trials, test on others.
#   python train.py +experiment=orientnet_broad
defaults:
  - override /data: broad
task_name: orientnet_broad
tags: [orientnet, broad]
trainer:
  max_epochs: 20
