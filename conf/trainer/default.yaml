_target_: lightning.pytorch.trainer.Trainer
default_root_dir: ${paths.output_dir}
min_epochs: 1
max_epochs: 20        # paper: converged within 20 epochs
accelerator: cpu
devices: 1
precision: 32
check_val_every_n_epoch: 1
log_every_n_steps: 10
gradient_clip_val: null        # e.g. 1.0: clip the gradient norm (gradient_clip_algorithm: norm | value)
gradient_clip_algorithm: norm
limit_train_batches: null      # null: all; an int counts batches, a float is a fraction
limit_val_batches: null
limit_test_batches: null
num_sanity_val_steps: 2
deterministic: true
plugins:
  - _target_: idol_lightning.utils.atomic_checkpoint.AtomicCheckpointIO   # checkpoints written atomically
