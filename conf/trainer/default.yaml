_target_: lightning.pytorch.trainer.Trainer
default_root_dir: ${paths.output_dir}
min_epochs: 1
max_epochs: 20        # paper: converged within 20 epochs
accelerator: cpu
devices: 1
precision: 32
check_val_every_n_epoch: 1
log_every_n_steps: 10
gradient_clip_val: null
deterministic: true
