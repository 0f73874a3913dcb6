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
