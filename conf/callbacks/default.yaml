model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "epoch_{epoch:03d}"
  monitor: val/orient_rmse
  mode: min
  save_last: true
  save_top_k: 1
  auto_insert_metric_name: false
  every_n_epochs: 1
finite_loss:
  _target_: idol_lightning.callbacks.FiniteLossGuard
prediction_writer:
  _target_: idol_lightning.callbacks.PredictionWriter
  output_dir: ${paths.output_dir}/predictions
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
progress_bar:
  _target_: lightning.pytorch.callbacks.RichProgressBar
model_summary:
  _target_: lightning.pytorch.callbacks.RichModelSummary
  max_depth: 2
