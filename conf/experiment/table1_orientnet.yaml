# @package _global_
# Table 1 (paper): OrientNet trained and tested in one building; pick it with building=b1|b2|b3.
#   python train.py -m +experiment=table1_orientnet building=b1,b2,b3 data.simulate.preset=mini
# Paper: Adam, lr 5e-4, batch 64, 20 epochs over ~6 h of training data per building. The mini
# preset has about a sixth of that (b1: 8 fit trajectories, 957 windows, 15 batches of 64), so 40
# epochs (600 steps) here: on 2 CPU cores ~6 s per epoch for b1, about 4 min per building (measured;
# validation RMSE was still falling at epoch 26). At paper scale set trainer.max_epochs=20.
defaults:
  - override /building: b1
  - override /subjects: known
task_name: table1_orientnet
tags: [orientnet, table1]
task:
  optimizer:
    lr: 5.0e-4
data:
  # plain lists in the data module's hparams, so the checkpoint loads with torch's weights_only
  # (load_from_checkpoint in OrientationPredictor and BrossardMethod); ListConfig does not.
  _convert_: all
  batch_size: 64
trainer:
  max_epochs: 40
