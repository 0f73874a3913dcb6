# Train OrientNet alone with the manifold NLL (paper: Adam, lr 5e-4, batch 64, ~20 epochs).
_target_: idol_lightning.modules.orientation_module.OrientationModule
net: ${model}
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 5.0e-4
  weight_decay: 0.0
scheduler: null
burn_in: 50          # steps at each window start not scored (LSTM warm-up from a zero state)
# The EKF inside training (null: off, the paper's separate training): Q per step (rad²), the scale
# on OrientNet's covariance, and the weight of the fused estimate's NLL added to the loss.
ekf_q_scale: null
ekf_r_scale: 1.0
ekf_loss_weight: 1.0
ekf_init_sigma: 1.0  # rad, the prior's σ about the window's first OrientNet output
init_from: null      # an OrientNet checkpoint whose network weights start this run (fine-tuning)
