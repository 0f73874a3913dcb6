prediction_writer:
  _target_: idol_lightning.callbacks.PredictionWriter
  output_dir: ${paths.output_dir}/predictions
progress_bar:
  _target_: lightning.pytorch.callbacks.RichProgressBar
