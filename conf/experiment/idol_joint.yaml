# @package _global_
# IDOL fine-tuned end to end on the 5-D pose (paper §"Position Module Training"): OrientNet + EKF +
# position net, started from a trained OrientNet run and a trained position run, 5 epochs on windows of
# the curriculum's end length (2000 samples, batch bounded by callbacks.curriculum.max_samples_per_batch).
#   python train.py +experiment=idol_joint task.orientation_checkpoint=<orientnet run>/checkpoints/epoch_XXX.ckpt \
#       task.position_checkpoint=<position run>/checkpoints/epoch_XXX.ckpt
#   ... task.freeze_orientnet=true             # OrientNet fixed: the position net adapts to the learned orientation
#   ... callbacks.curriculum.start=100         # a growing window instead (100 → 2000 over callbacks.curriculum.duration)
#   ... task.ekf=bias_gated task.ekf_record=outputs/table1/<preset>/building1/tuning.json
#                                              # the tables' gated bias-state EKF (differentiable), at Table 1's choice
# The networks come from the two checkpoints (their sizes too: the model group is not used).
defaults:
  - override /task: joint
  - override /callbacks: position
task_name: idol_joint
tags: [idol, joint]
optimized_metric: val/ate
data:
  _target_: idol_lightning.data.joint_datamodule.JointDataModule
  orientation_checkpoint: ${task.orientation_checkpoint}
  calibration: checkpoint   # the OrientNet checkpoint's magnetometer calibration (no new fit)
  window: 2000        # samples (the curriculum sets it per epoch; this is the length without one)
  stride: 100
  batch_size: 64
callbacks:
  curriculum:
    start: 2000       # a fixed window at the curriculum's end length
    end: 2000
  model_checkpoint:
    monitor: val/ate
trainer:
  max_epochs: 5
