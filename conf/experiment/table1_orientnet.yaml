# @package _global_
# Table 1 (paper): OrientNet trained and tested in one building; pick it with building=b1|b2|b3.
#   python train.py -m +experiment=table1_orientnet building=b1,b2,b3 data.simulate.preset=mini
# Paper: Adam, lr 5e-4, batch 64, 20 epochs over ~6 h of training data per building. mini has a
# sixth of that (b1: 8 fit trajectories, 1909 windows at the default stride of 100, 30 batches;
# b2/b3: 5 fit trajectories, ~1100 windows, 18 batches), so 60 epochs here (measured on mini b3:
# validation RMSE 1.70 → 0.78 at epoch 40, best 0.64 at epoch 64, flat to 120; with 40 epochs at
# stride 200 it had not left its initial plateau, 1.63). On 2 free cores ~6.5 s per epoch in b1,
# ~4 s in b2/b3: about 15 min for the three buildings. At paper scale set trainer.max_epochs=20.
defaults:
  - override /building: b1
  - override /subjects: known
task_name: table1_orientnet
tags: [orientnet, table1]
task:
  optimizer:
    lr: 5.0e-4
data:
  batch_size: 64
trainer:
  max_epochs: 60
